//! Training tasks on given rows, for the training benchmark.

use super::*;

/// The E2E visuomotor task on given training rows (benchmark).
pub(crate) fn bench_demo_task<'a>(
    set: &'a EpisodeSet,
    rows: Vec<usize>,
    x_stats: &'a Stats,
    actions: Actions,
) -> impl Task<Visuomotor> + 'a {
    ImageTask(DemoTask { set, rows: [rows, vec![]], x_stats, actions, latents: None })
}
