//! Where commands write: the library's output-path rule and staging
//! (`pgvl_experiment::out`), used by every command with an `--out`.

pub(crate) use pgvl_experiment::fs::{move_into_place, partial_dir, write_atomic};
pub(crate) use pgvl_experiment::out::{FolderKind, OutKind, OutPath, Staging, write_marker};
