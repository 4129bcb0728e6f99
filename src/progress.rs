//! Progress of long commands (run, sweep, compare, solve), at the bottom of
//! the layers so that every command can use it.
//!
//! On a terminal, an indicatif bar on stderr that appears once a run has
//! lasted a second. Without one (output piped to a file, a batch job, CI), a
//! plain line on stderr every [`DEFAULT_EVERY`] (`CASTAWAY_PROGRESS_SECS`
//! changes it), `label: done/total (share) after 12 s, eta 30 s`, written by
//! a ticker thread, so a line appears even while no task finishes; a run
//! shorter than the interval prints nothing.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The interval of the plain progress lines without a terminal.
pub const DEFAULT_EVERY: Duration = Duration::from_secs(5);

/// The environment variable that sets the interval of the plain lines, in
/// seconds (a positive number; anything else keeps the default).
pub const EVERY_VAR: &str = "CASTAWAY_PROGRESS_SECS";

/// A progress display: a bar on a terminal, periodic lines elsewhere.
pub struct LazyProgress {
    bar: indicatif::ProgressBar,
    start: Instant,
    shown: bool,
    terminal: bool,
    ticker: Option<Ticker>,
}

/// The thread that writes a line every interval until it is stopped.
struct Ticker {
    pos: Arc<AtomicU64>,
    stop: Option<Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Ticker {
    fn start(total: u64, label: String, every: Duration, mut out: Box<dyn Write + Send>) -> Ticker {
        let pos = Arc::new(AtomicU64::new(0));
        let (stop, rx) = mpsc::channel::<()>();
        let shared = pos.clone();
        let start = Instant::now();
        let thread = std::thread::spawn(move || {
            while let Err(RecvTimeoutError::Timeout) = rx.recv_timeout(every) {
                let line = progress_line(
                    &label,
                    shared.load(Ordering::Relaxed),
                    total,
                    start.elapsed(),
                );
                // A closed stderr is no reason to stop the command.
                let _ = writeln!(out, "{line}");
                let _ = out.flush();
            }
        });
        Ticker {
            pos,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    fn stop(&mut self) {
        // Dropping the sender wakes the thread, which then returns.
        self.stop.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One plain progress line: `label: done/total (share) after T, eta E`.
pub fn progress_line(label: &str, done: u64, total: u64, elapsed: Duration) -> String {
    let secs = elapsed.as_secs_f64();
    let share = if total == 0 {
        100.0
    } else {
        100.0 * done as f64 / total as f64
    };
    let eta = if done == 0 || done >= total {
        String::new()
    } else {
        let left = secs * (total - done) as f64 / done as f64;
        format!(", eta {}", seconds(left))
    };
    format!(
        "{label}: {done}/{total} ({share:.0} %) after {}{eta}",
        seconds(secs)
    )
}

/// `12 s`, `3 min 04 s` or `2 h 05 min`.
fn seconds(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// The interval of the plain lines: [`EVERY_VAR`] if set to a positive
/// number of seconds, else [`DEFAULT_EVERY`].
fn every_from_env() -> Duration {
    std::env::var(EVERY_VAR)
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0 && *s < 1e6)
        .map_or(DEFAULT_EVERY, Duration::from_secs_f64)
}

impl LazyProgress {
    /// A bar when stderr is a terminal, plain lines on stderr otherwise.
    pub fn new(total: u64, message: &str) -> LazyProgress {
        if std::io::stderr().is_terminal() {
            Self::bar(total, message)
        } else {
            Self::lines(
                total,
                message,
                every_from_env(),
                Box::new(std::io::stderr()),
            )
        }
    }

    /// Plain lines to `out` every `every` (the form without a terminal).
    pub fn lines(
        total: u64,
        message: &str,
        every: Duration,
        out: Box<dyn Write + Send>,
    ) -> LazyProgress {
        let mut p = Self::bar(total, message);
        p.terminal = false;
        p.ticker = Some(Ticker::start(total, message.to_string(), every, out));
        p
    }

    fn bar(total: u64, message: &str) -> LazyProgress {
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length(total);
        bar.set_message(message.to_string());
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
        ) {
            bar.set_style(style);
        }
        LazyProgress {
            bar,
            start: Instant::now(),
            shown: false,
            terminal: true,
            ticker: None,
        }
    }

    pub fn set(&mut self, pos: u64) {
        if let Some(t) = &self.ticker {
            t.pos.store(pos, Ordering::Relaxed);
            return;
        }
        if !self.shown && self.terminal && self.start.elapsed().as_secs_f64() > 1.0 {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position(pos);
    }

    /// Clears the bar or stops the lines (no line after this returns).
    pub fn finish(&mut self) {
        if let Some(t) = &mut self.ticker {
            t.stop();
        }
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// A sink the test can read while the ticker writes to it.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Shared {
        fn text(&self) -> String {
            String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
        }
    }

    #[test]
    fn without_a_terminal_lines_come_while_no_task_finishes_and_stop_at_finish() {
        let sink = Shared::default();
        let mut p =
            LazyProgress::lines(8, "solve", Duration::from_millis(5), Box::new(sink.clone()));
        p.set(3);
        // Wait (without a time bound on the machine's speed) for two lines.
        while sink.text().lines().count() < 2 {
            std::thread::sleep(Duration::from_millis(1));
        }
        p.finish();
        let after = sink.text();
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(sink.text(), after, "a line after finish");
        let first = after.lines().next().unwrap();
        assert!(first.starts_with("solve: 3/8 (38 %) after "), "{first}");
        assert!(first.contains(", eta "), "{first}");
    }

    #[test]
    fn a_short_run_prints_nothing() {
        let sink = Shared::default();
        let mut p =
            LazyProgress::lines(2, "run", Duration::from_secs(3600), Box::new(sink.clone()));
        p.set(2);
        p.finish();
        assert_eq!(sink.text(), "");
    }

    #[test]
    fn the_line_states_share_elapsed_and_eta() {
        let l = progress_line("compare", 10, 40, Duration::from_secs(65));
        assert_eq!(l, "compare: 10/40 (25 %) after 1 min 05 s, eta 3 min 15 s");
        assert_eq!(
            progress_line("sweep", 0, 9000, Duration::from_secs(7300)),
            "sweep: 0/9000 (0 %) after 2 h 01 min"
        );
        assert_eq!(
            progress_line("solve", 5, 5, Duration::from_millis(400)),
            "solve: 5/5 (100 %) after 0 s"
        );
    }
}
