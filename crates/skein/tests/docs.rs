//! Every sample output in the README and `docs/` comes from a command this test runs, so none
//! can go stale.
//!
//! A sample is a fenced block right after a marker line:
//! - `<!-- sample: ARGS -->`: `skein ARGS` prints exactly this, except what depends on the
//!   machine (numbers in `us` or `ms`, the wall seconds of `simulated in X s`, the log line's path
//!   and count);
//! - `<!-- sample-format: ARGS -->`: the same lines with every number masked (benchmark figures,
//!   measured in release, shown for their shape; the test runs a smaller case);
//! - `<!-- sample-json: ARGS -->`: ARGS write `{json}`, whose JSON equals the block's, keys ending
//!   `_us` and `wall_time_s` aside.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::root;
use std::path::Path;
use std::process::Command;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Exact,
    Format,
    Json,
}

/// A marker, its command and the block after it.
#[derive(Debug)]
struct Sample {
    file: String,
    line: usize,
    kind: Kind,
    args: String,
    block: String,
}

fn samples(file: &str) -> Vec<Sample> {
    let text = std::fs::read_to_string(root().join(file)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let Some(rest) = l.strip_prefix("<!-- sample") else { continue };
        let (kind, rest) = match rest.split_once(": ") {
            Some(("", r)) => (Kind::Exact, r),
            Some(("-format", r)) => (Kind::Format, r),
            Some(("-json", r)) => (Kind::Json, r),
            _ => panic!("{file}:{}: unknown marker {l}", i + 1),
        };
        let args = rest.strip_suffix(" -->").unwrap_or_else(|| panic!("{file}:{}: unclosed marker", i + 1));
        assert!(lines.get(i + 1).is_some_and(|f| f.starts_with("```")), "{file}:{}: no block after the marker", i + 1);
        let body: Vec<&str> = lines[i + 2..].iter().take_while(|b| !b.starts_with("```")).copied().collect();
        out.push(Sample { file: file.into(), line: i + 1, kind, args: args.into(), block: body.join("\n") });
    }
    out
}

fn is_number(t: &str) -> bool {
    let t = t.trim_matches(|c: char| ",;:()%".contains(c));
    !t.is_empty() && t.parse::<f64>().is_ok()
}

/// One line, whitespace collapsed, with what varies from machine to machine masked.
fn mask_line(line: &str, kind: Kind) -> String {
    let toks: Vec<&str> = line.split_whitespace().collect();
    if toks.first() == Some(&"log") {
        return "log #".into();
    }
    let masked = toks.iter().enumerate().map(|(i, t)| {
        let next = toks.get(i + 1).map(|n| n.trim_end_matches([',', ')']));
        let wall = matches!(next, Some("us" | "ms")) || (i > 0 && toks[i - 1] == "in" && next == Some("s"));
        if is_number(t) && (kind == Kind::Format || wall) { "#" } else { t }
    });
    masked.collect::<Vec<_>>().join(" ")
}

fn mask(text: &str, kind: Kind) -> Vec<String> {
    text.lines().map(|l| mask_line(l, kind)).filter(|l| !l.is_empty()).collect()
}

fn mask_json(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m.iter_mut() {
                if k.ends_with("_us") || k == "wall_time_s" {
                    *x = serde_json::Value::Null;
                } else {
                    mask_json(x);
                }
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(mask_json),
        _ => {}
    }
}

fn check(s: &Sample, dir: &Path) {
    let json = dir.join(format!("sample-{}.json", s.line));
    let args: Vec<String> =
        s.args.split_whitespace().map(|a| a.replace("{json}", &json.display().to_string())).collect();
    let args = if args.iter().any(|a| a == "--log" || a == "--no-log") || args[0] != "sim" {
        args
    } else {
        [args, vec!["--log".into(), dir.join(format!("sample-{}.mcap", s.line)).display().to_string()]].concat()
    };
    let out = Command::new(env!("CARGO_BIN_EXE_skein")).args(&args).current_dir(root()).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let at = format!("{}:{} (`skein {}`)", s.file, s.line, s.args);
    assert!(out.status.success(), "{at} failed:\n{stdout}{}", String::from_utf8_lossy(&out.stderr));
    if s.kind == Kind::Json {
        let parse = |t: &str| -> serde_json::Value {
            let mut v = serde_json::from_str(t).unwrap_or_else(|e| panic!("{at}: not JSON ({e}):\n{t}"));
            mask_json(&mut v);
            v
        };
        let written = std::fs::read_to_string(&json).unwrap_or_else(|e| panic!("{at}: no {}: {e}", json.display()));
        assert_eq!(parse(&s.block), parse(&written), "{at} is stale; the command wrote\n{written}");
        return;
    }
    let (doc, got) = (mask(&s.block, s.kind), mask(&stdout, s.kind));
    assert_eq!(doc, got, "{at} is stale; the command prints\n{stdout}");
}

#[test]
fn every_sample_output_in_the_docs_is_what_the_binary_prints() {
    let mut files = vec!["README.md".to_string()];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            files.push(format!("docs/{}", p.file_name().unwrap().to_string_lossy()));
        }
    }
    let all: Vec<Sample> = files.iter().flat_map(|f| samples(f)).collect();
    assert!(all.len() >= 5, "the docs' samples are marked: {all:?}");
    let dir = std::env::temp_dir().join(format!("skein-docs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for s in &all {
        // Samples of the agents over Zenoh need the binary built with them (as CI builds it).
        if s.args.contains("--bus zenoh") && !cfg!(feature = "zenoh") {
            continue;
        }
        check(s, &dir);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_masking_keeps_what_a_seed_decides() {
    let a = "  controller   260 steps, median 153 us, p99 670 us\n  time   5.20 s simulated in 0.07 s";
    let b = "  controller   260 steps, median 1881 us, p99 7684 us\n  time  5.20 s simulated in 0.54 s";
    assert_eq!(mask(a, Kind::Exact), mask(b, Kind::Exact));
    assert_ne!(mask(a, Kind::Exact), mask(&b.replace("260", "261"), Kind::Exact));
    assert_ne!(mask(a, Kind::Exact), mask(&b.replace("5.20", "5.40"), Kind::Exact));
    assert_eq!(mask(a, Kind::Format), mask(&b.replace("260", "20"), Kind::Format));
}
