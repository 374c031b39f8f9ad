//! Formation flights end to end (`skein sim configs/formation/<controller>.toml`): the shipped
//! configs loaded as the CLI loads them, flown (shortened: debug builds are slow), logged to
//! MCAP, and read back with skein-log's reader.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use skein_e2e::root;
use skein_formation::ControllerKind;
use skein_log::{
    LogReader,
    foxglove::{FrameTransform, PoseInFrame, Quaternion},
    records::{FormationCommandsRecord, FormationStepRecord},
    topics,
};
use skein_station::{
    FormationConfig, FormationOptions, FormationOutcome, formation_log::LoggedFormation, formation_sim,
};

fn shipped(name: &str) -> PathBuf {
    root().join("configs/formation").join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-e2e-formation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Fly `cfg` with a log, and read the log back.
fn fly_logged(cfg: &FormationConfig, log_name: &str) -> (FormationOutcome, LogReader, PathBuf) {
    let path = scratch(log_name);
    let out = formation_sim::fly(cfg, &FormationOptions { log: Some(path.clone()) }).unwrap();
    let (logged, written) = out.log.as_ref().unwrap();
    assert_eq!(logged, &path);
    assert!(written.as_ref().is_ok_and(|&n| n > 0), "{written:?}");
    let log = LogReader::open(&path).unwrap();
    assert!(log.truncated.is_none(), "{:?}", log.truncated);
    (out, log, path)
}

/// Everything the log must hold about the run, checked against the run itself.
fn check_log(cfg: &FormationConfig, out: &FormationOutcome, log: &LogReader, path: &Path) {
    let r = &out.result;
    let n = r.steps;
    let names = cfg.agent_names();
    assert_eq!(n, cfg.steps().unwrap());
    assert_eq!(r.trace.len(), n);
    for topic in [topics::FORMATION, topics::FORMATION_REFERENCE, topics::FORMATION_STATE, topics::FORMATION_COMMANDS] {
        assert_eq!(log.topic(topic).count(), n, "{topic}");
    }
    // e recomputed from the logged e(k) is the run's eq. 4.1 e, exactly.
    let steps: Vec<FormationStepRecord> = log.decode_all(topics::FORMATION).unwrap();
    let e: f64 = steps.iter().map(|s| s.error).sum::<f64>() / n as f64;
    assert_eq!(Some(e), r.overall_error);
    assert_eq!(out.summary.overall_error, r.overall_error);
    for (k, s) in steps.iter().enumerate() {
        assert_eq!(s.k, k as u64);
        assert_eq!(s.error, r.trace[k].error);
        assert_eq!(s.pairs.len(), r.metrics.pairs().len());
        for p in &s.pairs {
            assert_eq!(p.e_m, r.metrics.pair_errors_m(p.i as usize, p.j as usize).unwrap()[k], "{}", p.name);
        }
    }
    // Every agent's /tf and pose is the trace's true state, attitude included.
    for (i, name) in names.iter().enumerate() {
        let tfs: Vec<FrameTransform> = log
            .topic(topics::TF)
            .map(|m| m.decode::<FrameTransform>().unwrap())
            .filter(|tf| &tf.child_frame_id == name)
            .collect();
        let poses: Vec<PoseInFrame> = log.decode_all(&topics::pose(name)).unwrap();
        assert_eq!((tfs.len(), poses.len()), (n, n), "{name}");
        for (k, (tf, pose)) in tfs.iter().zip(&poses).enumerate() {
            let s = &r.trace[k].states[i];
            let p = [tf.translation.x, tf.translation.y, tf.translation.z];
            assert_eq!(p, <[f64; 3]>::from(s.pos_world), "{name} step {k}");
            assert_eq!(tf.parent_frame_id, "world");
            assert_eq!(tf.rotation, Quaternion::from_euler_zyx(s.att_rad.x, s.att_rad.y, s.att_rad.z));
            assert_eq!(pose.pose.position, tf.translation);
            assert_eq!(tf.timestamp.to_ns(), (r.trace[k].reference.t_s * 1e9).round() as u64);
        }
    }
    let reference =
        log.topic(topics::TF).filter(|m| m.decode::<FrameTransform>().unwrap().child_frame_id == "reference");
    assert_eq!(reference.count(), n);
    // Commands and solve times.
    let commands: Vec<FormationCommandsRecord> = log.decode_all(topics::FORMATION_COMMANDS).unwrap();
    for (k, c) in commands.iter().enumerate() {
        assert_eq!(c.agents.len(), names.len());
        for (i, a) in c.agents.iter().enumerate() {
            assert_eq!(a.name, names[i]);
            assert_eq!(a.thrust_n, r.trace[k].commands[i].thrust_n);
            assert_eq!(a.roll_ref_rad, r.trace[k].commands[i].roll_ref_rad);
            assert_eq!(a.solve_us, r.solve_us[k * names.len() + i]);
        }
    }
    // The summary, recomputed from the log, equals the live one; the metadata names the run.
    let logged = LoggedFormation::from_log(log, path).unwrap();
    assert_eq!(logged.summary(), out.summary);
    assert_eq!(out.summary.messages.sent, r.messages.sent);
    assert_eq!(out.summary.messages.dropped, r.messages.dropped);
    let meta = &log.metadata[topics::META_FORMATION];
    assert_eq!(meta["controller"], cfg.spec.controller.name());
    assert_eq!(meta["seed"], cfg.spec.seed.to_string());
    assert_eq!(log.metadata[topics::META_CONFIG]["mode"], "formation");
    assert!(log.topic(topics::SCENE).count() >= n);
}

#[test]
fn every_controller_flies_its_shipped_config_and_the_log_reads_back() {
    for c in ControllerKind::ALL {
        let file = format!("{}.toml", c.name().replace('_', "-"));
        let mut cfg = FormationConfig::load(&shipped(&file)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cfg.spec.controller, c);
        assert_eq!(cfg.agent_names(), ["leader", "f1", "f2"]);
        cfg.spec.duration_s = Some(1.0);
        let (out, log, path) = fly_logged(&cfg, &format!("{}.mcap", c.name()));
        assert_eq!(out.result.steps, 20, "{file}");
        check_log(&cfg, &out, &log, &path);
        assert_eq!(out.summary.pairs.len(), 4, "complete graph of 2 followers: f1-leader, f1-f2, f2-leader, f2-f1");
        // The config the log keeps is the flight flown: the shortened duration, the scenario inlined.
        let again = LoggedFormation::from_log(&log, &path).unwrap().cfg;
        assert_eq!(again.spec.duration_s, Some(1.0));
        assert_eq!(again.scenario, cfg.scenario);
        assert_eq!(again.spec.controller, c);
        assert!(out.summary.overall_error.unwrap().is_finite());
    }
}

#[test]
fn the_wedge_flies_four_followers_over_a_lossy_delayed_channel() {
    let mut cfg = FormationConfig::load(&shipped("wedge-4.toml")).unwrap();
    cfg.spec.duration_s = Some(1.5);
    assert_eq!(cfg.agent_names(), ["leader", "f1", "f2", "f3", "f4"]);
    let (out, log, path) = fly_logged(&cfg, "wedge.mcap");
    check_log(&cfg, &out, &log, &path);
    assert_eq!(out.result.trace[0].states.len(), 5);
    // Neighbours of F1..F4: 2 + 2 + 2 + 2 pairs.
    let names: Vec<&str> = out.summary.pairs.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names.len(), 8, "{names:?}");
    assert!(names.contains(&"f3-f1") && names.contains(&"f4-f3"), "{names:?}");
    let m = out.summary.messages;
    assert!(m.sent > 0 && m.dropped > 0, "5 % loss: {m:?}");
    assert!(m.dropped + m.delivered <= m.sent, "{m:?}");
}

#[test]
fn the_seed_changes_the_flight_and_the_same_seed_repeats_it() {
    let mut cfg = FormationConfig::load(&shipped("wedge-4.toml")).unwrap();
    cfg.spec.duration_s = Some(0.5);
    let fly = |cfg: &FormationConfig| formation_sim::fly(cfg, &FormationOptions::default()).unwrap();
    let (a, b) = (fly(&cfg), fly(&cfg));
    assert!(a.log.is_none());
    assert_eq!(a.result.trace, b.result.trace);
    cfg.spec.seed = 2;
    assert_ne!(fly(&cfg).result.trace, a.result.trace, "sensor noise and losses follow the seed");
}

/// `velocity-sharing.toml` in a scratch directory, edited, its scenario file copied beside it
/// unless `scenario` says otherwise.
fn edited(name: &str, edit: impl Fn(String) -> String, scenario: Option<&str>) -> PathBuf {
    let dir = scratch(name);
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(shipped("velocity-sharing.toml")).unwrap();
    std::fs::write(dir.join("flight.toml"), edit(text)).unwrap();
    let sc = std::fs::read_to_string(shipped("scenario-1.toml")).unwrap();
    std::fs::write(dir.join("scenario-1.toml"), scenario.unwrap_or(&sc)).unwrap();
    dir.join("flight.toml")
}

#[test]
fn bad_formation_configs_name_the_problem() {
    let err = |path: &Path| FormationConfig::load(path).unwrap_err();
    let e = err(&edited("unknown-key", |t| t.replace("seed = 1\n", "seed = 1\nrho = 2\n"), None));
    assert_eq!(e.key, "rho", "{e}");
    assert!(e.reason.contains("unknown field `rho`") && e.to_string().contains("flight.toml:"), "{e}");
    let e = err(&edited("unknown-ctrl", |t| t.replace("\"velocity_sharing\"", "\"lqr\""), None));
    assert_eq!(e.key, "controller", "{e}");
    assert!(e.reason.contains("unknown variant `lqr`"), "{e}");
    let e = err(&edited("no-scenario", |t| t.replace("scenario-1.toml", "nope.toml"), None));
    assert_eq!(e.key, "scenario_file", "{e}");
    assert!(e.reason.contains("cannot read scenario") && e.reason.contains("nope.toml"), "{e}");
    let e = err(&edited("mode", |t| t.replace("\"formation\"", "\"formaton\""), None));
    assert_eq!(e.key, "mode", "{e}");
    let e = err(&edited("loss", |t| t.replace("loss_probability = 0.0", "loss_probability = 1.5"), None));
    assert_eq!(e.key, "channel", "{e}");
    // Problems inside the scenario file name that file and the key in it.
    let sc = std::fs::read_to_string(shipped("scenario-1.toml")).unwrap();
    let e = err(&edited("sc-key", |t| t, Some(&sc.replace("dt_s = 0.05", "dt_s = 0.05\nspeed = 1"))));
    assert!(e.file.ends_with("scenario-1.toml") && e.key == "speed", "{e}");
    let bad_graph =
        sc.replace("graph = { kind = \"complete\" }", "graph = { kind = \"explicit\", neighbours = [[1], [5], [0]] }");
    let e = err(&edited("sc-graph", |t| t, Some(&bad_graph)));
    assert!(e.file.ends_with("scenario-1.toml") && e.key == "formation", "{e}");
    assert!(e.reason.contains("neighbour"), "{e}");
    // Values that would exhaust memory are refused by validation.
    let e = err(&edited("sc-dt", |t| t, Some(&sc.replace("dt_s = 0.05", "dt_s = 1e-9"))));
    assert!(e.file.ends_with("scenario-1.toml") && e.key == "dt_s", "{e}");
    let e = err(&edited("duration", |t| format!("duration_s = 1e9\n{t}"), None));
    assert_eq!(e.key, "duration_s", "{e}");
    // A swarm config is not a formation config, and the shipped formation configs are.
    assert!(!formation_sim::is_formation_config(&root().join("configs/sim/poster-10.toml")));
    assert!(formation_sim::is_formation_config(&shipped("pso.toml")));
}
