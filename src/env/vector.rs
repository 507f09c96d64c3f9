//! N environments stepped together, each on its own SUMO in its own thread, with SB3's
//! same-step autoreset: when an environment's episode ends, `step` resets it at once and
//! returns the new episode's first observation, the last one of the finished episode going in
//! that environment's info (`final_observation`), as Stable-Baselines3's `VecEnv` does (not
//! Gymnasium 1.x's default next-step autoreset).
//!
//! Environment `i` of a vector seeded with `seed` runs its `k`-th episode on seed
//! `seed + i + k * N`: the first episodes use `seed + i`, and no two episodes share a seed.
//! [`VecEnv::with_starts`] replaces that plan (training uses its own seeds and continued
//! traffic).

use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;

use serde::{Deserialize, Serialize};

use super::{Action, Env, EnvError, Observation, ResetInfo, Result, StepRecord, Termination};

/// What one environment reports from a vector step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VecInfo {
    /// The step as the environment saw it (the finished episode's last step on autoreset).
    pub record: StepRecord,
    /// Why the episode ended, on the step that ended it.
    pub termination: Option<Termination>,
    /// The finished episode's last observation, on the step that ended it (the returned
    /// observation is then the next episode's first).
    pub final_observation: Option<Observation>,
    /// The reset that started the next episode, on the step that ended one.
    pub reset: Option<ResetInfo>,
}

/// The outcome of one vector step, one entry per environment.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep {
    pub observations: Vec<Observation>,
    /// The evaluation rewards ...
    pub rewards: Vec<f64>,
    /// ... and what training optimises (`[training]`; the same where that is unset).
    pub train_rewards: Vec<f64>,
    /// Ended by the driving (collision, route end, merge failure, teleport, removal).
    pub terminated: Vec<bool>,
    /// Ended by the time limit.
    pub truncated: Vec<bool>,
    pub infos: Vec<VecInfo>,
}

/// How an episode of one environment of the vector begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EpisodeStart {
    /// Fresh warmed-up traffic from this seed ([`Env::reset`]).
    Seed(u64),
    /// The running traffic with the ego re-inserted ([`Env::reset_continue`]).
    Continue,
    /// [`EpisodeStart::Continue`], or fresh traffic from this seed where the running traffic
    /// has no gap for the ego (random driving jams it; `bench` keeps going on).
    ContinueOr(u64),
}

/// Environment `i`'s `k`-th episode (both from 0) begins this way.
pub type StartPlan = Box<dyn Fn(usize, u64) -> EpisodeStart + Send + Sync>;

/// One environment's step: the observation to act on next, the (evaluation, training)
/// rewards and what happened.
pub(super) type Stepped = (Observation, (f64, f64), VecInfo);

/// What one thread of a vector drives: an [`Env`] here, or one in a worker process
/// ([`super::remote::RemoteEnv`]).
pub(super) trait Member {
    /// Begins the next episode.
    fn begin(&mut self, start: EpisodeStart) -> Result<ResetInfo>;
    /// Steps, and begins the next episode as `next` says where this one ends.
    fn step_autoreset(&mut self, action: Action, next: EpisodeStart) -> Result<Stepped>;
}

impl Member for Env {
    fn begin(&mut self, start: EpisodeStart) -> Result<ResetInfo> {
        begin(self, start)
    }

    fn step_autoreset(&mut self, action: Action, next: EpisodeStart) -> Result<Stepped> {
        step_autoreset(self, action, next)
    }
}

enum Cmd {
    Reset(EpisodeStart),
    /// The action, and how to begin the next episode if this one ends.
    Step(Action, EpisodeStart),
}

enum Reply {
    /// The environment is built (or why not).
    Ready(Result<()>),
    Reset(Result<ResetInfo>),
    /// Boxed: a step's record is large, and one goes through the channel per step anyway.
    Step(Box<Result<Stepped>>),
}

struct Worker {
    tx: Option<Sender<Cmd>>,
    rx: Receiver<Reply>,
    thread: Option<JoinHandle<()>>,
}

/// N environments, each owned by one thread (a SUMO connection is not shared between
/// threads), advancing in parallel on every call.
pub struct VecEnv {
    workers: Vec<Worker>,
    starts: StartPlan,
    /// Episodes begun per environment, for the next start.
    begun: Vec<u64>,
}

impl VecEnv {
    /// Starts `n` environments, environment `i` built by `make(i)` in its own thread (so
    /// `Env` need not be `Send`). libsumo runs one simulation per process: build the
    /// environments on the TraCI backend.
    pub fn new<F>(n: usize, seed: u64, make: F) -> Result<VecEnv>
    where
        F: Fn(usize) -> Result<Env> + Send + Sync + 'static,
    {
        VecEnv::of_members(n, seed, move |i| {
            make(i).map(|e| Box::new(e) as Box<dyn Member>)
        })
    }

    fn of_members<F>(n: usize, seed: u64, make: F) -> Result<VecEnv>
    where
        F: Fn(usize) -> Result<Box<dyn Member>> + Send + Sync + 'static,
    {
        if n == 0 {
            return Err(EnvError::Usage(
                "a vector of environments needs at least one".into(),
            ));
        }
        let make = std::sync::Arc::new(make);
        let workers = (0..n)
            .map(|i| spawn(i, make.clone()))
            .collect::<Result<Vec<_>>>()?;
        let v = VecEnv {
            workers,
            starts: seeded(seed, n),
            begun: vec![0; n],
        };
        // All are being built at once; each says when it is ready.
        for i in 0..v.len() {
            match v.recv(i)? {
                Reply::Ready(r) => r.map_err(|e| worker_error(i, e))?,
                _ => return Err(protocol(i)),
            }
        }
        Ok(v)
    }

    pub fn len(&self) -> usize {
        self.workers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Replaces the seeds of the module's doc with `plan`: environment `i`'s `k`-th episode
    /// begins as `plan(i, k)` says (counted from the next reset on).
    pub fn with_starts(mut self, plan: StartPlan) -> VecEnv {
        self.starts = plan;
        self
    }

    /// Episodes begun per environment since the vector was made (or last seeded).
    pub fn episodes_begun(&self) -> &[u64] {
        &self.begun
    }

    fn next_start(&mut self, i: usize) -> EpisodeStart {
        let s = (self.starts)(i, self.begun[i]);
        self.begun[i] += 1;
        s
    }

    /// Begins the next episode of every environment (by default environment `i` on seed
    /// `seed + i` the first time).
    pub fn reset(&mut self) -> Result<Vec<ResetInfo>> {
        for i in 0..self.len() {
            let s = self.next_start(i);
            self.send(i, Cmd::Reset(s))?;
        }
        (0..self.len())
            .map(|i| match self.recv(i)? {
                Reply::Reset(r) => r.map_err(|e| worker_error(i, e)),
                _ => Err(protocol(i)),
            })
            .collect()
    }

    /// Starts the seed sequence again from `seed` (as if the vector had been made with it) and
    /// resets every environment, environment `i` on `seed + i` (Gymnasium's `reset(seed=)`).
    pub fn reset_with_seed(&mut self, seed: u64) -> Result<Vec<ResetInfo>> {
        self.starts = seeded(seed, self.len());
        self.begun.fill(0);
        self.reset()
    }

    /// Steps every environment with its action, all at once; finished episodes are reset
    /// in the same step (see the module's doc).
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep> {
        if actions.len() != self.len() {
            return Err(EnvError::Usage(format!(
                "{} actions for {} environments",
                actions.len(),
                self.len()
            )));
        }
        // Starts are counted only for the episodes that do end, so seeds stay dense.
        for (i, a) in actions.iter().enumerate() {
            let s = (self.starts)(i, self.begun[i]);
            self.send(i, Cmd::Step(*a, s))?;
        }
        let mut out = VecStep {
            observations: Vec::with_capacity(actions.len()),
            rewards: Vec::with_capacity(actions.len()),
            train_rewards: Vec::with_capacity(actions.len()),
            terminated: Vec::with_capacity(actions.len()),
            truncated: Vec::with_capacity(actions.len()),
            infos: Vec::with_capacity(actions.len()),
        };
        for i in 0..actions.len() {
            let (obs, (reward, train_reward), info) = match self.recv(i)? {
                Reply::Step(r) => (*r).map_err(|e| worker_error(i, e))?,
                _ => return Err(protocol(i)),
            };
            if info.termination.is_some() {
                self.begun[i] += 1;
            }
            out.truncated
                .push(info.termination == Some(Termination::TimeLimit));
            out.terminated.push(
                info.termination
                    .is_some_and(|t| t != Termination::TimeLimit),
            );
            out.observations.push(obs);
            out.rewards.push(reward);
            out.train_rewards.push(train_reward);
            out.infos.push(info);
        }
        Ok(out)
    }

    fn send(&self, i: usize, cmd: Cmd) -> Result<()> {
        let sent = self.workers[i].tx.as_ref().map(|tx| tx.send(cmd).is_ok());
        if sent == Some(true) {
            Ok(())
        } else {
            Err(EnvError::Usage(format!(
                "environment {i} of the vector has stopped"
            )))
        }
    }

    fn recv(&self, i: usize) -> Result<Reply> {
        self.workers[i]
            .rx
            .recv()
            .map_err(|_| EnvError::Usage(format!("environment {i} of the vector has stopped")))
    }
}

impl Drop for VecEnv {
    fn drop(&mut self) {
        // Closing the channels ends each worker's loop; joining closes its SUMO in order.
        for w in &mut self.workers {
            w.tx = None;
        }
        for w in &mut self.workers {
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}

/// The module doc's seeds: environment `i`'s `k`-th episode on `seed + i + k * n`.
fn seeded(seed: u64, n: usize) -> StartPlan {
    Box::new(move |i, k| EpisodeStart::Seed(seed + i as u64 + k * n as u64))
}

fn worker_error(i: usize, e: EnvError) -> EnvError {
    match e {
        EnvError::Usage(m) => EnvError::Usage(format!("environment {i} of the vector: {m}")),
        other => other,
    }
}

fn protocol(i: usize) -> EnvError {
    EnvError::Usage(format!(
        "environment {i} of the vector answered out of turn"
    ))
}

fn spawn<F>(i: usize, make: std::sync::Arc<F>) -> Result<Worker>
where
    F: Fn(usize) -> Result<Box<dyn Member>> + Send + Sync + 'static,
{
    let (tx, cmds) = mpsc::channel::<Cmd>();
    let (replies, rx) = mpsc::channel::<Reply>();
    let thread = std::thread::Builder::new()
        .name(format!("env-{i}"))
        .spawn(move || match make(i) {
            Ok(env) => {
                if replies.send(Reply::Ready(Ok(()))).is_ok() {
                    serve(env, cmds, replies);
                }
            }
            Err(e) => {
                let _ = replies.send(Reply::Ready(Err(e)));
            }
        })
        .map_err(|e| EnvError::Usage(format!("cannot start the thread of environment {i}: {e}")))?;
    Ok(Worker {
        tx: Some(tx),
        rx,
        thread: Some(thread),
    })
}

/// One environment's thread: answers each command until the vector hangs up.
fn serve(mut env: Box<dyn Member>, cmds: Receiver<Cmd>, replies: Sender<Reply>) {
    for cmd in cmds {
        let reply = match cmd {
            Cmd::Reset(start) => Reply::Reset(env.begin(start)),
            Cmd::Step(a, next) => Reply::Step(Box::new(env.step_autoreset(a, next))),
        };
        if replies.send(reply).is_err() {
            return;
        }
    }
}

pub(super) fn begin(env: &mut Env, start: EpisodeStart) -> Result<ResetInfo> {
    match start {
        EpisodeStart::Seed(s) => Ok(env.reset_with_a_gap(s)?.1),
        EpisodeStart::Continue => env.reset_continue(),
        EpisodeStart::ContinueOr(s) => match env.reset_continue() {
            Err(EnvError::NoGap { .. }) => Ok(env.reset_with_a_gap(s)?.1),
            other => other,
        },
    }
}

pub(super) fn step_autoreset(env: &mut Env, a: Action, next: EpisodeStart) -> Result<Stepped> {
    let out = env.step(a)?;
    let rewards = (out.reward, out.train_reward);
    let mut info = VecInfo {
        record: out.record,
        termination: out.done,
        final_observation: None,
        reset: None,
    };
    if out.done.is_none() {
        return Ok((out.observation, rewards, info));
    }
    let r = begin(env, next)?;
    let obs = r.observation;
    info.final_observation = Some(out.observation);
    info.reset = Some(r);
    Ok((obs, rewards, info))
}

/// What [`launch`] builds each environment of a vector from.
#[derive(Debug, Clone)]
pub struct VecEnvSpec {
    pub backend: crate::sim::Backend,
    pub sumo: crate::provision::SumoInstall,
    pub scenario: crate::scenario::Scenario,
    pub cfg: super::EnvConfig,
    pub start: super::StartKind,
    /// SUMO's output of every environment (appended).
    pub log: Option<std::path::PathBuf>,
}

/// `n` environments of `spec`, each on its own SUMO (SUMO seeded like its first episode).
/// libsumo is one simulation per process, so a libsumo vector of more than one runs each
/// environment whole in a worker process of its own ([`super::remote`]), one message per
/// reset or step, driven from its thread here.
pub fn launch(spec: VecEnvSpec, n: usize, seed: u64) -> Result<VecEnv> {
    let workers = spec.backend == crate::sim::Backend::Libsumo && n > 1;
    launch_with(spec, n, seed, workers)
}

/// [`launch`], each environment in a worker process where `workers` says so, on any backend
/// (a TraCI vector in workers tests the workers' protocol without libsumo).
pub fn launch_with(spec: VecEnvSpec, n: usize, seed: u64, workers: bool) -> Result<VecEnv> {
    VecEnv::of_members(n, seed, move |i| {
        let s = seed + i as u64;
        let log = spec.log.as_deref();
        if workers {
            let init = super::remote::EnvInit {
                env: crate::sim::remote::SimInit::new(
                    spec.backend,
                    &spec.sumo,
                    &spec.scenario,
                    s,
                    log,
                ),
                cfg: spec.cfg.clone(),
                start: spec.start,
            };
            let remote = super::remote::RemoteEnv::spawn(i, &init)?;
            return Ok(Box::new(remote) as Box<dyn Member>);
        }
        let sim =
            crate::sim::start_logged(spec.backend, &spec.sumo, &spec.scenario, s, false, log)?;
        let env = Env::new(sim, spec.scenario.clone(), spec.cfg.clone(), spec.start)?;
        Ok(Box::new(env) as Box<dyn Member>)
    })
}
