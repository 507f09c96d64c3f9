//! `train.csv`, the training log: one row per finished training episode. The row type is
//! shared by the training loop that writes it and the report that reads it, so this module
//! needs nothing of the training code.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::Termination;

/// The training log's file name, in a run's (or its checkpoint's) directory.
pub const TRAIN_CSV: &str = "train.csv";

/// One finished training episode (a row of `train.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainEpisode {
    pub episode: u64,
    pub end_step: u64,
    pub length: u32,
    /// The return the learner saw (shaped for hybrid agents) ...
    pub episode_return: f64,
    /// ... and the environment's.
    pub env_return: f64,
    pub termination: Option<Termination>,
    /// Mean TD loss of the training phases that finished since the previous episode ended
    /// (empty before learning starts, and in logs written before this column existed).
    #[serde(default)]
    pub loss: Option<f32>,
    /// Mean LLM score (0..10) of the episode's scored steps (shaped training only; a step that
    /// ends the episode is not scored; absent in logs written before this column existed).
    #[serde(default)]
    pub llm_score: Option<f64>,
    /// No other vehicle came near the ego in any step (the demand ran out, or never reached
    /// the ego's road; absent in logs written before this column existed).
    #[serde(default)]
    pub alone: Option<bool>,
}

/// A `train.csv` that cannot be read, or a row of it that is not a training episode.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {detail}")]
pub struct TrainLogError {
    pub path: PathBuf,
    pub detail: String,
}

fn log_error(path: &Path, detail: String) -> TrainLogError {
    TrainLogError {
        path: path.to_path_buf(),
        detail,
    }
}

/// Reads a `train.csv`.
pub fn read_train_csv(path: &Path) -> Result<Vec<TrainEpisode>, TrainLogError> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| log_error(path, format!("cannot read the training log: {e}")))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.map_err(|e| log_error(path, format!("row {}: not a training episode: {e}", i + 1)))
        })
        .collect()
}

/// Writes `train.csv` with `rows`, atomically.
pub fn write_train_csv(path: &Path, rows: &[TrainEpisode]) -> std::io::Result<()> {
    crate::fsutil::write_csv(path, rows)
}
