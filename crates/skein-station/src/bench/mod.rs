//! The benchmarks, each measuring the runtime from outside: flights they generate and fly
//! through the station (or its transports), and the figures they print. The binary's
//! `skein bench ...` commands drive them; `docs/benchmarks.md` has their results.

pub mod agents;
pub mod assign;
pub mod faults;
pub mod formation;
pub mod formation_links;
pub mod garbage;
pub mod links;
pub mod logging;
pub mod mocap;
pub mod qp;
pub mod robustness;
pub mod scale;
pub mod transitions;

pub use transitions::{
    BenchError, DETOUR_SOONER, Failures, ROBUST_BLOCKED, SizeResult, TransitionSpec, detour_sooner, random_drones,
    recursively_feasible, robust_blocked, run_transitions,
};
pub(crate) use transitions::{bench_config, trial_seed};

/// Run `run` on every job on `threads` threads pulling from one queue, reporting
/// `progress(done, total)` on the calling thread; results in job order. The first failure (by
/// job index) stops the rest and is returned. A job left without a result (its thread stopped)
/// is `None`.
pub(crate) fn run_parallel<J: Sync, O: Send, E: Send>(
    jobs: &[J],
    threads: usize,
    run: impl Fn(&J) -> Result<O, E> + Sync,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<Option<O>>, E> {
    use std::sync::{
        atomic::{AtomicBool, AtomicUsize, Ordering},
        mpsc,
    };
    let total = jobs.len();
    let (next, stop) = (AtomicUsize::new(0), AtomicBool::new(false));
    let mut slots: Vec<Option<O>> = std::iter::repeat_with(|| None).take(total).collect();
    let mut failure: Option<(usize, E)> = None;
    progress(0, total);
    std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel();
        for _ in 0..threads.clamp(1, total.max(1)) {
            let (tx, next, stop, run) = (tx.clone(), &next, &stop, &run);
            s.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    if tx.send((i, run(job))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (done, (i, r)) in rx.into_iter().enumerate() {
            match r {
                Ok(o) => slots[i] = Some(o),
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    // The failure of the earliest job, whatever order the threads report in.
                    if failure.as_ref().is_none_or(|(j, _)| i < *j) {
                        failure = Some((i, e));
                    }
                }
            }
            progress(done + 1, total);
        }
    });
    match failure {
        Some((_, e)) => Err(e),
        None => Ok(slots),
    }
}
