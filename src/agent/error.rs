//! The training error of the agent layer: what stops a training run (the environment, the
//! learner, the log, a checkpoint, the reward shaper), below every module that trains, so none
//! of them depends on the training loop for it.

use std::path::PathBuf;

use super::dqn::DqnError;
use crate::env::EnvError;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Dqn(#[from] DqnError),
    #[error(transparent)]
    Sb3(#[from] Sb3Error),
    #[error(transparent)]
    Log(#[from] super::train_log::TrainLogError),
    #[error("{path}: {detail}")]
    Checkpoint { path: PathBuf, detail: String },
    /// The reward shaper failed (the LLM, after its retries); the checkpoint was saved.
    #[error("{detail}; stopped at step {steps}{}", checkpoint.as_ref().map(|d| format!(", checkpoint saved in {}", d.display())).unwrap_or_default())]
    Shaper {
        detail: String,
        steps: u64,
        checkpoint: Option<PathBuf>,
    },
    /// The simulation failed (SUMO died, ...); the checkpoint was saved.
    #[error("{detail}; stopped at step {steps}{}", checkpoint.as_ref().map(|d| format!(", checkpoint saved in {}", d.display())).unwrap_or_default())]
    Simulation {
        detail: String,
        steps: u64,
        checkpoint: Option<PathBuf>,
    },
    #[error("{0}")]
    Other(String),
}

pub type Result<T> = std::result::Result<T, TrainError>;

/// An SB3 model zip that cannot be imported: the file and what is wrong with it. Defined
/// here, not in `sb3`, so that this module depends on none that trains or imports.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {detail}")]
pub struct Sb3Error {
    pub path: PathBuf,
    pub detail: String,
}
