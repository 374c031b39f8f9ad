//! The lab workflow across two processes on wall time: `skein sitl` hosts the drones behind
//! real sockets (CRTP Crazyflies, MAVLink PX4 vehicles) and a NatNet mocap; `skein fly` takes
//! them from the floor through the whole lifecycle, lands them and stops their motors, and
//! exits by itself; what the drones did is read on the SITL's side.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{
    io::Read,
    path::{Path, PathBuf},
    process::{Child, Command, Output, Stdio},
    time::{Duration, Instant},
};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-lab-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A free loopback UDP port (bound, read, released).
fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn skein() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_skein"));
    c.current_dir(root());
    c
}

/// Two drones on the floor with a NatNet mocap, both at ports picked now. They pass each other
/// 1 m apart: this checks the two-process pipeline, not avoidance on a loaded machine.
fn config(name: &str, uris: [String; 2]) -> PathBuf {
    config_with(name, uris, "")
}

/// [`config`] with `extra` TOML (a `[sitl]` table, say) added.
fn config_with(name: &str, uris: [String; 2], extra: &str) -> PathBuf {
    let natnet = free_port();
    let path = scratch(name);
    std::fs::write(
        &path,
        format!(
            "[link]\ncrazyflie_params = {{ \"stabilizer.estimator\" = 2 }}\n\
             [mocap]\nkind = \"natnet\"\nserver = \"127.0.0.1:{natnet}\"\nmulticast = false\n\
             [workspace]\nmin = [-2.0, -2.0, 0.2]\nmax = [2.0, 2.0, 2.0]\n\
             [[drones]]\nname = \"d1\"\nuri = \"{}\"\nstart = [0.6, 0.5, 1.0]\ngoal = [-0.6, 0.5, 1.0]\n\
             [[drones]]\nname = \"d2\"\nuri = \"{}\"\nstart = [-0.6, -0.5, 1.0]\ngoal = [0.6, -0.5, 1.0]\n{extra}",
            uris[0], uris[1]
        ),
    )
    .unwrap();
    path
}

fn crazyflies() -> [String; 2] {
    [format!("udp://127.0.0.1:{}", free_port()), format!("udp://127.0.0.1:{}", free_port())]
}

fn px4s() -> [String; 2] {
    let station = free_port();
    [1, 2].map(|id| format!("mavlink+udp://127.0.0.1:{station}?sysid={id}"))
}

/// `skein sitl CONFIG`, hosting until told to stop.
fn host(cfg: &Path) -> Child {
    let child =
        skein().args(["sitl", cfg.to_str().unwrap()]).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    child
}

fn interrupt(child: &Child) {
    let ok = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(ok.success());
}

/// One drone as the SITL saw it at the end.
#[derive(Debug)]
struct Hosted {
    name: String,
    pos: [f64; 3],
    motors_on: bool,
}

/// Stop the host with Ctrl-C; what it printed about each drone, and its crash lines.
fn stop(mut sitl: Child) -> (Vec<Hosted>, Vec<String>) {
    interrupt(&sitl);
    let mut out = String::new();
    sitl.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(sitl.wait().unwrap().success(), "{out}");
    let drones = out
        .lines()
        .filter(|l| l.contains(" motors "))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let pos = [w[1], w[2], w[3]].map(|v| v.parse().unwrap());
            Hosted { name: w[0].into(), pos, motors_on: w[5] == "on" }
        })
        .collect();
    let crashes = out.lines().filter(|l| l.starts_with("crash ")).map(String::from).collect();
    (drones, crashes)
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

const LANDED: &str = "landing (mission_complete) > landed (touchdown) > stopped (motors_stopped)";

/// Status texts, and (battery reports, own state estimates) per drone.
type Told = (Vec<String>, Vec<(usize, usize)>);

/// What the drones told the station, from the flight's log: every status text from a drone in
/// `/events`, and how many battery reports and own state estimates each drone logged.
fn told(log: &Path) -> Told {
    use skein_log::{LogReader, foxglove, records::TelemetryRecord, topics};
    let reader = LogReader::open(log).unwrap();
    let events: Vec<foxglove::Log> = reader.decode_all(topics::EVENTS).unwrap();
    let texts = events.into_iter().filter(|e| e.name.starts_with('d')).map(|e| e.message).collect();
    let batteries = ["d1", "d2"]
        .iter()
        .map(|d| {
            let n = |kind| reader.decode_all::<TelemetryRecord>(&topics::telemetry(d, kind)).unwrap().len();
            (n("battery"), n("onboard"))
        })
        .collect();
    (texts, batteries)
}

/// `skein sitl CFG` hosting while `skein fly CFG --log LOG` flies (and must succeed): what
/// `fly` printed, and the drones and crashes as the SITL saw them at the end.
fn fly_hosted(cfg: &Path, log: &Path) -> (String, Vec<Hosted>, Vec<String>) {
    fly_hosted_with(cfg, log, &[])
}

/// [`fly_hosted`] with `extra` arguments to `skein fly`.
fn fly_hosted_with(cfg: &Path, log: &Path, extra: &[&str]) -> (String, Vec<Hosted>, Vec<String>) {
    let sitl = host(cfg);
    let out =
        skein().args(["fly", cfg.to_str().unwrap(), "--log", log.to_str().unwrap()]).args(extra).output().unwrap();
    let (hosted, crashes) = stop(sitl);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    (stdout, hosted, crashes)
}

fn fly_from_the_floor_and_back(name: &str, uris: [String; 2]) -> Told {
    fly_from_the_floor_and_back_with(name, uris, &[]).0
}

/// [`fly_from_the_floor_and_back`] with `extra` arguments to `skein fly`; also what it printed.
fn fly_from_the_floor_and_back_with(name: &str, uris: [String; 2], extra: &[&str]) -> (Told, String) {
    let cfg = config(&format!("{name}.toml"), uris);
    let log = scratch(&format!("{name}.mcap"));
    let (stdout, hosted, crashes) = fly_hosted_with(&cfg, &log, extra);
    for d in ["d1", "d2"] {
        let line = stdout.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.contains("armed (armed) > taking_off (takeoff) > flying (takeoff_complete) > "), "{line}");
        assert!(line.ends_with(LANDED), "{line}");
    }
    assert!(stdout.contains("reached      2/2") && stdout.contains(" 0 colliding pairs"), "{stdout}");
    // The SITL's side: both on the floor below their goals, motors off, nothing fell.
    assert!(crashes.is_empty(), "{crashes:?}");
    assert_eq!(hosted.len(), 2, "{hosted:?}");
    for (h, (name, goal_x)) in hosted.iter().zip([("d1", -0.6), ("d2", 0.6)]) {
        assert_eq!(h.name, name);
        assert!(h.pos[2] < 0.02 && (h.pos[0] - goal_x).abs() < 0.1, "{h:?}");
        assert!(!h.motors_on, "{h:?}");
    }
    // The log of a real flight is readable, and its report names what it holds.
    let report = skein().args(["report", log.to_str().unwrap()]).output().unwrap();
    let (rtext, rerr) = text(&report);
    assert!(report.status.success(), "{rerr}");
    assert!(rtext.contains("from the station's mocap estimates"), "{rtext}");
    (told(&log), stdout)
}

#[cfg(feature = "zenoh")]
#[test]
fn fly_with_agents_over_zenoh_takes_crazyflies_from_the_floor_and_back() {
    // Each drone's controller in its own `skein agent` process, the station a Zenoh router.
    let (_, stdout) = fly_from_the_floor_and_back_with("agents", crazyflies(), &["--bus", "zenoh"]);
    assert!(stdout.contains("zenoh        2 agents") && stdout.contains("(0 missed)"), "{stdout}");
}

#[test]
fn fly_takes_crazyflies_hosted_by_sitl_from_the_floor_and_lands_them() {
    let (texts, reports) = fly_from_the_floor_and_back("crazyflies", crazyflies());
    // CRTP telemetry: the parameters the config asks for (and the high-level commander the
    // on-board take-off needs) are set and read back; log blocks bring battery and state.
    for said in ["param stabilizer.estimator = 2 (set, read back)", "param commander.enHighLevel = 1 (set, read back)"]
    {
        assert_eq!(texts.iter().filter(|t| t.contains(said)).count(), 2, "{said}: {texts:?}");
    }
    assert!(
        reports.iter().all(|&(battery, onboard)| battery >= 20 && onboard >= 100),
        "5 Hz and 20 Hz blocks: {reports:?}"
    );
}

#[test]
fn fly_takes_px4_vehicles_hosted_by_sitl_from_the_floor_lands_and_disarms_them() {
    let (texts, batteries) = fly_from_the_floor_and_back("px4", px4s());
    // PX4's own words reach the operator: STATUSTEXT on the wire, an event from the drone.
    for said in ["Armed by external command", "Takeoff detected", "Landing detected"] {
        assert!(texts.iter().filter(|t| t.contains(said)).count() >= 2, "{said}: {texts:?}");
    }
    assert!(batteries.iter().all(|&(n, _)| n >= 5), "BATTERY_STATUS at 1 Hz: {batteries:?}");
}

/// `skein fly CONFIG` in the background; Ctrl-C `times` times once the swarm flies its mission.
fn fly_interrupted(name: &str, times: usize) -> (Output, Vec<Hosted>, Vec<String>) {
    let cfg = config(&format!("{name}.toml"), crazyflies());
    let sitl = host(&cfg);
    let fly = skein()
        .args(["fly", cfg.to_str().unwrap(), "--no-log"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Preflight 1 s, take-off 4.4 s: mid-transition by 7 s.
    let started = Instant::now();
    std::thread::sleep(Duration::from_secs(7));
    for _ in 0..times {
        interrupt(&fly);
        std::thread::sleep(Duration::from_millis(300));
    }
    let out = fly.wait_with_output().unwrap();
    assert!(started.elapsed() < Duration::from_secs(40), "took {:?}", started.elapsed());
    let (hosted, crashes) = stop(sitl);
    (out, hosted, crashes)
}

#[test]
fn ctrl_c_lands_every_drone_and_fly_exits_0_once_they_are_down() {
    let (out, hosted, crashes) = fly_interrupted("ctrl-c", 1);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("interrupted: landing every drone"), "{stderr}");
    for d in ["d1", "d2"] {
        let line = stdout.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.ends_with("landing (shutdown) > landed (touchdown) > stopped (motors_stopped)"), "{line}");
    }
    assert!(crashes.is_empty(), "{crashes:?}");
    assert!(hosted.iter().all(|h| h.pos[2] < 0.02 && !h.motors_on), "{hosted:?}");
}

#[test]
fn a_second_ctrl_c_cuts_every_motor() {
    let (out, hosted, crashes) = fly_interrupted("ctrl-c-twice", 2);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}\n{stderr}");
    assert!(stderr.contains("emergency stop: cutting every motor"), "{stderr}");
    for d in ["d1", "d2"] {
        let line = stdout.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.ends_with("stopped (shutdown)"), "{line}");
    }
    // Cut in the air, they fell: the SITL reports every fall.
    assert_eq!(crashes.len(), 2, "{crashes:?}");
    assert!(hosted.iter().all(|h| !h.motors_on), "{hosted:?}");
}

#[test]
fn a_flight_whose_estimates_rest_on_held_mocap_is_not_called_clean() {
    // The mocap system loses d1 for 4 s mid-flight: d1 holds, then lands blind on its held
    // estimate; the summary cannot vouch for d1, and the exit code says so.
    let extra = "[sitl]\nmocap_faults = [{ kind = \"dropout\", body = \"d1\", at_s = 6.0, duration_s = 4.0 }]\n";
    let cfg = config_with("dropout.toml", crazyflies(), extra);
    let sitl = host(&cfg);
    let out = skein().args(["fly", cfg.to_str().unwrap(), "--no-log"]).output().unwrap();
    let (_, crashes) = stop(sitl);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(5), "{stdout}\n{stderr}");
    assert!(stderr.contains("the summary rests on held or rejected mocap") && stderr.contains("d1 "), "{stderr}");
    let mocap = stdout.lines().find(|l| l.trim_start().starts_with("mocap ")).unwrap_or_else(|| panic!("{stdout}"));
    assert!(mocap.contains("lowest d1"), "{mocap}");
    assert!(crashes.is_empty(), "{crashes:?}");
}

/// A lab formation config (configs/formation/scenario-lab.toml, 1 step of delay, 5 % loss) on
/// three drones at `uris`, with a NatNet mocap, at ports picked now.
fn formation_config(name: &str, uris: [String; 3]) -> PathBuf {
    let natnet = free_port();
    let scenario = root().join("configs/formation/scenario-lab.toml");
    let drones: String = ["leader", "f1", "f2"]
        .iter()
        .zip(&uris)
        .map(|(n, u)| format!("[[station.drones]]\nname = \"{n}\"\nuri = \"{u}\"\n"))
        .collect();
    let path = scratch(name);
    std::fs::write(
        &path,
        format!(
            "mode = \"formation\"\ncontroller = \"velocity_sharing\"\nscenario_file = \"{}\"\n\
             [channel]\ndelay = {{ kind = \"constant\", steps = 1 }}\nloss_probability = 0.05\n\
             [station.mocap]\nkind = \"natnet\"\nserver = \"127.0.0.1:{natnet}\"\nmulticast = false\n{drones}",
            scenario.display()
        ),
    )
    .unwrap();
    path
}

/// `skein sitl` + `skein fly` on a formation: preflight, take-off to the first slots, the
/// formation over real sockets on wall time, landing below the last slots; `skein report`
/// recomputes e, e_ij and P_ij from the log exactly as `fly` printed them.
fn formation_from_the_floor_and_back(name: &str, uris: [String; 3]) {
    let cfg = formation_config(&format!("{name}.toml"), uris);
    let log = scratch(&format!("{name}.mcap"));
    let (stdout, hosted, crashes) = fly_hosted(&cfg, &log);
    assert!(stdout.contains("337 of 337 steps flown, from the station's mocap estimates"), "{stdout}");
    for d in ["leader", "f1", "f2"] {
        let line = stdout.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.ends_with(LANDED), "{line}");
    }
    let formation = |s: &str| -> Vec<String> {
        s.lines().filter(|l| l.starts_with("  formation    e ") || l.starts_with("  pair ")).map(String::from).collect()
    };
    let lines = formation(&stdout);
    assert_eq!(lines.len(), 5, "{stdout}");
    let e: f64 = lines[0].split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!(e < 0.03, "{stdout}");
    assert!(crashes.is_empty(), "{crashes:?}");
    assert_eq!(hosted.len(), 3, "{hosted:?}");
    // Below their last slots: the leader at (1, -1), the followers 1 m behind, 0.5 m aside.
    for (h, goal) in hosted.iter().zip([[1.0, -1.0], [0.0, -1.5], [0.0, -0.5]]) {
        assert!((h.pos[0] - goal[0]).hypot(h.pos[1] - goal[1]) < 0.15 && h.pos[2] < 0.02 && !h.motors_on, "{h:?}");
    }
    let report = skein().args(["report", log.to_str().unwrap()]).output().unwrap();
    let (rtext, rerr) = text(&report);
    assert!(report.status.success(), "{rerr}");
    assert_eq!(formation(&rtext), lines, "{rtext}");
}

#[test]
fn fly_takes_a_formation_of_crazyflies_hosted_by_sitl_from_the_floor_and_back() {
    let uris = [0, 1, 2].map(|_| format!("udp://127.0.0.1:{}", free_port()));
    formation_from_the_floor_and_back("formation-crazyflies", uris);
}

#[test]
fn fly_takes_a_formation_of_px4_vehicles_hosted_by_sitl_from_the_floor_and_back() {
    let station = free_port();
    let uris = [1, 2, 3].map(|id| format!("mavlink+udp://127.0.0.1:{station}?sysid={id}"));
    formation_from_the_floor_and_back("formation-px4", uris);
}
