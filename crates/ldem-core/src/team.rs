//! A team of threads for the node ranges of a step, which wait for the next step spinning.
//!
//! A step's ranges were run as a rayon parallel iterator. Between two steps the serial part
//! (the reactions, the energies, the stop checks) is short, but long enough for rayon's idle
//! workers to go to sleep, and waking one took about 26 µs on the 2-vCPU machine measured
//! (a step of 53 k bars: the ranges took 69 and 83 µs, the parallel region 109 µs; 226 k bars:
//! 269 and 287 µs, the region 324 µs). The team's workers spin (yielding the CPU to any other
//! runnable thread) for a while after each job and only then sleep, so that the next step finds
//! them awake (`docs/performance.md`, "A team for the ranges"). What a range computes does not
//! depend on the thread that runs it.

use std::any::Any;
use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// How long an idle worker spins before it sleeps.
const SPIN: Duration = Duration::from_micros(500);

/// A job: tasks `0..tasks`, each run once by whichever thread takes it first.
type Job = dyn Fn(usize) + Sync;

struct Shared {
    /// Raised by the caller for each job.
    epoch: AtomicU64,
    /// The current job (valid while the caller waits in [`Team::run`]), as a pointer whose
    /// lifetime was erased.
    job: UnsafeCell<Option<*const Job>>,
    tasks: AtomicUsize,
    /// The next task to take.
    next: AtomicUsize,
    /// Workers that have finished the current job.
    done: AtomicUsize,
    /// A worker's task panicked: its payload.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    stop: AtomicBool,
    sleeping: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
}

// SAFETY: `job` is written by the caller only while no worker reads it (before it raises
// `epoch`, after every worker has counted itself `done`), and read by the workers only between
// those two points; the job itself is `Sync`.
unsafe impl Sync for Shared {}
// SAFETY: as above; the pointer is only dereferenced under that protocol.
unsafe impl Send for Shared {}

/// `threads - 1` worker threads; the caller of [`Team::run`] is the team's first thread.
pub(crate) struct Team {
    shared: Arc<Shared>,
    workers: Vec<std::thread::JoinHandle<()>>,
}

impl Team {
    /// A team of `threads` threads (the caller and `threads - 1` workers).
    pub(crate) fn new(threads: usize) -> Team {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            job: UnsafeCell::new(None),
            tasks: AtomicUsize::new(0),
            next: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            panic: Mutex::new(None),
            stop: AtomicBool::new(false),
            sleeping: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
        });
        let workers = (1..threads.max(1))
            .filter_map(|k| {
                let s = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("ldem-range-{k}"))
                    .spawn(move || work(&s))
                    .ok()
            })
            .collect();
        Team { shared, workers }
    }

    /// Threads in the team, the caller included.
    pub(crate) fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs `f(0)`, .., `f(tasks - 1)` on the team, the caller taking part, and returns when
    /// all have run. A panic in a task is resumed here once every thread has stopped.
    pub(crate) fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        let s = &*self.shared;
        if self.workers.is_empty() || tasks <= 1 {
            (0..tasks).for_each(f);
            return;
        }
        // SAFETY: no worker reads `job` now (each counted itself done for the last job, or
        // there was none); the lifetime is erased, and the pointer is not used after this
        // function returns (it waits for every worker below, even when `f` panics).
        unsafe {
            let f: *const (dyn Fn(usize) + Sync + '_) = f;
            *s.job.get() = Some(std::mem::transmute::<
                *const (dyn Fn(usize) + Sync + '_),
                *const Job,
            >(f));
        }
        s.tasks.store(tasks, SeqCst);
        s.next.store(0, SeqCst);
        s.done.store(0, SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        if s.sleeping.load(SeqCst) > 0 {
            let _g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
            s.wake.notify_all();
        }
        let mine = catch_unwind(AssertUnwindSafe(|| take_tasks(s, f)));
        let workers = self.workers.len();
        let mut spins = 0u32;
        while s.done.load(SeqCst) < workers {
            spins += 1;
            if spins < 1 << 12 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        // SAFETY: every worker is done with the job.
        unsafe { *s.job.get() = None };
        if let Err(p) = mine {
            resume_unwind(p);
        }
        let worker_panic = s.panic.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(p) = worker_panic {
            resume_unwind(p);
        }
    }
}

/// `f(k, &mut items[k])` for every item, on `team` (each item taken by one thread) or, without
/// one, on this thread in order.
pub(crate) fn for_each_mut<T: Send>(
    team: Option<&Team>,
    items: &mut [T],
    f: impl Fn(usize, &mut T) + Sync,
) {
    match team {
        None => items.iter_mut().enumerate().for_each(|(k, t)| f(k, t)),
        Some(team) => {
            // Each item behind a lock that only its one task takes: the tasks share `cells`.
            let cells: Vec<Mutex<&mut T>> = items.iter_mut().map(Mutex::new).collect();
            team.run(cells.len(), &|k| {
                let mut g = cells[k].lock().unwrap_or_else(|e| e.into_inner());
                f(k, &mut **g)
            });
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.stop.store(true, SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        {
            let _g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
            s.wake.notify_all();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// Takes tasks of the current job until none is left.
fn take_tasks(s: &Shared, f: &(dyn Fn(usize) + Sync)) {
    let tasks = s.tasks.load(SeqCst);
    loop {
        let k = s.next.fetch_add(1, SeqCst);
        if k >= tasks {
            return;
        }
        f(k);
    }
}

/// A worker: waits for each job (spinning for [`SPIN`], then asleep), takes its tasks, and
/// counts itself done.
fn work(s: &Shared) {
    // The epoch the team was made with (0), not the one now: a job may already be waiting.
    let mut seen = 0;
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        while s.epoch.load(SeqCst) == seen {
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) {
                std::hint::spin_loop();
                continue;
            }
            // Another thread that can run (rayon's, a test's) takes the CPU first.
            std::thread::yield_now();
            if since.elapsed() > SPIN {
                let g = s.lock.lock().unwrap_or_else(|e| e.into_inner());
                s.sleeping.fetch_add(1, SeqCst);
                let mut g = g;
                while s.epoch.load(SeqCst) == seen {
                    g = s.wake.wait(g).unwrap_or_else(|e| e.into_inner());
                }
                s.sleeping.fetch_sub(1, SeqCst);
                drop(g);
            }
        }
        seen = s.epoch.load(SeqCst);
        if s.stop.load(SeqCst) {
            return;
        }
        // SAFETY: the caller set `job` before raising `epoch` and clears it only after this
        // worker counts itself done.
        let job = unsafe { *s.job.get() };
        if let Some(f) = job {
            // SAFETY: the job outlives this use (the caller waits for `done`).
            let f = unsafe { &*f };
            if let Err(p) = catch_unwind(AssertUnwindSafe(|| take_tasks(s, f))) {
                *s.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
            }
        }
        s.done.fetch_add(1, SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::Team;
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};

    #[test]
    fn a_team_runs_every_task_once_job_after_job() {
        for threads in 1..=3 {
            let team = Team::new(threads);
            assert_eq!(team.threads(), threads);
            for tasks in [0, 1, 2, 5, 17] {
                let counts: Vec<AtomicUsize> = (0..tasks).map(|_| AtomicUsize::new(0)).collect();
                for _ in 0..50 {
                    team.run(tasks, &|k| {
                        counts[k].fetch_add(1, SeqCst);
                    });
                }
                assert!(
                    counts.iter().all(|c| c.load(SeqCst) == 50),
                    "{threads} threads"
                );
            }
        }
    }

    #[test]
    fn a_panic_in_a_task_reaches_the_caller_and_the_team_goes_on() {
        let team = Team::new(2);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(4, &|k| {
                if k == 3 {
                    panic!("task 3");
                }
            })
        }));
        assert!(r.is_err());
        let n = AtomicUsize::new(0);
        team.run(4, &|_| {
            n.fetch_add(1, SeqCst);
        });
        assert_eq!(n.load(SeqCst), 4);
    }
}
