//! The inter-agent channel of eq. 4.6: `y_rx(k) = y_tx(k - tau)`, each message lost with
//! probability `theta`.
//!
//! Time is counted in controller steps. A message sent at step `k` with delay `d` is received at
//! step `k + d` (`d = 0`: the same step). The delay is either constant (section 4.2, MATLAB) or
//! Gaussian (section 4.3, Webots: mean 3 or 10 steps, `sigma` = 1 step), drawn per message,
//! rounded to whole steps and clamped to `[0, max_delay_steps]`; the clamp at 0 raises the mean
//! slightly when `mean < 3 sigma`. With Gaussian delays messages can overtake each other: a
//! receiver keeps the freshest with [`LatestValue`].
//!
//! Determinism: one Xoshiro256++ stream per channel. Every `send` draws the loss uniform, then
//! (Gaussian only) the delay normal, whether or not the message is lost, so changing `theta`
//! does not reshuffle the delays.

use std::collections::BTreeMap;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt as _, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How long messages take, in steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DelayModel {
    /// `tau` steps for every message (eq. 4.6).
    Constant {
        /// `tau` (steps).
        steps: u32,
    },
    /// `round(N(mean, sigma^2))` steps, clamped to `[0, max_delay_steps]`.
    Gaussian {
        /// Mean (steps).
        mean_steps: f64,
        /// Standard deviation (steps); the report uses 1.
        #[serde(default = "one")]
        sigma_steps: f64,
    },
}

fn one() -> f64 {
    1.0
}

impl Default for DelayModel {
    fn default() -> Self {
        Self::Constant { steps: 0 }
    }
}

/// Parameters of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelParams {
    /// Delay model; default no delay.
    #[serde(default)]
    pub delay: DelayModel,
    /// Loss probability `theta` in `[0, 1]`; the report uses 0.05.
    #[serde(default)]
    pub loss_probability: f64,
    /// Largest Gaussian delay (steps); default 1000.
    #[serde(default = "default_max_delay")]
    pub max_delay_steps: u32,
}

fn default_max_delay() -> u32 {
    1000
}

impl Default for ChannelParams {
    /// A perfect channel.
    fn default() -> Self {
        Self { delay: DelayModel::default(), loss_probability: 0.0, max_delay_steps: default_max_delay() }
    }
}

impl ChannelParams {
    /// Section 4.2: constant delay of `tau` steps and 5 % loss.
    pub fn matlab(tau_steps: u32) -> Self {
        Self { delay: DelayModel::Constant { steps: tau_steps }, loss_probability: 0.05, ..Self::default() }
    }
    /// Section 4.3: Gaussian delay of the given mean, sigma 1 step, and 5 % loss (the report
    /// states the loss for the MATLAB runs; we keep it).
    pub fn webots(mean_steps: f64) -> Self {
        Self { delay: DelayModel::Gaussian { mean_steps, sigma_steps: 1.0 }, loss_probability: 0.05, ..Self::default() }
    }
}

/// Invalid channel parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChannelError {
    /// `theta` outside `[0, 1]` or not finite.
    #[error("loss probability {0} not in [0, 1]")]
    LossProbability(f64),
    /// A negative or non-finite delay parameter.
    #[error("delay parameters must be finite and non-negative")]
    Delay,
}

/// What happened to a sent message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendOutcome {
    /// Lost (probability `theta`).
    Dropped,
    /// Will be received at this step.
    Scheduled {
        /// Step of arrival.
        arrival_step: u64,
    },
}

/// A received message.
#[derive(Debug, Clone, PartialEq)]
pub struct Delivered<T> {
    /// Step it was sent.
    pub sent_step: u64,
    /// Step it arrived.
    pub arrival_step: u64,
    /// The message.
    pub msg: T,
}

/// Counters of a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelStats {
    /// Messages sent.
    pub sent: u64,
    /// Messages lost.
    pub dropped: u64,
    /// Messages handed to the receiver.
    pub delivered: u64,
}

/// One directed link carrying messages of type `T`.
#[derive(Debug, Clone)]
pub struct Channel<T> {
    params: ChannelParams,
    rng: Xoshiro256PlusPlus,
    in_flight: BTreeMap<(u64, u64), (u64, T)>,
    seq: u64,
    stats: ChannelStats,
}

impl<T> Channel<T> {
    /// A channel with validated parameters and its own seed (see [`link_seed`]).
    pub fn new(params: ChannelParams, seed: u64) -> Result<Self, ChannelError> {
        let theta = params.loss_probability;
        if !(0.0..=1.0).contains(&theta) {
            return Err(ChannelError::LossProbability(theta));
        }
        if let DelayModel::Gaussian { mean_steps, sigma_steps } = params.delay
            && !(mean_steps.is_finite() && mean_steps >= 0.0 && sigma_steps.is_finite() && sigma_steps >= 0.0)
        {
            return Err(ChannelError::Delay);
        }
        Ok(Self {
            params,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            in_flight: BTreeMap::new(),
            seq: 0,
            stats: ChannelStats::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ChannelParams {
        &self.params
    }

    /// Transmit `msg` at step `step_k`.
    pub fn send(&mut self, step_k: u64, msg: T) -> SendOutcome {
        self.stats.sent += 1;
        let lost = self.rng.random::<f64>() < self.params.loss_probability;
        let delay = match self.params.delay {
            DelayModel::Constant { steps } => u64::from(steps),
            DelayModel::Gaussian { mean_steps, sigma_steps } => {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                (mean_steps + sigma_steps * z).round().clamp(0.0, f64::from(self.params.max_delay_steps)) as u64
            }
        };
        if lost {
            self.stats.dropped += 1;
            return SendOutcome::Dropped;
        }
        let arrival_step = step_k.saturating_add(delay);
        self.in_flight.insert((arrival_step, self.seq), (step_k, msg));
        self.seq += 1;
        SendOutcome::Scheduled { arrival_step }
    }

    /// Everything that has arrived by step `step_k` and not been received yet, in order of
    /// arrival (ties in order of sending).
    pub fn receive(&mut self, step_k: u64) -> Vec<Delivered<T>> {
        let later = match step_k.checked_add(1) {
            Some(next) => self.in_flight.split_off(&(next, 0)),
            None => BTreeMap::new(),
        };
        let due = std::mem::replace(&mut self.in_flight, later);
        self.stats.delivered += due.len() as u64;
        due.into_iter()
            .map(|((arrival_step, _), (sent_step, msg))| Delivered { sent_step, arrival_step, msg })
            .collect()
    }

    /// Messages sent and not yet received.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Counters.
    pub fn stats(&self) -> ChannelStats {
        self.stats
    }
}

/// The freshest message (by send step) a receiver has seen: what eq. 3.8 builds on when
/// delays reorder or lose messages.
#[derive(Debug, Clone, PartialEq)]
pub struct LatestValue<T> {
    latest: Option<Delivered<T>>,
}

impl<T> Default for LatestValue<T> {
    fn default() -> Self {
        Self { latest: None }
    }
}

impl<T> LatestValue<T> {
    /// Nothing received yet.
    pub fn new() -> Self {
        Self::default()
    }
    /// Keep `d` if it was sent later than the current one (or there is none); returns whether it
    /// was kept.
    pub fn offer(&mut self, d: Delivered<T>) -> bool {
        if self.latest.as_ref().is_some_and(|cur| cur.sent_step >= d.sent_step) {
            return false;
        }
        self.latest = Some(d);
        true
    }
    /// Offer every message of a [`Channel::receive`].
    pub fn offer_all(&mut self, ds: impl IntoIterator<Item = Delivered<T>>) {
        for d in ds {
            self.offer(d);
        }
    }
    /// The freshest message.
    pub fn get(&self) -> Option<&Delivered<T>> {
        self.latest.as_ref()
    }
    /// Steps since the freshest message was sent, at step `now`.
    pub fn age_steps(&self, now: u64) -> Option<u64> {
        self.latest.as_ref().map(|d| now.saturating_sub(d.sent_step))
    }
}

/// A seed for the link `from -> to` derived from a run seed (SplitMix64 mixing), so every link
/// of a swarm has its own independent stream.
pub fn link_seed(run_seed: u64, from: usize, to: usize) -> u64 {
    let mut z = run_seed ^ ((from as u64) << 32 | (to as u64 & 0xffff_ffff)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
