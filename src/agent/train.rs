//! The DQN training loop (SB3's order of operations), checkpoints, and the adapter that turns
//! the driving environment into an RL environment (seeded first reset, then continued traffic).

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use super::dqn::{Dqn, DqnConfig, DqnError, QNetwork, OBS_DIM};
use super::Policy;
use crate::env::{Action, Env, EnvError, ObsMode, Observation, Termination};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Dqn(#[from] DqnError),
    #[error("{path}: {detail}")]
    Checkpoint { path: PathBuf, detail: String },
    #[error("{0}")]
    Other(String),
}

pub type Result<T> = std::result::Result<T, TrainError>;

/// One environment step as the learner sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct RlStep {
    pub obs: [f32; OBS_DIM],
    pub reward: f64,
    /// The episode ended in a way that does not bootstrap (collision, goal, failure).
    pub terminated: bool,
    /// The episode was cut by its time limit (bootstraps, as SB3 handles timeouts).
    pub truncated: bool,
    pub termination: Option<Termination>,
    /// The environment's own reward (differs from `reward` when it is shaped).
    pub env_reward: f64,
}

/// What the training loop needs from an environment.
pub trait RlEnv {
    fn reset(&mut self) -> Result<[f32; OBS_DIM]>;
    fn step(&mut self, action: usize) -> Result<RlStep>;
}

/// How training episodes start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum TrainResets {
    /// Keep the traffic running and re-insert the ego (no warm-up per episode; default).
    #[default]
    Continue,
    /// Fresh warmed-up traffic every episode, seeded seed + episode (like highway-env's
    /// random placements; costs one warm-up per episode).
    Seeded,
}

/// The driving environment for training: the first reset uses `seed`; later ones follow
/// `resets`.
pub struct EnvAdapter<'a> {
    pub env: &'a mut Env,
    pub seed: u64,
    pub resets: TrainResets,
    episodes: u64,
}

impl<'a> EnvAdapter<'a> {
    pub fn new(env: &'a mut Env, seed: u64) -> Self {
        Self::with_resets(env, seed, TrainResets::Continue)
    }

    pub fn with_resets(env: &'a mut Env, seed: u64, resets: TrainResets) -> Self {
        EnvAdapter {
            env,
            seed,
            resets,
            episodes: 0,
        }
    }
}

impl RlEnv for EnvAdapter<'_> {
    fn reset(&mut self) -> Result<[f32; OBS_DIM]> {
        let k = self.episodes;
        self.episodes += 1;
        let info = match (k, self.resets) {
            (0, _) => self.env.reset(self.seed)?,
            (_, TrainResets::Continue) => self.env.reset_continue()?,
            (_, TrainResets::Seeded) => self.env.reset(self.seed.wrapping_add(k))?,
        };
        Ok(info.observation.to_array())
    }

    fn step(&mut self, action: usize) -> Result<RlStep> {
        let a = Action::from_index(action)
            .ok_or_else(|| TrainError::Other(format!("action {action} is not one of 0..4")))?;
        let out = self.env.step(a)?;
        Ok(RlStep {
            obs: out.observation.to_array(),
            reward: out.reward,
            terminated: out.done.is_some_and(|d| d != Termination::TimeLimit),
            truncated: out.done == Some(Termination::TimeLimit),
            termination: out.done,
            env_reward: out.reward,
        })
    }
}

fn observation_of(o: &[f32; OBS_DIM]) -> Observation {
    Observation {
        speed: f64::from(o[0]),
        ttc: [f64::from(o[1]), f64::from(o[2]), f64::from(o[3])],
    }
}

/// An environment whose rewards are shaped by an LLM's score of every transition that does
/// not end the episode (the paper's hybrid agents). The deployed policy is a plain DQN.
pub struct ShapedEnv<'a> {
    pub inner: &'a mut dyn RlEnv,
    pub scorer: &'a mut super::llm_scorer::LlmScorer,
    pub scheme: super::shaping::Scheme,
    prev: Option<[f32; OBS_DIM]>,
}

impl<'a> ShapedEnv<'a> {
    pub fn new(
        inner: &'a mut dyn RlEnv,
        scorer: &'a mut super::llm_scorer::LlmScorer,
        scheme: super::shaping::Scheme,
    ) -> Self {
        ShapedEnv {
            inner,
            scorer,
            scheme,
            prev: None,
        }
    }
}

impl RlEnv for ShapedEnv<'_> {
    fn reset(&mut self) -> Result<[f32; OBS_DIM]> {
        let o = self.inner.reset()?;
        self.prev = Some(o);
        Ok(o)
    }

    fn step(&mut self, action: usize) -> Result<RlStep> {
        let mut s = self.inner.step(action)?;
        let before = self.prev.replace(s.obs);
        if !(s.terminated || s.truncated) {
            if let (Some(b), Some(a)) = (before, Action::from_index(action)) {
                let score = self
                    .scorer
                    .score(&observation_of(&b), a, &observation_of(&s.obs))
                    .map_err(|e| TrainError::Other(e.to_string()))?;
                s.reward = self.scheme.shape(s.env_reward, score);
            }
        }
        Ok(s)
    }
}

/// Metadata written next to the weights.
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
}

pub const CHECKPOINT_FORMAT: u32 = 1;
pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const META_FILE: &str = "model.json";

/// Saves weights and metadata (each atomically; the metadata last, so a metadata file always
/// describes complete weights).
pub fn save_checkpoint(dir: &Path, dqn: &Dqn, meta: &CheckpointMeta) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::Checkpoint {
        path: dir.to_path_buf(),
        detail: e.to_string(),
    })?;
    dqn.save_weights(&dir.join(WEIGHTS_FILE))?;
    let json = serde_json::to_string_pretty(meta).map_err(|e| TrainError::Other(e.to_string()))?;
    crate::fsutil::write_atomic(&dir.join(META_FILE), json.as_bytes()).map_err(|e| {
        TrainError::Checkpoint {
            path: dir.join(META_FILE),
            detail: e.to_string(),
        }
    })
}

/// Reads a checkpoint's metadata, checking it is one of ours.
pub fn read_meta(dir_or_file: &Path) -> Result<(PathBuf, CheckpointMeta)> {
    let dir = if dir_or_file.is_dir() {
        dir_or_file.to_path_buf()
    } else {
        dir_or_file.parent().unwrap_or(Path::new(".")).to_path_buf()
    };
    let meta_path = dir.join(META_FILE);
    let text = std::fs::read_to_string(&meta_path).map_err(|e| TrainError::Checkpoint {
        path: meta_path.clone(),
        detail: format!("cannot read the checkpoint metadata: {e}"),
    })?;
    let meta: CheckpointMeta = serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint {
        path: meta_path.clone(),
        detail: format!("not a valid checkpoint description: {e}"),
    })?;
    if meta.format != CHECKPOINT_FORMAT {
        return Err(TrainError::Checkpoint {
            path: meta_path,
            detail: format!(
                "format {} (this build reads format {CHECKPOINT_FORMAT})",
                meta.format
            ),
        });
    }
    Ok((dir, meta))
}

/// Loads a checkpoint into a fresh learner, checking it fits `obs_mode`.
pub fn load_checkpoint(dir_or_file: &Path, obs_mode: ObsMode) -> Result<(Dqn, CheckpointMeta)> {
    let (dir, meta) = read_meta(dir_or_file)?;
    if meta.obs_mode != obs_mode {
        return Err(TrainError::Checkpoint {
            path: dir.join(META_FILE),
            detail: format!(
                "trained with observation mode {:?}, but this run uses {:?} (pass --obs-mode)",
                meta.obs_mode, obs_mode
            ),
        });
    }
    let mut dqn = Dqn::new(meta.config.clone())?;
    dqn.load_weights(&dir.join(WEIGHTS_FILE))?;
    dqn.steps = meta.steps;
    dqn.gradient_steps_done = meta.gradient_steps;
    dqn.resume_streams();
    Ok((dqn, meta))
}

/// One finished training episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainEpisode {
    pub episode: u64,
    pub end_step: u64,
    pub length: u32,
    /// The return the learner saw (shaped for hybrid agents) ...
    pub episode_return: f64,
    /// ... and the environment's.
    pub env_return: f64,
    pub termination: Option<Termination>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct TrainLog {
    pub episodes: Vec<TrainEpisode>,
    pub steps: u64,
    pub wall_s: f64,
    /// Seconds spent in gradient updates.
    pub learn_s: f64,
    pub last_loss: Option<f32>,
}

/// Where and how often to checkpoint.
#[derive(Debug, Clone)]
pub struct CheckpointPlan {
    pub dir: PathBuf,
    pub every: u64,
    pub meta: CheckpointMeta,
}

/// Trains until `dqn.steps == total`, SB3 order: act, step, store, bookkeeping (target
/// update, gradient steps), reset on episode end.
pub fn train(
    dqn: &mut Dqn,
    env: &mut dyn RlEnv,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    let start = Instant::now();
    let mut log = TrainLog::default();
    let mut obs: Option<[f32; OBS_DIM]> = None;
    let mut ep_return = 0.0;
    let mut env_return = 0.0;
    let mut ep_len = 0u32;
    let mut episodes = checkpoints.as_ref().map_or(0, |c| c.meta.episodes);
    let mut checkpoints = checkpoints;
    let mut recent: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
    while dqn.steps < total {
        let o = match obs {
            Some(o) => o,
            None => env.reset()?,
        };
        let a = dqn.act(&o, total)?;
        let s = env.step(a)?;
        dqn.buffer.push(o, a, s.reward as f32, s.obs, s.terminated);
        ep_return += s.reward;
        env_return += s.env_reward;
        ep_len += 1;
        let t = Instant::now();
        if let Some(l) = dqn.after_env_step()? {
            log.last_loss = Some(l);
            log.learn_s += t.elapsed().as_secs_f64();
        }
        progress.inc(1);
        if s.terminated || s.truncated {
            log.episodes.push(TrainEpisode {
                episode: episodes,
                end_step: dqn.steps,
                length: ep_len,
                episode_return: ep_return,
                env_return,
                termination: s.termination,
            });
            episodes += 1;
            recent.push_back(ep_return);
            if recent.len() > 20 {
                recent.pop_front();
            }
            let mean: f64 = recent.iter().sum::<f64>() / recent.len() as f64;
            progress.set_message(format!(
                "episodes {episodes}, mean return (20) {mean:.2}, eps {:.3}",
                super::dqn::epsilon(&dqn.cfg, dqn.steps, total)
            ));
            ep_return = 0.0;
            env_return = 0.0;
            ep_len = 0;
            obs = None;
        } else {
            obs = Some(s.obs);
        }
        if let Some(plan) = checkpoints.as_deref_mut() {
            if plan.every > 0 && dqn.steps.is_multiple_of(plan.every) && dqn.steps < total {
                plan.meta.steps = dqn.steps;
                plan.meta.gradient_steps = dqn.gradient_steps_done;
                plan.meta.episodes = episodes;
                save_checkpoint(&plan.dir, dqn, &plan.meta)?;
            }
        }
    }
    if let Some(plan) = checkpoints {
        plan.meta.steps = dqn.steps;
        plan.meta.gradient_steps = dqn.gradient_steps_done;
        plan.meta.episodes = episodes;
        save_checkpoint(&plan.dir, dqn, &plan.meta)?;
    }
    log.steps = dqn.steps;
    log.wall_s = start.elapsed().as_secs_f64();
    Ok(log)
}

/// The greedy policy of a trained Q-network (what the paper deploys, no exploration).
pub struct DqnPolicy {
    q: QNetwork,
    device: candle_core::Device,
}

impl DqnPolicy {
    pub fn from_dqn(dqn: Dqn) -> Self {
        DqnPolicy {
            q: dqn.q,
            device: dqn.device,
        }
    }
}

impl Policy for DqnPolicy {
    fn name(&self) -> &str {
        "rl"
    }

    fn act(&mut self, obs: &Observation) -> std::result::Result<Action, super::AgentError> {
        // A forward pass over our own tensors cannot fail on valid shapes; IDLE if it did.
        let a = self.q.greedy(&obs.to_array(), &self.device).unwrap_or(1);
        Ok(Action::from_index(a).unwrap_or(Action::Idle))
    }
}

/// Writes `train.csv`: one row per training episode.
pub fn write_train_csv(path: &Path, log: &TrainLog) -> std::io::Result<()> {
    crate::fsutil::write_csv(path, &log.episodes)
}
