//! The simulated world: every drone's physics, the mocap system, and ground-truth metrics.

use std::{collections::VecDeque, sync::Arc};

use rand::{RngExt as _, SeedableRng, rngs::Xoshiro256PlusPlus};
use rand_distr::{Distribution, StandardNormal};
use skein_link::Command;
use skein_metrics::FlightMetrics;
use skein_mocap::{BodyPose, MocapFrame};
use skein_types::{NS_PER_S, NonFinite, UnitQuaternion, Vec3};

use crate::{Crash, CrazyflieSim, Delivery, DeliveryStats, Drive, MocapFault, MocapSim, SitlConfig, Spawn};

/// Why a world cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SitlError {
    /// A start position or floor height is not finite.
    #[error(transparent)]
    NonFinite(#[from] NonFinite),
    /// A fault or battery override names a rigid body no drone has.
    #[error("sitl.{key}: no drone has rigid body `{body}`")]
    UnknownBody {
        /// The config key (e.g. `link_faults[0]`).
        key: String,
        /// The name.
        body: String,
    },
}

/// All simulated drones on one clock.
#[derive(Debug)]
pub struct SitlWorld {
    cfg: SitlConfig,
    mocap: MocapSim,
    t_ns: u64,
    dt_ns: u64,
    drones: Vec<CrazyflieSim>,
    names: Vec<Arc<str>>,
    spawn: Spawn,
    /// Per drone: the windows (ns) in which its link is down.
    link_down_ns: Vec<Vec<(u64, u64)>>,
    crashes: Vec<Crash>,
    gusts: Vec<Vec3>,
    mocap_period_ns: u64,
    next_mocap_ns: u64,
    frame_number: u64,
    frames: VecDeque<MocapFrame>,
    delivery: Delivery,
    rng: Xoshiro256PlusPlus,
    metrics: Option<FlightMetrics>,
    truth: Option<Vec<TruthSample>>,
    steps: u64,
    truth_every: u64,
    pos_buf: Vec<Vec3>,
    vel_buf: Vec<Vec3>,
}

/// Ground truth of every drone at one physics step.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    /// Time (ns).
    pub t_ns: u64,
    /// Positions (m).
    pub pos_world: Vec<Vec3>,
    /// Velocities (m/s).
    pub vel_world: Vec<Vec3>,
    /// Whose motors run.
    pub motors_on: Vec<bool>,
}

impl SitlWorld {
    /// A world at time 0 with drones `(rigid-body name, start position)` spawned as `spawn`
    /// (on the ground: at rest under their start, on the floor), noise seeded by `seed`.
    pub fn new(
        cfg: SitlConfig,
        mocap: MocapSim,
        drones: &[(Arc<str>, Vec3)],
        seed: u64,
        spawn: Spawn,
    ) -> Result<Self, SitlError> {
        for (key, body) in cfg.named_bodies() {
            if !drones.iter().any(|(n, _)| n.as_ref() == body) {
                return Err(SitlError::UnknownBody { key, body: body.to_string() });
            }
        }
        let dt_ns = (NS_PER_S as f64 / cfg.physics_hz).round() as u64;
        let mocap_period_ns = (NS_PER_S as f64 / mocap.rate_hz).round().max(1.0) as u64;
        let sims = drones
            .iter()
            .map(|(name, p)| {
                let cf = CrazyflieSim::new(*p, spawn, 0, cfg.tilt_max_deg)?;
                Ok(cf.with_battery(cfg.battery.battery(name)))
            })
            .collect::<Result<Vec<_>, NonFinite>>()?;
        let to_ns = |s: f64| (s * NS_PER_S as f64).round() as u64;
        let link_down_ns = drones
            .iter()
            .map(|(name, _)| {
                let faults = cfg.link_faults.iter().filter(|f| f.body == name.as_ref());
                faults.map(|f| (to_ns(f.at_s), to_ns(f.at_s + f.duration_s))).collect()
            })
            .collect();
        Ok(Self {
            t_ns: 0,
            dt_ns,
            names: drones.iter().map(|(n, _)| n.clone()).collect(),
            spawn,
            link_down_ns,
            crashes: Vec::new(),
            gusts: vec![Vec3::zeros(); sims.len()],
            drones: sims,
            mocap_period_ns,
            next_mocap_ns: 0,
            frame_number: 0,
            frames: VecDeque::new(),
            delivery: Delivery::new(&cfg.mocap_delivery, mocap_period_ns, seed),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            metrics: None,
            truth: None,
            steps: 0,
            truth_every: (cfg.physics_hz / cfg.truth_hz).round().max(1.0) as u64,
            pos_buf: Vec::new(),
            vel_buf: Vec::new(),
            mocap,
            cfg,
        })
    }

    /// How the drones were spawned.
    pub fn spawn(&self) -> Spawn {
        self.spawn
    }

    /// Every crash so far, in the order they happened.
    pub fn crashes(&self) -> &[Crash] {
        &self.crashes
    }

    /// Battery cell voltage of drone `i` (V).
    pub fn battery_v(&self, i: usize) -> Option<f64> {
        self.drones.get(i).map(CrazyflieSim::battery_v)
    }

    /// Whether the link to drone `i` is up now (outside its `link_faults` windows).
    pub fn link_up(&self, i: usize) -> bool {
        self.link_down_ns.get(i).is_none_or(|w| !w.iter().any(|(a, b)| (*a..*b).contains(&self.t_ns)))
    }

    /// Simulated time (ns).
    pub fn t_ns(&self) -> u64 {
        self.t_ns
    }

    /// The drones (true state).
    pub fn drones(&self) -> &[CrazyflieSim] {
        &self.drones
    }

    /// Drone `i`, to deliver what a transport decoded (at [`Self::t_ns`]).
    pub fn drone_mut(&mut self, i: usize) -> Option<&mut CrazyflieSim> {
        self.drones.get_mut(i)
    }

    /// Feed ground truth into `metrics` at `truth_hz` from now on.
    pub fn attach_metrics(&mut self, metrics: FlightMetrics) {
        self.metrics = Some(metrics);
    }

    /// Keep ground truth at `truth_hz` until [`Self::drain_truth`] takes it (flight logs).
    pub fn record_truth(&mut self) {
        self.truth.get_or_insert_with(Vec::new);
    }

    /// Move the recorded ground truth to `out`.
    pub fn drain_truth(&mut self, out: &mut Vec<TruthSample>) {
        if let Some(t) = self.truth.as_mut() {
            out.append(t);
        }
    }

    /// The metrics being fed, if attached (to tell them of a goal re-assigned in flight).
    pub fn metrics_mut(&mut self) -> Option<&mut FlightMetrics> {
        self.metrics.as_mut()
    }

    /// Take the metrics back.
    pub fn take_metrics(&mut self) -> Option<FlightMetrics> {
        self.metrics.take()
    }

    /// Deliver a command to drone `i` at the current time.
    pub fn command(&mut self, i: usize, cmd: &Command) {
        let t = self.t_ns;
        let Some(cf) = self.drones.get_mut(i) else { return };
        let refused = match cmd {
            Command::Setpoint(sp) => {
                cf.set_setpoint(t, *sp);
                None
            }
            Command::NotifyStop => {
                cf.notify_setpoints_stop();
                None
            }
            Command::EmergencyStop => {
                cf.emergency_stop();
                None
            }
            Command::Arm => (!cf.request_arming(true)).then_some("arming"),
            // As the CRTP links send it: the stop setpoint, notify-setpoint-stop, disarm.
            Command::StopMotors => {
                cf.stop_setpoint(t);
                cf.notify_setpoints_stop();
                (!cf.request_arming(false)).then_some("disarming")
            }
            Command::Takeoff { height_m, duration_s } => {
                cf.hl_takeoff(t, *height_m, None, *duration_s).err().map(|_| "take-off")
            }
            Command::Land { height_m, duration_s } => {
                cf.hl_land(t, *height_m, None, *duration_s).err().map(|_| "landing")
            }
            Command::ExternalPose { .. } => {
                cf.external_pose();
                None
            }
        };
        if let Some(what) = refused {
            tracing::debug!(drone = i, state = ?cf.supervisor_state(), "SITL Crazyflie refused {what}");
        }
    }

    /// Drive drone `i`'s motors from an autopilot modelled elsewhere (a MAVLink vehicle).
    pub fn drive(&mut self, i: usize, drive: Drive) {
        if let Some(cf) = self.drones.get_mut(i) {
            cf.drive(drive);
        }
    }

    /// Turn every mocap pose by `rotation` from now on: the station takes the stream for
    /// other axes than it is in (`skein_sitl::axis_error(streamed, assumed)`). For the
    /// in-process mocap only: the NatNet emulator streams in the axes it is given instead.
    pub fn set_axis_error(&mut self, rotation: Option<UnitQuaternion<f64>>) {
        self.delivery.set_axis_error(rotation);
    }

    /// Counters of the mocap delivery (`[sitl.mocap_delivery]`).
    pub fn mocap_delivery_stats(&self) -> DeliveryStats {
        self.delivery.stats()
    }

    /// Mocap frames that have reached the station by now (after the configured latency and
    /// `[sitl.mocap_delivery]`), in arrival order.
    pub fn drain_frames(&mut self, out: &mut Vec<MocapFrame>) {
        while self.frames.front().is_some_and(|f| f.t_ns <= self.t_ns) {
            out.extend(self.frames.pop_front());
        }
    }

    /// Integrate physics up to `t_ns` (no-op if already there).
    pub fn advance_to(&mut self, t_ns: u64) {
        while self.t_ns + self.dt_ns <= t_ns {
            self.step();
        }
    }

    fn step(&mut self) {
        if self.t_ns >= self.next_mocap_ns {
            self.emit_frame();
            self.next_mocap_ns += self.mocap_period_ns;
        }
        self.t_ns += self.dt_ns;
        let dt_s = self.dt_ns as f64 * 1e-9;
        let (decay, drive) = (1.0 - dt_s / self.cfg.gust_tau_s, (2.0 * dt_s / self.cfg.gust_tau_s).sqrt());
        let t_s = self.t_ns as f64 * 1e-9;
        for (i, (cf, gust)) in self.drones.iter_mut().zip(&mut self.gusts).enumerate() {
            let kick = gaussian3(&mut self.rng);
            *gust = *gust * decay + kick * (self.cfg.gust_n * drive);
            let name = &self.names[i];
            let push: Vec3 = self.cfg.push_faults.iter().filter(|f| f.body == **name).map(|f| f.force_at(t_s)).sum();
            if let Some(c) = cf.step(self.t_ns, dt_s, &(*gust + push)) {
                tracing::warn!(drone = i, t_ns = c.t_ns, impact_mps = c.impact_mps, cause = ?c.cause, "SITL crash");
                self.crashes.push(Crash { drone: i, t_ns: c.t_ns, impact_mps: c.impact_mps, cause: c.cause });
            }
        }
        self.steps += 1;
        if (self.metrics.is_none() && self.truth.is_none()) || !self.steps.is_multiple_of(self.truth_every) {
            return;
        }
        self.pos_buf.clear();
        self.vel_buf.clear();
        self.pos_buf.extend(self.drones.iter().map(|d| d.state.pos_world));
        self.vel_buf.extend(self.drones.iter().map(|d| d.state.vel_world));
        let flying: Vec<bool> = self.drones.iter().map(|d| d.motors_on()).collect();
        if let Some(m) = self.metrics.as_mut() {
            m.observe_flying(self.t_ns, &self.pos_buf, &self.vel_buf, &flying);
        }
        if let Some(t) = self.truth.as_mut() {
            let (pos_world, vel_world, motors_on) = (self.pos_buf.clone(), self.vel_buf.clone(), flying);
            t.push(TruthSample { t_ns: self.t_ns, pos_world, vel_world, motors_on });
        }
    }

    fn emit_frame(&mut self) {
        let mut bodies = Vec::with_capacity(self.drones.len());
        for (cf, name) in self.drones.iter().zip(&self.names) {
            let n = gaussian3(&mut self.rng) * self.mocap.noise_m;
            let r = cf.state.rpy_rad;
            let dropped = self.cfg.mocap_dropout_prob > 0.0 && self.rng.random::<f64>() < self.cfg.mocap_dropout_prob;
            bodies.push(BodyPose {
                name: name.clone(),
                pos_world: cf.state.pos_world + n,
                quat_world_body: UnitQuaternion::from_euler_angles(r.x, r.y, r.z),
                tracked: !dropped,
            });
        }
        self.apply_faults(&mut bodies);
        let latency_ns = (self.cfg.mocap_latency_s * NS_PER_S as f64).round() as u64;
        let frame = MocapFrame {
            t_ns: self.t_ns + latency_ns,
            frame_number: self.frame_number,
            t_source_ns: Some(self.t_ns),
            latency_ns: Some(latency_ns),
            bodies,
        };
        self.delivery.deliver(frame, &mut self.frames);
        self.frame_number += 1;
    }

    /// The scheduled faults active now, applied to a frame's bodies.
    fn apply_faults(&self, bodies: &mut [BodyPose]) {
        let t_s = self.t_ns as f64 / NS_PER_S as f64;
        let index = |name: &str| self.names.iter().position(|n| n.as_ref() == name);
        for f in self.cfg.mocap_faults.iter().filter(|f| f.active(t_s)) {
            match f {
                MocapFault::Dropout { body, .. } => {
                    if let Some(i) = index(body) {
                        bodies[i].tracked = false;
                    }
                }
                MocapFault::Jump { body, offset_m, .. } => {
                    if let Some(i) = index(body) {
                        bodies[i].pos_world += Vec3::from(*offset_m);
                    }
                }
                MocapFault::Swap { a, b, .. } => {
                    if let (Some(i), Some(j)) = (index(a), index(b)) {
                        let (pi, qi) = (bodies[i].pos_world, bodies[i].quat_world_body);
                        bodies[i].pos_world = bodies[j].pos_world;
                        bodies[i].quat_world_body = bodies[j].quat_world_body;
                        bodies[j].pos_world = pi;
                        bodies[j].quat_world_body = qi;
                    }
                }
            }
        }
    }
}

/// A vector of three independent standard normal samples.
fn gaussian3(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
    let mut g = || -> f64 { StandardNormal.sample(rng) };
    Vec3::new(g(), g(), g())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BatterySim, CrashCause, LinkFault};
    use skein_types::Setpoint;

    const S: u64 = NS_PER_S;

    fn bodies() -> Vec<(Arc<str>, Vec3)> {
        vec![(Arc::from("cf1"), Vec3::new(0.0, 0.0, 1.0)), (Arc::from("cf2"), Vec3::new(1.0, 0.5, 1.0))]
    }

    fn ground_world(cfg: SitlConfig) -> SitlWorld {
        let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
        SitlWorld::new(cfg, mocap, &bodies(), 1, Spawn::OnGround { floor_z_m: 0.1 }).unwrap()
    }

    #[test]
    fn a_push_moves_a_hovering_drone_only_while_it_lasts() {
        let push = crate::PushFault { body: "cf2".into(), force_n: [0.2, 0.0, 0.0], at_s: 1.0, duration_s: 1.0 };
        let cfg = SitlConfig { gust_n: 0.0, push_faults: vec![push], ..SitlConfig::default() };
        let mut w =
            SitlWorld::new(cfg, MocapSim { rate_hz: 100.0, noise_m: 0.0 }, &bodies(), 1, Spawn::Hovering).unwrap();
        // The station streams each drone a hover at its start (the watchdog would act otherwise).
        let fly_to = |w: &mut SitlWorld, until_ns: u64| {
            while w.t_ns() < until_ns {
                for (i, (_, p)) in bodies().iter().enumerate() {
                    w.command(i, &Command::Setpoint(Setpoint::hover(*p).unwrap()));
                }
                w.advance_to(w.t_ns() + 20_000_000);
            }
        };
        fly_to(&mut w, S);
        assert!((w.drones()[1].state.pos_world - Vec3::new(1.0, 0.5, 1.0)).norm() < 1e-3);
        fly_to(&mut w, 2 * S);
        let pushed = w.drones()[1].state.pos_world.x - 1.0;
        assert!(pushed > 0.3, "a 0.2 N push on 32 g beats a 25 degree tilt: moved {pushed} m");
        assert!((w.drones()[0].state.pos_world - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-3, "only cf2 is pushed");
        fly_to(&mut w, 6 * S);
        let back = w.drones()[1].state.pos_world;
        assert!((back - Vec3::new(1.0, 0.5, 1.0)).norm() < 0.05, "back once it stops: {back:?}, pushed {pushed}");
    }

    #[test]
    fn ground_spawned_drones_sit_on_the_floor_and_the_lifecycle_commands_fly_them() {
        let mut w = ground_world(SitlConfig { gust_n: 0.0, ..SitlConfig::default() });
        assert_eq!(w.spawn(), Spawn::OnGround { floor_z_m: 0.1 });
        w.advance_to(S);
        let d = &w.drones()[1];
        assert_eq!((d.state.pos_world, d.is_armed(), d.motors_on()), (Vec3::new(1.0, 0.5, 0.1), false, false));
        w.command(1, &Command::Takeoff { height_m: 1.0, duration_s: 2.0 });
        w.advance_to(2 * S);
        assert_eq!(w.drones()[1].state.pos_world.z, 0.1, "take-off refused before arming");
        w.command(1, &Command::Arm);
        w.advance_to(2 * S + 10_000_000);
        w.command(1, &Command::Takeoff { height_m: 1.0, duration_s: 2.0 });
        w.advance_to(6 * S);
        assert!((w.drones()[1].state.pos_world.z - 1.0).abs() < 0.01);
        w.command(1, &Command::Land { height_m: 0.1, duration_s: 2.0 });
        w.advance_to(9 * S);
        let d = &w.drones()[1];
        assert!(d.on_floor() && !d.motors_on());
        w.command(1, &Command::StopMotors);
        w.advance_to(10 * S);
        assert!(w.crashes().is_empty(), "{:?}", w.crashes());
        assert_eq!(w.drones()[0].state.pos_world, Vec3::new(0.0, 0.0, 0.1), "the other one never moved");
    }

    #[test]
    fn an_emergency_stop_in_flight_is_recorded_as_a_crash_of_that_drone() {
        let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
        let mut w = SitlWorld::new(SitlConfig::default(), mocap, &bodies(), 1, Spawn::Hovering).unwrap();
        w.advance_to(S / 10);
        w.command(1, &Command::EmergencyStop);
        w.advance_to(S);
        let [c] = w.crashes() else { panic!("{:?}", w.crashes()) };
        assert_eq!((c.drone, c.cause), (1, CrashCause::EmergencyStop));
        assert!(c.impact_mps > 3.0 && c.t_ns > S / 10 && c.t_ns < S);
    }

    #[test]
    fn batteries_start_per_body_and_drain_only_in_flight() {
        let battery = BatterySim { start_v_by_body: [("cf2".to_string(), 3.45)].into(), ..BatterySim::default() };
        let mut w = ground_world(SitlConfig { battery, ..SitlConfig::default() });
        w.advance_to(S);
        assert_eq!((w.battery_v(0), w.battery_v(1), w.battery_v(2)), (Some(4.15), Some(3.45), None));
    }

    #[test]
    fn faults_and_overrides_must_name_a_drone() {
        let mocap = MocapSim { rate_hz: 100.0, noise_m: 0.0 };
        let cfg = SitlConfig {
            link_faults: vec![LinkFault { body: "cf9".into(), at_s: 1.0, duration_s: 1.0 }],
            ..SitlConfig::default()
        };
        let err = SitlWorld::new(cfg, mocap, &bodies(), 1, Spawn::Hovering).unwrap_err();
        assert_eq!(err, SitlError::UnknownBody { key: "link_faults[0]".into(), body: "cf9".into() });
        assert_eq!(err.to_string(), "sitl.link_faults[0]: no drone has rigid body `cf9`");
        let nan = SitlWorld::new(SitlConfig::default(), mocap, &bodies(), 1, Spawn::OnGround { floor_z_m: f64::NAN });
        assert!(matches!(nan, Err(SitlError::NonFinite(_))));
    }
}
