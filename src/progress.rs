//! Progress bars and log lines on one terminal.
//!
//! Every visible progress bar is drawn by one [`MultiProgress`], and log lines go through it
//! ([`LogWriter`]): the bars are taken off the screen, the line is written, and the bars are
//! drawn again below it, so a log line never lands in the middle of a bar. Off a terminal
//! indicatif draws no bars and the lines go straight to stderr.

use std::io::{self, Write};
use std::sync::OnceLock;

use indicatif::{MultiProgress, ProgressBar};

fn bars() -> &'static MultiProgress {
    static BARS: OnceLock<MultiProgress> = OnceLock::new();
    BARS.get_or_init(MultiProgress::new)
}

/// `pb`, drawn below the log lines with the other bars. Pass visible bars only: a hidden
/// one would be drawn.
pub fn show(pb: ProgressBar) -> ProgressBar {
    bars().add(pb)
}

/// Stderr for `tracing`: each formatted event is written in one piece with the progress
/// bars out of the way.
pub struct LogWriter;

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        bars().suspend(|| io::stderr().write_all(buf))?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        io::stderr().flush()
    }
}
