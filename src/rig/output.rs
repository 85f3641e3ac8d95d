//! An agent's output, teed: every line to its log file, the last one kept
//! in memory.
//!
//! A failing agent's last line is usually its error, and `rig up` names it
//! in the one line it fails with. Kept in memory, that line survives a log
//! file that can no longer be written: the disk that stopped the recorder
//! is full for its log too.

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};
use tokio::process::Child;

/// How long [`Output::last_line`] waits for an exited agent's last lines
/// to be read from its pipes.
const DRAIN_WAIT: Duration = Duration::from_secs(2);

/// The captured stdout and stderr of one agent.
pub struct Output {
    log_path: PathBuf,
    tail: Arc<(Mutex<Tail>, Condvar)>,
}

#[derive(Default)]
struct Tail {
    last: Option<String>,
    /// Pipes not yet at their end.
    open: usize,
}

impl Output {
    /// Takes `child`'s piped stdout and stderr and tees them into
    /// `log_path` (created anew) on a thread each.
    pub fn capture(child: &mut Child, log_path: &Path) -> Result<Self> {
        let log =
            File::create(log_path).with_context(|| format!("creating {}", log_path.display()))?;
        let log = Arc::new(Mutex::new(log));
        let tail = Arc::new((Mutex::new(Tail::default()), Condvar::new()));
        let pipes = [
            child.stdout.take().map(|p| p.into_owned_fd()),
            child.stderr.take().map(|p| p.into_owned_fd()),
        ];
        for pipe in pipes.into_iter().flatten() {
            let pipe = File::from(pipe.context("taking an agent's output pipe")?);
            tail.0.lock().expect("tail lock").open += 1;
            let (log, tail) = (log.clone(), tail.clone());
            std::thread::Builder::new()
                .name("agent-output".into())
                .spawn(move || tee(pipe, &log, &tail))
                .context("starting an output thread")?;
        }
        Ok(Self {
            log_path: log_path.to_owned(),
            tail,
        })
    }

    /// The last non-empty line the agent wrote, once its pipes are read
    /// to their end (or [`DRAIN_WAIT`] has passed).
    pub fn last_line(&self) -> Option<String> {
        let (lock, ended) = &*self.tail;
        let tail = lock.lock().expect("tail lock");
        let (tail, _) = ended
            .wait_timeout_while(tail, DRAIN_WAIT, |t| t.open > 0)
            .expect("tail lock");
        tail.last.clone()
    }

    /// Where the whole output is.
    pub fn log_path(&self) -> &Path {
        &self.log_path
    }
}

fn tee(pipe: File, log: &Mutex<File>, tail: &(Mutex<Tail>, Condvar)) {
    for line in BufReader::new(pipe).lines() {
        let Ok(line) = line else { break };
        // A log that cannot be written must not stop the agent's output.
        let _ = writeln!(log.lock().expect("log lock"), "{line}");
        if !line.trim().is_empty() {
            tail.0.lock().expect("tail lock").last = Some(line.trim().to_owned());
        }
    }
    tail.0.lock().expect("tail lock").open -= 1;
    tail.1.notify_all();
}
