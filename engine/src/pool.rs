//! A fixed pool of worker threads that run one step's chunks of work with
//! the calling thread, and nothing else: no queue, no allocation per run.
//!
//! [`Pool::for_each_chunk`] splits slices into chunks; the caller and the
//! workers take chunks in turn (an atomic counter) until none is left, and
//! the call returns when every chunk is done. Each chunk's result depends
//! only on its own items, so the outcome is the same for any number of
//! threads. The workers sleep on a condition variable between runs (they
//! never spin), so an idle pool costs nothing but its threads.
//!
//! Depends on std only.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// The most threads a pool runs (the caller included).
pub const MAX_THREADS: usize = 256;

/// One run's work, its lifetime erased: valid while the run lasts, which
/// [`Pool::run`] guarantees by waiting for every worker before it returns.
#[derive(Clone, Copy)]
struct Job {
    task: *const (dyn Fn(usize) + Sync),
    chunks: usize,
}

// SAFETY: the task is `Sync` and outlives every use of the pointer (see Job).
unsafe impl Send for Job {}

struct State {
    /// Runs started so far; a worker runs each one once.
    generation: u64,
    job: Option<Job>,
    /// Workers still in the current run.
    active: usize,
    shutdown: bool,
}

struct Shared {
    state: Mutex<State>,
    start: Condvar,
    done: Condvar,
    next: AtomicUsize,
    panicked: AtomicBool,
}

/// Worker threads for [`Pool::for_each_chunk`]; one thread (the caller
/// alone) when built with `threads <= 1`.
pub struct Pool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool").field("threads", &self.threads()).finish()
    }
}

impl Pool {
    /// A pool of `threads` threads in all: the caller and `threads - 1`
    /// workers (at most [`MAX_THREADS`]). Fails only if the system refuses
    /// a thread.
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: Mutex::new(State { generation: 0, job: None, active: 0, shutdown: false }),
            start: Condvar::new(),
            done: Condvar::new(),
            next: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
        });
        let mut pool = Self { shared, workers: Vec::new() };
        for k in 1..threads.clamp(1, MAX_THREADS) {
            let shared = Arc::clone(&pool.shared);
            let worker = std::thread::Builder::new().name(format!("mrldm-worker-{k}")).spawn(move || work(&shared))?;
            pool.workers.push(worker);
        }
        Ok(pool)
    }

    /// The threads that run a step's chunks, the caller included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Calls `task(k)` for every `k` in `0..chunks`, on the caller and the
    /// workers, and returns when all are done. A panic in a task is
    /// raised again here, once every thread has stopped.
    pub fn run(&self, chunks: usize, task: &(dyn Fn(usize) + Sync)) {
        if self.workers.is_empty() || chunks <= 1 {
            (0..chunks).for_each(task);
            return;
        }
        // SAFETY: only the lifetime is erased; the pointer is dropped from
        // the shared state, and no worker uses it, before this returns.
        let job = Job {
            task: unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), *const (dyn Fn(usize) + Sync)>(task) },
            chunks,
        };
        {
            let mut state = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
            self.shared.next.store(0, Ordering::Relaxed);
            state.job = Some(job);
            state.active = self.workers.len();
            state.generation += 1;
        }
        self.shared.start.notify_all();
        take_chunks(&self.shared, job);
        let mut state = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
        while state.active > 0 {
            state = self.shared.done.wait(state).unwrap_or_else(|e| e.into_inner());
        }
        state.job = None;
        drop(state);
        if self.shared.panicked.swap(false, Ordering::Relaxed) {
            panic!("a task of the worker pool panicked");
        }
    }

    /// Splits two slices of one length into chunks of `chunk` items (the
    /// last may be shorter), chunk `k` of each the same range of indices,
    /// and calls `task(offset, a_chunk, b_chunk)` for each, as
    /// [`Pool::run`] does: `offset` is the chunk's first index.
    pub fn for_each_chunk<A: Send, B: Send>(
        &self,
        a: &mut [A],
        b: &mut [B],
        chunk: usize,
        task: impl Fn(usize, &mut [A], &mut [B]) + Sync,
    ) {
        assert_eq!(a.len(), b.len(), "for_each_chunk: slices of one length");
        let chunk = chunk.max(1);
        let len = a.len();
        let (base_a, base_b) = (SendPtr(a.as_mut_ptr()), SendPtr(b.as_mut_ptr()));
        let (base_a, base_b) = (&base_a, &base_b);
        self.run(len.div_ceil(chunk), &|k| {
            let offset = k * chunk;
            let n = chunk.min(len - offset);
            // SAFETY: chunk k covers offset..offset + n, inside both slices,
            // and no two chunks overlap; each k is run exactly once, while
            // both slices are borrowed mutably by this call.
            let (part_a, part_b) = unsafe {
                (
                    std::slice::from_raw_parts_mut(base_a.0.add(offset), n),
                    std::slice::from_raw_parts_mut(base_b.0.add(offset), n),
                )
            };
            task(offset, part_a, part_b);
        });
    }
}

/// A slice's base pointer, shared with the threads that write its chunks.
struct SendPtr<T>(*mut T);
// SAFETY: the threads write disjoint chunks of a `T: Send` slice.
unsafe impl<T: Send> Sync for SendPtr<T> {}

/// Takes chunks of `job` until none is left.
fn take_chunks(shared: &Shared, job: Job) {
    loop {
        let k = shared.next.fetch_add(1, Ordering::Relaxed);
        if k >= job.chunks {
            return;
        }
        // SAFETY: the run that published `job` is waiting for this thread.
        let task = unsafe { &*job.task };
        if catch_unwind(AssertUnwindSafe(|| task(k))).is_err() {
            shared.panicked.store(true, Ordering::Relaxed);
        }
    }
}

/// A worker: waits for a run, takes its chunks, reports, again.
fn work(shared: &Shared) {
    let mut seen = 0u64;
    loop {
        let job = {
            let mut state = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            while state.generation == seen && !state.shutdown {
                state = shared.start.wait(state).unwrap_or_else(|e| e.into_inner());
            }
            if state.shutdown {
                return;
            }
            seen = state.generation;
            state.job
        };
        if let Some(job) = job {
            take_chunks(shared, job);
        }
        let mut state = shared.state.lock().unwrap_or_else(|e| e.into_inner());
        state.active -= 1;
        if state.active == 0 {
            shared.done.notify_one();
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.state.lock().unwrap_or_else(|e| e.into_inner()).shutdown = true;
        self.shared.start.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chunk_runs_once_whatever_the_threads() {
        for threads in [1, 2, 3, 8] {
            let pool = Pool::new(threads).unwrap();
            assert_eq!(pool.threads(), threads);
            for len in [0usize, 1, 7, 1000] {
                let (mut items, mut other) = (vec![0u64; len], vec![0u32; len]);
                for round in 1..=3u64 {
                    pool.for_each_chunk(&mut items, &mut other, 16, |offset, chunk, others| {
                        for (i, (x, y)) in chunk.iter_mut().zip(others.iter_mut()).enumerate() {
                            *x += (offset + i) as u64 * round;
                            *y += 1;
                        }
                    });
                }
                assert!(items.iter().enumerate().all(|(i, &x)| x == 6 * i as u64), "{threads} threads, {len}");
                assert!(other.iter().all(|&y| y == 3), "{threads} threads, {len}");
            }
        }
    }

    #[test]
    fn a_panicking_task_is_raised_in_the_caller_and_the_pool_goes_on() {
        let pool = Pool::new(3).unwrap();
        let caught = catch_unwind(AssertUnwindSafe(|| {
            pool.run(10, &|k| assert_ne!(k, 7, "chunk 7 fails"));
        }));
        assert!(caught.is_err());
        let count = AtomicUsize::new(0);
        pool.run(10, &|_| {
            count.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(count.load(Ordering::Relaxed), 10);
    }
}
