//! An environment in a worker process: [`RemoteEnv`] sends one message per reset or policy
//! step to [`serve`], which runs the whole [`Env`] (its simulator in-process) there and answers
//! with the observation and the step's record. libsumo runs one simulation per process, so
//! this is how a libsumo vector of more than one runs; a simulator call per message
//! ([`crate::sim::remote::RemoteSim`]) costs several round trips a step.
//!
//! A worker's first line says which it is: an [`EnvInit`] here, a
//! [`crate::sim::remote::SimInit`] for a bare simulator.

use std::io::BufRead;

use serde::{Deserialize, Serialize};

use super::vector::{self, EpisodeStart, Member, Stepped};
use super::{Action, Env, EnvConfig, EnvError, ResetInfo, Result, StartKind};
use crate::sim::remote::{self as sim_remote, Hello, SimInit, WorkerProcess};
use crate::sim::SimError;

/// What an environment worker runs: the simulation, and the environment over it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvInit {
    pub env: SimInit,
    pub cfg: EnvConfig,
    pub start: StartKind,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
enum EnvRequest {
    Begin(EpisodeStart),
    Step(Action, EpisodeStart),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
enum EnvAnswer {
    Begun(Box<ResetInfo>),
    Stepped(Box<Stepped>),
}

/// An [`EnvError`] on the wire: the kinds the parent tells apart, the rest as text.
#[derive(Debug, Clone, Serialize, Deserialize)]
enum WireError {
    NoGap {
        lane: String,
        pos: f64,
        attempts: u32,
        search: f64,
    },
    Usage(String),
    Sim {
        message: String,
        refused: bool,
    },
}

impl From<EnvError> for WireError {
    fn from(e: EnvError) -> WireError {
        match e {
            EnvError::NoGap {
                lane,
                pos,
                attempts,
                search,
            } => WireError::NoGap {
                lane,
                pos,
                attempts,
                search,
            },
            EnvError::Usage(m) => WireError::Usage(m),
            EnvError::Sim(s) => WireError::Sim {
                refused: s.is_refused(),
                message: s.to_string(),
            },
        }
    }
}

impl WireError {
    fn into_env_error(self, index: usize) -> EnvError {
        match self {
            WireError::NoGap {
                lane,
                pos,
                attempts,
                search,
            } => EnvError::NoGap {
                lane,
                pos,
                attempts,
                search,
            },
            WireError::Usage(m) => EnvError::Usage(m),
            WireError::Sim { message, refused } => EnvError::Sim(if refused {
                SimError::Refused(message)
            } else {
                SimError::Other(format!("simulator worker {index}: {message}"))
            }),
        }
    }
}

/// An environment running in worker process `index`.
pub struct RemoteEnv {
    process: WorkerProcess,
}

impl RemoteEnv {
    /// Starts worker `index` running `init`.
    pub fn spawn(index: usize, init: &EnvInit) -> Result<RemoteEnv> {
        let (process, _) = WorkerProcess::spawn(index, init)?;
        Ok(RemoteEnv { process })
    }

    /// This worker's process id.
    pub fn pid(&self) -> u32 {
        self.process.pid()
    }

    fn call(&mut self, req: &EnvRequest) -> Result<EnvAnswer> {
        self.process.send(req)?;
        let reply: std::result::Result<EnvAnswer, WireError> = self.process.receive()?;
        reply.map_err(|e| e.into_env_error(self.process.index()))
    }

    fn out_of_turn(&self) -> EnvError {
        EnvError::Usage(format!(
            "environment worker {} answered out of turn",
            self.process.index()
        ))
    }
}

impl Member for RemoteEnv {
    fn begin(&mut self, start: EpisodeStart) -> Result<ResetInfo> {
        match self.call(&EnvRequest::Begin(start))? {
            EnvAnswer::Begun(r) => Ok(*r),
            EnvAnswer::Stepped(_) => Err(self.out_of_turn()),
        }
    }

    fn step_autoreset(&mut self, action: Action, next: EpisodeStart) -> Result<Stepped> {
        match self.call(&EnvRequest::Step(action, next))? {
            EnvAnswer::Stepped(s) => Ok(*s),
            EnvAnswer::Begun(_) => Err(self.out_of_turn()),
        }
    }
}

/// A worker process's main: reads its first line from stdin and serves an environment
/// ([`EnvInit`]) or a bare simulator ([`SimInit`]) until stdin ends. Replies go to what was
/// stdout; anything else printing there (SUMO) goes to stderr.
pub fn serve() -> std::io::Result<()> {
    let mut out = sim_remote::protocol_stdout()?;
    let stdin = std::io::stdin();
    let mut lines = stdin.lock().lines();
    let Some(first) = lines.next().transpose()? else {
        return Ok(());
    };
    let Ok(init) = serde_json::from_str::<EnvInit>(&first) else {
        return sim_remote::serve_sim(&first, lines, &mut out);
    };
    let started = init
        .env
        .scenario()
        .and_then(|sc| Ok((init.env.start(&sc)?, sc)))
        .map_err(EnvError::from)
        .and_then(|(sim, sc)| {
            let hello = Hello::of(Ok(sim.as_ref()));
            Ok((Env::new(sim, sc, init.cfg, init.start)?, hello))
        });
    let mut env = match started {
        Ok((env, hello)) => {
            sim_remote::write_line(&mut out, &hello)?;
            env
        }
        Err(e) => return sim_remote::write_line(&mut out, &Hello::of(Err(e.to_string()))),
    };
    for line in lines {
        let line = line?;
        let answer: std::result::Result<EnvAnswer, WireError> =
            match serde_json::from_str::<EnvRequest>(&line) {
                Ok(EnvRequest::Begin(s)) => {
                    vector::begin(&mut env, s).map(|r| EnvAnswer::Begun(Box::new(r)))
                }
                Ok(EnvRequest::Step(a, next)) => vector::step_autoreset(&mut env, a, next)
                    .map(|s| EnvAnswer::Stepped(Box::new(s))),
                Err(e) => Err(EnvError::Usage(format!("not a request ({e}): {line}"))),
            }
            .map_err(WireError::from);
        sim_remote::write_line(&mut out, &answer)?;
    }
    Ok(())
}
