//! The channel of eq. 4.6: delay and loss statistics, ordering, determinism.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use skein_formation::channel::{
    Channel, ChannelError, ChannelParams, DelayModel, Delivered, LatestValue, SendOutcome, link_seed,
};

const N: u64 = 100_000;

/// Send one message per step and collect (delay, lost) per message.
fn run(params: ChannelParams, seed: u64, n: u64) -> Vec<Option<u64>> {
    let mut ch = Channel::new(params, seed).unwrap();
    let mut delays = vec![None; n as usize];
    for k in 0..n {
        ch.send(k, k);
        for d in ch.receive(k) {
            assert_eq!(d.arrival_step, k);
            delays[d.msg as usize] = Some(d.arrival_step - d.sent_step);
        }
    }
    for d in ch.receive(u64::MAX) {
        delays[d.msg as usize] = Some(d.arrival_step - d.sent_step);
    }
    delays
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt())
}

#[test]
fn constant_delay_and_loss_rate() {
    let delays = run(ChannelParams::matlab(5), 1, N);
    let received: Vec<u64> = delays.iter().flatten().copied().collect();
    assert!(received.iter().all(|&d| d == 5));
    let loss = 1.0 - received.len() as f64 / N as f64;
    // sd of the estimate: sqrt(0.05 * 0.95 / 1e5) = 0.0007.
    assert!((loss - 0.05).abs() < 0.004, "loss rate {loss}");
}

#[test]
fn gaussian_delay_statistics() {
    for mean in [3.0, 10.0] {
        let delays = run(ChannelParams::webots(mean), 2, N);
        let received: Vec<f64> = delays.iter().flatten().map(|&d| d as f64).collect();
        let (m, s) = mean_std(&received);
        // Rounding N(mean, 1) to steps keeps the mean and adds 1/12 to the variance.
        let s_expected = (1.0f64 + 1.0 / 12.0).sqrt();
        assert!((m - mean).abs() < 0.02, "mean delay {m} for {mean}");
        assert!((s - s_expected).abs() < 0.03, "sd {s}, expected {s_expected}");
        let loss = 1.0 - received.len() as f64 / N as f64;
        assert!((loss - 0.05).abs() < 0.004, "loss rate {loss}");
    }
}

#[test]
fn gaussian_delays_are_clamped() {
    let p = ChannelParams {
        delay: DelayModel::Gaussian { mean_steps: 0.0, sigma_steps: 1.0 },
        loss_probability: 0.0,
        max_delay_steps: 1,
    };
    let received: Vec<u64> = run(p, 3, 10_000).into_iter().flatten().collect();
    assert!(received.iter().all(|&d| d <= 1));
    // P(round(z) <= 0) = P(z < 0.5) = 0.691.
    let zeros = received.iter().filter(|&&d| d == 0).count() as f64 / received.len() as f64;
    assert!((zeros - 0.691).abs() < 0.02, "{zeros}");
}

#[test]
fn perfect_channel_is_the_identity() {
    let mut ch = Channel::new(ChannelParams::default(), 0).unwrap();
    for k in 0..100 {
        assert_eq!(ch.send(k, k * 2), SendOutcome::Scheduled { arrival_step: k });
        let got = ch.receive(k);
        assert_eq!(got, vec![Delivered { sent_step: k, arrival_step: k, msg: k * 2 }]);
    }
    assert_eq!(ch.in_flight(), 0);
    assert_eq!(ch.stats().delivered, 100);
}

#[test]
fn seeded_runs_repeat_and_links_differ() {
    let p = ChannelParams::webots(3.0);
    assert_eq!(run(p, 42, 2000), run(p, 42, 2000));
    assert_ne!(run(p, link_seed(42, 1, 0), 2000), run(p, link_seed(42, 0, 1), 2000));
    assert_ne!(link_seed(7, 1, 2), link_seed(7, 2, 1));
}

#[test]
fn loss_does_not_reshuffle_delays() {
    let lossless = run(ChannelParams { loss_probability: 0.0, ..ChannelParams::webots(3.0) }, 9, 5000);
    let lossy = run(ChannelParams { loss_probability: 0.5, ..ChannelParams::webots(3.0) }, 9, 5000);
    for (a, b) in lossless.iter().zip(&lossy) {
        if let Some(b) = b {
            assert_eq!(Some(*b), *a);
        }
    }
}

#[test]
fn latest_value_keeps_the_freshest_message() {
    let mut l = LatestValue::new();
    assert!(l.get().is_none());
    assert!(l.offer(Delivered { sent_step: 5, arrival_step: 8, msg: "b" }));
    assert!(!l.offer(Delivered { sent_step: 4, arrival_step: 9, msg: "a" }), "overtaken message ignored");
    l.offer_all([Delivered { sent_step: 7, arrival_step: 9, msg: "c" }]);
    assert_eq!(l.get().map(|d| d.msg), Some("c"));
    assert_eq!(l.age_steps(10), Some(3));
}

#[test]
fn parameters_are_validated_and_parse_from_toml() {
    let bad_loss = ChannelParams { loss_probability: 1.5, ..ChannelParams::default() };
    assert!(matches!(Channel::<u8>::new(bad_loss, 0), Err(ChannelError::LossProbability(_))));
    let bad_delay = ChannelParams {
        delay: DelayModel::Gaussian { mean_steps: -1.0, sigma_steps: 1.0 },
        ..ChannelParams::default()
    };
    assert_eq!(Channel::<u8>::new(bad_delay, 0).err(), Some(ChannelError::Delay));
    let p: ChannelParams =
        toml::from_str("loss_probability = 0.05\ndelay = { kind = \"gaussian\", mean_steps = 3.0 }").unwrap();
    assert_eq!(p, ChannelParams::webots(3.0));
    let c: ChannelParams = toml::from_str("delay = { kind = \"constant\", steps = 7 }").unwrap();
    assert_eq!(c.delay, DelayModel::Constant { steps: 7 });
    assert!(toml::from_str::<ChannelParams>("loss = 0.1").is_err());
}

proptest! {
    #[test]
    fn every_scheduled_message_arrives_once_on_time(
        seed in any::<u64>(),
        theta in 0.0f64..1.0,
        mean in 0.0f64..8.0,
        sends in prop::collection::vec(0u64..4, 1..200),
    ) {
        let mut ch = Channel::new(ChannelParams { loss_probability: theta, ..ChannelParams::webots(mean) }, seed).unwrap();
        let mut expected = Vec::new();
        let mut got = Vec::new();
        let mut k = 0;
        for (id, gap) in sends.iter().enumerate() {
            k += gap;
            if let SendOutcome::Scheduled { arrival_step } = ch.send(k, id) {
                expected.push((id, k, arrival_step));
            }
            for d in ch.receive(k) {
                prop_assert!(d.arrival_step <= k && d.arrival_step >= d.sent_step);
                got.push((d.msg, d.sent_step, d.arrival_step));
            }
        }
        got.extend(ch.receive(u64::MAX).into_iter().map(|d| (d.msg, d.sent_step, d.arrival_step)));
        got.sort_unstable();
        prop_assert_eq!(got, expected);
        let s = ch.stats();
        prop_assert_eq!(s.sent, sends.len() as u64);
        prop_assert_eq!(s.dropped + s.delivered, s.sent);
    }
}
