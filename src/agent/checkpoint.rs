//! Checkpoints: the weights (`model.safetensors`) and their description (`model.json`),
//! written atomically during and after training, read back to evaluate or resume; and the
//! rows of `train.csv` a resumed run keeps.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::dqn::{Dqn, DqnConfig};
use super::error::{Result, TrainError};
use super::train_log::{read_train_csv, write_train_csv, TrainEpisode, TRAIN_CSV};
use crate::env::config::ObservationConfig;
use crate::env::ObsMode;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    pub format: u32,
    pub config: DqnConfig,
    pub steps: u64,
    pub total_steps: u64,
    pub gradient_steps: u64,
    pub episodes: u64,
    pub obs_mode: ObsMode,
    pub train_net: String,
    /// Rows of `train.csv` this checkpoint covers (absent in older checkpoints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub logged_episodes: Option<u64>,
    /// The agent that trained it (`rl`, `shaped`; absent in older and imported checkpoints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<String>,
    /// The shaping scheme (shaped agent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheme: Option<super::shaping::Scheme>,
    /// Environments trained on at once (`--envs`; absent in older checkpoints: 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub envs: Option<u64>,
    /// Episodes begun in each environment, so that a resume continues the training seeds
    /// where this checkpoint left them (absent in older checkpoints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_episodes: Option<Vec<u64>>,
    /// The shaping LLM's settings by name (model, URL, reading mode, decoding, constraint;
    /// older checkpoints also the prompts' path), which a resume must repeat (shaped agent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub llm: Option<std::collections::BTreeMap<String, String>>,
    /// Every setting that determines training, by its dotted name in `config.toml` (the
    /// network as `train_net_sha256`), which a resume must repeat (absent in older
    /// checkpoints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings: Option<std::collections::BTreeMap<String, String>>,
}

impl CheckpointMeta {
    /// The description of a learner with `config` that has not trained yet (every count 0,
    /// nothing optional recorded); callers set what they know.
    pub fn new(config: DqnConfig, obs_mode: ObsMode, train_net: String) -> Self {
        CheckpointMeta {
            format: CHECKPOINT_FORMAT,
            config,
            steps: 0,
            total_steps: 0,
            gradient_steps: 0,
            episodes: 0,
            obs_mode,
            train_net,
            logged_episodes: None,
            agent: None,
            scheme: None,
            envs: None,
            env_episodes: None,
            llm: None,
            settings: None,
        }
    }
}

pub const CHECKPOINT_FORMAT: u32 = 1;
pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const META_FILE: &str = "model.json";
/// The snapshots a training chooses its policy among (`dqn.select_candidates`), each a
/// weights file with its own description, named by the step it was planned at.
pub const CANDIDATES_DIR: &str = "candidates";
/// The chosen policy, a copy of one candidate; what evaluating the run's directory reads.
pub const POLICY_FILE: &str = "policy.safetensors";

/// Where the snapshot planned at `step` is kept in the run directory `dir`.
pub fn candidate_path(dir: &Path, step: u64) -> PathBuf {
    dir.join(CANDIDATES_DIR)
        .join(format!("step-{step}.safetensors"))
}

/// Saves a checkpoint: the weights with their metadata inside (one file, renamed at once:
/// the unit a resume trusts), then `model.json`, a copy of that metadata for people and tools.
pub fn save_checkpoint(dir: &Path, dqn: &Dqn, meta: &CheckpointMeta) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::Checkpoint {
        path: dir.to_path_buf(),
        detail: e.to_string(),
    })?;
    let json = serde_json::to_string_pretty(meta).map_err(|e| TrainError::Other(e.to_string()))?;
    dqn.save_weights_with(&dir.join(WEIGHTS_FILE), Some(json.as_bytes()))?;
    crate::fsutil::write_atomic(&dir.join(META_FILE), json.as_bytes()).map_err(|e| {
        TrainError::Checkpoint {
            path: dir.join(META_FILE),
            detail: e.to_string(),
        }
    })
}

/// The metadata stored inside a weights file by [`save_checkpoint`]: `None` for weights
/// without it (older checkpoints) or no weights file.
pub fn meta_in_weights(weights: &Path) -> Result<Option<CheckpointMeta>> {
    if !weights.is_file() {
        return Ok(None);
    }
    let bad = |detail: String| TrainError::Checkpoint {
        path: weights.to_path_buf(),
        detail,
    };
    let tensors = candle_core::safetensors::load(weights, &candle_core::Device::Cpu)
        .map_err(|e| bad(format!("not a readable safetensors file: {e}")))?;
    let Some(t) = tensors.get(crate::agent::dqn::META_TENSOR) else {
        return Ok(None);
    };
    let bytes = t.to_vec1::<u8>().map_err(|e| {
        bad(format!(
            "its {} tensor is not bytes: {e}",
            crate::agent::dqn::META_TENSOR
        ))
    })?;
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|e| bad(format!("its checkpoint description is not valid: {e}")))
}

/// Reads a checkpoint's metadata, checking it is one of ours. Where the weights carry a
/// newer description than `model.json` (a kill between renaming the two leaves the
/// checkpoint before's `model.json`), the weights' own is used: nothing is described as an
/// earlier step than it is.
pub fn read_meta(dir_or_file: &Path) -> Result<(PathBuf, CheckpointMeta)> {
    let dir = if dir_or_file.is_dir() {
        dir_or_file.to_path_buf()
    } else {
        dir_or_file.parent().unwrap_or(Path::new(".")).to_path_buf()
    };
    let meta_path = dir.join(META_FILE);
    let own = meta_in_weights(&dir.join(WEIGHTS_FILE))?;
    // The weights file is the checkpoint (it carries its own description); `model.json` is
    // a copy, missing where a run stopped between the first checkpoint's two renames.
    let mut meta = match (&own, meta_path.is_file()) {
        (Some(own), false) => own.clone(),
        _ => read_meta_json(&meta_path)?,
    };
    if let Some(own) = own {
        if own.steps > meta.steps {
            tracing::warn!(
                "{} describes step {}, but {} holds step {} (a run stopped between writing \
                 them); using the weights' own description",
                meta_path.display(),
                meta.steps,
                WEIGHTS_FILE,
                own.steps
            );
            meta = own;
        }
    }
    check_meta(&meta, &meta_path)?;
    Ok((dir, meta))
}

/// A description read from `path` is one this build can load: its format, and a
/// configuration within limits (checked before any network or buffer is sized from it).
fn check_meta(meta: &CheckpointMeta, path: &Path) -> Result<()> {
    if meta.format != CHECKPOINT_FORMAT {
        return Err(TrainError::Checkpoint {
            path: path.to_path_buf(),
            detail: format!(
                "format {} (this build reads format {CHECKPOINT_FORMAT})",
                meta.format
            ),
        });
    }
    meta.config.validate().map_err(|e| TrainError::Checkpoint {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })
}

fn read_meta_json(meta_path: &Path) -> Result<CheckpointMeta> {
    let text = std::fs::read_to_string(meta_path).map_err(|e| TrainError::Checkpoint {
        path: meta_path.to_path_buf(),
        detail: format!("cannot read the checkpoint metadata: {e}"),
    })?;
    serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint {
        path: meta_path.to_path_buf(),
        detail: format!("not a valid checkpoint description: {e}"),
    })
}

/// Whether `dir` holds a checkpoint: `model.json`, or weights that carry their own
/// description (the state a kill between the first checkpoint's two renames leaves).
pub fn has_checkpoint(dir: &Path) -> bool {
    dir.join(META_FILE).is_file() || matches!(meta_in_weights(&dir.join(WEIGHTS_FILE)), Ok(Some(_)))
}

/// Whether a model described by `meta` takes what `obs` observes: the same mode and width.
fn check_fits(meta: &CheckpointMeta, obs: &ObservationConfig, path: PathBuf) -> Result<()> {
    let detail = if meta.obs_mode != obs.mode {
        format!(
            "trained with observation mode {:?}, but this run uses {:?} (pass --obs-mode)",
            meta.obs_mode, obs.mode
        )
    } else if meta.config.obs_dim != obs.width() {
        format!(
            "takes {} observed values, but this run observes {} (`[observation] kinematics` \
             in the env config: 16 with it, 4 without)",
            meta.config.obs_dim,
            obs.width()
        )
    } else {
        return Ok(());
    };
    Err(TrainError::Checkpoint { path, detail })
}

/// Loads a checkpoint into a fresh learner, checking it fits the observation `obs`.
pub fn load_checkpoint(
    dir_or_file: &Path,
    obs: &ObservationConfig,
) -> Result<(Dqn, CheckpointMeta)> {
    let (dir, meta) = read_meta(dir_or_file)?;
    check_fits(&meta, obs, dir.join(META_FILE))?;
    let mut dqn = Dqn::new(meta.config.clone())?;
    dqn.load_weights(&dir.join(WEIGHTS_FILE))?;
    dqn.resume_at(meta.steps, meta.gradient_steps);
    Ok((dqn, meta))
}

/// The policy `path` names, for evaluation: a weights file as it is (a checkpoint's, a
/// candidate, the chosen policy); a run directory's chosen policy where its training chose
/// one ([`POLICY_FILE`]), else its checkpoint. A weights file without its own description is
/// described by the `model.json` beside it.
pub fn load_policy(path: &Path, obs: &ObservationConfig) -> Result<Dqn> {
    let weights = match path.is_dir() {
        true if path.join(POLICY_FILE).is_file() => path.join(POLICY_FILE),
        true => path.join(WEIGHTS_FILE),
        false => path.to_path_buf(),
    };
    // A training's own weights are described by `model.json` beside them (checked, and
    // named in every error) unless a kill left only the weights' copy; a chosen policy or a
    // snapshot by its own description alone.
    let meta = match meta_in_weights(&weights)? {
        Some(meta) if weights.file_name() != Some(std::ffi::OsStr::new(WEIGHTS_FILE)) => {
            check_meta(&meta, &weights)?;
            meta
        }
        _ => read_meta(&weights)?.1,
    };
    check_fits(&meta, obs, weights.clone())?;
    let mut dqn = Dqn::new(meta.config.clone())?;
    dqn.load_weights(&weights)?;
    dqn.resume_at(meta.steps, meta.gradient_steps);
    Ok(dqn)
}

/// Where and how often to checkpoint.
#[derive(Debug, Clone)]
pub struct CheckpointPlan {
    pub dir: PathBuf,
    pub every: u64,
    pub meta: CheckpointMeta,
    /// Keep `train.csv` in `dir` in step with the checkpoints (each save rewrites it with every
    /// row so far, before the metadata that says how many rows it covers).
    pub train_csv: bool,
    /// The rows of earlier processes, from [`resumed_rows`]; the log continues after them.
    pub earlier: Vec<TrainEpisode>,
}

impl CheckpointPlan {
    /// Saves `dqn` with the metadata brought up to date (`episodes` ended so far; `rows`, the
    /// log so far) and, with `train_csv`, the episode log first: a kill after it leaves a log
    /// with rows the older checkpoint does not cover, which a resume drops.
    pub(super) fn save(
        &mut self,
        dqn: &Dqn,
        (episodes, started): (u64, Vec<u64>),
        rows: &[TrainEpisode],
    ) -> Result<()> {
        self.meta.steps = dqn.steps();
        self.meta.gradient_steps = dqn.gradient_steps();
        self.meta.episodes = episodes;
        self.meta.env_episodes = (!started.is_empty()).then_some(started);
        self.meta.logged_episodes = Some(rows.len() as u64);
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::Checkpoint {
            path: self.dir.clone(),
            detail: e.to_string(),
        })?;
        if self.train_csv {
            let path = self.dir.join(TRAIN_CSV);
            write_train_csv(&path, rows).map_err(|e| TrainError::Checkpoint {
                path,
                detail: e.to_string(),
            })?;
        }
        save_checkpoint(&self.dir, dqn, &self.meta)
    }

    /// [`CheckpointPlan::save`] at the end of a stretch of steps from `from` that reached a
    /// multiple of `every`, unless that is the end of training (which saves anyway). The
    /// episode counts are asked for only when a checkpoint is due (every stretch asks).
    pub(super) fn save_if_due(
        &mut self,
        dqn: &Dqn,
        (from, total): (u64, u64),
        episodes: impl FnOnce() -> (u64, Vec<u64>),
        rows: &[TrainEpisode],
    ) -> Result<()> {
        self.save_candidates(dqn, from, |c| c < total)?;
        // Stretches end at checkpoints, so with one environment this is a multiple.
        let due = self.every > 0 && dqn.steps() / self.every > from / self.every;
        if due && dqn.steps() < total {
            self.save(dqn, episodes(), rows)?;
        }
        Ok(())
    }
}

impl CheckpointPlan {
    /// Saves the snapshots planned in `(from, dqn.steps()]` that `wanted` accepts (their
    /// weights, with this plan's description at this step).
    fn save_candidates(&self, dqn: &Dqn, from: u64, wanted: impl Fn(u64) -> bool) -> Result<()> {
        let steps = self.meta.config.candidate_steps(self.meta.total_steps);
        for c in steps
            .into_iter()
            .filter(|&c| from < c && c <= dqn.steps() && wanted(c))
        {
            let path = candidate_path(&self.dir, c);
            let dir = path.parent().unwrap_or(&self.dir);
            std::fs::create_dir_all(dir).map_err(|e| TrainError::Checkpoint {
                path: dir.to_path_buf(),
                detail: e.to_string(),
            })?;
            let meta = CheckpointMeta {
                steps: dqn.steps(),
                gradient_steps: dqn.gradient_steps(),
                ..self.meta.clone()
            };
            let json = serde_json::to_string_pretty(&meta)
                .map_err(|e| TrainError::Other(e.to_string()))?;
            dqn.save_weights_with(&path, Some(json.as_bytes()))?;
        }
        Ok(())
    }

    /// After the final checkpoint: the last snapshot, the final weights (selection on).
    pub(super) fn save_final_candidate(&self, dqn: &Dqn) -> Result<()> {
        let total = self.meta.total_steps;
        self.save_candidates(dqn, total.saturating_sub(1), |c| c == total)
    }
}

fn log_error(path: &Path, detail: String) -> TrainError {
    TrainError::Checkpoint {
        path: path.to_path_buf(),
        detail,
    }
}

/// The rows of `dir/train.csv` that the checkpoint `meta` covers: the first
/// `logged_episodes` (episodes 0, 1, ... in order), dropping the rows written after it, which
/// the resumed run does again. Older checkpoints, which do not say, keep the rows up to their
/// step. Missing or renumbered rows are an error, since continuing would lose them.
pub fn resumed_rows(dir: &Path, meta: &CheckpointMeta) -> Result<Vec<TrainEpisode>> {
    let path = dir.join(TRAIN_CSV);
    let Some(n) = meta.logged_episodes else {
        if !path.is_file() {
            return Ok(Vec::new());
        }
        let mut rows = read_train_csv(&path)?;
        rows.retain(|r| r.end_step <= meta.steps);
        return Ok(rows);
    };
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut rows = read_train_csv(&path)?;
    if (rows.len() as u64) < n {
        return Err(log_error(
            &path,
            format!(
                "has {} episodes, but the checkpoint in {} covers {n}; the log was changed \
                 or truncated after the checkpoint was written",
                rows.len(),
                dir.display()
            ),
        ));
    }
    rows.truncate(n as usize);
    if let Some((i, r)) = rows
        .iter()
        .enumerate()
        .find(|(i, r)| r.episode != *i as u64)
    {
        return Err(log_error(
            &path,
            format!(
                "row {}: episode {} where episode {i} was expected",
                i + 1,
                r.episode
            ),
        ));
    }
    Ok(rows)
}
