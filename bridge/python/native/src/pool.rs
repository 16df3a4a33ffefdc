//! The asynchronous side of the in-process vector env (EnvPool's `send`/`recv`): worker
//! threads that take single-env jobs from a queue, run each as a one-item batch of the host
//! (the same checks, claims and fault handling as every batch), and put the transitions on
//! a done queue that `recv` takes the first `batch_size` of.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use catchds_bridge::host::EnvHost;
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::gym::{BatchItem, BatchStep, Transition};
use catchds_schemas::messages::ServiceError;

/// One env's request: its index, what to run, the client's id.
pub struct Job {
    pub index: usize,
    pub item: BatchItem,
    pub client: u64,
}

/// One env's answer.
pub type Done = (usize, Result<Transition, ServiceError>);

#[derive(Default)]
struct Queues {
    jobs: VecDeque<Job>,
    done: VecDeque<Done>,
    /// Jobs taken by a worker and not done yet.
    running: usize,
}

/// The workers and their queues.
pub struct Pool {
    queues: Mutex<Queues>,
    work: Condvar,
    finished: Condvar,
    stop: AtomicBool,
    workers: Mutex<Vec<JoinHandle<()>>>,
}

fn lock(m: &Mutex<Queues>) -> MutexGuard<'_, Queues> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Pool {
    /// `threads` workers on `host`.
    pub fn start(host: Arc<EnvHost>, threads: usize) -> Arc<Pool> {
        let pool = Arc::new(Pool {
            queues: Mutex::new(Queues::default()),
            work: Condvar::new(),
            finished: Condvar::new(),
            stop: AtomicBool::new(false),
            workers: Mutex::new(Vec::new()),
        });
        let handles = (0..threads.max(1))
            .map(|_| {
                let (pool, host) = (pool.clone(), host.clone());
                std::thread::spawn(move || pool.work(&host))
            })
            .collect();
        *pool.workers.lock().unwrap_or_else(|p| p.into_inner()) = handles;
        pool
    }

    fn work(&self, host: &EnvHost) {
        loop {
            let job = {
                let mut q = lock(&self.queues);
                loop {
                    if self.stop.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Some(j) = q.jobs.pop_front() {
                        q.running += 1;
                        break j;
                    }
                    q = self.work.wait(q).unwrap_or_else(|p| p.into_inner());
                }
            };
            let req = BatchStep {
                version: PROTOCOL_VERSION,
                client: job.client,
                items: vec![job.item],
            };
            // The envs catch their own panics; this is for a bug around them, so that the
            // answer still comes and `running` goes back down.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                host.batch_transitions_of(&req, Instant::now())
                    .map(|(mut ts, _)| ts.remove(0))
            }))
            .unwrap_or_else(|_| {
                Err(ServiceError::new(
                    catchds_schemas::messages::ErrorKind::Fault,
                    "internal error: the job panicked",
                ))
            });
            let mut q = lock(&self.queues);
            q.running -= 1;
            q.done.push_back((job.index, r));
            self.finished.notify_all();
        }
    }

    /// Queues `jobs`; returns at once.
    pub fn send(&self, jobs: Vec<Job>) {
        let mut q = lock(&self.queues);
        q.jobs.extend(jobs);
        self.work.notify_all();
    }

    /// Envs queued or running, and done but not taken.
    pub fn pending(&self) -> (usize, usize) {
        let q = lock(&self.queues);
        (q.jobs.len() + q.running, q.done.len())
    }

    /// The first `batch_size` answers, waiting for them at most `timeout` (fewer if
    /// fewer are pending: then all that are).
    pub fn recv(&self, batch_size: usize, timeout: Duration) -> Vec<Done> {
        let deadline = Instant::now() + timeout;
        let mut q = lock(&self.queues);
        loop {
            let can = q.done.len() + q.jobs.len() + q.running;
            let want = batch_size.min(can);
            if q.done.len() >= want {
                let k = want.min(q.done.len());
                return q.done.drain(..k).collect();
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let k = q.done.len().min(batch_size);
                return q.done.drain(..k).collect();
            }
            q = self
                .finished
                .wait_timeout(q, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    /// Puts answers back in front of the done queue (a `recv` that raised on one of them).
    pub fn put_back(&self, done: Vec<Done>) {
        let mut q = lock(&self.queues);
        for d in done.into_iter().rev() {
            q.done.push_front(d);
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.work.notify_all();
    }
}

/// Stops the workers of `pool` and waits for them.
pub fn shut_down(pool: &Pool) {
    pool.stop.store(true, Ordering::Relaxed);
    {
        let _q = lock(&pool.queues);
        pool.work.notify_all();
    }
    let handles = std::mem::take(&mut *pool.workers.lock().unwrap_or_else(|p| p.into_inner()));
    for h in handles {
        let _ = h.join();
    }
}
