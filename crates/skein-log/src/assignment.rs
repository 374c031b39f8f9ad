//! `skein.Goal` on `/assignment`: a goal given to a drone in flight, when the goals of
//! `[mission] goals` are given out again after a drone was taken out.

use serde::{Deserialize, Serialize};

use crate::foxglove::Time;

/// One drone's new goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalRecord {
    /// Foxglove timestamp.
    pub timestamp: Time,
    /// When (ns, station clock).
    pub t_ns: u64,
    /// Drone index, in config order.
    pub drone: u32,
    /// Drone name.
    pub name: String,
    /// Its goal from now on (m, world); `None`: taken out, its goal flown by another.
    pub goal: Option<[f64; 3]>,
}
