//! `skein replay --check`: re-run every controller on its logged inputs and compare each
//! plan with the logged one, bit for bit (as copper-rs checks its determinism).

use std::collections::HashMap;

use skein_log::{LogError, records::StartRecord, topics};
use skein_mpc::{Controller, Neighbour, Plan, PlanRecord, StepError, StepInput};
use skein_types::{DroneId, State, Vec3};

use crate::{config::FlightConfig, flightlog::outcome_name, report::LoggedFlight};

/// Where a replay first differed from the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Divergence {
    /// Round number.
    pub round: u64,
    /// Drone name.
    pub drone: String,
    /// What differed.
    pub what: String,
}

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The log could not be used.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A controller could not be rebuilt or stepped.
    #[error("controller failed")]
    Controller(#[from] StepError),
    /// The log names a drone the config does not have.
    #[error("round {round}: the log has drone {drone}, the config fewer drones")]
    UnknownDrone {
        /// Round.
        round: u64,
        /// The drone index.
        drone: u32,
    },
    /// The config flies other drones than the log recorded.
    #[error(
        "the log recorded {logged} drones ({log_names}), the config has {configured} ({config_names}): a replay needs the same drones, in the same order"
    )]
    OtherDrones {
        /// Drones in the log.
        logged: usize,
        /// Their names.
        log_names: String,
        /// Drones in the config.
        configured: usize,
        /// Their names.
        config_names: String,
    },
    /// The log refers to a plan it does not contain.
    #[error("round {round}: drone {drone} had a plan of drone {of} from t = {t0_ns} ns that the log lacks")]
    MissingPlan {
        /// Round.
        round: u64,
        /// Receiving drone.
        drone: u32,
        /// Sender.
        of: u32,
        /// The plan's start.
        t0_ns: u64,
    },
}

/// Replay every round of `flight` with the controllers of `cfg` (the logged config, or an
/// override). `Ok(None)`: every plan reproduced; `Ok(Some(d))`: the first divergence.
pub fn check(flight: &LoggedFlight, cfg: &FlightConfig) -> Result<(u64, Option<Divergence>), ReplayError> {
    fn names(c: &FlightConfig) -> Vec<&str> {
        c.drones.iter().map(|d| d.name.as_str()).collect()
    }
    if names(cfg) != names(&flight.cfg) {
        return Err(ReplayError::OtherDrones {
            logged: flight.cfg.drones.len(),
            log_names: names(&flight.cfg).join(", "),
            configured: cfg.drones.len(),
            config_names: names(cfg).join(", "),
        });
    }
    let start: StartRecord =
        flight.log.topic(topics::START).next().ok_or_else(|| LogError::Missing("/start record".into()))?.decode()?;
    let robust = cfg.bus.robust_params(&cfg.mpc.robust);
    let mut ctrls = cfg
        .drones
        .iter()
        .enumerate()
        .map(|(i, d)| Controller::new(DroneId(i as u32), cfg.mpc.clone(), d.goal_world, robust))
        .collect::<Result<Vec<_>, _>>()?;
    // Plans by sender, start time and (robust sharing) the round they were sent in.
    let key = |drone: u32, p: &Plan| (drone, p.t0_ns, p.proposals().map(|q| q.sent_round));
    let mut plans: HashMap<(u32, u64, Option<u64>), Plan> = HashMap::new();
    for (i, (c, p)) in ctrls.iter_mut().zip(start.plans).enumerate() {
        plans.insert(key(i as u32, &p), p.clone());
        c.seed(p);
    }
    let mut checked = 0;
    for round in flight.rounds()? {
        for s in &round.seeds {
            if let Some(ctrl) = ctrls.get_mut(s.drone as usize) {
                ctrl.seed(s.plan.clone());
            }
        }
        for s in &round.shared {
            plans.insert(key(s.drone, &s.plan), s.plan.clone());
        }
        let mut made = Vec::with_capacity(round.drones.len());
        for d in &round.drones {
            let Some(ctrl) = ctrls.get_mut(d.drone as usize) else {
                return Err(ReplayError::UnknownDrone { round: round.round, drone: d.drone });
            };
            let mut neighbours = Vec::with_capacity(d.inbox.len());
            for r in &d.inbox {
                let plan = plans.get(&(r.drone, r.t0_ns, r.sent_round)).ok_or(ReplayError::MissingPlan {
                    round: round.round,
                    drone: d.drone,
                    of: r.drone,
                    t0_ns: r.t0_ns,
                })?;
                neighbours.push(Neighbour { id: DroneId(r.drone), plan });
            }
            let measured = State { pos_world: Vec3::from(d.measured.pos), vel_world: Vec3::from(d.measured.vel) };
            let out = ctrl.step(round.round, &StepInput { t_ns: round.t_ns, measured, neighbours: &neighbours })?;
            let name = cfg.drones.get(d.drone as usize).map_or_else(|| d.drone.to_string(), |c| c.name.clone());
            if let Some(what) = difference(&out.plan, &d.plan, &outcome_name(out.outcome), &d.outcome) {
                return Ok((checked, Some(Divergence { round: round.round, drone: name, what })));
            }
            checked += 1;
            made.push((d.drone, out.plan));
        }
        for (i, p) in made {
            plans.insert(key(i, &p), p);
        }
    }
    Ok((checked, None))
}

/// How a replayed plan differs from the logged one, bit for bit; `None` if it does not.
fn difference(replayed: &Plan, logged: &Plan, out_now: &str, out_logged: &str) -> Option<String> {
    if out_now != out_logged {
        return Some(format!("outcome {out_now} instead of {out_logged}"));
    }
    let (a, b) = (PlanRecord::from(replayed.clone()), PlanRecord::from(logged.clone()));
    match (&a, &b) {
        (PlanRecord::Spline { ctrl: ca, knots: ka, .. }, PlanRecord::Spline { ctrl: cb, knots: kb, .. })
            if ka == kb =>
        {
            for (l, (pa, pb)) in ca.iter().zip(cb).enumerate() {
                for (axis, (x, y)) in pa.iter().zip(pb).enumerate() {
                    if x.to_bits() != y.to_bits() {
                        return Some(format!(
                            "control point {l}, axis {}: {x:?} instead of {y:?} (off by {:e} m)",
                            ["x", "y", "z"][axis],
                            x - y
                        ));
                    }
                }
            }
            if a.t0_ns() != b.t0_ns() {
                return Some(format!("start {} ns instead of {} ns", a.t0_ns(), b.t0_ns()));
            }
            (bits(&a) != bits(&b)).then(|| format!("plan {a:?} instead of {b:?}"))
        }
        _ if a == b && bits(&a) == bits(&b) => None,
        _ => Some(format!("plan {a:?} instead of {b:?}")),
    }
}

/// The exact text of a plan (every f64 printed to round-trip).
fn bits(p: &PlanRecord) -> String {
    serde_json::to_string(p).unwrap_or_default()
}
