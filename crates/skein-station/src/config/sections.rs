//! The tables of a flight config, each with its defaults.

use serde::{Deserialize, Serialize};
use skein_types::checks::Checks;

/// `[bus]`: how predictions travel between drone tasks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Extra communication delay (rounds). 0: a plan shared at the end of round k is used
    /// in round k + 1 (the synchronous algorithm's own lag); d: in round k + 1 + d.
    pub delay_rounds: u32,
    /// Gaussian jitter of the delay (rounds, the report's eq. 4.6): each message is
    /// delayed by `delay_rounds + N(0, delay_std_rounds^2)` rounds, rounded and at least 0.
    pub delay_std_rounds: f64,
    /// Probability that a message is lost.
    pub drop_prob: f64,
    /// Over Zenoh (`skein sim --bus zenoh`): agents plan against exactly the plans the
    /// in-process bus would deliver, so a flight reproduces the in-process one plan for plan.
    /// `false`: each agent plans against the newest plans that reached it over the network.
    pub lockstep: bool,
    /// Over Zenoh: how long the station waits for an agent's plan in a round (ms); an agent
    /// that does not answer in time misses the round and its drone holds.
    pub reply_timeout_ms: u32,
}

impl BusConfig {
    /// Check every key against its documented range.
    pub fn check(&self, c: &mut Checks) {
        c.count("delay_rounds", u64::from(self.delay_rounds), 0, 1000);
        c.range("delay_std_rounds", self.delay_std_rounds, 0.0, 100.0);
        c.range("drop_prob", self.drop_prob, 0.0, 1.0);
        c.count("reply_timeout_ms", u64::from(self.reply_timeout_ms), 1, 600_000);
    }

    /// True when messages can arrive late or not at all.
    pub fn is_lossy_or_late(&self) -> bool {
        self.delay_rounds > 0 || self.delay_std_rounds > 0.0 || self.drop_prob > 0.0
    }

    /// The robust controller's settings for this bus, or `None` for the synchronous one
    /// (`[mpc.robust] sharing`; `auto`: robust exactly when [`Self::is_lossy_or_late`]).
    /// Unset rounds follow the bus: the delay bound is the delay plus twice the jitter
    /// (rounded up), the loss wait the fewest rounds with `drop_prob^(rounds + 1) <= 1 %`.
    pub fn robust_params(&self, r: &skein_mpc::RobustConfig) -> Option<skein_mpc::RobustParams> {
        self.robust_params_if(r, self.is_lossy_or_late())
    }

    /// The robust controller's settings for agents planning over a network (Zenoh): `auto`
    /// is robust unless the agents run in lockstep, when they fly what the in-process bus would.
    pub fn network_robust_params(&self, r: &skein_mpc::RobustConfig) -> Option<skein_mpc::RobustParams> {
        self.robust_params_if(r, !self.lockstep || self.is_lossy_or_late())
    }

    fn robust_params_if(&self, r: &skein_mpc::RobustConfig, auto: bool) -> Option<skein_mpc::RobustParams> {
        use skein_mpc::Sharing;
        let robust = match r.sharing {
            Sharing::Auto => auto,
            Sharing::Synchronous => false,
            Sharing::Robust => true,
        };
        let jitter = (2.0 * self.delay_std_rounds).ceil() as u32;
        let delay_bound_rounds = r.delay_bound_rounds.unwrap_or(self.delay_rounds + jitter);
        let loss_wait_rounds = r
            .loss_wait_rounds
            .unwrap_or_else(|| (0..32u32).find(|w| self.drop_prob.powi(*w as i32 + 1) <= 0.01 + 1e-12).unwrap_or(32));
        robust.then_some(skein_mpc::RobustParams {
            delay_bound_rounds,
            loss_wait_rounds,
            horizon_steps: r.horizon_steps,
            n_ctrl: r.n_ctrl,
        })
    }
}

impl Default for BusConfig {
    fn default() -> Self {
        Self { delay_rounds: 0, delay_std_rounds: 0.0, drop_prob: 0.0, lockstep: false, reply_timeout_ms: 150 }
    }
}

/// `[link]`: setpoint streaming, link security, and what the links ask of the drones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Setpoints per second per drone.
    pub setpoint_rate_hz: f64,
    /// Crazyflies (`udp://`, `radio://`): read their log blocks (state estimate, battery,
    /// supervisor, RSSI) and set `crazyflie_params` over CRTP's log and parameter ports.
    pub crazyflie_telemetry: bool,
    /// Crazyflie parameters set at connection and read back, by full name
    /// (`{ "stabilizer.estimator" = 2 }`). `commander.enHighLevel = 1` is added when
    /// `fly.onboard_takeoff` is on, unless given here.
    pub crazyflie_params: std::collections::BTreeMap<String, f64>,
    /// MAVLink 2 signing: a file holding the 32-byte key as 64 hex digits, relative to the
    /// config file. Never the key itself: the config's text goes into every flight log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mavlink_key_file: Option<std::path::PathBuf>,
}

impl LinkConfig {
    /// Check every key against its documented range (at least one setpoint a round of `h_s`).
    pub fn check(&self, c: &mut Checks, h_s: f64) {
        c.range("setpoint_rate_hz", self.setpoint_rate_hz, (1.0 / h_s).clamp(0.5, 100.0), 1000.0);
        c.count("crazyflie_params", self.crazyflie_params.len() as u64, 0, 64);
        for (name, v) in &self.crazyflie_params {
            let key = format!("crazyflie_params.\"{name}\"");
            let parts: Vec<&str> = name.split('.').collect();
            let named = parts.len() == 2 && parts.iter().all(|p| !p.is_empty() && p.len() <= 30 && p.is_ascii());
            c.require(&key, named, "a parameter is named `group.name` (ASCII, as in the firmware's TOC)");
            c.require(&key, v.is_finite(), "must be a finite number");
        }
        let empty = self.mavlink_key_file.as_ref().is_some_and(|p| p.as_os_str().is_empty());
        c.require("mavlink_key_file", !empty, "is empty: name the file that holds the key");
    }
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            setpoint_rate_hz: 50.0,
            crazyflie_telemetry: true,
            crazyflie_params: Default::default(),
            mavlink_key_file: None,
        }
    }
}

/// Most goals `[mission] goals` may list.
pub const MAX_GOALS: usize = 10_000;

/// `[mission]`: who flies where, and when a flight is done.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Who flies to which goal: `fixed` (each drone's own `goal`), `hungarian` (the optimum,
    /// computed by the station) or `auction` (the drones' distributed auction over the bus).
    pub assignment: skein_assign::Method,
    /// The goals to give out (m, world) when `assignment` is not `fixed`; the drones then list
    /// no `goal`.
    pub goals: Vec<[f64; 3]>,
    /// The auction's bid increment (m^2): its total is within drones x this of the optimum.
    pub auction_epsilon_m2: f64,
    /// Give up after this long (s).
    pub max_time_s: f64,
    /// A drone has arrived within this distance of its goal (m) ...
    pub goal_tol_m: f64,
    /// ... and below this speed (m/s).
    pub goal_vel_tol_mps: f64,
    /// All drones must stay arrived this long before the flight ends (s).
    pub settle_s: f64,
}

impl MissionConfig {
    /// Check every key against its documented range (a flight lasts at most an hour).
    pub fn check(&self, c: &mut Checks) {
        c.above("max_time_s", self.max_time_s, 0.0, 3600.0);
        c.above("goal_tol_m", self.goal_tol_m, 0.0, 1.0);
        c.above("goal_vel_tol_mps", self.goal_vel_tol_mps, 0.0, 1.0);
        c.range("settle_s", self.settle_s, 0.0, 60.0);
        c.above("auction_epsilon_m2", self.auction_epsilon_m2, 0.0, 1.0);
        if self.goals.len() > MAX_GOALS {
            c.fail("goals", format!("{} goals; at most {MAX_GOALS}", self.goals.len()));
        }
        match (self.assignment, self.goals.is_empty()) {
            (skein_assign::Method::Fixed, false) => {
                c.fail("goals", "goals are given out only with assignment = \"hungarian\" or \"auction\"")
            }
            (m, true) if m != skein_assign::Method::Fixed => {
                c.fail("goals", format!("assignment = \"{m}\" needs goals"))
            }
            _ => {}
        }
    }
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            assignment: skein_assign::Method::Fixed,
            goals: Vec::new(),
            auction_epsilon_m2: 1e-3,
            max_time_s: 30.0,
            goal_tol_m: 0.05,
            goal_vel_tol_mps: 0.05,
            settle_s: 1.0,
        }
    }
}

/// `[mocap]` (or `mocap = { ... }`): the motion-capture system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    /// Which system: `sitl` (in-process), `natnet` (OptiTrack Motive), `qualisys` (QTM RT), `vrpn`.
    pub kind: MocapKind,
    /// The mocap server: `IP` or `IP:PORT` (default ports: NatNet 1510, Qualisys 22223, VRPN
    /// 3883). In `skein sim`, a `natnet` server on a loopback address is emulated by SITL.
    pub server: Option<String>,
    /// Local interface to receive on (NatNet), default `0.0.0.0`.
    pub local: Option<String>,
    /// NatNet: receive frames by multicast (Motive's default) instead of unicast.
    pub multicast: bool,
    /// Which axis of the mocap system points up (default: `y` for NatNet, Motive's default; `z`
    /// otherwise).
    pub up: Option<skein_mocap::UpAxis>,
    /// VRPN tracker names to subscribe to (default: every drone's rigid body).
    pub trackers: Option<Vec<String>>,
    /// Frame rate (Hz): sets the SITL system, and the tracker's gains.
    pub rate_hz: f64,
    /// Position noise, standard deviation (m): applied by SITL, assumed by the tracker.
    pub noise_m: f64,
}

/// Kinds of mocap systems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MocapKind {
    /// Poses from the in-process SITL plant.
    Sitl,
    /// OptiTrack Motive's NatNet (UDP).
    Natnet,
    /// Qualisys Track Manager's real-time protocol (TCP).
    Qualisys,
    /// A VRPN server's trackers (TCP).
    Vrpn,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            kind: MocapKind::Sitl,
            server: None,
            local: None,
            multicast: false,
            up: None,
            trackers: None,
            rate_hz: 100.0,
            noise_m: 0.0005,
        }
    }
}

impl MocapConfig {
    /// Check every key against its documented range (the SITL's frame rate is at most its
    /// physics rate) and the addresses.
    pub fn check(&self, c: &mut Checks, physics_hz: f64) {
        c.range("rate_hz", self.rate_hz, 1.0, physics_hz.clamp(1.0, 10_000.0));
        c.range("noise_m", self.noise_m, 0.0, 0.1);
        if self.kind != MocapKind::Sitl {
            if let Err(why) = self.server_addr() {
                c.fail("server", why);
            }
            if let Err(why) = self.local_ip() {
                c.fail("local", why);
            }
        }
    }

    /// The up axis in effect.
    pub fn up_axis(&self) -> skein_mocap::UpAxis {
        self.up.unwrap_or(if self.kind == MocapKind::Natnet { skein_mocap::UpAxis::Y } else { skein_mocap::UpAxis::Z })
    }

    /// The server's address, with the system's default port when none is given.
    pub fn server_addr(&self) -> Result<std::net::SocketAddr, String> {
        let port = match self.kind {
            MocapKind::Sitl => return Err("the sitl mocap has no server".into()),
            MocapKind::Natnet => 1510,
            MocapKind::Qualisys => 22223,
            MocapKind::Vrpn => 3883,
        };
        let s = self.server.as_deref().ok_or("needs `server = \"IP\"` (or \"IP:PORT\")")?;
        let s = s.strip_prefix("localhost").map_or(s.to_string(), |rest| format!("127.0.0.1{rest}"));
        if let Ok(a) = s.parse::<std::net::SocketAddr>() {
            return Ok(a);
        }
        s.parse::<std::net::IpAddr>()
            .map(|ip| std::net::SocketAddr::new(ip, port))
            .map_err(|_| format!("`{s}` is not IP or IP:PORT"))
    }

    /// The local interface to receive on.
    pub fn local_ip(&self) -> Result<std::net::IpAddr, String> {
        let s = self.local.as_deref().unwrap_or("0.0.0.0");
        s.parse().map_err(|_| format!("`{s}` is not an IP address"))
    }
}

/// Where the drones are when a flight starts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartOn {
    /// On the floor below their `start`: preflight, arm, take off to `start`, fly to `goal`,
    /// land below it and stop the motors.
    #[default]
    Ground,
    /// Hovering at their `start` (SITL only, e.g. the poster's benchmark): the mission starts
    /// at once and the flight ends when every drone has arrived.
    Air,
}

/// `[fly]`: the flight lifecycle (take-off, landing, preflight checks).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlyConfig {
    /// Where the drones start.
    pub start: StartOn,
    /// Height of the floor in the world frame (m).
    pub floor_z_m: f64,
    /// Peak climb speed of a take-off (m/s).
    pub takeoff_speed_mps: f64,
    /// Peak descent speed of a landing (m/s).
    pub landing_speed_mps: f64,
    /// How long preflight watches the mocap before arming (s).
    pub preflight_s: f64,
    /// Preflight: each body within this of its `start` in x and y (m) ...
    pub start_tol_m: f64,
    /// ... and within this of the floor (m).
    pub floor_tol_m: f64,
    /// Preflight: each body tracked at no less than this fraction of `mocap.rate_hz`.
    pub mocap_rate_min: f64,
    /// Crazyflies take off and land with their own high-level commander (the firmware flies
    /// the move, so a lost link cannot leave one hanging mid-way); `false` streams the moves.
    pub onboard_takeoff: bool,
    /// Every link must be up and (PX4/ArduPilot) engaged within this after arming (s).
    pub engage_timeout_s: f64,
}

impl Default for FlyConfig {
    fn default() -> Self {
        Self {
            start: StartOn::Ground,
            floor_z_m: 0.0,
            takeoff_speed_mps: 0.5,
            landing_speed_mps: 0.3,
            preflight_s: 1.0,
            start_tol_m: 0.3,
            floor_tol_m: 0.1,
            mocap_rate_min: 0.8,
            onboard_takeoff: true,
            engage_timeout_s: 10.0,
        }
    }
}

impl FlyConfig {
    /// Check every key against its documented range.
    pub fn check(&self, c: &mut Checks) {
        c.range("floor_z_m", self.floor_z_m, -100.0, 100.0);
        c.range("takeoff_speed_mps", self.takeoff_speed_mps, 0.05, 3.0);
        c.range("landing_speed_mps", self.landing_speed_mps, 0.05, 2.0);
        c.range("preflight_s", self.preflight_s, 0.1, 60.0);
        c.range("start_tol_m", self.start_tol_m, 0.01, 5.0);
        c.range("floor_tol_m", self.floor_tol_m, 0.01, 2.0);
        c.range("mocap_rate_min", self.mocap_rate_min, 0.0, 1.0);
        c.range("engage_timeout_s", self.engage_timeout_s, 1.0, 600.0);
    }
}
