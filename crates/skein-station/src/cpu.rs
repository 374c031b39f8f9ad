//! CPU time of this process and of the calling thread, for benchmarks: Linux's
//! `/proc/self/stat` and `/proc/thread-self/stat` (fields 14 and 15, `utime` and `stime`, in
//! clock ticks of `USER_HZ`, which is 100 on every Linux architecture). `None` elsewhere.

/// Clock ticks per second of `/proc/*/stat` (`USER_HZ`; `sysconf(_SC_CLK_TCK)` on Linux).
const USER_HZ: f64 = 100.0;

/// User plus system CPU time (s) in the text of a `/proc/.../stat` file.
fn stat_cpu_s(text: &str) -> Option<f64> {
    // The command name (field 2) is in parentheses and may hold spaces: count from after it.
    let rest = &text[text.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11); // field 3 is the first after ')'
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some((utime + stime) as f64 / USER_HZ)
}

/// CPU time (s) this process has used so far, all threads, those that ended included.
pub fn process_cpu_s() -> Option<f64> {
    stat_cpu_s(&std::fs::read_to_string("/proc/self/stat").ok()?)
}

/// CPU time (s) the calling thread has used so far.
pub fn thread_cpu_s() -> Option<f64> {
    stat_cpu_s(&std::fs::read_to_string("/proc/thread-self/stat").ok()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_fields_are_read_after_the_command_name() {
        let line = "4242 (skein bench (x)) S 1 4242 4242 0 -1 4194560 500 0 0 0 250 75 0 0 20 0 9 0 100";
        assert_eq!(stat_cpu_s(line), Some(3.25));
        assert_eq!(stat_cpu_s("garbage"), None);
    }

    #[test]
    fn a_busy_thread_shows_up_in_both_counters() {
        let (Some(p0), Some(t0)) = (process_cpu_s(), thread_cpu_s()) else { return };
        // Spin until this thread has used 50 ms of CPU (however long that takes on a busy box).
        let mut x = 0u64;
        while thread_cpu_s().is_some_and(|t| t - t0 < 0.05) {
            for _ in 0..10_000 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            }
        }
        std::hint::black_box(x);
        let (p1, t1) = (process_cpu_s().unwrap(), thread_cpu_s().unwrap());
        assert!(p1 - p0 >= t1 - t0 - 1.0 / USER_HZ, "thread {} s, process {} s", t1 - t0, p1 - p0);
    }
}
