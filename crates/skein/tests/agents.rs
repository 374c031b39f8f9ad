//! Drone controllers as agent processes over Zenoh (`skein agent`, `skein sim --bus zenoh`):
//! real processes, real Zenoh sessions on loopback, real faults (SIGKILL, SIGSTOP).

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{flight_part, root, scratch, skein};
use std::{
    io::{BufRead, BufReader},
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    sync::{Arc, Mutex},
    time::{Duration, Instant},
};

use serde_json::Value;

/// The flights of this file run one at a time: each starts eleven processes on two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The poster's config with `bus` as its `[bus]` table, written to the scratch directory.
fn poster_with_bus(name: &str, bus: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/sim/poster-10.toml")).unwrap();
    let start = text.find("[bus]").unwrap();
    let end = start + text[start..].find("\n[").unwrap();
    let text = format!("{}[bus]\n{bus}\n{}", &text[..start], &text[end..]);
    let path = scratch(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn summary(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn sim(config: &Path, extra: &[&str], name: &str) -> (Value, String) {
    let json = scratch(&format!("{name}.json"));
    let log = scratch(&format!("{name}.mcap"));
    let mut args = vec!["sim", config.to_str().unwrap(), "--summary-json", json.to_str().unwrap()];
    args.extend(["--log", log.to_str().unwrap()]);
    args.extend(extra);
    let out = skein(&args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    (summary(&json), stdout)
}

#[test]
fn lockstep_agents_reproduce_the_in_process_flight_plan_for_plan() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // A lossy, late bus: the robust controller, its proposals and the bus's choices all count.
    let cfg = poster_with_bus(
        "lockstep.toml",
        "delay_rounds = 1\ndrop_prob = 0.2\nlockstep = true\nreply_timeout_ms = 30000",
    );
    let (local, _) = sim(&cfg, &[], "local");
    let (remote, stdout) = sim(&cfg, &["--bus", "zenoh"], "remote");
    assert!(stdout.contains("zenoh        10 agents"), "{stdout}");
    assert!(stdout.contains("(0 missed)"), "{stdout}");
    assert_eq!(remote["reached"], 10, "{remote}");
    assert_eq!(flight_part(local), flight_part(remote), "the agents flew another flight");
    // Every plan the agents made is the one the in-process controllers make from the log.
    let log = scratch("remote.mcap");
    let out = skein(&["replay", log.to_str().unwrap(), "--check"]);
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn free_running_agents_fly_the_poster_safely_through_injected_delay_and_loss() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // On top of the network's own timing: 2 ± 1 rounds of delay and 30 % loss, per message.
    let cfg = poster_with_bus("free.toml", "delay_rounds = 2\ndelay_std_rounds = 1.0\ndrop_prob = 0.3");
    let (s, stdout) = sim(&cfg, &["--bus", "zenoh", "--agents", "processes"], "free");
    assert_eq!(s["reached"], 10, "{stdout}");
    assert_eq!(s["collisions"], 0, "{stdout}");
    assert!(s["min_distance_m"].as_f64().unwrap() >= 0.2, "{stdout}");
    assert!(stdout.contains("zenoh        10 agents"), "{stdout}");
}

/// An agent process, started as a user would.
fn agent(cfg: &Path, drone: &str, endpoint: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["agent", cfg.to_str().unwrap(), "--drone", drone, "--connect", endpoint])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Wait (at most 60 s) until `n` TCP connections to the loopback `port` are established
/// (`/proc/net/tcp`): every agent has reached the station.
fn wait_for_connections(port: u16, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(60);
    let to_port = format!("0100007F:{port:04X}");
    loop {
        let table = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
        let established = table
            .lines()
            .filter(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                f.len() > 3 && f[2] == to_port && f[3] == "01"
            })
            .count();
        if established >= n || Instant::now() > deadline {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap().success();
    assert!(ok, "kill {sig}");
}

/// Lines of `r` with the time each arrived, collected by a thread.
fn timed_lines(r: impl std::io::Read + Send + 'static) -> Arc<Mutex<Vec<(Instant, String)>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(r).lines().map_while(Result::ok) {
            sink.lock().unwrap().push((Instant::now(), line));
        }
    });
    lines
}

#[test]
fn a_killed_or_frozen_agent_holds_its_drone_until_it_is_back_and_the_others_fly_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = root().join("configs/sim/poster-10.toml");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let json = scratch("faults.json");
    let mut station = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["sim", cfg.to_str().unwrap(), "--bus", "zenoh", "--agents", "external", "--listen", &endpoint])
        .args(["--realtime", "--no-console", "--no-log", "--summary-json", json.to_str().unwrap()])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let events = timed_lines(station.stderr.take().unwrap());
    let stdout = timed_lines(station.stdout.take().unwrap());
    let mut agents: Vec<Child> = (1..=10).map(|i| agent(&cfg, &format!("cf{i}"), &endpoint)).collect();
    // The flight starts once every agent has joined and lasts about six seconds of wall
    // time: the faults below fall into its first half.
    wait_for_connections(port, 10);
    std::thread::sleep(Duration::from_millis(1500));
    agents[2].kill().unwrap();
    let killed = Instant::now();
    let _ = agents[2].wait();
    std::thread::sleep(Duration::from_millis(300));
    signal(&agents[6], "-STOP");
    std::thread::sleep(Duration::from_millis(1200));
    agents[2] = agent(&cfg, "cf3", &endpoint);
    std::thread::sleep(Duration::from_millis(300));
    signal(&agents[6], "-CONT");
    let status = station.wait().unwrap();
    for a in &mut agents {
        let _ = a.kill();
        let _ = a.wait();
    }
    std::thread::sleep(Duration::from_millis(200));
    let out: Vec<String> = stdout.lock().unwrap().iter().map(|(_, l)| l.clone()).collect();
    let out = out.join("\n");
    let err = events.lock().unwrap().clone();
    let err_text: Vec<&str> = err.iter().map(|(_, l)| l.as_str()).collect();
    assert!(status.success(), "{out}\n{}", err_text.join("\n"));
    let s = summary(&json);
    assert_eq!(s["reached"], 10, "{out}");
    assert_eq!(s["collisions"], 0, "{out}");
    for d in ["cf3", "cf7"] {
        let line = out.lines().find(|l| l.trim_start().starts_with(&format!("drone {d} ")));
        let line = line.unwrap_or_else(|| panic!("no lifecycle of {d}:\n{out}\n{}", err_text.join("\n")));
        assert!(line.contains("holding (controller_lost) > flying (controller_back)"), "{out}");
    }
    let held = err.iter().find(|(_, l)| l.contains("cf3") && l.contains("holding (controller_lost)"));
    let held = held.unwrap_or_else(|| panic!("cf3 never held:\n{}\n{out}", err_text.join("\n")));
    let latency = held.0.duration_since(killed);
    println!("cf3 held {} ms after its agent was killed", latency.as_millis());
    assert!(latency < Duration::from_millis(300), "cf3 held {} ms after the kill", latency.as_millis());
    assert!(err.iter().any(|(_, l)| l.contains("cf7") && l.contains("no plan for round")), "{}", err_text.join("\n"));
}

#[test]
fn an_agent_for_a_drone_the_config_lacks_says_so() {
    let out = skein(&["agent", "configs/sim/poster-10.toml", "--drone", "cf99", "--connect", "tcp/127.0.0.1:1"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no drone `cf99`") && err.contains("cf1, cf2"), "{err}");
}

#[test]
fn bench_agents_flies_both_modes_and_writes_its_json() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let json = scratch("bench-agents.json");
    let dir = scratch("bench-agents");
    let out =
        skein(&["bench", "agents", "--agents", "4", "--dir", dir.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let v = summary(&json);
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2, "{v}");
    for (c, mode) in cases.iter().zip(["free_running", "lockstep"]) {
        assert_eq!(c["mode"], mode);
        assert_eq!(
            (c["agents"].as_u64(), c["reached"].as_u64(), c["collisions"].as_u64()),
            (Some(4), Some(4), Some(0)),
            "{c}"
        );
        assert!(c["round_trip_ms"]["median"].as_f64().unwrap() > 0.0, "{c}");
        assert!(c["agent_to_agent"][1].as_f64().unwrap() > 0.1, "plans have kilobytes: {c}");
    }
    assert!(stdout.contains("free-running") && stdout.contains("lockstep"), "{stdout}");
}

#[test]
fn agents_exit_when_their_station_dies() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = root().join("configs/sim/poster-10.toml");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut station = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["sim", cfg.to_str().unwrap(), "--bus", "zenoh", "--agents", "external", "--listen", &endpoint])
        .args(["--realtime", "--no-console", "--no-log"])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut agents: Vec<Child> = (1..=10).map(|i| agent(&cfg, &format!("cf{i}"), &endpoint)).collect();
    std::thread::sleep(Duration::from_millis(2000));
    station.kill().unwrap();
    let _ = station.wait();
    let deadline = Instant::now() + Duration::from_secs(10);
    for a in &mut agents {
        let status = loop {
            if let Some(s) = a.try_wait().unwrap() {
                break Some(s);
            }
            if Instant::now() > deadline {
                let _ = a.kill();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(status.is_some_and(|s| s.success()), "an agent outlived its station: {status:?}");
    }
}
