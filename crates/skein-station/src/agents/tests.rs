//! The agents' parts that need no other process: what an agent plans against, and what the
//! station does with messages that are not what they claim to be (real Zenoh sessions).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{sync::Arc, time::Duration};

use skein_mpc::{Intent, Plan};
use skein_types::Vec3;

use super::{
    agent::Inbox,
    host::AgentHost,
    key,
    wire::{PlanKey, SharedPlan, Source, StepReport, encode},
    zenoh_config,
};
use crate::{
    config::{BusConfig, FlightConfig},
    swarm::ControllerEvent,
};

fn plan(t0_ns: u64) -> Arc<Plan> {
    Arc::new(Plan::brake(t0_ns, Vec3::new(0.0, 0.0, 1.0), Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)))
}

fn shared(drone: u32, round: u64, source: Source, plan: Arc<Plan>) -> SharedPlan {
    SharedPlan { drone, round, source, plan, step: None }
}

/// The t0 of the plan of drone 1 that drone 0 uses in `round`.
fn used_t0(inbox: &mut Inbox, round: u64) -> Option<u64> {
    inbox.newest(round).iter().find(|(k, _)| k.drone == 1).map(|(k, _)| k.t0_ns)
}

#[test]
fn an_agent_uses_the_newest_plan_the_bus_delay_lets_through() {
    let bus = BusConfig { delay_rounds: 1, ..BusConfig::default() };
    let mut inbox = Inbox::new(2, 0, bus, 7);
    inbox.insert(shared(1, 0, Source::Seed, plan(0)));
    assert_eq!(used_t0(&mut inbox, 0), Some(0), "a seed is there at once");
    inbox.insert(shared(1, 3, Source::Agent, plan(30)));
    assert_eq!(used_t0(&mut inbox, 4), Some(0), "sent in round 3, due in round 3 + 1 + 1");
    assert_eq!(used_t0(&mut inbox, 5), Some(30));
    // An older message that overtook nothing is not taken over a newer one.
    inbox.insert(shared(1, 2, Source::Agent, plan(20)));
    assert_eq!(used_t0(&mut inbox, 6), Some(30));
    // The station's obstacle of the same round is newer than the agent's plan.
    let hold = Arc::new(plan(31).as_ref().clone().with_intent(Intent {
        goal_world: Vec3::zeros(),
        stuck: false,
        obstacle_m: Some(0.0),
    }));
    inbox.insert(shared(1, 3, Source::Obstacle, hold));
    assert_eq!(used_t0(&mut inbox, 6), Some(31));
    // Its own plans and unknown drones are not neighbours.
    inbox.insert(shared(0, 9, Source::Agent, plan(90)));
    inbox.insert(shared(5, 9, Source::Agent, plan(90)));
    assert_eq!(inbox.newest(20).len(), 1);
}

#[test]
fn an_agent_on_a_bus_that_loses_everything_keeps_only_seeds() {
    let bus = BusConfig { drop_prob: 1.0, ..BusConfig::default() };
    let mut inbox = Inbox::new(2, 0, bus, 7);
    inbox.insert(shared(1, 0, Source::Seed, plan(0)));
    for r in 1..10 {
        inbox.insert(shared(1, r, Source::Agent, plan(r * 10)));
    }
    assert_eq!(used_t0(&mut inbox, 20), Some(0));
}

#[test]
fn plan_keys_survive_the_wire() {
    let p = plan(5);
    let bytes = encode(&shared(1, 2, Source::Agent, p.clone()));
    let back: SharedPlan = super::wire::decode(&bytes).unwrap();
    assert_eq!(back.plan, p);
    assert_eq!(PlanKey::of(1, &back.plan), PlanKey::of(1, &p));
    let key = PlanKey { drone: 3, t0_ns: 400, sent_round: Some(2), obstacle: false };
    assert_eq!(String::from_utf8(encode(&key)).unwrap(), "[3,400,2,false]");
    assert_eq!(super::wire::decode::<PlanKey>(b"[3,400,2,false]").unwrap(), key);
}

fn poster() -> FlightConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sim/poster-10.toml");
    FlightConfig::load(&path).unwrap()
}

async fn eventually(mut f: impl FnMut() -> bool) -> bool {
    for _ in 0..250 {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

#[test]
fn the_station_counts_and_drops_messages_that_are_not_plans_of_its_agents() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        let cfg = poster();
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut host = AgentHost::open(&cfg, &endpoint, Duration::ZERO).await.unwrap();
        let (_tasks, mut remote) = host.controllers().await.unwrap();
        let peer = zenoh::open(zenoh_config(false, &endpoint).unwrap()).await.unwrap();
        let token = peer.liveliness().declare_token(key(&cfg.name, "cf1", "alive")).await.unwrap();
        assert!(eventually(|| !host.missing().contains(&"cf1".to_string())).await, "cf1 never joined");
        let at = key(&cfg.name, "cf1", "step");
        peer.put(&at, b"not json".to_vec()).await.unwrap();
        peer.put(&at, encode(&shared(99, 0, Source::Agent, plan(0)))).await.unwrap();
        peer.put(&at, encode(&shared(0, 0, Source::Obstacle, plan(0)))).await.unwrap();
        let non_finite = br#"{"drone":0,"round":0,"source":"agent","plan":{"kind":"brake","t0_ns":0,"p0":[1e999,0,0],"v0":[0,0,0],"acc":[0,0,0],"t_stop_s":0}}"#;
        peer.put(&at, non_finite.to_vec()).await.unwrap();
        assert!(eventually(|| host.stats().bad == 4).await, "{:?}", host.stats());
        peer.put(&at, encode(&shared(0, 0, Source::Agent, plan(0)))).await.unwrap();
        let step = StepReport {
            outcome: skein_mpc::Outcome::Optimal,
            max_slack_m: 0.0,
            step_us: 1.0,
            constraints: Vec::new(),
            used: Vec::new(),
            shared_bytes: 321,
        };
        let answer = SharedPlan { step: Some(step), ..shared(0, 0, Source::Agent, plan(0)) };
        peer.put(&at, encode(&answer)).await.unwrap();
        assert!(eventually(|| host.stats().steps.0 == 1).await, "{:?}", host.stats());
        assert_eq!(host.stats().plans, (1, 321));
        assert_eq!(host.stats().bad, 5, "a plan without its step is not an answer");
        assert!(remote.events().is_empty(), "joining is not an event");
        drop(token);
        let mut seen = Vec::new();
        assert!(eventually(|| {
            seen.extend(remote.events());
            !seen.is_empty()
        })
        .await);
        assert!(matches!(&seen[0], ControllerEvent::Lost(0, why) if why.contains("went away")), "{seen:?}");
    });
}
