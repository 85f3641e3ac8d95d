//! Progress of long work (a full set's `rig up`, reading a recording of
//! gigabytes): a bar with an estimate when stdout is a terminal, and plain
//! lines when it is not, so that a log file or CI shows it too.
//!
//! Plain lines come at each new message (a new trial) and at every tenth of
//! the work; notes (a loss) are printed at once in both modes.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::Result;
use indicatif::{HumanBytes, HumanDuration, ProgressBar, ProgressDrawTarget, ProgressStyle};
use pwf_recorder::chunks::MessageRef;
use pwf_recorder::read::Message;

/// What the work is counted in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// Things, with their name in the plural (`trials`).
    Items(&'static str),
    /// Bytes, shown as KiB, MiB, GiB.
    Bytes,
}

/// The progress of one piece of work; see the [module docs](self).
pub struct Progress {
    what: String,
    unit: Unit,
    total: u64,
    started: Instant,
    /// The bar on a terminal; `None` where plain lines are printed.
    bar: Option<ProgressBar>,
    plain: Mutex<PlainState>,
}

/// What the plain lines have shown so far.
#[derive(Default)]
struct PlainState {
    position: u64,
    message: String,
    /// Shown after the message, changing without a line of its own.
    detail: String,
    /// The tenths of the work already announced.
    tenths_shown: u64,
}

impl Progress {
    /// Work `what` of `total` in `unit`, shown as a bar when stdout is a
    /// terminal.
    pub fn new(what: &str, total: u64, unit: Unit) -> Self {
        Self::with_terminal(what, total, unit, std::io::stdout().is_terminal())
    }

    fn with_terminal(what: &str, total: u64, unit: Unit, terminal: bool) -> Self {
        let bar = terminal.then(|| {
            let count = match unit {
                Unit::Items(name) => format!("{{pos}}/{{len}} {name}"),
                Unit::Bytes => "{bytes}/{total_bytes}".to_owned(),
            };
            let template = format!(
                "{{prefix}} [{{bar:30}}] {count} {{elapsed}} elapsed, ~{{eta}} left {{wide_msg}}"
            );
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stdout())
                .with_prefix(what.to_owned())
                .with_style(
                    ProgressStyle::with_template(&template)
                        .expect("a valid template")
                        .progress_chars("=> "),
                );
            bar.enable_steady_tick(Duration::from_millis(500));
            bar
        });
        Self {
            what: what.to_owned(),
            unit,
            total,
            started: Instant::now(),
            bar,
            plain: Mutex::default(),
        }
    }

    /// Moves on by `n`.
    pub fn advance(&self, n: u64) {
        let position = self.state().position + n;
        self.set(position, None);
    }

    /// Sets how far the work is, and what it is on now (a trial's id).
    pub fn set(&self, position: u64, message: Option<&str>) {
        let mut state = self.state();
        state.position = position;
        let tenths = (position.saturating_mul(10) / self.total.max(1)).min(10);
        let new_message = message.filter(|m| *m != state.message);
        if let Some(message) = new_message {
            state.message = message.to_owned();
        }
        if let Some(bar) = &self.bar {
            bar.set_position(position);
            bar.set_message(shown_message(&state));
        }
        if new_message.is_some() || tenths > state.tenths_shown {
            state.tenths_shown = state.tenths_shown.max(tenths);
            if self.bar.is_none() {
                println!("{}", self.line(&state));
            }
        }
    }

    /// Sets what follows the message (the recorder's backlog): on the bar
    /// at once, in plain lines when the next one comes.
    pub fn set_detail(&self, detail: String) {
        let mut state = self.state();
        state.detail = detail;
        if let Some(bar) = &self.bar {
            bar.set_message(shown_message(&state));
        }
    }

    /// A line that stays, printed at once (above the bar on a terminal).
    pub fn note(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => println!("{line}"),
        }
    }

    /// The work is over: the bar is cleared, leaving what is printed next.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, PlainState> {
        self.plain.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// `trials: 12/105 (11 %), 2m elapsed, about 16m left: apple/s03/t1`.
    fn line(&self, state: &PlainState) -> String {
        let amount = |n: u64| match self.unit {
            Unit::Items(_) => n.to_string(),
            Unit::Bytes => HumanBytes(n).to_string(),
        };
        let name = match self.unit {
            Unit::Items(name) => format!(" {name}"),
            Unit::Bytes => String::new(),
        };
        let elapsed = self.started.elapsed();
        let left = match state.position {
            0 => String::new(),
            done => {
                let rest = self.total.saturating_sub(done) as f64 / done as f64;
                format!(", about {} left", HumanDuration(elapsed.mul_f64(rest)))
            }
        };
        let message = match shown_message(state) {
            message if message.is_empty() => message,
            message => format!(": {message}"),
        };
        format!(
            "{}: {}/{}{name} ({} %), {} elapsed{left}{message}",
            self.what,
            amount(state.position),
            amount(self.total),
            state.position * 100 / self.total.max(1),
            HumanDuration(elapsed),
        )
    }
}

/// The message and its detail, as one.
fn shown_message(state: &PlainState) -> String {
    match (state.message.as_str(), state.detail.as_str()) {
        (message, "") => message.to_owned(),
        ("", detail) => detail.to_owned(),
        (message, detail) => format!("{message}; {detail}"),
    }
}

/// Reads every message of `files` (a split recording's further files
/// included) in order, with progress over their bytes: `each` gets the
/// message and whether it is the first of its file.
pub fn read_recordings(
    what: &str,
    files: &[PathBuf],
    mut each: impl FnMut(Message, bool),
) -> Result<()> {
    map_recordings(
        what,
        files,
        |m| Some((m.to_message(), m.first_in_file)),
        |(m, first)| each(m, first),
    )
}

/// [`read_recordings`] with the work split: `map` runs on every core, on
/// each message borrowed from its chunk (decoding it, or leaving it out
/// with `None`), and `each` gets what it made in file order
/// ([`pwf_recorder::chunks`]).
pub fn map_recordings<T: Send>(
    what: &str,
    files: &[PathBuf],
    map: impl Fn(MessageRef<'_>) -> Option<T> + Sync,
    mut each: impl FnMut(T),
) -> Result<()> {
    let files = pwf_recorder::read::with_splits(files);
    let total = files.iter().map(|f| file_size(f)).sum();
    let progress = Progress::new(what, total, Unit::Bytes);
    for file in &files {
        pwf_recorder::chunks::map_messages(
            file,
            &map,
            |bytes| progress.advance(bytes as u64),
            &mut each,
        )?;
    }
    progress.finish();
    Ok(())
}

fn file_size(path: &Path) -> u64 {
    std::fs::metadata(path).map_or(0, |m| m.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_say_how_far_how_long_and_on_what() {
        let progress = Progress::with_terminal("trials", 4, Unit::Items("trials"), false);
        progress.set(1, Some("apple/s01/t0"));
        let line = progress.line(&progress.state());
        assert!(line.starts_with("trials: 1/4 trials (25 %), "), "{line}");
        assert!(line.contains(" left: apple/s01/t0"), "{line}");
        // The same message again is no new line; the next tenth would be.
        progress.set(1, Some("apple/s01/t0"));
        assert_eq!(progress.state().tenths_shown, 2);
        progress.set_detail("recorder 0 B behind".into());
        let line = progress.line(&progress.state());
        assert!(
            line.ends_with(": apple/s01/t0; recorder 0 B behind"),
            "{line}"
        );

        let bytes = Progress::with_terminal("reading", 3 << 20, Unit::Bytes, false);
        bytes.advance(1 << 20);
        bytes.advance(1 << 19);
        let line = bytes.line(&bytes.state());
        assert!(
            line.starts_with("reading: 1.50 MiB/3.00 MiB (50 %)"),
            "{line}"
        );
    }
}
