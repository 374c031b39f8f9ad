//! The agents of one architecture and the eq. 4.6 channels between them: who sends what to
//! whom, and when it is used.

use std::time::Instant;

use skein_types::Vec3;

use super::{Architecture, ClosedLoopConfig, ClosedLoopError};
use crate::channel::{Channel, ChannelStats, LatestValue, link_seed};
use crate::controller::{
    AdmmFollower, Consensus, ControlError, ControlInput, ControlOutput, DecentralizedFollowerMpc, DmpcParams,
    FollowerMpc, FormationController, LeaderMpc, PsoMpc, compensate_stale_velocity, hold_shared_velocity,
};
use crate::model::{FollowerState, LeaderState, PredictionModel};
use crate::scenario::{Formation, ReferenceSample};

/// What a follower knows at step `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerObservation {
    /// Own `[v, t]` and the relative positions of its neighbours.
    pub state: FollowerState,
    /// Own estimate of each neighbour's current velocity (used only by the decentralized MPC).
    pub neighbour_vel_world: Vec<Vec3>,
}

/// What every agent knows at step `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The leader's `[x, v, t]`.
    pub leader: LeaderState,
    /// Reference samples `k..=k+N`.
    pub reference: Vec<ReferenceSample>,
    /// Followers `f_1..f_M`.
    pub followers: Vec<FollowerObservation>,
}

/// A team of agents of one architecture.
pub(super) trait Team {
    /// Every agent's control step at `k` (index 0 = leader), messages included.
    fn control(&mut self, k: u64, obs: &Observation) -> Result<Vec<ControlOutput>, ClosedLoopError>;
    /// Messages over all links, summed.
    fn messages(&self) -> ChannelStats;
    /// What the freshest message of follower `i`'s neighbour slot `m` predicts for step `k`,
    /// and its age (steps); `None` if nothing arrived or nothing is sent.
    fn shared_velocity(&self, i: usize, m: usize, k: u64) -> Option<(Vec3, u64)>;
}

fn predicted_now(links: &[Vec<VelocityLink>], i: usize, m: usize, k: u64) -> Option<(Vec3, u64)> {
    let d = links.get(i)?.get(m)?.1.get()?;
    Some((hold_shared_velocity(&d.msg, d.sent_step, k, 0)[0], k.saturating_sub(d.sent_step)))
}

/// Salt separating the PSO seeds from the channel and sensor seeds.
const PSO_SEED_SALT: u64 = 0x9505_5eed_9505_5eed;
/// Salt separating the ADMM consensus channels from the velocity channels.
const CONSENSUS_SEED_SALT: u64 = 0xadd0_c0de_add0_c0de;

/// The team of `cfg.architecture`.
pub(super) fn build(
    cfg: &ClosedLoopConfig,
    params: &DmpcParams,
    model: PredictionModel,
    f: &Formation,
    heading0_rad: f64,
) -> Result<Box<dyn Team>, ClosedLoopError> {
    let rel =
        |i: usize| -> Vec<Vec3> { f.neighbours(i).iter().map(|&j| f.desired_rel_world(i, j, heading0_rad)).collect() };
    let err = |i: usize| move |e: ControlError| ClosedLoopError::Control(i, e);
    let velocity_links = |salt: u64| -> Result<Vec<Vec<VelocityLink>>, ClosedLoopError> {
        (0..f.agents())
            .map(|i| {
                let from = if i == 0 { &[][..] } else { f.neighbours(i) };
                from.iter()
                    .map(|&j| Ok((Channel::new(cfg.channel, link_seed(cfg.seed ^ salt, j, i))?, LatestValue::new())))
                    .collect()
            })
            .collect()
    };
    if let Architecture::Admm(admm) = cfg.architecture {
        let leader = LeaderMpc::new(params.clone(), model).map_err(err(0))?;
        let followers = (1..f.agents())
            .map(|i| {
                let leader_slot = f.neighbours(i).iter().map(|&j| j == 0).collect();
                AdmmFollower::new(params.clone(), admm, model, rel(i), leader_slot).map_err(err(i))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut consensus = vec![Vec::new(); f.agents()];
        for j in 1..f.agents() {
            for &i in f.neighbours(j).iter().filter(|&&i| i != 0) {
                let ch = Channel::new(cfg.channel, link_seed(cfg.seed ^ CONSENSUS_SEED_SALT, j, i))?;
                consensus[i].push((j, ch, LatestValue::new()));
            }
        }
        let vel = velocity_links(0)?;
        return Ok(Box::new(AdmmTeam { f: f.clone(), leader, followers, vel, consensus }));
    }
    let mut ctrls: Vec<Box<dyn FormationController>> = Vec::with_capacity(f.agents());
    for i in 0..f.agents() {
        let (p, seed) = (params.clone(), link_seed(cfg.seed ^ PSO_SEED_SALT, i, i));
        let c = match (cfg.architecture, i) {
            (Architecture::Pso(pso), 0) => boxed(PsoMpc::leader(p, pso, model, seed)),
            (_, 0) => boxed(LeaderMpc::new(p, model)),
            (Architecture::Decentralized, _) => boxed(DecentralizedFollowerMpc::new(p, model, rel(i))),
            (Architecture::Pso(pso), _) => boxed(PsoMpc::follower(p, pso, model, rel(i), seed)),
            _ => boxed(FollowerMpc::new(p, model, rel(i))),
        };
        ctrls.push(c.map_err(err(i))?);
    }
    let sends = cfg.architecture != Architecture::Decentralized;
    let compensate = params.delay_compensation;
    let links = velocity_links(0)?;
    Ok(Box::new(SharingTeam { f: f.clone(), ctrls, links, sends, horizon: params.horizon, compensate }))
}

fn boxed<C: FormationController + 'static>(
    c: Result<C, ControlError>,
) -> Result<Box<dyn FormationController>, ControlError> {
    c.map(|c| Box::new(c) as Box<dyn FormationController>)
}

/// An incoming consensus link: sender, channel, freshest message.
type ConsensusLink = (usize, Channel<Consensus>, LatestValue<Consensus>);

/// A follower's incoming velocity link from one neighbour: the channel and the freshest message.
type VelocityLink = (Channel<Vec<Vec3>>, LatestValue<Vec<Vec3>>);

fn sum_stats<'a>(stats: impl Iterator<Item = ChannelStats> + 'a) -> ChannelStats {
    stats.fold(ChannelStats::default(), |a, s| ChannelStats {
        sent: a.sent + s.sent,
        dropped: a.dropped + s.dropped,
        delivered: a.delivered + s.delivered,
    })
}

/// Velocity sharing, PSO and decentralized: one controller per agent; at step `k` every agent
/// solves, then sends `v_bar_i[k+n|k]` to each follower that has it as a neighbour (nothing for
/// the decentralized MPC). A follower solving at `k` uses what arrived by `k - 1` (eq. 3.8).
struct SharingTeam {
    f: Formation,
    ctrls: Vec<Box<dyn FormationController>>,
    /// `links[i][m]`: from the `m`-th neighbour of follower `i` to `i`.
    links: Vec<Vec<VelocityLink>>,
    sends: bool,
    horizon: usize,
    /// [`DmpcParams::delay_compensation`].
    compensate: bool,
}

impl Team for SharingTeam {
    fn control(&mut self, k: u64, obs: &Observation) -> Result<Vec<ControlOutput>, ClosedLoopError> {
        let mut outputs = Vec::with_capacity(self.ctrls.len());
        for (i, ctrl) in self.ctrls.iter_mut().enumerate() {
            let input = if i == 0 {
                ControlInput::Leader { state: obs.leader, reference: obs.reference.clone() }
            } else {
                let o = &obs.followers[i - 1];
                let neighbour_vel_world = if self.sends {
                    self.links[i]
                        .iter()
                        .zip(&o.neighbour_vel_world)
                        .map(|((_, latest), est)| match latest.get() {
                            Some(d) => {
                                let mut v = hold_shared_velocity(&d.msg, d.sent_step, k, self.horizon);
                                if self.compensate {
                                    compensate_stale_velocity(&mut v, *est, k.saturating_sub(d.sent_step));
                                }
                                v
                            }
                            None => hold_shared_velocity(&[], 0, k, self.horizon),
                        })
                        .collect()
                } else {
                    // Decentralized: own estimate of each neighbour's current velocity only.
                    o.neighbour_vel_world.iter().map(|v| vec![*v]).collect()
                };
                ControlInput::Follower { state: o.state.clone(), neighbour_vel_world }
            };
            outputs.push(ctrl.step(k, &input).map_err(|e| ClosedLoopError::Control(i, e))?);
        }
        if self.sends {
            for (i, row) in self.links.iter_mut().enumerate() {
                for (m, (ch, latest)) in row.iter_mut().enumerate() {
                    ch.send(k, outputs[self.f.neighbours(i)[m]].predicted_vel_world.clone());
                    latest.offer_all(ch.receive(k));
                }
            }
        }
        Ok(outputs)
    }

    fn messages(&self) -> ChannelStats {
        sum_stats(self.links.iter().flatten().map(|(ch, _)| ch.stats()))
    }

    fn shared_velocity(&self, i: usize, m: usize, k: u64) -> Option<(Vec3, u64)> {
        if self.sends { predicted_now(&self.links, i, m, k) } else { None }
    }
}

/// Algorithm 2: primal step on what arrived of the neighbours' `(z_ji, lambda_ji)`, velocity
/// exchange, slack and dual step, consensus exchange. With no delay the velocities of step `k`
/// are used at `k` (line 8) and the consensus of `k` at `k + 1` (line 5).
struct AdmmTeam {
    f: Formation,
    leader: LeaderMpc,
    /// Follower `f_i` at index `i - 1`.
    followers: Vec<AdmmFollower>,
    /// `vel[i][m]`: velocities from the `m`-th neighbour of follower `i`.
    vel: Vec<Vec<VelocityLink>>,
    /// `consensus[i]`: `(j, channel, freshest)` for every follower `j` that has `i` as a neighbour.
    consensus: Vec<Vec<ConsensusLink>>,
}

impl Team for AdmmTeam {
    fn control(&mut self, k: u64, obs: &Observation) -> Result<Vec<ControlOutput>, ClosedLoopError> {
        let input = ControlInput::Leader { state: obs.leader, reference: obs.reference.clone() };
        let mut outputs = vec![self.leader.step(k, &input).map_err(|e| ClosedLoopError::Control(0, e))?];
        for (idx, fo) in self.followers.iter_mut().enumerate() {
            let incoming: Vec<_> = self.consensus[idx + 1].iter().filter_map(|(_, _, l)| l.get()).collect();
            let out = fo.primal(k, &obs.followers[idx].state, &incoming);
            outputs.push(out.map_err(|e| ClosedLoopError::Control(idx + 1, e))?);
        }
        for (i, row) in self.vel.iter_mut().enumerate() {
            for (m, (ch, latest)) in row.iter_mut().enumerate() {
                ch.send(k, outputs[self.f.neighbours(i)[m]].predicted_vel_world.clone());
                latest.offer_all(ch.receive(k));
            }
        }
        for (idx, fo) in self.followers.iter_mut().enumerate() {
            let i = idx + 1;
            let received: Vec<_> = self.vel[i].iter().map(|(_, l)| l.get()).collect();
            let t0 = Instant::now();
            let sends = fo
                .update(k, &obs.followers[idx].state.rel_pos_world, &received)
                .map_err(|e| ClosedLoopError::Control(i, e))?;
            // An agent's solve time is its primal and its slack step.
            let slack_us = u64::try_from(t0.elapsed().as_micros()).unwrap_or(u64::MAX);
            outputs[i].solve_us = outputs[i].solve_us.saturating_add(slack_us);
            for (m, msg) in sends.into_iter().enumerate() {
                let Some(msg) = msg else { continue };
                let j = self.f.neighbours(i)[m];
                if let Some((_, ch, _)) = self.consensus[j].iter_mut().find(|(from, _, _)| *from == i) {
                    ch.send(k, msg);
                }
            }
        }
        for (_, ch, latest) in self.consensus.iter_mut().flatten() {
            latest.offer_all(ch.receive(k));
        }
        Ok(outputs)
    }

    fn messages(&self) -> ChannelStats {
        let vel = self.vel.iter().flatten().map(|(ch, _)| ch.stats());
        sum_stats(vel.chain(self.consensus.iter().flatten().map(|(_, ch, _)| ch.stats())))
    }

    fn shared_velocity(&self, i: usize, m: usize, k: u64) -> Option<(Vec3, u64)> {
        predicted_now(&self.vel, i, m, k)
    }
}
