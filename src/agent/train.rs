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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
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

/// One transition on its way to the replay buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub obs: [f32; OBS_DIM],
    pub action: usize,
    /// The step's outcome; a shaper rewrites `step.reward`.
    pub step: RlStep,
    /// The learner's step count after this transition (for the episode log).
    pub end_step: u64,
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

/// Per-episode bookkeeping of the transitions as they enter the buffer.
#[derive(Default)]
struct EpisodeTally {
    ret: f64,
    env_ret: f64,
    len: u32,
    episodes: u64,
    recent: std::collections::VecDeque<f64>,
    /// TD losses of the training phases since the last episode ended.
    loss_sum: f64,
    loss_n: u32,
}

impl EpisodeTally {
    /// Counts `t`; returns the finished episode when `t` ends one.
    fn add(&mut self, t: &Transition) -> Option<TrainEpisode> {
        self.ret += t.step.reward;
        self.env_ret += t.step.env_reward;
        self.len += 1;
        if !(t.step.terminated || t.step.truncated) {
            return None;
        }
        let ep = TrainEpisode {
            episode: self.episodes,
            end_step: t.end_step,
            length: self.len,
            episode_return: self.ret,
            env_return: self.env_ret,
            termination: t.step.termination,
            loss: (self.loss_n > 0).then(|| (self.loss_sum / f64::from(self.loss_n)) as f32),
        };
        (self.loss_sum, self.loss_n) = (0.0, 0);
        self.episodes += 1;
        self.recent.push_back(self.ret);
        if self.recent.len() > 20 {
            self.recent.pop_front();
        }
        (self.ret, self.env_ret, self.len) = (0.0, 0.0, 0);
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
    mut shaper: Option<&mut dyn Shaper>,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    let start = Instant::now();
    let mut checkpoints = checkpoints;
    let (mut log, mut tally, mut run) = initial_state(checkpoints.as_deref_mut());
    let every = checkpoints.as_ref().map_or(0, |c| c.every);
    dqn.sync_actor()?;
    // The environment steps up to the next training step (or checkpoint) run as one stretch:
    // nothing trains inside a stretch, so the bookkeeping at its end is SB3's per-step order;
    // with `overlap` the previous training phase runs on a second thread meanwhile.
    while dqn.steps < total {
        let from = dqn.steps;
        let end = stretch_end(from, dqn.cfg.train_freq, every, total);
        let owed = std::mem::take(&mut dqn.owed);
        let (mut learner, mut actor) = dqn.split();
        let (acted, job) = std::thread::scope(|s| {
            let job = (owed > 0).then(|| {
                s.spawn(move || {
                    let t = Instant::now();
                    (learner.train(owed), t.elapsed().as_secs_f64())
                })
            });
            let acted = run.steps(&mut actor, env, shaper.as_deref_mut(), end, total, progress);
            (acted, job.map(|j| j.join()))
        });
        match job {
            Some(Ok((loss, secs))) => {
                tally.note_loss(&mut log, loss?);
                log.learn_s += secs;
                dqn.sync_actor()?;
            }
            Some(Err(_)) => return Err(TrainError::Other("the learner thread panicked".into())),
            None => {}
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
        if let Some(l) = dqn.end_of_steps(from)? {
            tally.note_loss(&mut log, l);
            log.learn_s += t.elapsed().as_secs_f64();
        }
        if let Some(plan) = checkpoints.as_deref_mut() {
            if plan.every > 0 && dqn.steps.is_multiple_of(plan.every) && dqn.steps < total {
                plan.save(dqn, run.started, &log)?;
            }
        }
    }
    // The last phase that was left for the next steps: there are none, so it runs now.
    let owed = std::mem::take(&mut dqn.owed);
    if owed > 0 {
        let t = Instant::now();
        let (mut learner, _) = dqn.split();
        tally.note_loss(&mut log, learner.train(owed)?);
        log.learn_s += t.elapsed().as_secs_f64();
    }
    if let Some(sh) = shaper {
        if let Err(e) = sh.flush(&mut run.staged) {
            let s = Stop::Shaper(e);
            return Err(stopped(
                dqn,
                checkpoints.as_deref_mut(),
                run.started,
                &log,
                s,
            ));
        }
        release(dqn, &mut run.staged, &mut log, &mut tally, progress, total);
    }
    if let Some(plan) = checkpoints {
        plan.save(dqn, run.started, &log)?;
    }
    log.steps = dqn.steps;
    log.wall_s = start.elapsed().as_secs_f64();
    Ok(log)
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
    };
    (log, tally, run)
}

/// The first step after `from` that trains or checkpoints, or `total`.
pub(crate) fn stretch_end(from: u64, train_freq: u64, every: u64, total: u64) -> u64 {
    let next = |k: u64| (from / k + 1) * k;
    let mut end = next(train_freq.max(1));
    if every > 0 {
        end = end.min(next(every));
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
