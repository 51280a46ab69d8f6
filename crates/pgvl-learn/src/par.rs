//! Parallel loops over a fixed number of tasks, for the kernels that run many short parallel
//! regions per training step.
//!
//! [`for_each`] and [`map`] run tasks `0..n`. Inside a [`team`] (opened by the training loops)
//! they run on the calling thread and helper threads that the team keeps waiting between
//! regions: each thread first takes a contiguous share of the tasks (the same share in every
//! region, so a thread finds its part of the data in its own cache), then takes what another
//! thread has not started. A helper spins between regions (without the `pause` instruction,
//! which makes a virtual machine's hypervisor take the core away) and sleeps after
//! [`SPIN`] without work, so a short serial stretch between two regions costs no wake-up. Outside a
//! team, or called from inside a task, the loops are rayon's.
//!
//! Which thread runs a task never changes what it computes: callers give every task its own
//! output and combine the tasks' results in task order, so results are the same bits on any
//! thread count, in a team or not.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Mutex};
use std::thread::Thread;
use std::time::{Duration, Instant};

use rayon::prelude::*;

/// How long a helper spins without work before it sleeps.
const SPIN: Duration = Duration::from_micros(200);

/// Bits of a cursor's task index and end; a region of more tasks runs through rayon.
const IDX_BITS: u32 = 20;
const IDX_MASK: u64 = (1 << IDX_BITS) - 1;
/// Bits of a region's generation in a cursor.
const GEN_MASK: u64 = (1 << (64 - 2 * IDX_BITS)) - 1;

/// `(generation, next task, end)` in one word, so that a claim checks all three at once.
fn pack(g: u64, i: u64, end: u64) -> u64 {
    (g << (2 * IDX_BITS)) | (i << IDX_BITS) | end
}

fn unpack(c: u64) -> (u64, u64, u64) {
    (c >> (2 * IDX_BITS), (c >> IDX_BITS) & IDX_MASK, c & IDX_MASK)
}

/// A cursor on its own cache line.
#[repr(align(128))]
struct Cursor(AtomicU64);

/// The task of the open region: a type-erased `&(dyn Fn(usize) + Sync)`.
type TaskRef<'a> = &'a (dyn Fn(usize) + Sync);

struct Shared {
    /// The last region's generation (0: none yet).
    generation: AtomicU64,
    /// Each thread's next task and end in the open region.
    cursors: Vec<Cursor>,
    /// Points at the open region's `TaskRef`.
    task: AtomicPtr<()>,
    /// Tasks of the open region finished.
    done: AtomicUsize,
    stop: AtomicBool,
    /// Helpers about to sleep or sleeping.
    sleepers: AtomicUsize,
    /// The helpers' threads, to wake.
    threads: Mutex<Vec<Thread>>,
    /// The first panic of a task in the open region, raised again on the calling thread.
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

impl Shared {
    /// Claims and runs tasks of region `g` from thread `t`'s cursor; false when none is left.
    fn run_from(&self, t: usize, g: u64) -> bool {
        let cursor = &self.cursors[t].0;
        let mut ran = false;
        loop {
            let c = cursor.load(SeqCst);
            let (cg, i, end) = unpack(c);
            if cg != g || i >= end {
                return ran;
            }
            if cursor.compare_exchange(c, pack(g, i + 1, end), SeqCst, SeqCst).is_ok() {
                // SAFETY: the claim succeeded in region `g`, which does not end (and its task
                // reference stays alive) until this task is counted done below.
                let f = unsafe { &*(self.task.load(SeqCst) as *const TaskRef<'_>) };
                if let Err(payload) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(i as usize)))
                {
                    self.panic.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert(payload);
                }
                self.done.fetch_add(1, SeqCst);
                ran = true;
            }
        }
    }

    /// Thread `t`'s share of region `g`, then whatever the others have not started.
    fn work(&self, t: usize, g: u64) {
        let n = self.cursors.len();
        self.run_from(t, g);
        for k in 1..n {
            self.run_from((t + k) % n, g);
        }
    }

    fn wake(&self) {
        if self.sleepers.load(SeqCst) > 0 {
            for th in self.threads.lock().unwrap_or_else(|e| e.into_inner()).iter() {
                th.unpark();
            }
        }
    }
}

/// Threads of the pools that run training loops now (see [`claim`]).
static TRAINING: AtomicUsize = AtomicUsize::new(0);

/// Counts this pool's threads as training until dropped.
pub(crate) struct Claim(usize);

/// Counts the current pool's threads among those training now: a [`team`] opens only while these
/// are no more than the machine's cores, since a helper that spins on a core another pool needs
/// slows both.
pub(crate) fn claim() -> Claim {
    claim_threads(rayon::current_num_threads())
}

/// Counts `n` threads as training until dropped.
fn claim_threads(n: usize) -> Claim {
    TRAINING.fetch_add(n, SeqCst);
    Claim(n)
}

impl Drop for Claim {
    fn drop(&mut self) {
        TRAINING.fetch_sub(self.0, SeqCst);
    }
}

thread_local! {
    /// The team this thread leads, if any.
    static TEAM: RefCell<Option<Arc<Shared>>> = const { RefCell::new(None) };
    /// Whether this thread is inside one of its team's regions.
    static IN_REGION: Cell<bool> = const { Cell::new(false) };
}

/// Keeps a team open on this thread until dropped.
pub(crate) struct TeamGuard(Option<Arc<Shared>>);

/// Opens a team of this thread and `rayon::current_num_threads() − 1` helpers, taken from the
/// current rayon pool for as long as the guard lives; nothing if this thread already leads one,
/// is not one of a rayon pool's threads (so that its own rayon loops never wait for a thread a
/// team holds), the pool has one thread, or the training pools (see [`claim`]) have more threads
/// than the machine has cores.
pub(crate) fn team() -> TeamGuard {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if TRAINING.load(SeqCst) > cores {
        return TeamGuard(None);
    }
    open()
}

/// A team whatever the training pools are (the tests' way to be sure one opens).
#[cfg(test)]
pub(crate) fn team_always() -> TeamGuard {
    let guard = open();
    assert!(rayon::current_num_threads() < 2 || guard.0.is_some(), "a team opened");
    guard
}

/// [`team`] without the check of the training pools.
fn open() -> TeamGuard {
    let threads = rayon::current_num_threads();
    if threads < 2 || rayon::current_thread_index().is_none() || TEAM.with(|t| t.borrow().is_some()) {
        return TeamGuard(None);
    }
    let shared = Arc::new(Shared {
        generation: AtomicU64::new(0),
        cursors: (0..threads).map(|_| Cursor(AtomicU64::new(0))).collect(),
        task: AtomicPtr::new(std::ptr::null_mut()),
        done: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
        sleepers: AtomicUsize::new(0),
        threads: Mutex::new(Vec::new()),
        panic: Mutex::new(None),
    });
    for t in 1..threads {
        let s = Arc::clone(&shared);
        rayon::spawn(move || helper(&s, t));
    }
    TEAM.with(|team| *team.borrow_mut() = Some(Arc::clone(&shared)));
    TeamGuard(Some(shared))
}

impl Drop for TeamGuard {
    fn drop(&mut self) {
        if let Some(s) = self.0.take() {
            TEAM.with(|t| *t.borrow_mut() = None);
            s.stop.store(true, SeqCst);
            for th in s.threads.lock().unwrap_or_else(|e| e.into_inner()).iter() {
                th.unpark();
            }
        }
    }
}

/// A helper's life: run the regions it sees until the team stops.
fn helper(s: &Shared, t: usize) {
    s.threads.lock().unwrap_or_else(|e| e.into_inner()).push(std::thread::current());
    let mut seen = s.generation.load(SeqCst);
    if seen != 0 {
        s.work(t, seen);
    }
    let mut idle = Instant::now();
    let mut polls = 0u32;
    while !s.stop.load(SeqCst) {
        let g = s.generation.load(SeqCst);
        if g != seen {
            seen = g;
            s.work(t, g);
            idle = Instant::now();
            continue;
        }
        polls = polls.wrapping_add(1);
        if polls.is_multiple_of(256) && idle.elapsed() > SPIN {
            s.sleepers.fetch_add(1, SeqCst);
            if s.generation.load(SeqCst) == seen && !s.stop.load(SeqCst) {
                std::thread::park_timeout(Duration::from_millis(10));
            }
            s.sleepers.fetch_sub(1, SeqCst);
            idle = Instant::now();
        }
    }
}

/// Runs `f(0) … f(n − 1)` in parallel; returns when all have.
pub(crate) fn for_each(n: usize, f: impl Fn(usize) + Sync) {
    if n == 0 {
        return;
    }
    let team = if n > 1 && (n as u64) < IDX_MASK && !IN_REGION.with(Cell::get) {
        TEAM.with(|t| t.borrow().clone())
    } else {
        None
    };
    let Some(s) = team else {
        if n == 1 {
            f(0);
        } else {
            (0..n).into_par_iter().for_each(&f);
        }
        return;
    };
    let task: TaskRef<'_> = &f;
    let threads = s.cursors.len();
    let g = (s.generation.load(SeqCst) % GEN_MASK) + 1;
    s.done.store(0, SeqCst);
    s.task.store(&task as *const TaskRef<'_> as *mut (), SeqCst);
    for (t, c) in s.cursors.iter().enumerate() {
        let (lo, hi) = (t * n / threads, (t + 1) * n / threads);
        c.0.store(pack(g, lo as u64, hi as u64), SeqCst);
    }
    s.generation.store(g, SeqCst);
    s.wake();
    IN_REGION.with(|r| r.set(true));
    s.work(0, g);
    let start = Instant::now();
    while s.done.load(SeqCst) < n {
        // A helper that was descheduled mid-task: give its core back after a while.
        if start.elapsed() > SPIN {
            std::thread::yield_now();
        }
    }
    IN_REGION.with(|r| r.set(false));
    if let Some(payload) = s.panic.lock().unwrap_or_else(|e| e.into_inner()).take() {
        std::panic::resume_unwind(payload);
    }
}

/// `[f(0), …, f(n − 1)]`, computed in parallel.
pub(crate) fn map<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(n);
    let slots = SharedMut::new(out.spare_capacity_mut());
    for_each(n, |i| {
        // SAFETY: every task writes its own slot once.
        unsafe { slots.at(i).write(f(i)) };
    });
    // SAFETY: all n slots were written above (a task's panic is raised again before this).
    unsafe { out.set_len(n) };
    out
}

/// A mutable slice that parallel tasks share, each writing only its own elements.
pub(crate) struct SharedMut<'a, T> {
    ptr: *mut T,
    len: usize,
    _slice: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: tasks write disjoint elements (the callers' contract, see `at` and `range`).
unsafe impl<T: Send> Send for SharedMut<'_, T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SharedMut<'_, T> {}

impl<'a, T> SharedMut<'a, T> {
    /// Shares `v`.
    pub(crate) fn new(v: &'a mut [T]) -> Self {
        Self { ptr: v.as_mut_ptr(), len: v.len(), _slice: std::marker::PhantomData }
    }

    /// Element `i`.
    ///
    /// # Safety
    /// No other task may use element `i` meanwhile.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn at(&self, i: usize) -> &mut T {
        assert!(i < self.len, "index in bounds");
        // SAFETY: in bounds; exclusive by the caller's contract.
        unsafe { &mut *self.ptr.add(i) }
    }

    /// Elements `start .. start + len`.
    ///
    /// # Safety
    /// No other task may use these elements meanwhile.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn range(&self, start: usize, len: usize) -> &mut [T] {
        assert!(start + len <= self.len, "range in bounds");
        // SAFETY: in bounds; exclusive by the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(start), len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool").install(f)
    }

    #[test]
    fn a_team_runs_every_task_once_in_order_of_results() {
        for threads in [1, 2, 3] {
            let out = in_pool(threads, || {
                let _team = team_always();
                let mut all = Vec::new();
                for n in [0, 1, 2, 3, 7, 64, 1000] {
                    let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
                    for_each(n, |i| {
                        hits[i].fetch_add(1, SeqCst);
                    });
                    assert!(hits.iter().all(|h| h.load(SeqCst) == 1), "{n} tasks on {threads} threads");
                    all.push(map(n, |i| i * i));
                }
                all
            });
            for v in out {
                assert!(v.iter().enumerate().all(|(i, &x)| x == i * i));
            }
        }
    }

    #[test]
    fn nested_loops_run_and_a_tasks_panic_reaches_the_caller() {
        in_pool(2, || {
            let _team = team_always();
            let sums = map(4, |i| map(5, |j| i * 10 + j).iter().sum::<usize>());
            assert_eq!(sums, vec![10, 60, 110, 160]);
            let caught = std::panic::catch_unwind(|| {
                for_each(8, |i| {
                    if i == 7 {
                        panic!("task 7");
                    }
                })
            });
            assert!(caught.is_err(), "the panic of a task is raised again");
            // The team still works after it.
            assert_eq!(map(3, |i| i + 1), vec![1, 2, 3]);
        });
    }

    #[test]
    fn no_team_opens_while_the_training_pools_hold_more_threads_than_cores() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        in_pool(2, || {
            let claim = claim_threads(cores + 1);
            assert!(team().0.is_none(), "more training threads than cores: no team");
            assert_eq!(map(4, |i| i), vec![0, 1, 2, 3], "the loops run on rayon");
            drop(claim);
            // Tests beside this one may be training; with none, the team opens again.
            if TRAINING.load(SeqCst) + 2 <= cores {
                assert!(team().0.is_some(), "the cores are free again");
            }
        });
    }

    #[test]
    fn outside_a_pool_no_team_opens_and_the_loops_still_run() {
        let guard = team();
        assert!(guard.0.is_none());
        assert_eq!(map(5, |i| 2 * i), vec![0, 2, 4, 6, 8]);
    }
}
