//! CPU time of the calling thread, beside the wall clock.
//!
//! The machines this harness runs on are often shared, so a solve's wall time
//! also counts the time the thread waited for a core. Its thread CPU time
//! (`CLOCK_THREAD_CPUTIME_ID` on Linux, through the `cpu-time` crate) does not,
//! and is the figure to compare planners by on a loaded machine; the wall time
//! stays the one that decides a deadline miss. Where the platform has no thread
//! clock the reading is `None`, and the files leave the field empty.

use std::time::Duration;

/// A running thread-CPU stopwatch.
pub struct CpuStopwatch(Option<cpu_time::ThreadTime>);

impl CpuStopwatch {
    /// Starts measuring the calling thread's CPU time.
    pub fn start() -> CpuStopwatch {
        CpuStopwatch(cpu_time::ThreadTime::try_now().ok())
    }

    /// CPU time of this thread since [`CpuStopwatch::start`]. Must be read on
    /// the thread that started it (every caller here does).
    pub fn elapsed(&self) -> Option<Duration> {
        self.0.map(|t| t.elapsed())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_work_and_not_sleep() {
        let clock = CpuStopwatch::start();
        std::thread::sleep(Duration::from_millis(30));
        let slept = clock.elapsed();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
        }
        std::hint::black_box(x);
        let worked = clock.elapsed();
        if let (Some(slept), Some(worked)) = (slept, worked) {
            // A 30 ms sleep costs far less than 30 ms of CPU; the loop costs some.
            assert!(
                slept < Duration::from_millis(15),
                "sleep counted: {slept:?}"
            );
            assert!(
                worked > slept,
                "work not counted: {slept:?} then {worked:?}"
            );
        }
    }
}
