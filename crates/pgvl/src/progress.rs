//! Progress bars on stderr, hidden when stderr is not a terminal or with `--quiet`.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use pgvl_data::{Progress, Split};

/// stderr, or nothing with `quiet` or when stderr is not a terminal.
pub(crate) fn draw_target(quiet: bool) -> ProgressDrawTarget {
    if quiet || !std::io::stderr().is_terminal() {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    }
}

/// A progress bar on stderr with `template`, hidden with `quiet` or when stderr is not a terminal.
pub(crate) fn bar(quiet: bool, template: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(0), draw_target(quiet));
    bar.set_style(ProgressStyle::with_template(template).expect("template").progress_chars("=> "));
    bar
}

/// A generation progress bar, one split at a time.
pub(crate) struct Bar(ProgressBar);

impl Bar {
    /// A bar that draws only when wanted and possible.
    pub(crate) fn new(quiet: bool) -> Self {
        Self(bar(quiet, "{msg:>6} [{bar:30}] {pos}/{len} {per_sec} eta {eta}"))
    }
}

impl Progress for Bar {
    fn start(&self, split: Split, total: u64) {
        self.0.set_message(split.name());
        self.0.set_length(total);
        self.0.set_position(0);
    }

    fn advance(&self, n: u64) {
        self.0.inc(n);
    }

    fn finish(&self) {
        self.0.set_position(self.0.length().unwrap_or(0));
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
