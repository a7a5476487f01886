//! Thread CPU time for benchmarks on a shared machine: wall time includes the time spent
//! waiting for a core, CPU time (`CLOCK_THREAD_CPUTIME_ID`, ns on the CPU) does not.
//! Benches return wall time to criterion and record CPU time per iteration beside it.
//!
//! (`/proc/thread-self/schedstat` was read before: for the running thread it is only brought
//! up to date at scheduler ticks, so it moved in 4 ms steps here — a 100-run batch of an
//! 80 µs inference read as 0 or 4 ms. The clock is exact and costs no file read.)

use std::time::Duration;

/// Nanoseconds this thread has run on a CPU.
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a timespec to write into
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Per-iteration samples of one benchmark, in µs: wall and CPU.
#[derive(Debug, Default, Clone)]
pub struct Samples {
    pub wall_us: Vec<f64>,
    pub cpu_us: Vec<f64>,
}

impl Samples {
    /// Record one batch of `iters` iterations that took `wall` and `cpu_ns` CPU.
    pub fn push(&mut self, iters: u64, wall: Duration, cpu_ns: u64) {
        let n = iters.max(1) as f64;
        self.wall_us.push(wall.as_secs_f64() * 1e6 / n);
        self.cpu_us.push(cpu_ns as f64 * 1e-3 / n);
    }
    /// `{"wall_us": median, "cpu_us": median, "batches": n}`.
    pub fn json(&self) -> String {
        format!(
            "{{\"wall_us\": {:.3}, \"cpu_us\": {:.3}, \"batches\": {}}}",
            median(&self.wall_us),
            median(&self.cpu_us),
            self.wall_us.len()
        )
    }
}

/// Median (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}
