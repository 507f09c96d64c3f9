//! The DQN training loop, in SB3's order of operations and read top to bottom like CleanRL's
//! `dqn.py`: act in the environments, store the transitions (through the reward shaper, if
//! any), learn when a training step or target update falls due, checkpoint. The pieces it
//! drives live beside it: the agent in `dqn`, the environments in `rl_env`, acting in
//! `rollout`, what passes to the buffer in `transition`, checkpoints in `checkpoint`, the log
//! rows in `train_log`, the error in `error`; the items of those that training's callers need
//! are re-exported here. None of them depends on this file.

use std::time::Instant;

use indicatif::ProgressBar;
use serde::Serialize;

use super::dqn::{Dqn, Step};
use super::rollout::{Envs, Rollout, StepFailure};

pub use super::error::{Result, TrainError};
pub use super::rl_env::{training_seed, TrainResets};
pub use super::transition::{Shaper, Transition};

pub use super::checkpoint::{
    candidate_path, has_checkpoint, load_checkpoint, load_policy, meta_in_weights, read_meta,
    resumed_rows, save_checkpoint, CheckpointMeta, CheckpointPlan, CANDIDATES_DIR,
    CHECKPOINT_FORMAT, META_FILE, POLICY_FILE, WEIGHTS_FILE,
};
pub use super::rl_env::{EnvAdapter, RlEnv, RlStep, RlVecEnv, RlVecStep, VecEnvAdapter};
pub use super::train_log::{read_train_csv, TrainEpisode, TRAIN_CSV};

/// What a training run did: its episodes (the rows of `train.csv`, earlier processes' first),
/// its steps and where its time went.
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

/// Trains until `dqn.steps() == total`, SB3 order: act, step, store, bookkeeping (target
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

/// [`train`] on a vector of environments with SB3's `n_envs` meaning: every vector step adds
/// one transition per environment (in environment order) and `n` to the step count;
/// `train_freq` and the target update interval count vector steps as in
/// [`Dqn::learn_if_due`]; exploration as in [`super::dqn::Actor::act_vec`]. Episodes are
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
    train_vec_shaped(dqn, env, None, total, checkpoints, progress)
}

/// [`train_vec`] with rewards rewritten by `shaper`: every vector step hands it one
/// transition per environment, in environment order (a terminal one at an autoreset with its
/// own final observation), so a stretch has `n x train_freq` scores in flight.
pub fn train_vec_shaped(
    dqn: &mut Dqn,
    env: &mut dyn RlVecEnv,
    shaper: Option<&mut dyn Shaper>,
    total: u64,
    checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    run_loop(dqn, Envs::Many(env), shaper, total, checkpoints, progress)
}

/// The loop of [`train_shaped`] and [`train_vec_shaped`], one stretch of environment steps at
/// a time: the steps up to the next training step (or checkpoint). Nothing trains inside a
/// stretch, so the bookkeeping at its end is SB3's per-step order; with `overlap` the training
/// phase that fell due at the end of the previous stretch runs on a second thread meanwhile.
/// A stretch ends with the shaper's barrier: every score it holds is awaited before the
/// transitions enter the buffer and the next gradient step reads it.
fn run_loop(
    dqn: &mut Dqn,
    mut envs: Envs<'_>,
    mut shaper: Option<&mut dyn Shaper>,
    total: u64,
    mut checkpoints: Option<&mut CheckpointPlan>,
    progress: &ProgressBar,
) -> Result<TrainLog> {
    let start = Instant::now();
    let n = envs.n();
    let (mut log, mut tally, mut rollout) = initial_state(checkpoints.as_deref_mut());
    let every = checkpoints.as_ref().map_or(0, |c| c.every);
    while dqn.steps() < total {
        let from = dqn.steps();
        let end = vec_stretch_end(from, n, dqn.cfg().train_freq, every, total);
        // Act and step until `end`, the transitions staged (their scores on their way).
        let (acted, phase) = dqn.act_while_learning(|actor| {
            let sh = shaper.as_deref_mut();
            rollout.run(actor, &mut envs, sh, (end, total), progress)
        })?;
        if let Some(p) = phase {
            tally.note_loss(&mut log, p.loss);
            log.learn_s += p.seconds;
        }
        // The barrier, also after a failed stretch: what was scored is kept.
        let barrier = barrier(shaper.as_deref_mut(), &mut rollout.staged);
        // Store what is final in the replay buffer, and the episodes it ends in the log.
        let logged = tally.logged;
        release(
            dqn,
            &mut rollout.staged,
            &mut log,
            &mut tally,
            (progress, total),
        );
        show_shaper_progress(shaper.as_deref(), &tally, logged, progress);
        let counts = || (rollout.episodes_ended, envs.episodes_started());
        if let Err(why) = acted.and(barrier) {
            let plan = checkpoints.as_deref_mut();
            return Err(stopped(dqn, plan, counts(), &log.episodes, why));
        }
        // Learn: the target update and the training phase, where due.
        let t = Instant::now();
        if let Some(loss) = dqn.learn_if_due(from, n)? {
            tally.note_loss(&mut log, loss);
            log.learn_s += t.elapsed().as_secs_f64();
        }
        if let Some(plan) = checkpoints.as_deref_mut() {
            plan.save_if_due(dqn, (from, total), counts, &log.episodes)?;
        }
    }
    let started = envs.episodes_started();
    finish(
        dqn,
        &mut rollout,
        &mut log,
        &mut tally,
        checkpoints,
        started,
    )?;
    log.steps = dqn.steps();
    log.wall_s = start.elapsed().as_secs_f64();
    Ok(log)
}

/// The shaper's barrier at a stretch's end: every score still out, awaited.
fn barrier<'s>(
    shaper: Option<&mut (dyn Shaper + 's)>,
    staged: &mut Vec<Transition>,
) -> std::result::Result<(), StepFailure> {
    match shaper {
        Some(sh) => sh.flush(staged).map_err(StepFailure::Shaper),
        None => Ok(()),
    }
}

/// After the last step (whose stretch ended with the shaper's barrier): the training phase
/// still pending (overlap), the final checkpoint.
fn finish(
    dqn: &mut Dqn,
    rollout: &mut Rollout,
    log: &mut TrainLog,
    tally: &mut EpisodeTally,
    checkpoints: Option<&mut CheckpointPlan>,
    started: Vec<u64>,
) -> Result<()> {
    if let Some(p) = dqn.finish_training()? {
        tally.note_loss(log, p.loss);
        log.learn_s += p.seconds;
    }
    if let Some(plan) = checkpoints {
        plan.save(dqn, (rollout.episodes_ended, started), &log.episodes)?;
        plan.save_final_candidate(dqn)?;
    }
    Ok(())
}

/// The log, tally and rollout a run starts from: empty, or after the checkpoint's rows and
/// counts.
fn initial_state(plan: Option<&mut CheckpointPlan>) -> (TrainLog, EpisodeTally, Rollout) {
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
        logged: meta.map_or(0, |m| m.logged_episodes.unwrap_or(m.episodes)),
        ..Default::default()
    };
    let rollout = Rollout::new(meta.map_or(0, |m| m.episodes));
    (log, tally, rollout)
}

/// Moves released transitions into the replay buffer and the episode log.
fn release(
    dqn: &mut Dqn,
    ready: &mut Vec<Transition>,
    log: &mut TrainLog,
    tally: &mut EpisodeTally,
    (progress, total): (&ProgressBar, u64),
) {
    for t in ready.drain(..) {
        let reward = t.step.reward as f32;
        let step = Step {
            obs: t.obs,
            action: t.action,
            reward,
            next: t.step.obs,
            terminated: t.step.terminated,
            truncated: t.step.truncated,
        };
        dqn.record(t.env, step);
        if let Some(ep) = tally.add(&t) {
            log.episodes.push(ep);
            progress.set_message(format!(
                "episodes {}, mean return (20) {:.2}, eps {:.3}",
                tally.logged,
                tally.mean_recent(),
                dqn.epsilon(total)
            ));
        }
    }
}

/// The shaper's status on the progress bar, after a stretch that logged episodes (the
/// rows' count was `logged_before`).
fn show_shaper_progress(
    shaper: Option<&dyn Shaper>,
    tally: &EpisodeTally,
    logged_before: u64,
    progress: &ProgressBar,
) {
    let Some(sh) = shaper else {
        return;
    };
    let p = sh.progress();
    if tally.logged > logged_before && !p.is_empty() {
        progress.set_message(format!(
            "episodes {}, mean return (20) {:.2}, {p}",
            tally.logged,
            tally.mean_recent()
        ));
    }
}

/// The error a failed stretch (or the shaper's last flush) stops training with. After a
/// shaper or simulation failure the learner itself is sound: the checkpoint is saved first
/// (with the `rows` logged and `episodes` ended so far) and the error says where it is. Any
/// other failure returns as it is.
fn stopped(
    dqn: &Dqn,
    plan: Option<&mut CheckpointPlan>,
    episodes: (u64, Vec<u64>),
    rows: &[TrainEpisode],
    why: StepFailure,
) -> TrainError {
    let (detail, by_shaper) = match why {
        StepFailure::Shaper(e) => (e.to_string(), true),
        StepFailure::Other(TrainError::Env(e)) => (e.to_string(), false),
        StepFailure::Other(e) => return e,
    };
    let checkpoint = plan.and_then(|plan| match plan.save(dqn, episodes, rows) {
        Ok(()) => Some(plan.dir.clone()),
        Err(err) => {
            tracing::error!(error = %err, "could not save the checkpoint");
            None
        }
    });
    let steps = dqn.steps();
    if by_shaper {
        TrainError::Shaper {
            detail,
            steps,
            checkpoint,
        }
    } else {
        TrainError::Simulation {
            detail,
            steps,
            checkpoint,
        }
    }
}

/// Per-episode bookkeeping of the transitions as they enter the buffer.
#[derive(Default)]
struct EpisodeTally {
    /// The episode running in each environment of the vector, so far.
    running: Vec<Running>,
    /// Episodes logged so far: the number of the next row.
    logged: u64,
    recent: std::collections::VecDeque<f64>,
    /// TD losses of the training phases since the last episode ended.
    loss_sum: f64,
    loss_n: u32,
}

/// What [`EpisodeTally`] adds up for the episode running in one environment.
#[derive(Default, Clone, Copy)]
struct Running {
    ret: f64,
    env_ret: f64,
    len: u32,
    /// Its transitions' LLM scores, for the episode's mean.
    score_sum: f64,
    score_n: u32,
    /// Another vehicle came near the ego in one of its steps.
    company: bool,
}

impl EpisodeTally {
    /// Counts `t`; returns the finished episode when `t` ends one (numbered in the order
    /// episodes finish, whichever environment ran them).
    fn add(&mut self, t: &Transition) -> Option<TrainEpisode> {
        if self.running.len() <= t.env {
            self.running.resize(t.env + 1, Running::default());
        }
        let r = &mut self.running[t.env];
        if let Some(s) = t.llm_score {
            r.score_sum += s;
            r.score_n += 1;
        }
        r.ret += t.step.reward;
        r.env_ret += t.step.env_reward;
        r.len += 1;
        r.company |= t.step.nearby > 0;
        if !(t.step.terminated || t.step.truncated) {
            return None;
        }
        let r = std::mem::take(r);
        let ep = TrainEpisode {
            episode: self.logged,
            end_step: t.end_step,
            length: r.len,
            episode_return: r.ret,
            env_return: r.env_ret,
            termination: t.step.termination,
            loss: (self.loss_n > 0).then(|| (self.loss_sum / f64::from(self.loss_n)) as f32),
            llm_score: (r.score_n > 0).then(|| r.score_sum / f64::from(r.score_n)),
            alone: Some(!r.company),
        };
        (self.loss_sum, self.loss_n) = (0.0, 0);
        self.logged += 1;
        self.recent.push_back(r.ret);
        if self.recent.len() > 20 {
            self.recent.pop_front();
        }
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

/// The first step after `from` that trains or checkpoints, or `total`.
#[cfg(test)]
pub(crate) fn stretch_end(from: u64, train_freq: u64, every: u64, total: u64) -> u64 {
    vec_stretch_end(from, 1, train_freq, every, total)
}

/// [`stretch_end`] for `n` environments: steps come `n` at a time, training falls every
/// `train_freq` vector steps, and a checkpoint on the first vector step at or after a
/// multiple of `every`.
pub(crate) fn vec_stretch_end(from: u64, n: u64, train_freq: u64, every: u64, total: u64) -> u64 {
    // Saturating: the counts are bounded where they are read (`MAX_STEP_COUNT`), and a stretch
    // end that wrapped to 0 would never be reached.
    let n = n.max(1);
    let next = |k: u64| (from / k).saturating_add(1).saturating_mul(k);
    let mut end = next(train_freq.max(1).saturating_mul(n));
    if every > 0 {
        end = end.min(next(every).div_ceil(n).saturating_mul(n));
    }
    end.min(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_environments_episode_gets_its_own_llm_scores() {
        let t = |env, score, done| Transition {
            obs: [0.0; crate::agent::dqn::OBS_DIM],
            action: 1,
            step: RlStep {
                obs: [0.0; crate::agent::dqn::OBS_DIM],
                reward: 0.5,
                terminated: false,
                truncated: done,
                termination: None,
                env_reward: 0.5,
                nearby: 1,
            },
            end_step: 0,
            env,
            llm_score: Some(score),
        };
        let mut tally = EpisodeTally::default();
        // Interleaved as a vector of two hands them over: env 0 scores 2s, env 1 scores 8s.
        assert!(tally.add(&t(0, 2.0, false)).is_none());
        assert!(tally.add(&t(1, 8.0, false)).is_none());
        assert!(tally.add(&t(1, 8.0, false)).is_none());
        let first = tally.add(&t(0, 2.0, true)).unwrap();
        assert_eq!((first.length, first.llm_score), (2, Some(2.0)));
        let second = tally.add(&t(1, 8.0, true)).unwrap();
        assert_eq!((second.length, second.llm_score), (3, Some(8.0)));
        assert_eq!((first.episode, second.episode), (0, 1));
    }

    #[test]
    fn stretches_end_at_training_steps_checkpoints_and_the_total() {
        assert_eq!(stretch_end(0, 4, 0, 100), 4);
        assert_eq!(stretch_end(4, 4, 0, 100), 8);
        assert_eq!(stretch_end(5, 4, 0, 100), 8);
        assert_eq!(stretch_end(5, 4, 6, 100), 6);
        assert_eq!(stretch_end(97, 4, 0, 99), 99);
        assert_eq!(stretch_end(3, 0, 0, 99), 4);
        // n environments: steps come n at a time, training every train_freq vector steps,
        // a checkpoint on the first vector step at or after a multiple of `every`.
        assert_eq!(vec_stretch_end(0, 2, 4, 0, 100), 8);
        assert_eq!(vec_stretch_end(8, 2, 4, 0, 100), 16);
        assert_eq!(vec_stretch_end(0, 2, 4, 5, 100), 6);
        assert_eq!(vec_stretch_end(6, 2, 4, 5, 100), 8);
        assert_eq!(vec_stretch_end(96, 4, 4, 0, 100), 100);
        assert_eq!(vec_stretch_end(5, 1, 4, 6, 100), stretch_end(5, 4, 6, 100));
        // Huge counts saturate instead of wrapping to a stretch end of 0.
        assert_eq!(vec_stretch_end(0, 4, 1 << 62, 0, 100), 100);
        assert_eq!(vec_stretch_end(0, 2, 4, u64::MAX, 100), 8);
    }
}
