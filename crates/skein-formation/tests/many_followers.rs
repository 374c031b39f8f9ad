//! `M` followers on a sparse neighbour graph from a config: every architecture flies the
//! start of scenario 1 with four followers, and the messages follow the graph.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use skein_formation::closed_loop::{Architecture, ClosedLoopConfig, Feedback, run};
use skein_formation::scenario::GraphSpec;
use skein_formation::{AdmmParams, ChannelParams, EkfParams, FormationSpec, PsoParams};

/// Table 4.1's wedge with a second row; back-row followers see only the follower ahead and
/// each other (as `configs/formation/wedge-4.toml`).
fn wedge_4() -> ClosedLoopConfig {
    let mut cfg = ClosedLoopConfig::scenario_1();
    cfg.scenario.formation = FormationSpec {
        graph: GraphSpec::Explicit { neighbours: vec![vec![1, 2], vec![0, 2], vec![0, 1], vec![1, 4], vec![2, 3]] },
        ..FormationSpec::wedge(4)
    };
    ClosedLoopConfig {
        duration_s: Some(2.0),
        channel: ChannelParams::matlab(3),
        feedback: Feedback::Ekf(EkfParams::default()),
        ..cfg
    }
}

#[test]
fn every_architecture_flies_four_followers_on_a_sparse_graph() {
    let archs = [
        ("velocity_sharing", Architecture::VelocitySharing),
        ("admm", Architecture::Admm(AdmmParams::default())),
        ("pso", Architecture::Pso(PsoParams::default())),
        ("decentralized", Architecture::Decentralized),
    ];
    // Directed follower links: f1 <- {L, f2}, f2 <- {L, f1}, f3 <- {f1, f4}, f4 <- {f2, f3}.
    let velocity_links = 8;
    // ADMM consensus links j -> i for followers i in N_j: f1->f2, f2->f1, f3->f1, f3->f4,
    // f4->f2, f4->f3.
    let consensus_links = 6;
    for (name, architecture) in archs {
        let r = run(&ClosedLoopConfig { architecture, ..wedge_4() }).unwrap();
        let e = r.overall_error.unwrap();
        println!("{name}: e = {e:.4}, messages {:?}", r.messages);
        assert!(e < 0.3, "{name}: e = {e}");
        assert_eq!(r.metrics.pairs().len(), 8, "{name}: eq. 4.1 sums over the graph's follower pairs");
        let per_step = match architecture {
            Architecture::Decentralized => 0,
            Architecture::Admm(_) => velocity_links + consensus_links,
            _ => velocity_links,
        };
        assert_eq!(r.messages.sent, per_step * r.steps as u64, "{name}");
    }
}
