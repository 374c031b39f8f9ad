//! A swarm flight's lifecycle as its log holds it: every supervisor transition (`/events`, as
//! the station logged it: `flying -> holding (mocap_stale)` from the drone), the state each
//! drone was last seen in, and whether the station aborted the mission.

use serde::{Deserialize, de::IntoDeserializer};
use skein_log::{LogError, LogReader, foxglove::Log, records::SupervisorRecord, topics};
use skein_supervisor::{DroneState, Reason, Transition};

/// What the station logs (from `station`, as an error) when it aborts the mission.
const ABORT_SUFFIX: &str = ": landing every drone";

/// The lifecycle of a swarm flight, read from its log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoggedLifecycle {
    /// Every transition logged, with the drone's index in the config, in log order.
    pub transitions: Vec<(usize, Transition)>,
    /// Per drone (config order): the state and reason it was last seen in, from its last
    /// transition, else the last `/supervisor` record; `None` if the log holds neither.
    pub final_states: Vec<Option<(DroneState, Reason)>>,
    /// Why the station aborted the mission, if it logged that it did.
    pub aborted: Option<String>,
}

/// A logged name (`flying`, `mocap_stale`) as the enum it names.
fn parse<'de, T: Deserialize<'de>>(s: &'de str) -> Option<T> {
    let r: Result<T, serde::de::value::Error> = T::deserialize(s.into_deserializer());
    r.ok()
}

/// `from -> to (reason)`, as [`Transition`]'s `Display` writes it.
fn parse_transition(message: &str, t_ns: u64) -> Option<Transition> {
    let (from, rest) = message.split_once(" -> ")?;
    let (to, reason) = rest.split_once(" (")?;
    let reason = reason.strip_suffix(')')?;
    Some(Transition { t_ns, trigger_ns: t_ns, from: parse(from)?, to: parse(to)?, reason: parse(reason)? })
}

impl LoggedLifecycle {
    /// Read the lifecycle of the drones `names` (config order) from `log`.
    pub fn read(log: &LogReader, names: &[String]) -> Result<Self, LogError> {
        let mut out = Self { final_states: vec![None; names.len()], ..Self::default() };
        if let Some(last) = log.topic(topics::SUPERVISOR).last() {
            let rec: SupervisorRecord = last.decode()?;
            for e in rec.drones {
                if let Some(i) = names.iter().position(|n| *n == e.drone) {
                    out.final_states[i] = parse(&e.state).zip(parse(&e.reason));
                }
            }
        }
        for m in log.topic(topics::EVENTS) {
            let Ok(ev) = m.decode::<Log>() else { continue };
            if ev.name == "station" && ev.message.ends_with(ABORT_SUFFIX) {
                out.aborted.get_or_insert_with(|| ev.message.trim_end_matches(ABORT_SUFFIX).to_string());
                continue;
            }
            let Some(i) = names.iter().position(|n| *n == ev.name) else { continue };
            if let Some(t) = parse_transition(&ev.message, m.t_ns) {
                out.transitions.push((i, t));
            }
        }
        // Every change of state is logged: a drone's last transition is where it ended.
        for (i, t) in &out.transitions {
            out.final_states[*i] = Some((t.to, t.reason));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transitions_parse_back_from_their_display() {
        let t = Transition {
            t_ns: 7,
            trigger_ns: 7,
            from: DroneState::Flying,
            to: DroneState::Holding,
            reason: Reason::MocapStale,
        };
        assert_eq!(parse_transition(&t.to_string(), 7), Some(t));
        assert_eq!(parse_transition("preflight: link: silent", 7), None);
        assert_eq!(parse_transition("flying -> nowhere (mocap_stale)", 7), None);
        assert_eq!(parse::<DroneState>("emergency_landing"), Some(DroneState::EmergencyLanding));
    }
}
