//! The DQN training loop (SB3's order of operations), checkpoints, and the adapter that turns
//! the driving environment into an RL environment (seeded first reset, then continued traffic).

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use super::dqn::{Dqn, DqnConfig, DqnError, QNetwork, OBS_DIM};
use super::Policy;
use crate::env::vector::{EpisodeStart, VecEnv};
use crate::env::{Action, Env, EnvError, ObsMode, Observation, Termination};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Dqn(#[from] DqnError),
    #[error(transparent)]
    Sb3(#[from] super::sb3::Sb3Error),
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainResets {
    /// Keep the traffic running and re-insert the ego (no warm-up per episode; default).
    #[default]
    Continue,
    /// Fresh warmed-up traffic every episode (like highway-env's random placements; costs
    /// one warm-up per episode), from seeds that evaluation never uses ([`training_seed`]).
    Seeded,
}

/// The traffic seed of training episode `k` (k >= 1) with `--train-resets seeded`: far from
/// the evaluation's seeds (episode i is seed i), so an agent never trains on the traffic it
/// is evaluated on, and distinct for every agent seed below 1000 and episode below 100,000.
pub fn training_seed(seed: u64, k: u64) -> u64 {
    1_000_000 + (seed % 1000) * 100_000 + k % 100_000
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
            (_, TrainResets::Seeded) => self.env.reset(training_seed(self.seed, k))?,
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

/// One environment's part of a vector step (SB3's `VecEnv`, same-step autoreset).
#[derive(Debug, Clone, PartialEq)]
pub struct RlVecStep {
    /// The step; on an episode's end `step.obs` is its last observation (SB3's
    /// `terminal_observation`), which goes into the replay buffer.
    pub step: RlStep,
    /// The observation to act on next: the next episode's first after an end.
    pub next_obs: [f32; OBS_DIM],
}

/// What vector training needs: `n` environments stepped together, each resetting itself in
/// the step that ends its episode.
pub trait RlVecEnv {
    fn num_envs(&self) -> usize;
    /// The first observation of every environment.
    fn reset(&mut self) -> Result<Vec<[f32; OBS_DIM]>>;
    fn step(&mut self, actions: &[usize]) -> Result<Vec<RlVecStep>>;
}

/// How environment `i` of `n` begins its `k`-th training episode (both from 0). Environment
/// 0 follows [`EnvAdapter`] (the first episode on `seed`, later ones as `resets` says), so
/// one environment trains as without a vector. The others take their first episode, and with
/// `--train-resets seeded` every episode, from [`training_seed`] at index `k n + i`: never an
/// evaluation seed, and distinct between environments and episodes while `k n + i` < 100,000.
pub fn episode_start(seed: u64, resets: TrainResets, n: usize, i: usize, k: u64) -> EpisodeStart {
    let index = k * n as u64 + i as u64;
    match (index, k, resets) {
        (0, _, _) => EpisodeStart::Seed(seed),
        (_, 0, _) | (_, _, TrainResets::Seeded) => EpisodeStart::Seed(training_seed(seed, index)),
        (_, _, TrainResets::Continue) => EpisodeStart::Continue,
    }
}

/// A vector of driving environments for training, started as [`episode_start`] says.
pub struct VecEnvAdapter {
    env: VecEnv,
    actions: Vec<Action>,
}

impl VecEnvAdapter {
    pub fn new(env: VecEnv, seed: u64, resets: TrainResets) -> Self {
        let n = env.len();
        let plan = Box::new(move |i, k| episode_start(seed, resets, n, i, k));
        VecEnvAdapter {
            env: env.with_starts(plan),
            actions: Vec::with_capacity(n),
        }
    }
}

impl RlVecEnv for VecEnvAdapter {
    fn num_envs(&self) -> usize {
        self.env.len()
    }

    fn reset(&mut self) -> Result<Vec<[f32; OBS_DIM]>> {
        Ok(self
            .env
            .reset()?
            .iter()
            .map(|r| r.observation.to_array())
            .collect())
    }

    fn step(&mut self, actions: &[usize]) -> Result<Vec<RlVecStep>> {
        self.actions.clear();
        for &a in actions {
            let a = Action::from_index(a)
                .ok_or_else(|| TrainError::Other(format!("action {a} is not one of 0..4")))?;
            self.actions.push(a);
        }
        let out = self.env.step(&self.actions)?;
        let steps = out.infos.into_iter().zip(out.observations).zip(out.rewards);
        Ok(steps
            .map(|((info, next), reward)| {
                let last = info.final_observation.as_ref().unwrap_or(&next);
                RlVecStep {
                    step: RlStep {
                        obs: last.to_array(),
                        reward,
                        terminated: info
                            .termination
                            .is_some_and(|d| d != Termination::TimeLimit),
                        truncated: info.termination == Some(Termination::TimeLimit),
                        termination: info.termination,
                        env_reward: reward,
                    },
                    next_obs: next.to_array(),
                }
            })
            .collect())
    }
}

/// One transition on its way to the replay buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub obs: [f32; OBS_DIM],
    pub action: usize,
    /// The step's outcome; a shaper rewrites `step.reward`.
    pub step: RlStep,
    /// The learner's step count after this transition (for the episode log).
    pub end_step: u64,
    /// The environment of the vector it happened in (0 without a vector).
    pub env: usize,
    /// The LLM's score of it (0..10), once a shaper has scored it.
    pub llm_score: Option<f64>,
}

/// Rewrites rewards before transitions enter the replay buffer, possibly later than they
/// happened (an LLM's score may still be on its way). It must hand transitions back in the
/// order it got them and after a delay that depends only on that order, so training stays
/// deterministic whatever the latencies.
pub trait Shaper {
    /// Takes the next transition; appends to `ready` those whose reward is final.
    fn push(&mut self, t: Transition, ready: &mut Vec<Transition>) -> Result<()>;
    /// Appends everything still pending.
    fn flush(&mut self, ready: &mut Vec<Transition>) -> Result<()>;
    /// A short status for the progress bar.
    fn progress(&self) -> String {
        String::new()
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
}

pub const CHECKPOINT_FORMAT: u32 = 1;
pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const META_FILE: &str = "model.json";
pub const TRAIN_CSV: &str = "train.csv";

/// Saves weights and metadata (each atomically; the metadata last, so a metadata file always
/// describes complete weights).
pub fn save_checkpoint(dir: &Path, dqn: &Dqn, meta: &CheckpointMeta) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::Checkpoint {
        path: dir.to_path_buf(),
        detail: e.to_string(),
    })?;
    dqn.save_weights(&dir.join(WEIGHTS_FILE))?;
    write_meta(dir, meta)
}

/// Writes `model.json` atomically.
fn write_meta(dir: &Path, meta: &CheckpointMeta) -> Result<()> {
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
    // Checked before any network or buffer is sized from it.
    meta.config.validate().map_err(|e| TrainError::Checkpoint {
        path: meta_path.clone(),
        detail: e.to_string(),
    })?;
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
    /// ends the episode is not scored).
    #[serde(default)]
    pub llm_score: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct TrainLog {
    pub episodes: Vec<TrainEpisode>,
    pub steps: u64,
    pub wall_s: f64,
    /// Seconds spent in gradient updates (with `overlap`, on the learner thread, alongside
    /// the simulation).
    pub learn_s: f64,
    pub last_loss: Option<f32>,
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
    /// Saves `dqn` with the metadata brought up to date (`episodes` started so far) and, with
    /// `train_csv`, the episode log first: a kill between the two leaves a log with rows the
    /// older metadata does not cover, which a resume drops.
    fn save(&mut self, dqn: &Dqn, episodes: u64, log: &TrainLog) -> Result<()> {
        self.meta.steps = dqn.steps;
        self.meta.gradient_steps = dqn.gradient_steps_done;
        self.meta.episodes = episodes;
        self.meta.logged_episodes = Some(log.episodes.len() as u64);
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::Checkpoint {
            path: self.dir.clone(),
            detail: e.to_string(),
        })?;
        dqn.save_weights(&self.dir.join(WEIGHTS_FILE))?;
        if self.train_csv {
            let path = self.dir.join(TRAIN_CSV);
            write_train_csv(&path, log).map_err(|e| TrainError::Checkpoint {
                path,
                detail: e.to_string(),
            })?;
        }
        write_meta(&self.dir, &self.meta)
    }
}

fn log_error(path: &Path, detail: String) -> TrainError {
    TrainError::Checkpoint {
        path: path.to_path_buf(),
        detail,
    }
}

/// Reads a `train.csv`.
pub fn read_train_csv(path: &Path) -> Result<Vec<TrainEpisode>> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| log_error(path, format!("cannot read the training log: {e}")))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.map_err(|e| log_error(path, format!("row {}: not a training episode: {e}", i + 1)))
        })
        .collect()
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
                "has {} episodes, but the checkpoint in {} covers {n}; the log was changed                  or truncated after the checkpoint was written",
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

/// Trains until `dqn.steps == total`, SB3 order: act, step, store, bookkeeping (target
/// update, gradient steps), reset on episode end.
pub fn train(
    dqn: &mut Dqn,
    env: &mut dyn RlEnv,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    train_shaped(dqn, env, None, total, checkpoints, progress)
}

/// [`train`] on a vector of environments with SB3's `n_envs` meaning: every vector step adds
/// one transition per environment (in environment order) and `n` to the step count;
/// `train_freq` and the target update interval count vector steps as in
/// [`Dqn::end_of_vec_steps`]; exploration as in [`super::dqn::Actor::act_vec`]. Episodes are
/// logged as they finish. Checkpoints fall on the first vector step at or after each
/// multiple of `every`; `total` should be a multiple of `n` (else the last vector step
/// passes it).
pub fn train_vec(
    dqn: &mut Dqn,
    env: &mut dyn RlVecEnv,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    run_loop(dqn, Envs::Many(env), None, total, checkpoints, progress)
}

/// The environments a run steps: one (acting on each observation as it comes), or a vector.
enum Envs<'e> {
    One(&'e mut dyn RlEnv),
    Many(&'e mut dyn RlVecEnv),
}

impl Envs<'_> {
    fn n(&self) -> u64 {
        match self {
            Envs::One(_) => 1,
            Envs::Many(v) => v.num_envs().max(1) as u64,
        }
    }
}

/// Per-episode bookkeeping of the transitions as they enter the buffer.
#[derive(Default)]
struct EpisodeTally {
    /// The return, the environment's return and the length of the episode running in each
    /// environment of the vector.
    running: Vec<(f64, f64, u32)>,
    episodes: u64,
    recent: std::collections::VecDeque<f64>,
    /// TD losses of the training phases since the last episode ended.
    loss_sum: f64,
    loss_n: u32,
    /// LLM scores of the running episode's transitions (shaping runs one environment).
    score_sum: f64,
    score_n: u32,
}

impl EpisodeTally {
    /// Counts `t`; returns the finished episode when `t` ends one (numbered in the order
    /// episodes finish, whichever environment ran them).
    fn add(&mut self, t: &Transition) -> Option<TrainEpisode> {
        if self.running.len() <= t.env {
            self.running.resize(t.env + 1, (0.0, 0.0, 0));
        }
        if let Some(s) = t.llm_score {
            self.score_sum += s;
            self.score_n += 1;
        }
        let (ret, env_ret, len) = &mut self.running[t.env];
        *ret += t.step.reward;
        *env_ret += t.step.env_reward;
        *len += 1;
        if !(t.step.terminated || t.step.truncated) {
            return None;
        }
        let ep = TrainEpisode {
            episode: self.episodes,
            end_step: t.end_step,
            length: *len,
            episode_return: *ret,
            env_return: *env_ret,
            termination: t.step.termination,
            loss: (self.loss_n > 0).then(|| (self.loss_sum / f64::from(self.loss_n)) as f32),
            llm_score: (self.score_n > 0).then(|| self.score_sum / f64::from(self.score_n)),
        };
        (self.score_sum, self.score_n) = (0.0, 0);
        (self.loss_sum, self.loss_n) = (0.0, 0);
        self.episodes += 1;
        self.recent.push_back(*ret);
        if self.recent.len() > 20 {
            self.recent.pop_front();
        }
        self.running[t.env] = (0.0, 0.0, 0);
        Some(ep)
    }

    /// Records one training phase's loss, also as the log's last.
    fn note_loss(&mut self, log: &mut TrainLog, loss: f32) {
        log.last_loss = Some(loss);
        self.loss_sum += f64::from(loss);
        self.loss_n += 1;
    }

    fn mean_recent(&self) -> f64 {
        self.recent.iter().sum::<f64>() / self.recent.len().max(1) as f64
    }
}

/// Moves released transitions into the replay buffer and the episode log.
fn release(
    dqn: &mut Dqn,
    ready: &mut Vec<Transition>,
    log: &mut TrainLog,
    tally: &mut EpisodeTally,
    progress: &ProgressBar,
    total: u64,
) {
    for t in ready.drain(..) {
        dqn.buffer.push(
            t.obs,
            t.action,
            t.step.reward as f32,
            t.step.obs,
            t.step.terminated,
        );
        if let Some(ep) = tally.add(&t) {
            log.episodes.push(ep);
            progress.set_message(format!(
                "episodes {}, mean return (20) {:.2}, eps {:.3}",
                tally.episodes,
                tally.mean_recent(),
                super::dqn::epsilon(&dqn.cfg, dqn.steps, total)
            ));
        }
    }
}

/// Why training stopped early with a checkpoint worth resuming from.
enum Stop {
    Shaper(TrainError),
    Simulation(EnvError),
}

/// Saves the checkpoint after a shaper or simulation failure (the learner itself is sound)
/// and wraps the error with where it is.
fn stopped(
    dqn: &Dqn,
    plan: Option<&mut CheckpointPlan>,
    started: u64,
    log: &TrainLog,
    why: Stop,
) -> TrainError {
    let checkpoint = plan.and_then(|plan| match plan.save(dqn, started, log) {
        Ok(()) => Some(plan.dir.clone()),
        Err(err) => {
            tracing::error!(error = %err, "could not save the checkpoint");
            None
        }
    });
    let steps = dqn.steps;
    match why {
        Stop::Shaper(e) => TrainError::Shaper {
            detail: e.to_string(),
            steps,
            checkpoint,
        },
        Stop::Simulation(e) => TrainError::Simulation {
            detail: e.to_string(),
            steps,
            checkpoint,
        },
    }
}

/// [`train`] with rewards rewritten by `shaper`. Transitions enter the replay buffer when the
/// shaper releases them. If the shaper fails, the checkpoint is saved before the error
/// returns, so the run can be resumed.
pub fn train_shaped(
    dqn: &mut Dqn,
    env: &mut dyn RlEnv,
    shaper: Option<&mut dyn Shaper>,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    run_loop(dqn, Envs::One(env), shaper, total, checkpoints, progress)
}

/// The training loop of [`train_shaped`] and [`train_vec`].
fn run_loop(
    dqn: &mut Dqn,
    mut envs: Envs<'_>,
    mut shaper: Option<&mut dyn Shaper>,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    let start = Instant::now();
    let n = envs.n();
    let mut checkpoints = checkpoints;
    let (mut log, mut tally, mut run) = initial_state(checkpoints.as_deref_mut());
    let every = checkpoints.as_ref().map_or(0, |c| c.every);
    dqn.sync_actor()?;
    // The environment steps up to the next training step (or checkpoint) run as one stretch:
    // nothing trains inside a stretch, so the bookkeeping at its end is SB3's per-step order;
    // with `overlap` the previous training phase runs on a second thread meanwhile.
    while dqn.steps < total {
        let from = dqn.steps;
        let end = vec_stretch_end(from, n, dqn.cfg.train_freq, every, total);
        let (acted, loss) = run_stretch(
            dqn,
            &mut envs,
            &mut run,
            &mut log,
            shaper.as_deref_mut(),
            (end, total),
            progress,
        )?;
        if let Some(l) = loss {
            tally.note_loss(&mut log, l);
        }
        let episodes = tally.episodes;
        release(dqn, &mut run.staged, &mut log, &mut tally, progress, total);
        if let Some(sh) = shaper.as_deref() {
            let p = sh.progress();
            if tally.episodes > episodes && !p.is_empty() {
                progress.set_message(format!(
                    "episodes {}, mean return (20) {:.2}, {p}",
                    tally.episodes,
                    tally.mean_recent()
                ));
            }
        }
        if let Err(f) = acted {
            let why = match f {
                StepFailure::Shaper(e) => Stop::Shaper(e),
                StepFailure::Other(TrainError::Env(e)) => Stop::Simulation(e),
                StepFailure::Other(e) => return Err(e),
            };
            let plan = checkpoints.as_deref_mut();
            return Err(stopped(dqn, plan, run.started, &log, why));
        }
        let t = Instant::now();
        if let Some(l) = dqn.end_of_vec_steps(from, n)? {
            tally.note_loss(&mut log, l);
            log.learn_s += t.elapsed().as_secs_f64();
        }
        if let Some(plan) = checkpoints.as_deref_mut() {
            // Stretches end at checkpoints, so with one environment this is a multiple.
            let due = plan.every > 0 && dqn.steps / plan.every > from / plan.every;
            if due && dqn.steps < total {
                plan.save(dqn, run.started, &log)?;
            }
        }
    }
    finish(
        dqn,
        &mut run,
        &mut log,
        &mut tally,
        shaper,
        checkpoints,
        (total, progress),
    )?;
    log.steps = dqn.steps;
    log.wall_s = start.elapsed().as_secs_f64();
    Ok(log)
}

/// After the last step: the phase still owed (overlap), what the shaper still holds, the
/// final checkpoint.
fn finish(
    dqn: &mut Dqn,
    run: &mut Steps,
    log: &mut TrainLog,
    tally: &mut EpisodeTally,
    shaper: Option<&mut dyn Shaper>,
    mut checkpoints: Option<&mut CheckpointPlan>,
    (total, progress): (u64, &ProgressBar),
) -> Result<()> {
    // The last phase that was left for the next steps: there are none, so it runs now.
    let owed = std::mem::take(&mut dqn.owed);
    if owed > 0 {
        let t = Instant::now();
        let (mut learner, _) = dqn.split();
        tally.note_loss(log, learner.train(owed)?);
        log.learn_s += t.elapsed().as_secs_f64();
    }
    if let Some(sh) = shaper {
        if let Err(e) = sh.flush(&mut run.staged) {
            let s = Stop::Shaper(e);
            return Err(stopped(
                dqn,
                checkpoints.as_deref_mut(),
                run.started,
                log,
                s,
            ));
        }
        release(dqn, &mut run.staged, log, tally, progress, total);
    }
    if let Some(plan) = checkpoints {
        plan.save(dqn, run.started, log)?;
    }
    let (g, u) = (dqn.gradient_steps_done, dqn.target_updates);
    if let Some(t) = dqn.trace.as_mut() {
        t.phases.push((dqn.steps, g, u));
    }
    Ok(())
}

/// Acts until the step count reaches `end` while the training phase left owed (overlap)
/// runs on a second thread, and joins it; returns that phase's loss. The outer error is the
/// learner's, the inner one the acting side's.
fn run_stretch<'s>(
    dqn: &mut Dqn,
    envs: &mut Envs<'_>,
    run: &mut Steps,
    log: &mut TrainLog,
    shaper: Option<&mut (dyn Shaper + 's)>,
    (end, total): (u64, u64),
    progress: &ProgressBar,
) -> Result<(std::result::Result<(), StepFailure>, Option<f32>)> {
    let owed = std::mem::take(&mut dqn.owed);
    let mut trace = dqn.trace.take();
    if let Some(t) = trace.as_mut() {
        t.phases
            .push((dqn.steps, dqn.gradient_steps_done, dqn.target_updates));
    }
    let (mut learner, mut actor) = dqn.split();
    let (acted, job) = std::thread::scope(|s| {
        let job = (owed > 0).then(|| {
            s.spawn(move || {
                let t = Instant::now();
                (learner.train(owed), t.elapsed().as_secs_f64())
            })
        });
        let acted = match envs {
            Envs::One(env) => run.steps(&mut actor, &mut **env, shaper, end, total, progress),
            Envs::Many(env) => {
                let t = trace.as_mut().map(|t| &mut t.steps);
                run.vec_steps(&mut actor, &mut **env, (end, total), t, progress)
            }
        };
        (acted, job.map(|j| j.join()))
    });
    dqn.trace = trace;
    match job {
        Some(Ok((loss, secs))) => {
            let loss = loss?;
            log.learn_s += secs;
            dqn.sync_actor()?;
            Ok((acted, Some(loss)))
        }
        Some(Err(_)) => Err(TrainError::Other("the learner thread panicked".into())),
        None => Ok((acted, None)),
    }
}

/// The log, tally and acting state a run starts from: empty, or after the checkpoint's rows
/// and counts.
fn initial_state(plan: Option<&mut CheckpointPlan>) -> (TrainLog, EpisodeTally, Steps) {
    let (earlier, meta) = match plan {
        Some(c) => (std::mem::take(&mut c.earlier), Some(&c.meta)),
        None => (Vec::new(), None),
    };
    let log = TrainLog {
        episodes: earlier,
        ..Default::default()
    };
    // Episodes are numbered after the rows kept, so the log stays consecutive even when a
    // shaper had not released the last episodes before the checkpoint.
    let tally = EpisodeTally {
        episodes: meta.map_or(0, |m| m.logged_episodes.unwrap_or(m.episodes)),
        ..Default::default()
    };
    let run = Steps {
        obs: None,
        started: meta.map_or(0, |m| m.episodes),
        staged: Vec::with_capacity(16),
        vec_obs: Vec::new(),
    };
    (log, tally, run)
}

/// The first step after `from` that trains or checkpoints, or `total`.
#[cfg(test)]
pub(crate) fn stretch_end(from: u64, train_freq: u64, every: u64, total: u64) -> u64 {
    vec_stretch_end(from, 1, train_freq, every, total)
}

/// [`stretch_end`] for `n` environments: steps come `n` at a time, training falls every
/// `train_freq` vector steps, and a checkpoint on the first vector step at or after a
/// multiple of `every`.
pub(crate) fn vec_stretch_end(from: u64, n: u64, train_freq: u64, every: u64, total: u64) -> u64 {
    let n = n.max(1);
    let next = |k: u64| (from / k + 1) * k;
    let mut end = next(train_freq.max(1) * n);
    if every > 0 {
        end = end.min(next(every).div_ceil(n) * n);
    }
    end.min(total)
}

enum StepFailure {
    /// The shaper (its LLM) gave up: checkpoint and stop.
    Shaper(TrainError),
    Other(TrainError),
}

/// The acting side of the loop, across stretches.
struct Steps {
    obs: Option<[f32; OBS_DIM]>,
    /// Episodes begun.
    started: u64,
    /// Transitions whose rewards are final, for the replay buffer at the end of the stretch.
    staged: Vec<Transition>,
    /// What each environment of a vector acts on next (empty before the first reset).
    vec_obs: Vec<[f32; OBS_DIM]>,
}

impl Steps {
    /// Acts, steps and shapes until the actor's step count reaches `end`.
    fn steps<'s>(
        &mut self,
        actor: &mut super::dqn::Actor<'_>,
        env: &mut dyn RlEnv,
        mut shaper: Option<&mut (dyn Shaper + 's)>,
        end: u64,
        total: u64,
        progress: &ProgressBar,
    ) -> std::result::Result<(), StepFailure> {
        let other = StepFailure::Other;
        while *actor.steps < end {
            let o = match self.obs {
                Some(o) => o,
                None => env.reset().map_err(other)?,
            };
            let a = actor.act(&o, total).map_err(|e| other(e.into()))?;
            let s = env.step(a).map_err(other)?;
            let done = s.terminated || s.truncated;
            self.obs = (!done).then_some(s.obs);
            let t = Transition {
                obs: o,
                action: a,
                step: s,
                end_step: *actor.steps + 1,
                env: 0,
                llm_score: None,
            };
            match shaper.as_deref_mut() {
                Some(sh) => sh.push(t, &mut self.staged).map_err(StepFailure::Shaper)?,
                None => self.staged.push(t),
            }
            *actor.steps += 1;
            progress.inc(1);
            if done {
                self.started += 1;
            }
        }
        Ok(())
    }
}

impl Steps {
    /// [`Steps::steps`] on a vector: acts in every environment at once until the step count
    /// reaches `end` (or passes it, when `end` is not a multiple of their number).
    fn vec_steps(
        &mut self,
        actor: &mut super::dqn::Actor<'_>,
        env: &mut dyn RlVecEnv,
        (end, total): (u64, u64),
        mut trace: Option<&mut Vec<(u64, f64)>>,
        progress: &ProgressBar,
    ) -> std::result::Result<(), StepFailure> {
        let other = StepFailure::Other;
        let n = env.num_envs() as u64;
        if self.vec_obs.is_empty() {
            self.vec_obs = env.reset().map_err(other)?;
        }
        let mut actions = Vec::with_capacity(self.vec_obs.len());
        while *actor.steps < end {
            let before = *actor.steps;
            let eps = actor.act_vec(&self.vec_obs, total, &mut actions);
            let eps = eps.map_err(|e| other(e.into()))?;
            if let Some(t) = trace.as_deref_mut() {
                t.push((before, eps));
            }
            let out = env.step(&actions).map_err(other)?;
            if out.len() != self.vec_obs.len() {
                let detail = format!("{} results for {} environments", out.len(), n);
                return Err(other(TrainError::Other(detail)));
            }
            *actor.steps += n;
            for (i, (s, &a)) in out.into_iter().zip(&actions).enumerate() {
                if s.step.terminated || s.step.truncated {
                    self.started += 1;
                }
                let o = std::mem::replace(&mut self.vec_obs[i], s.next_obs);
                self.staged.push(Transition {
                    obs: o,
                    action: a,
                    step: s.step,
                    end_step: *actor.steps,
                    env: i,
                    llm_score: None,
                });
            }
            progress.inc(n);
        }
        Ok(())
    }
}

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
