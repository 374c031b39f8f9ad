//! The `skein` binary, run as a user runs it, from the repository root.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{flight_part, root, scratch, skein};
use std::{
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;

fn sim_summary(seed: &str, name: &str) -> (Value, String) {
    let path = scratch(name);
    let log = scratch(&format!("{name}.mcap"));
    let out = skein(&["sim", "--seed", seed, "--summary-json", path.to_str().unwrap(), "--log", log.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("reached      10/10"), "{stdout}");
    let text = std::fs::read_to_string(path).unwrap();
    (serde_json::from_str(&text).unwrap(), text)
}

#[test]
fn default_sim_flies_the_poster_scenario_safely_and_deterministically() {
    let (a, text) = sim_summary("7", "a.json");
    let keys =
        ["agents", "reached", "transition_time_s", "min_distance_m", "collisions", "qp", "sim_time_s", "wall_time_s"];
    let at: Vec<usize> = keys.iter().map(|k| text.find(&format!("\"{k}\"")).expect(k)).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "field order in {text}");
    assert_eq!(a["agents"], 10);
    assert_eq!(a["reached"], 10);
    assert_eq!(a["collisions"], 0);
    assert!(a["min_distance_m"].as_f64().unwrap() >= 0.2, "{a}");
    assert!(a["transition_time_s"].as_f64().unwrap() < 9.0, "slower than the poster: {a}");
    assert!(a["qp"]["count"].as_u64().unwrap() > 100);
    let (b, _) = sim_summary("7", "b.json");
    assert_eq!(flight_part(a.clone()), flight_part(b), "same seed, different flight");
    let (c, _) = sim_summary("8", "c.json");
    assert_ne!(a["min_distance_m"], c["min_distance_m"], "the seed should change the noise");
}

#[test]
fn report_and_replay_reproduce_a_flight_from_its_log() {
    let (summary, _) = sim_summary("3", "r.json");
    let log = scratch("r.json.mcap");
    let json = scratch("report.json");
    let plots = scratch("plots");
    let out =
        skein(&["report", log.to_str().unwrap(), "--json", json.to_str().unwrap(), "--plots", plots.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reported: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(reported, summary, "the report must reproduce the live summary exactly");
    for name in ["trajectories_top", "trajectories_side", "min_distance", "step_time"] {
        for ext in ["png", "svg"] {
            let f = plots.join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&f).map(|m| m.len() > 10_000).unwrap_or(false),
                "{} missing or empty",
                f.display()
            );
        }
    }
    let out = skein(&["replay", log.to_str().unwrap(), "--check"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("reproduced bit for bit"));
    // A changed controller parameter is caught, naming the round.
    let text = std::fs::read_to_string(root().join("configs/sim/poster-10.toml")).unwrap();
    let changed = scratch("changed.toml");
    std::fs::write(&changed, text.replace("q_acc = 0.1 ", "q_acc = 0.12 ")).unwrap();
    let out = skein(&["replay", log.to_str().unwrap(), "--check", "--config", changed.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("replay diverges at round 0 (cf1): control point"), "{err}");
    // A config with other drones is named as such.
    let lab = root().join("configs/sim/lab-4.toml");
    let out = skein(&["replay", log.to_str().unwrap(), "--check", "--config", lab.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the log recorded 10 drones (cf1, cf2,") && err.contains("the config has 4"), "{err}");
}

#[test]
fn list_options_take_spaces_or_commas_as_their_help_shows() {
    for args in [["--rates", "100", "360"], ["--rates", "100,360", "--"]] {
        let mut all = vec!["bench", "mocap", "--bodies", "2", "--seconds", "0.1"];
        all.extend(args.iter().filter(|a| **a != "--"));
        let out = skein(&all);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
        let rows = stdout.lines().filter(|l| l.trim_start().starts_with("100 ") || l.trim_start().starts_with("360 "));
        assert_eq!(rows.count(), 2, "{stdout}");
    }
}

#[test]
fn a_station_killed_mid_flight_leaves_a_log_readable_to_within_a_second_of_the_kill() {
    use std::io::{BufRead, BufReader};
    let log = scratch("killed.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["sim", "--realtime", "--log", log.to_str().unwrap()])
        .current_dir(root())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The first line is printed just before the flight starts.
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let started = std::time::Instant::now();
    std::thread::sleep(std::time::Duration::from_secs(3));
    child.kill().unwrap(); // SIGKILL
    let killed_after = started.elapsed().as_secs_f64();
    child.wait().unwrap();
    let r = skein_log::LogReader::open(&log).unwrap();
    assert!(r.topic(skein_log::topics::END).next().is_none(), "the flight should not have finished");
    let last_s = r.last_t_ns().unwrap() as f64 * 1e-9;
    assert!(last_s >= killed_after - 1.1, "readable up to {last_s:.2} s, killed at {killed_after:.2} s");
    assert!(r.topic(skein_log::topics::ROUNDS).count() >= 5);
}

#[test]
fn validate_names_file_line_key_and_reason() {
    let good = root().join("configs/sim/poster-10.toml");
    let text = std::fs::read_to_string(&good).unwrap();
    let bad = scratch("bad.toml");
    std::fs::write(
        &bad,
        text.replacen("goal = [-1.5, 0.0, 1.0]", "goal = [-1.5, 0.0, 9.0]", 1).replacen(
            "h_s = 0.2",
            "h_s = 0.2\nspeed = 2",
            1,
        ),
    )
    .unwrap();
    let out = skein(&["validate", good.to_str().unwrap(), bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bad.toml:9:1: `mpc.speed`: unknown field `speed`"), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("poster-10.toml: ok"));
    // Fix the type error: every range problem is reported, each with its line.
    let ranges = text
        .replacen("goal = [-1.5, 0.0, 1.0]", "goal = [-1.5, 0.0, 9.0]", 1)
        .replacen("max_time_s = 30.0", "max_time_s = 2e10", 1)
        .replacen("n_ctrl = 5 ", "n_ctrl = 4000000000 ", 1);
    std::fs::write(&bad, ranges).unwrap();
    let out = skein(&["validate", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let lines: Vec<_> = stderr.lines().filter(|l| l.contains("bad.toml:")).collect();
    assert_eq!(lines.len(), 3, "{stderr}");
    assert!(lines[0].contains(":10:") && lines[0].contains("`mpc.n_ctrl`: must be an integer in [4, 64]"), "{stderr}");
    assert!(lines[1].contains("`mission.max_time_s`: must be in (0, 3600]"), "{stderr}");
    assert!(lines[2].contains("`drones[0].goal`") && lines[2].contains("outside the workspace"), "{stderr}");
}

#[test]
fn every_shipped_config_validates_and_the_documented_ranges_are_the_checked_ones() {
    let mut configs: Vec<String> = Vec::new();
    for dir in ["configs/sim", "configs/sitl", "configs/bench", "configs/formation"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            configs.push(format!("{dir}/{}", e.unwrap().file_name().to_string_lossy()));
        }
    }
    let mut args = vec!["validate"];
    args.extend(configs.iter().map(String::as_str));
    let out = skein(&args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("transitions.toml: ok as a template"), "{stdout}");
    let ranges = skein(&["validate", "--ranges"]);
    let printed = String::from_utf8_lossy(&ranges.stdout);
    let doc = std::fs::read_to_string(root().join("docs/configs.md")).unwrap();
    let documented =
        doc.split("<!-- ranges:begin -->\n```\n").nth(1).and_then(|d| d.split("```\n<!-- ranges:end -->").next());
    assert_eq!(documented, Some(printed.as_ref()), "docs/configs.md is stale: paste `skein validate --ranges`");
}

#[test]
fn the_default_flight_runs_from_any_directory() {
    let elsewhere = scratch("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let out =
        Command::new(env!("CARGO_BIN_EXE_skein")).args(["sim", "--no-log"]).current_dir(&elsewhere).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("poster-10 (10 drones") && stdout.contains("reached      10/10"), "{stdout}");
    let out = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["validate", "configs/sim/poster-10.toml"])
        .current_dir(&elsewhere)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn sim_without_a_config_file_says_so() {
    let out = skein(&["sim", "configs/sim/nope.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.toml: cannot read"));
}

#[test]
fn bench_transitions_writes_its_json() {
    let path = scratch("bench.json");
    let out = skein(&["bench", "transitions", "--agents", "4", "--trials", "2", "--json", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("failures: not arrived / collision / left cube"), "{stdout}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let four = &v["agents"]["4"];
    assert!(four["failures"]["not_arrived"].is_u64() && four["failures"]["collision"].is_u64(), "{v}");
    for k in ["collision_planned", "collision_tracking", "not_arrived_far", "not_arrived_near", "failed_solves"] {
        assert!(four["failures"][k].is_u64(), "{k} missing in {v}");
    }
    assert_eq!(four["trials"], 2);
    for k in ["success_rate", "transition_time_mean_s", "compute_time_total_s"] {
        assert!(four.get(k).is_some(), "{k} missing in {v}");
    }
    assert!(four["qp"]["median_us"].as_f64().unwrap() > 0.0);
    assert_eq!(v["setting"]["deadline_s"], 20.0, "{v}");
    // The online setting of Luis, Vukosavljev & Schoellig: its room and r_min; another deadline.
    let args = ["bench", "transitions", "--preset", "luis-vukosavljev", "--agents", "4", "--trials", "1"];
    let out = skein(&[&args[..], &["--deadline", "12", "--json", path.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("room 3 x 3 x 2 m, r_min 0.3 m, 12 s deadline"));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["setting"]["room_m"], serde_json::json!([3.0, 3.0, 2.0]), "{v}");
    assert_eq!(v["setting"]["r_min_m"], 0.3);
    assert_eq!(v["setting"]["deadline_s"], 12.0, "{v}");
    let out = skein(&[&args[..], &["--deadline", "0"]].concat());
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--deadline must be positive"));
    assert_eq!(v["agents"]["4"]["trials"], 1);
}

#[test]
fn bench_scale_prints_its_table_and_writes_the_documented_json() {
    let path = scratch("scale.json");
    let out = skein(&["bench", "scale", "--agents", "4,12", "--deadline", "8", "--json", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("round med ms") && stdout.contains("no flight log"), "{stdout}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for n in ["4", "12"] {
        let size = &v["agents"][n];
        assert!(size["round_ms"]["median"].as_f64().unwrap() > 0.0, "{v}");
        assert!(size["round_ms"]["p99"].as_f64().unwrap() >= size["round_ms"]["median"].as_f64().unwrap());
        assert!(size["realtime_factor"].as_f64().unwrap() > 0.0, "{v}");
        assert!((0.0..=1.0).contains(&size["success_rate"].as_f64().unwrap()), "{v}");
        assert!(size["collisions"].is_u64() && size["min_distance_m"].as_f64().unwrap() > 0.0, "{v}");
        assert!(size.get("peak_rss_mb").is_some(), "{v}");
    }
    let refused = skein(&["bench", "scale", "--agents", "0"]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("positive"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
}

#[test]
fn bench_formation_writes_its_json_and_plots_and_refuses_bad_options() {
    let (path, plots) = (scratch("formation.json"), scratch("formation-plots"));
    let (json, dir) = (path.to_str().unwrap(), plots.to_str().unwrap());
    let tiny = ["--controllers", "velocity_sharing", "--delays", "0", "--seeds", "1", "--duration", "0.5"];
    let gaussian = ["--gaussian", "3", "--gaussian-controllers", "decentralized"];
    let args: Vec<&str> = ["bench", "formation"].into_iter().chain(tiny).chain(gaussian).collect();
    let out = skein(&[args.as_slice(), &["--json", json, "--plots", dir]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("Table 4.2") && stdout.contains("Table 4.3") && stdout.contains("0.1164"), "{stdout}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(v["constant_delay"]["velocity_sharing"]["0"]["mean"].as_f64().is_some(), "{v}");
    assert_eq!(v["gaussian_delay"]["decentralized"]["3"]["std"], 0.0, "{v}");
    assert!(v["solve_us"]["decentralized"]["p99"].as_f64().is_some(), "{v}");
    assert!(plots.join("velocity_sharing_error.png").exists() && plots.join("error_all.svg").exists());

    for (bad, why) in [
        (["--controllers", "lqr"], "unknown controller \"lqr\""),
        (["--seeds", "0"], "seeds must be at least 1"),
        (["--gaussian-controllers", "nope"], "--gaussian-controllers"),
    ] {
        let out = skein(&[&["bench", "formation"], bad.as_slice(), &["--plots", dir]].concat());
        assert!(!out.status.success(), "{bad:?} accepted");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(why), "{bad:?}: {stderr}");
    }
}

#[test]
fn sitl_hosts_udp_crazyflies_and_refuses_what_it_cannot_host() {
    let cfg = scratch("sitl-udp.toml");
    let drones = "[fly]\nstart = \"air\"\n[workspace]\nmin = [-2.0, -2.0, 0.2]\nmax = [2.0, 2.0, 2.0]\n\
                  [[drones]]\nname = \"cf1\"\nuri = \"udp://127.0.0.1:0\"\nstart = [0.0, 0.0, 1.0]\ngoal = [0.5, 0.0, 1.0]\n\
                  [[drones]]\nname = \"cf2\"\nuri = \"udp://127.0.0.1:0\"\nstart = [1.0, 0.0, 1.0]\ngoal = [0.5, 0.5, 1.0]\n";
    // Port 0 picks a free port; two drones cannot share one URI, so the second listens on IPv4's any-address.
    let drones = drones.replacen("udp://127.0.0.1:0", "udp://0.0.0.0:0", 1);
    std::fs::write(&cfg, &drones).unwrap();
    let out = skein(&["sitl", cfg.to_str().unwrap(), "--duration", "0.3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cf1") && stderr.contains("cf2") && stderr.contains("on 127.0.0.1:"), "{stderr}");
    // Nobody streamed setpoints: both still hover where they spawned.
    let stdout = String::from_utf8_lossy(&out.stdout);
    for (name, start) in [("cf1", [0.0, 0.0, 1.0]), ("cf2", [1.0, 0.0, 1.0])] {
        let line = stdout.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("{stdout}"));
        let pos: Vec<f64> = line.split_whitespace().skip(1).take(3).map(|v| v.parse().unwrap()).collect();
        assert!(pos.iter().zip(start).all(|(p, s)| (p - s).abs() < 0.01), "{line}");
    }

    std::fs::write(&cfg, drones.replacen("udp://0.0.0.0:0", "sitl://x", 1)).unwrap();
    let out = skein(&["sitl", cfg.to_str().unwrap(), "--duration", "0.1"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot be hosted"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn sim_flies_the_default_scenario_through_udp_sockets() {
    let out = skein(&["sim", "--no-log", "--transport", "udp"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("reached      10/10") && stdout.contains(" 0 colliding pairs"), "{stdout}");
}

/// `configs/formation/velocity-sharing.toml` shortened to `duration_s` in a scratch file (its
/// scenario file by absolute path).
fn short_formation(name: &str, duration_s: f64) -> PathBuf {
    let dir = root().join("configs/formation");
    let text = std::fs::read_to_string(dir.join("velocity-sharing.toml")).unwrap();
    let scenario = dir.join("scenario-1.toml").canonicalize().unwrap();
    let text = text
        .replace("seed = 1\n", &format!("seed = 1\nduration_s = {duration_s:?}\n"))
        .replace("\"scenario-1.toml\"", &format!("{:?}", scenario.display().to_string()));
    let path = scratch(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn sim_flies_a_formation_config_and_report_recomputes_its_summary() {
    let cfg = short_formation("short-vs.toml", 1.0);
    let (json, log) = (scratch("formation.json"), scratch("formation.mcap"));
    let (cfg_s, json_s, log_s) = (cfg.to_str().unwrap(), json.to_str().unwrap(), log.to_str().unwrap());
    let out = skein(&["sim", cfg_s, "--seed", "3", "--summary-json", json_s, "--log", log_s]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    for want in [
        "(formation: velocity_sharing, leader + 2 followers, seed 3)",
        "steps        20 ",
        "  formation    e 0.",
        "pair f1-leader",
        "P_ij(0.1 m)",
        "messages     sent ",
        "formation.mcap (",
    ] {
        assert!(stdout.contains(want), "`{want}` missing in\n{stdout}");
    }
    let sim: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(sim["mode"], "formation");
    assert_eq!(sim["seed"], 3);
    assert_eq!(sim["steps"], 20);
    // The report recomputes the summary from the log: identical, wall time included.
    let rjson = scratch("formation-report.json");
    let out = skein(&["report", log_s, "--json", rjson.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("skein report: short-vs (formation: velocity_sharing"), "{text}");
    let reported: Value = serde_json::from_str(&std::fs::read_to_string(&rjson).unwrap()).unwrap();
    assert_eq!(reported, sim);
    let e_line = |s: &str| s.lines().find(|l| l.contains("  formation    e ")).map(str::to_string);
    assert_eq!(e_line(&text), e_line(&stdout));
    // Without --seed the config's own seed flies; --no-log writes nothing.
    let out = skein(&["sim", cfg_s, "--no-log"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && stdout.contains("seed 1)") && !stdout.contains("  log "), "{stdout}");
}

#[test]
fn formation_configs_refuse_what_they_cannot_do_and_validate() {
    let cfg = short_formation("formation-flags.toml", 0.2);
    let c = cfg.to_str().unwrap();
    let out = skein(&["sim", c, "--no-log", "--realtime", "--live"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is a formation config: --realtime, --live do not apply to its pure closed loop"), "{err}");
    assert!(err.contains("add --transport in-process|udp|mavlink"), "{err}");
    for args in [["sim", c, "--natnet"].as_slice(), &["sim", c, "--live"], &["sim", c, "--threads", "2"]] {
        let out = skein(args);
        assert!(!out.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("does not apply"), "{args:?}");
    }
    // Its drones are sitl:// ones: `skein sitl` and `skein fly` say which URIs they need.
    let out = skein(&["sitl", c, "--duration", "1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("`sitl://leader` cannot be hosted: use udp://"));
    let out = skein(&["fly", c, "--no-log", "--no-console"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("use `skein sim` for sitl:// drones"));
    // A formation log is reported, not replayed, and has no swarm plots.
    let log = scratch("formation-flags.mcap");
    assert!(skein(&["sim", c, "--log", log.to_str().unwrap()]).status.success());
    let out = skein(&["replay", log.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("formation flight's log"));
    let out = skein(&["report", log.to_str().unwrap(), "--plots", scratch("fplots").to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--plots draws swarm plots"));
    // validate: the shipped formation configs, and a bad one naming its key.
    let bad = scratch("formation-bad.toml");
    std::fs::write(&bad, std::fs::read_to_string(&cfg).unwrap().replace("\"velocity_sharing\"", "\"lqr\"")).unwrap();
    let out = skein(&[
        "validate",
        "configs/formation/velocity-sharing.toml",
        "configs/formation/pso.toml",
        "configs/formation/decentralized.toml",
        "configs/formation/wedge-4.toml",
        "configs/formation/scenario-2.toml",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(
            "wedge-4.toml: ok (formation, velocity_sharing, leader + 4 followers, 566 steps); through the station: \
             leader sitl://leader, f1 sitl://f1, f2 sitl://f2, f3 sitl://f3, f4 sitl://f4"
        ),
        "{stdout}"
    );
    assert!(stdout.contains("pso.toml: ok (formation, pso"), "{stdout}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("formation-bad.toml:4:14: `controller`: unknown variant `lqr`"), "{stderr}");
    assert!(stderr.contains("1 of 6 configs invalid"), "{stderr}");
    assert!(
        stdout.contains("scenario-2.toml: ok (formation scenario, leader + 2 followers, 920 steps of 0.05 s)"),
        "{stdout}"
    );
    let out = skein(&["sim", "configs/formation/scenario-1.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a formation scenario, not a flight config"));
}

/// `skein sim configs/formation/lab-circle.toml --transport T`: from the floor, through the
/// station, back to the floor; its log's report recomputes the same e, e_ij and P_ij.
fn formation_through(transport: &str) {
    let log = scratch(&format!("lab-circle-{transport}.mcap"));
    let l = log.to_str().unwrap();
    let out = skein(&["sim", "configs/formation/lab-circle.toml", "--transport", transport, "--log", l]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    for want in [
        "skein sim: lab-circle (3 drones, seed 1)",
        "  reached      3/3",
        "  formation    velocity_sharing (leader, f1, f2), 337 of 337 steps flown, from the station's mocap estimates",
        "feedback mocap",
        "  pair f1-f2 ",
        "> landing (mission_complete) > landed (touchdown) > stopped (motors_stopped)",
    ] {
        assert!(stdout.contains(want), "{want}: {stdout}");
    }
    let formation_lines = |s: &str| -> Vec<String> {
        s.lines().filter(|l| l.starts_with("  formation    e ") || l.starts_with("  pair ")).map(String::from).collect()
    };
    let e_line = formation_lines(&stdout);
    let e: f64 = e_line[0].split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!(e < 0.025, "mocap states: below the pure loop's 0.033: {e}");
    let report = skein(&["report", l]);
    let rtext = String::from_utf8_lossy(&report.stdout);
    assert!(report.status.success(), "{rtext}");
    assert_eq!(formation_lines(&rtext), e_line, "{rtext}");
    let out = skein(&["replay", l]);
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("formation flight through the station")
    );
}

#[test]
fn a_formation_flies_through_the_station_over_crtp_sockets() {
    formation_through("udp");
}

#[test]
fn a_formation_flies_through_the_station_as_px4_vehicles_over_mavlink() {
    formation_through("mavlink");
}

#[test]
fn a_reader_that_goes_away_changes_nothing() {
    use std::process::Stdio;
    // `skein -v sim ... 2>&1 | head -1`: the reader leaves at once, while the flight prints
    // its events to stderr as plain lines and its summary to stdout.
    let mut child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["-v", "sim", "configs/sim/lab-4.toml", "--realtime", "--no-console", "--no-log"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "no panic (101): the flight's own verdict");
    // Output to a full disk is an error, said on stderr, after the flight.
    if Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_skein"))
            .args(["sim", "--no-log"])
            .current_dir(root())
            .stdout(full)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&out.stderr).contains("writing standard output"));
    }
}

#[test]
fn sim_exit_codes_say_what_went_wrong() {
    let text = std::fs::read_to_string(root().join("configs/sim/poster-10.toml")).unwrap();
    // Out of time: not every drone arrives (3).
    let late = scratch("late.toml");
    std::fs::write(&late, text.replace("max_time_s = 30.0", "max_time_s = 1.0")).unwrap();
    let out = skein(&["sim", late.to_str().unwrap(), "--no-log"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("of 10 drones arrived"), "{stderr}");
    // A round of bus delay with the synchronous controller forced: pairs collide (4), the
    // gravest. Left to itself, the same config flies the robust controller, clean (0).
    let delayed_text = text.replace("delay_rounds = 0 ", "delay_rounds = 1 ");
    let delayed = scratch("delayed.toml");
    std::fs::write(&delayed, format!("{delayed_text}\n[mpc.robust]\nsharing = \"synchronous\"\n")).unwrap();
    let out = skein(&["sim", delayed.to_str().unwrap(), "--no-log"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("came closer than r_min"), "{stderr}");
    let robust = scratch("delayed-robust.toml");
    std::fs::write(&robust, delayed_text).unwrap();
    let out = skein(&["sim", robust.to_str().unwrap(), "--no-log"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("0 colliding pairs"));
}

#[test]
fn bench_robustness_prints_both_controllers_and_writes_the_documented_json_and_plots() {
    let (json, plots) = (scratch("robustness.json"), scratch("robustness-plots"));
    let args = ["bench", "robustness", "--delays", "1", "--kinds", "constant", "--loss", "0.3", "--seeds", "1"];
    let rest = ["--scenarios", "poster-10", "--json", json.to_str().unwrap(), "--plots", plots.to_str().unwrap()];
    let out = skein(&[&args[..], &rest[..]].concat());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("robust") && stdout.contains("synchronous"), "{stdout}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2, "{v}");
    for c in cases {
        for key in ["scenario", "controller", "delay_rounds", "delay", "loss", "seeds", "collisions"] {
            assert!(!c[key].is_null(), "no {key} in {c}");
        }
        assert!(c["min_distance_m"].as_f64().is_some() && c["reached_fraction"].as_f64().is_some(), "{c}");
        assert!(c["transition_time_s"].get("mean").is_some() && c["transition_time_s"].get("max").is_some(), "{c}");
        assert_eq!(
            (c["scenario"].as_str(), c["delay"].as_str(), c["delay_rounds"].as_u64()),
            (Some("poster-10"), Some("constant"), Some(1))
        );
    }
    let robust = cases.iter().find(|c| c["controller"] == "robust").unwrap();
    assert_eq!(robust["collisions"], 0, "{robust}");
    assert!(std::fs::read_dir(&plots).unwrap().count() >= 4, "PNG and SVG per chart");
}

#[test]
fn bench_garbage_floods_a_short_flight_and_prints_the_cpu_and_whether_it_arrived() {
    let path = scratch("garbage.json");
    let config = "configs/bench/garbage-1.toml";
    let out = skein(&["bench", "garbage", "--config", config, "--rate", "500", "--json", path.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    for field in ["station CPU", "flood cost", "reached", "unaffected", "crtp link"] {
        assert!(stdout.contains(field), "no {field} in {stdout}");
    }
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let flights = v["flights"].as_array().unwrap();
    let targets: Vec<&str> = flights.iter().map(|f| f["target"].as_str().unwrap()).collect();
    assert_eq!(targets, ["none", "mavlink", "natnet"], "{v}");
    for f in flights {
        assert!(f["station_cpu_pct"].as_f64().unwrap().is_finite(), "{f}");
        assert_eq!(f["reached"], 1, "{f}");
    }
    assert!(flights[1]["datagrams"].as_u64().unwrap() > 100, "{v}");
    assert!(v["crtp"]["poll_cpu_pct"].as_f64().is_some(), "{v}");
    let bad = skein(&["bench", "garbage", "--config", config, "--size", "70000"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--size"));
}

#[test]
fn a_drone_taken_out_has_its_goal_given_out_again_and_the_log_says_who_took_it() {
    let log = scratch("pads-6.mcap");
    let out = skein(&["sim", "configs/sim/pads-6.toml", "--log", log.to_str().unwrap()]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stdout}{stderr}");
    // Five goals, six drones: cf3 lands for its battery, the others (and the spare) cover the
    // five goals, so five of the five drones still on the mission arrive.
    assert!(stdout.contains("reached      5/5"), "{stdout}");
    assert!(stdout.contains("drone cf3      armed (armed) > taking_off (takeoff) > flying (takeoff_complete) > landing (battery_critical)"), "{stdout}");
    let reader = skein_log::LogReader::open(&log).unwrap();
    let events: Vec<skein_log::foxglove::Log> = reader.decode_all(skein_log::topics::EVENTS).unwrap();
    let takeover = events
        .iter()
        .find(|e| e.message.starts_with("cf3 is out (battery_critical): goals given out again by auction"));
    let takeover = takeover
        .unwrap_or_else(|| panic!("no takeover event: {:?}", events.iter().map(|e| &e.message).collect::<Vec<_>>()));
    assert!(takeover.message.contains("takes goal"), "{}", takeover.message);
    // The goals given out again are in the log, and `skein report` judges the flight as it flew.
    let goals: Vec<skein_log::assignment::GoalRecord> = reader.decode_all(skein_log::topics::ASSIGNMENT).unwrap();
    assert!(goals.iter().any(|g| g.name == "cf3" && g.goal.is_none()), "{goals:?}");
    assert!(goals.iter().filter(|g| g.goal.is_some()).count() >= 1, "{goals:?}");
    let report = skein(&["report", log.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&report.stdout);
    assert!(report.status.success() && text.contains("reached      5/5"), "{text}");
}

#[test]
fn bench_assignment_prints_the_optimum_beside_the_auction_and_writes_json() {
    let json = scratch("assign.json");
    let out = skein(&[
        "bench",
        "assignment",
        "--agents",
        "5,12",
        "--trials",
        "0",
        "--loss",
        "0.2",
        "--delay",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for n in ["5", "12"] {
        let (h, a) = (&v["agents"][n]["hungarian"], &v["agents"][n]["auction"]);
        assert_eq!(h["cost_ratio"], 1.0, "{v}");
        let ratio = a["cost_ratio"].as_f64().unwrap();
        assert!((1.0..1.001).contains(&ratio), "the auction is within n epsilon of the optimum: {v}");
        assert!(a["rounds"].as_u64().unwrap() > 2 && a["messages"].as_u64().unwrap() > 0, "{v}");
    }
    let flights = v["flights"].as_array().unwrap();
    assert_eq!(flights.len(), 3, "the poster flown three ways: {v}");
    assert!(stdout.contains("poster-10    hungarian"), "{stdout}");
    let bad = skein(&["bench", "assignment", "--loss", "1.5"]);
    assert_eq!(bad.status.code(), Some(1));
}
