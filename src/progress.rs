//! A progress bar for long commands (sweep, compare, solve), at the bottom of
//! the layers so that every command can use it.

use std::io::IsTerminal;
use std::time::Instant;

/// A progress bar on stderr that appears only on a terminal and only once a run
/// has lasted a second.
pub struct LazyProgress {
    bar: indicatif::ProgressBar,
    start: Instant,
    shown: bool,
    terminal: bool,
}

impl LazyProgress {
    pub fn new(total: u64, message: &str) -> LazyProgress {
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
            terminal: std::io::stderr().is_terminal(),
        }
    }

    pub fn set(&mut self, pos: u64) {
        if !self.shown && self.terminal && self.start.elapsed().as_secs_f64() > 1.0 {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position(pos);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
