//! A thread of its own for the live analyzer's long computations (a cut's
//! MFCC, an image's forward pass), so that its loop keeps receiving samples
//! and answering commands meanwhile.
//!
//! Jobs queue without bound and are done in order: none is dropped, however
//! far behind the worker is, and results come out in the order their jobs
//! went in.

use std::sync::mpsc;
use std::thread::JoinHandle;

/// A worker thread: jobs go in by [`Worker::send`] or an [`Worker::inbox`],
/// and what each gives comes out on the channel given to [`Worker::spawn`].
pub struct Worker<Job> {
    jobs: mpsc::Sender<Job>,
    thread: JoinHandle<()>,
}

impl<Job: Send + 'static> Worker<Job> {
    /// Starts a thread called `name`. On it, `start` prepares the work (its
    /// state lives on the thread) and returns what does each job; a job that
    /// gives `Some` result sends it to `results`.
    pub fn spawn<Out, Work>(
        name: &str,
        results: tokio::sync::mpsc::UnboundedSender<Out>,
        start: impl FnOnce() -> Work + Send + 'static,
    ) -> Self
    where
        Out: Send + 'static,
        Work: FnMut(Job) -> Option<Out>,
    {
        let (jobs, inbox) = mpsc::channel::<Job>();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let mut work = start();
                for job in inbox {
                    if let Some(out) = work(job) {
                        if results.send(out).is_err() {
                            break;
                        }
                    }
                }
            })
            .unwrap_or_else(|e| panic!("spawning the {name} thread: {e}"));
        Self { jobs, thread }
    }

    /// Queues a job.
    pub fn send(&self, job: Job) {
        // The thread only stops once every sender is gone, or if its
        // results are no longer wanted, when the job is moot.
        let _ = self.jobs.send(job);
    }

    /// Where jobs can be queued from elsewhere (a subscriber's callback).
    pub fn inbox(&self) -> mpsc::Sender<Job> {
        self.jobs.clone()
    }

    /// Waits until the worker has done every queued job; every inbox must be
    /// gone. Its results are then all on the channel.
    pub fn finish(self) {
        drop(self.jobs);
        let _ = self.thread.join();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_is_done_in_order_before_finish_returns() {
        let (results, mut done) = tokio::sync::mpsc::unbounded_channel();
        let worker = Worker::spawn("test", results, || {
            let mut total = 0;
            move |n: u32| {
                total += n;
                // Odd jobs give nothing back.
                n.is_multiple_of(2).then_some(total)
            }
        });
        let inbox = worker.inbox();
        for n in 1..=6 {
            if n <= 3 {
                worker.send(n);
            } else {
                inbox.send(n).unwrap();
            }
        }
        drop(inbox);
        worker.finish();
        let mut out = Vec::new();
        while let Ok(total) = done.try_recv() {
            out.push(total);
        }
        assert_eq!(out, [3, 10, 21]);
    }
}
