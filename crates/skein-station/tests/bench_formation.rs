//! `skein bench formation` on a tiny budget: the JSON shape, the statistics, independence of the
//! thread count, the plot files, and the option errors. No timing assertions.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use skein_formation::ControllerKind;
use skein_station::bench::formation::{
    FormationBenchError, FormationBenchOptions, FormationBenchResult, parse_controllers, run_formation_bench,
    write_plots,
};

/// One controller, delays 0 and 3, two seeds, one simulated second.
fn tiny() -> FormationBenchOptions {
    FormationBenchOptions {
        controllers: vec![ControllerKind::VelocitySharing],
        delays: vec![0, 3],
        gaussian_controllers: vec![ControllerKind::VelocitySharing],
        gaussian_means: vec![0.0, 3.0],
        seeds: 2,
        duration_s: Some(1.0),
        threads: 2,
        ..FormationBenchOptions::default()
    }
}

fn run(o: &FormationBenchOptions) -> FormationBenchResult {
    let mut calls = Vec::new();
    let r = run_formation_bench(o, &mut |done, total| calls.push((done, total))).expect("bench runs");
    let total = o.runs();
    assert_eq!(calls.first(), Some(&(0, total)), "progress starts at 0");
    assert_eq!(calls.last(), Some(&(total, total)), "progress ends at the total");
    assert!(calls.windows(2).all(|w| w[1].0 == w[0].0 + 1), "progress counts every run");
    r
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skein-bench-formation-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn tiny_bench_writes_the_documented_json() {
    let r = run(&tiny());
    let text = serde_json::to_string_pretty(&r).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for table in ["constant_delay", "gaussian_delay"] {
        let t = v[table].as_object().unwrap_or_else(|| panic!("{table} is an object"));
        assert_eq!(t.keys().collect::<Vec<_>>(), ["velocity_sharing"], "{table}");
        let cells = t["velocity_sharing"].as_object().unwrap();
        assert_eq!(cells.keys().collect::<Vec<_>>(), ["0", "3"], "{table}");
        for (delay, cell) in cells {
            let cell = cell.as_object().unwrap();
            assert_eq!(cell.keys().collect::<Vec<_>>(), ["mean", "std"], "{table} {delay}");
            let (mean, std) = (cell["mean"].as_f64().unwrap(), cell["std"].as_f64().unwrap());
            assert!(mean.is_finite() && mean >= 0.0, "{table} {delay}: mean {mean}");
            assert!(std.is_finite() && std >= 0.0, "{table} {delay}: std {std}");
        }
    }
    let solve = v["solve_us"].as_object().unwrap();
    assert_eq!(solve.keys().collect::<Vec<_>>(), ["velocity_sharing"]);
    let s = solve["velocity_sharing"].as_object().unwrap();
    assert_eq!(s.keys().collect::<Vec<_>>(), ["median", "p99"]);
    assert!(s["p99"].as_f64().unwrap() >= s["median"].as_f64().unwrap());
    assert_eq!(v["report"]["table_4_2"]["velocity_sharing"]["0"], 0.1164);
    assert_eq!(v["config"]["seeds"], serde_json::json!([1, 2]));
    // Every solve of every run: 20 steps x 3 agents x (4 constant + 4 Gaussian runs).
    assert_eq!(r.solve_us[0].solves, 20 * 3 * 8);
    assert_eq!(r.steps, (20, 20));
}

#[test]
fn std_is_zero_for_one_seed_and_positive_across_seeds() {
    let two = run(&tiny());
    for table in [&two.constant_delay, &two.gaussian_delay] {
        for cell in &table.columns[0].cells {
            assert_eq!(cell.errors.len(), 2);
            assert_ne!(cell.errors[0], cell.errors[1], "seeds draw different sensor noise and losses");
            assert!(cell.std > 0.0, "delay {}: std {}", cell.key(), cell.std);
            let mean = (cell.errors[0] + cell.errors[1]) / 2.0;
            assert!((cell.mean - mean).abs() < 1e-15);
            // Sample standard deviation of two values: |a - b| / sqrt(2).
            let std = (cell.errors[0] - cell.errors[1]).abs() / 2f64.sqrt();
            assert!((cell.std - std).abs() < 1e-12, "{} vs {std}", cell.std);
        }
    }
    let one = run(&FormationBenchOptions { seeds: 1, ..tiny() });
    for table in [&one.constant_delay, &one.gaussian_delay] {
        for cell in &table.columns[0].cells {
            assert_eq!(cell.std, 0.0);
            assert_eq!(cell.errors.len(), 1);
        }
    }
    // Seed 1 is the same run whatever the number of seeds.
    assert_eq!(one.constant_delay.columns[0].cells[1].errors[0], two.constant_delay.columns[0].cells[1].errors[0]);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let o = FormationBenchOptions {
        controllers: vec![ControllerKind::VelocitySharing, ControllerKind::Decentralized],
        ..tiny()
    };
    let (a, b) =
        (run(&FormationBenchOptions { threads: 1, ..o.clone() }), run(&FormationBenchOptions { threads: 3, ..o }));
    assert_eq!(a.constant_delay, b.constant_delay);
    assert_eq!(a.gaussian_delay, b.gaussian_delay);
    assert_eq!(a.plots, b.plots);
    assert_eq!(
        a.solve_us.iter().map(|s| s.solves).collect::<Vec<_>>(),
        b.solve_us.iter().map(|s| s.solves).collect::<Vec<_>>()
    );
}

#[test]
fn plots_are_written_as_svg_and_png() {
    let o = FormationBenchOptions { delays: vec![3], seeds: 1, gaussian_means: vec![3.0], ..tiny() };
    // No zero delay in the table: the plots get their own zero-delay seed-1 run.
    assert_eq!(o.runs(), 1 + 1 + 1);
    let r = run(&o);
    assert_eq!(r.plots.len(), 1);
    let p = &r.plots[0];
    assert_eq!(p.name, "velocity_sharing");
    assert_eq!(p.time_s.len(), 20);
    assert_eq!(p.step_errors.len(), 20);
    let labels: Vec<&str> = p.pairs.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(labels, ["F1-L", "F1-F2", "F2-L", "F2-F1"]);
    assert!(p.pairs.iter().all(|s| s.errors_m.len() == 20 && s.degradation.len() == p.eps_m.len()));
    let dir = scratch("plots");
    let files = write_plots(&r, &dir).unwrap();
    assert_eq!(files.len(), 2 * 4, "error, pair errors, degradation, all: PNG and SVG each");
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(!bytes.is_empty(), "{}", f.display());
        match f.extension().and_then(|e| e.to_str()) {
            Some("png") => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display()),
            Some("svg") => {
                let text = String::from_utf8(bytes).unwrap();
                assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"), "{}", f.display());
            }
            other => panic!("unexpected file {other:?}"),
        }
    }
    assert!(dir.join("velocity_sharing_degradation.svg").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_options_are_refused_clearly() {
    let err = parse_controllers(&["velocity_sharing", "lqr"]).unwrap_err();
    assert!(matches!(&err, FormationBenchError::UnknownController { name, .. } if name == "lqr"));
    let msg = err.to_string();
    assert!(msg.contains("\"lqr\"") && msg.contains("velocity_sharing") && msg.contains("decentralized"), "{msg}");
    assert_eq!(
        parse_controllers(&["pso", " decentralized"]).unwrap(),
        [ControllerKind::Pso, ControllerKind::Decentralized]
    );

    let check = |o: FormationBenchOptions| run_formation_bench(&o, &mut |_, _| {}).unwrap_err();
    let e = check(FormationBenchOptions { delays: vec![], ..tiny() });
    assert_eq!(e, FormationBenchError::Empty("constant delay"));
    assert_eq!(e.to_string(), "no constant delay given");
    assert_eq!(check(FormationBenchOptions { seeds: 0, ..tiny() }), FormationBenchError::NoSeeds);
    assert_eq!(
        check(FormationBenchOptions { controllers: vec![], ..tiny() }),
        FormationBenchError::Empty("controller")
    );
    assert_eq!(
        check(FormationBenchOptions { gaussian_means: vec![], ..tiny() }),
        FormationBenchError::Empty("Gaussian delay mean")
    );
    assert_eq!(check(FormationBenchOptions { threads: 0, ..tiny() }), FormationBenchError::NoThreads);
    assert_eq!(
        check(FormationBenchOptions { delays: vec![3, 0, 3], ..tiny() }),
        FormationBenchError::Duplicate("constant delay", "3".into())
    );
    assert_eq!(
        check(FormationBenchOptions { gaussian_means: vec![-1.0], ..tiny() }),
        FormationBenchError::GaussianMean(-1.0)
    );
    assert_eq!(check(FormationBenchOptions { duration_s: Some(0.0), ..tiny() }), FormationBenchError::Duration(0.0));
    assert_eq!(check(FormationBenchOptions { loss_probability: 1.5, ..tiny() }), FormationBenchError::Loss(1.5));
    assert!(FormationBenchOptions::default().validate().is_ok());
}
