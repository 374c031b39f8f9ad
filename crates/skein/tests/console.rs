//! The operator's console, for real: `skein sim --realtime` inside tmux, keys sent with
//! `tmux send-keys`, the screen read with `tmux capture-pane`, and what the drones did read from
//! the lifecycle `skein sim` prints once the console gives the terminal back. Without tmux the
//! tests say SKIPPED and pass (`tests/run.sh` installs it where it can).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::root;
use std::{
    process::Command,
    time::{Duration, Instant},
};

fn have_tmux() -> bool {
    Command::new("tmux").arg("-V").output().is_ok_and(|o| o.status.success())
}

/// A tmux session running one `skein` command in a 200 x 50 terminal; killed on drop.
struct Session {
    name: String,
}

impl Session {
    fn start(name: &str, args: &str) -> Self {
        let name = format!("skein-{name}-{}", std::process::id());
        let bin = env!("CARGO_BIN_EXE_skein");
        // The shell keeps the pane after skein exits, with its exit code on the last line.
        let cmd = format!("cd {:?} && {bin} {args}; echo \"exit code $?\"; sleep 60", root());
        let ok = Command::new("tmux")
            .args(["new-session", "-d", "-s", &name, "-x", "200", "-y", "50", &cmd])
            .status()
            .unwrap();
        assert!(ok.success());
        Self { name }
    }

    fn screen(&self) -> String {
        let out = Command::new("tmux").args(["capture-pane", "-p", "-t", &self.name]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn keys(&self, keys: &str) {
        assert!(Command::new("tmux").args(["send-keys", "-t", &self.name, keys]).status().unwrap().success());
    }

    /// Wait (at most `within`) until the screen satisfies `ok`; returns it.
    fn wait_for(&self, within: Duration, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let screen = self.screen();
            if ok(&screen) {
                return screen;
            }
            assert!(start.elapsed() < within, "no {what} within {within:?}:\n{screen}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = Command::new("tmux").args(["kill-session", "-t", &self.name]).status();
    }
}

/// The row of `drone` on the console's screen.
fn row<'a>(screen: &'a str, drone: &str) -> &'a str {
    screen.lines().find(|l| l.contains(&format!(" {drone} "))).unwrap_or("")
}

const LAB: &str = "sim configs/sim/lab-4.toml --realtime --no-log";

#[test]
fn the_console_shows_the_swarm_and_lands_one_drone_then_all() {
    if !have_tmux() {
        eprintln!("SKIPPED: tmux not found");
        return;
    }
    let s = Session::start("land", LAB);
    let screen = s.wait_for(Duration::from_secs(30), "a flying swarm", |sc| {
        ["cf1", "cf2", "cf3", "cf4"].iter().all(|d| row(sc, d).contains("flying (takeoff_complete)"))
    });
    // The swarm line, the table's columns and the keys are on screen.
    assert!(screen.contains("skein · lab-4 · round") && screen.contains("closest") && screen.contains("solve median"));
    for col in ["state", "plan", "mocap", "age", "link", "loss", "rtt", "battery", "solve", "warn"] {
        assert!(screen.contains(col), "no column {col}:\n{screen}");
    }
    assert!(screen.contains("l land all") && screen.contains("E emergency stop all") && screen.contains("q quit"));
    assert!(row(&screen, "cf1").contains("100 Hz") && row(&screen, "cf1").contains(" V"), "{screen}");
    // Select cf2 and land it alone: the others fly on.
    s.keys("2");
    s.keys("L");
    let screen = s.wait_for(Duration::from_secs(5), "cf2 landing", |sc| row(sc, "cf2").contains("landing (operator)"));
    assert!(row(&screen, "cf1").contains("flying"), "{screen}");
    assert!(screen.contains("cf2       flying -> landing (operator)"), "the event pane shows it:\n{screen}");
    // Land all.
    s.keys("l");
    let done = s.wait_for(Duration::from_secs(40), "skein sim's end", |sc| sc.contains("exit code"));
    assert!(done.contains("exit code 0"), "{done}");
    let line = |d: &str| done.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or("").to_string();
    assert!(line("cf2").contains("landing (operator) > landed (touchdown) > stopped (motors_stopped)"), "{done}");
    for d in ["cf1", "cf3", "cf4"] {
        assert!(line(d).ends_with("> landed (touchdown) > stopped (motors_stopped)"), "{d}: {done}");
    }
}

#[test]
fn an_emergency_stop_needs_a_confirmation_and_then_cuts_every_motor() {
    if !have_tmux() {
        eprintln!("SKIPPED: tmux not found");
        return;
    }
    let s = Session::start("estop", LAB);
    s.wait_for(Duration::from_secs(30), "a flying swarm", |sc| row(sc, "cf4").contains("flying (takeoff_complete)"));
    s.keys("E");
    s.wait_for(Duration::from_secs(3), "the confirmation", |sc| sc.contains("EMERGENCY STOP every drone"));
    s.keys("n");
    let screen = s.wait_for(Duration::from_secs(3), "the prompt gone", |sc| !sc.contains("EMERGENCY STOP"));
    assert!(row(&screen, "cf1").contains("flying"), "cancelled: still flying\n{screen}");
    s.keys("E");
    s.wait_for(Duration::from_secs(3), "the confirmation", |sc| sc.contains("EMERGENCY STOP every drone"));
    s.keys("y");
    let done = s.wait_for(Duration::from_secs(20), "skein sim's end", |sc| sc.contains("exit code"));
    assert!(done.contains("exit code 2"), "cut, not landed: {done}");
    for d in ["cf1", "cf2", "cf3", "cf4"] {
        let line = done.lines().find(|l| l.contains(&format!("drone {d} "))).unwrap_or("");
        assert!(line.ends_with("stopped (operator)"), "{d}: {done}");
    }
    assert!(done.contains("crash        cf1"), "the falls are reported: {done}");
}

#[test]
fn without_a_terminal_repeated_warnings_are_counted_not_printed() {
    // A 1 s jump of cf1's mocap: a hundred rejected frames, and the ladder's rungs.
    let cfg = std::env::temp_dir().join(format!("skein-console-plain-{}.toml", std::process::id()));
    let text = std::fs::read_to_string(root().join("configs/sim/lab-4.toml")).unwrap().replacen(
        "[sitl]\n",
        "[sitl]\nmocap_faults = [{ kind = \"jump\", body = \"cf1\", offset_m = [0.3, 0.0, 0.0], at_s = 6.5, duration_s = 0.09 }]\n",
        1,
    );
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["sim", cfg.to_str().unwrap(), "--no-log"])
        .current_dir(root())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let jumps = stderr.lines().filter(|l| l.contains("jump of")).count();
    // Nine frames (90 ms at 100 Hz) rejected, one line printed.
    assert_eq!(jumps, 1, "{stderr}");
    assert!(stderr.contains("warn  cf1      mocap: jump of"), "{stderr}");
}
