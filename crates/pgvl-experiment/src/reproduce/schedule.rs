//! The stage scheduler of `pgvl reproduce`: tasks with dependencies, run up to a number of
//! workers at once, highest priority first among the ready ones, each on a rayon pool of its
//! own whose size the scheduler chooses.

use std::sync::{Condvar, Mutex};

use crate::{ExperimentError, Result};

/// One task: the tasks it waits for, its rank among ready tasks, and its work, which is given
/// the number of threads of the rayon pool it runs on.
pub(crate) struct Task<'a, T> {
    /// Indices (into the same list) of the tasks that must finish first.
    pub(crate) after: Vec<usize>,
    /// Among the tasks ready to start, the highest goes first (ties: the lower index).
    pub(crate) priority: u32,
    /// The work; its argument is the size of the pool it runs on.
    pub(crate) work: Box<dyn FnOnce(usize) -> Result<T> + Send + 'a>,
}

/// Runs the tasks that are `Some` (a `None` is already done and counts as finished), up to
/// `workers` at once, a task starting once every task it comes `after` has finished. A task
/// gets a pool of `threads` when others wait for it (so that the critical path gets every core)
/// or when it starts with nothing else running or ready; one thread otherwise (two tasks on one
/// thread each use two cores better than one task on two). After a failure no new task starts;
/// the running ones finish. Returns each task's result by index, `None` for the tasks that were
/// done already or never started.
pub(crate) fn run<T: Send>(
    tasks: Vec<Option<Task<'_, T>>>,
    workers: usize,
    threads: usize,
) -> Vec<Option<Result<T>>> {
    struct State<'a, T> {
        todo: Vec<(usize, Task<'a, T>)>,
        done: Vec<bool>,
        running: usize,
        failed: bool,
        results: Vec<Option<Result<T>>>,
    }
    let n = tasks.len();
    let done = tasks.iter().map(Option::is_none).collect();
    let todo: Vec<(usize, Task<'_, T>)> =
        tasks.into_iter().enumerate().filter_map(|(i, t)| t.map(|t| (i, t))).collect();
    let workers = workers.clamp(1, todo.len().max(1));
    let results = (0..n).map(|_| None).collect();
    let state = Mutex::new(State { todo, done, running: 0, failed: false, results });
    let ready = Condvar::new();
    let ready_now = |st: &State<'_, T>| -> Vec<usize> {
        (0..st.todo.len()).filter(|&k| st.todo[k].1.after.iter().all(|&a| st.done[a])).collect()
    };
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    let mut st = state.lock().expect("scheduler lock");
                    let (i, task) = loop {
                        if st.failed || st.todo.is_empty() {
                            return;
                        }
                        let next = ready_now(&st)
                            .into_iter()
                            .max_by_key(|&k| (st.todo[k].1.priority, std::cmp::Reverse(st.todo[k].0)));
                        match next {
                            Some(k) => break st.todo.remove(k),
                            None => st = ready.wait(st).expect("scheduler lock"),
                        }
                    };
                    let upstream = st.todo.iter().any(|(_, t)| t.after.contains(&i));
                    let alone = st.running == 0 && ready_now(&st).is_empty();
                    let pool_threads = if upstream || alone { threads.max(1) } else { 1 };
                    st.running += 1;
                    drop(st);
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(pool_threads)
                        .start_handler(|_| pgvl_learn::flush_denormals())
                        .build();
                    // A panicking task counts as failed, so that the waiting workers wake and end.
                    let result = match pool {
                        Ok(pool) => std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            pool.install(|| (task.work)(pool_threads))
                        }))
                        .unwrap_or_else(|_| Err(ExperimentError::Panicked)),
                        Err(e) => Err(ExperimentError::ThreadPool { message: e.to_string() }),
                    };
                    let mut st = state.lock().expect("scheduler lock");
                    st.running -= 1;
                    match &result {
                        Ok(_) => st.done[i] = true,
                        Err(_) => st.failed = true,
                    }
                    st.results[i] = Some(result);
                    drop(st);
                    ready.notify_all();
                }
            });
        }
    });
    state.into_inner().expect("scheduler lock").results
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// What each task saw: when it started and ended, its pool size and rayon's.
    #[derive(Debug, Clone, Copy)]
    struct Seen {
        start: Instant,
        end: Instant,
        threads: usize,
        rayon: usize,
    }

    fn task<'a>(after: &[usize], priority: u32, ms: u64, fail: bool) -> Option<Task<'a, Seen>> {
        Some(Task {
            after: after.to_vec(),
            priority,
            work: Box::new(move |threads| {
                let start = Instant::now();
                std::thread::sleep(Duration::from_millis(ms));
                if fail {
                    return Err(ExperimentError::input("task failed"));
                }
                Ok(Seen { start, end: Instant::now(), threads, rayon: rayon::current_num_threads() })
            }),
        })
    }

    fn seen(r: &[Option<Result<Seen>>], i: usize) -> Seen {
        *r[i].as_ref().expect("ran").as_ref().expect("succeeded")
    }

    #[test]
    fn dependencies_wait_and_upstream_tasks_get_every_thread() {
        // 0 and 1 first (upstream), 2 and 3 after both, 4 independent.
        let tasks = vec![
            task(&[], 6, 30, false),
            task(&[], 5, 30, false),
            task(&[0, 1], 4, 20, false),
            task(&[0], 3, 20, false),
            task(&[], 2, 20, false),
        ];
        let r = run(tasks, 2, 3);
        for (t, deps) in [(2, [0, 1].as_slice()), (3, &[0])] {
            for &d in deps {
                assert!(seen(&r, t).start >= seen(&r, d).end, "task {t} started before {d} ended");
            }
        }
        for i in 0..5 {
            assert_eq!(seen(&r, i).rayon, seen(&r, i).threads, "task {i} runs on the pool it was given");
        }
        assert_eq!((seen(&r, 0).threads, seen(&r, 1).threads), (3, 3), "others wait for 0 and 1");
        assert_eq!(seen(&r, 2).threads, 1, "2 starts beside 3 or 4");
    }

    #[test]
    fn one_worker_takes_the_highest_priority_first_and_a_lone_task_every_thread() {
        let tasks = vec![task(&[], 1, 5, false), task(&[], 3, 5, false), task(&[], 2, 5, false)];
        let r = run(tasks, 1, 2);
        let (a, b, c) = (seen(&r, 0), seen(&r, 1), seen(&r, 2));
        assert!(b.end <= c.start && c.end <= a.start, "order by priority: 1, 2, 0");
        assert_eq!(a.threads, 2, "the last task starts alone");
    }

    #[test]
    fn a_panicking_task_fails_without_hanging_the_others() {
        let mut tasks = vec![task(&[], 1, 5, false), task(&[], 1, 20, false)];
        tasks.push(Some(Task { after: vec![], priority: 9, work: Box::new(|_| panic!("boom")) }));
        let r = run(tasks, 2, 2);
        assert!(matches!(r[2], Some(Err(_))), "the panic is an error");
    }

    #[test]
    fn done_tasks_are_skipped_and_a_failure_stops_new_starts() {
        let tasks = vec![None, task(&[0], 5, 5, true), task(&[1], 4, 5, false), task(&[], 1, 5, false)];
        let r = run(tasks, 1, 2);
        assert!(r[0].is_none(), "done before");
        assert!(matches!(r[1], Some(Err(_))), "ran after the done task and failed");
        assert!(r[2].is_none() && r[3].is_none(), "nothing starts after a failure");
    }
}
