//! What a running pipeline tells its caller.

use super::*;

/// What a running pipeline tells its caller: log lines and progress. `()` tells nothing.
pub trait Observer: Sync {
    /// A line about the pipeline (a stage starting).
    fn log(&self, line: &str);
    /// Progress of dataset generation.
    fn generation(&self) -> Box<dyn pgvl_data::Progress + '_>;
    /// Progress of one training stage (called on the stage's thread; several may be alive).
    fn training(&self) -> Box<dyn TrainProgress + '_>;
}

impl Observer for () {
    fn log(&self, _line: &str) {}
    fn generation(&self) -> Box<dyn pgvl_data::Progress + '_> {
        Box::new(())
    }
    fn training(&self) -> Box<dyn TrainProgress + '_> {
        Box::new(())
    }
}
