//! The simulated world: every drone's physics, the mocap system, and ground-truth metrics.

use std::{collections::VecDeque, sync::Arc};

use rand::{RngExt as _, SeedableRng, rngs::Xoshiro256PlusPlus};
use rand_distr::{Distribution, StandardNormal};
use skein_link::Command;
use skein_metrics::FlightMetrics;
use skein_mocap::{BodyPose, MocapFrame};
use skein_types::{NS_PER_S, NonFinite, UnitQuaternion, Vec3};

use crate::{CrazyflieSim, Delivery, DeliveryStats, MocapFault, MocapSim, SitlConfig};

/// All simulated drones on one clock.
#[derive(Debug)]
pub struct SitlWorld {
    cfg: SitlConfig,
    mocap: MocapSim,
    t_ns: u64,
    dt_ns: u64,
    drones: Vec<CrazyflieSim>,
    names: Vec<Arc<str>>,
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
}

impl SitlWorld {
    /// A world at time 0 with drones `(rigid-body name, hover position)`, noise seeded by `seed`.
    pub fn new(cfg: SitlConfig, mocap: MocapSim, drones: &[(Arc<str>, Vec3)], seed: u64) -> Result<Self, NonFinite> {
        let dt_ns = (NS_PER_S as f64 / cfg.physics_hz).round() as u64;
        let mocap_period_ns = (NS_PER_S as f64 / mocap.rate_hz).round().max(1.0) as u64;
        let sims = drones
            .iter()
            .map(|(_, p)| CrazyflieSim::hovering(*p, 0, cfg.tilt_max_deg))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            t_ns: 0,
            dt_ns,
            names: drones.iter().map(|(n, _)| n.clone()).collect(),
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

    /// Simulated time (ns).
    pub fn t_ns(&self) -> u64 {
        self.t_ns
    }

    /// The drones (true state).
    pub fn drones(&self) -> &[CrazyflieSim] {
        &self.drones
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

    /// Take the metrics back.
    pub fn take_metrics(&mut self) -> Option<FlightMetrics> {
        self.metrics.take()
    }

    /// Deliver a command to drone `i` at the current time.
    pub fn command(&mut self, i: usize, cmd: &Command) {
        let t = self.t_ns;
        let Some(cf) = self.drones.get_mut(i) else { return };
        match cmd {
            Command::Setpoint(sp) => cf.set_setpoint(t, *sp),
            Command::NotifyStop => {
                // Hand-over to the onboard high-level commander: hold the current position.
                if let Ok(sp) = skein_types::Setpoint::hover(cf.state.pos_world) {
                    cf.set_setpoint(t, sp);
                }
            }
            Command::EmergencyStop => cf.lock(),
            // Arming, on-board take-off and landing, and motor stop are not modelled yet.
            Command::Arm | Command::StopMotors | Command::Takeoff { .. } | Command::Land { .. } => {}
            Command::ExternalPose { .. } => cf.external_pose(),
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
        for (cf, gust) in self.drones.iter_mut().zip(&mut self.gusts) {
            let kick = gaussian3(&mut self.rng);
            *gust = *gust * decay + kick * (self.cfg.gust_n * drive);
            cf.step(self.t_ns, dt_s, gust);
        }
        self.steps += 1;
        if (self.metrics.is_none() && self.truth.is_none()) || !self.steps.is_multiple_of(self.truth_every) {
            return;
        }
        self.pos_buf.clear();
        self.vel_buf.clear();
        self.pos_buf.extend(self.drones.iter().map(|d| d.state.pos_world));
        self.vel_buf.extend(self.drones.iter().map(|d| d.state.vel_world));
        if let Some(m) = self.metrics.as_mut() {
            m.observe(self.t_ns, &self.pos_buf, &self.vel_buf);
        }
        if let Some(t) = self.truth.as_mut() {
            t.push(TruthSample { t_ns: self.t_ns, pos_world: self.pos_buf.clone(), vel_world: self.vel_buf.clone() });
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
