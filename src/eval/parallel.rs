//! Evaluation on several environments at once (`--jobs N`): N workers, each with its own
//! environment (its own SUMO) and its own copy of the policy (the llm agent: its own client on
//! the shared answer cache), take the next episode number in turn. Episode `i` is seeded with
//! `i` whoever runs it, and the policy is reset for it, so every episode equals its `--jobs 1`
//! run and the episodes come back in order.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use indicatif::ProgressBar;

use super::{run_episode_recorded, EpisodeLog, EvalError, MAX_EPISODES};
use crate::agent::Policy;
use crate::env::Env;
use crate::llm::cached::LlmStats;
use crate::sim::SimInfo;

/// What a parallel evaluation returns: the episodes in order, the simulation, and the LLM
/// statistics of every worker added up (the llm agent).
pub struct Evaluated {
    pub logs: Vec<EpisodeLog>,
    pub sim: SimInfo,
    pub llm: Option<LlmStats>,
}

/// Episodes `0..episodes` on `jobs` workers, each built by `make` (in its own thread);
/// `record` keeps the vehicles around the ego. The first failure stops the others after their
/// current episode and is returned.
pub fn run_parallel<E, F>(
    jobs: usize,
    episodes: u64,
    record: bool,
    bar: &ProgressBar,
    make: F,
) -> Result<Evaluated, E>
where
    E: From<EvalError> + Send,
    F: Fn() -> Result<(Env, Box<dyn Policy>), E> + Sync,
{
    let next = AtomicU64::new(0);
    let failed = AtomicBool::new(false);
    let jobs = jobs.clamp(1, episodes.max(1) as usize);
    let worker = || -> Result<Evaluated, E> {
        let run = || {
            let (mut env, mut policy) = make()?;
            let mut logs = Vec::new();
            while !failed.load(Ordering::Relaxed) {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= episodes {
                    break;
                }
                logs.push(run_episode_recorded(
                    &mut env,
                    policy.as_mut(),
                    i,
                    i,
                    record,
                )?);
                bar.inc(1);
            }
            let llm = policy.llm_stats().cloned();
            Ok(Evaluated {
                logs,
                sim: env.sim_info().clone(),
                llm,
            })
        };
        let r = run();
        if r.is_err() {
            failed.store(true, Ordering::Relaxed);
        }
        r
    };
    let results: Vec<Result<Evaluated, E>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs).map(|_| s.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(EvalError::WorkerPanicked.into()))
            })
            .collect()
    });
    merge(results, episodes)
}

/// The workers' results as one: episodes sorted by number, LLM statistics added up.
fn merge<E: From<EvalError>>(
    results: Vec<Result<Evaluated, E>>,
    episodes: u64,
) -> Result<Evaluated, E> {
    let mut logs = Vec::with_capacity(episodes.min(MAX_EPISODES) as usize);
    let (mut sim, mut llm) = (None, None::<LlmStats>);
    for r in results {
        let e = r?;
        logs.extend(e.logs);
        sim = Some(e.sim);
        if let Some(s) = e.llm {
            llm.get_or_insert_with(LlmStats::default).merge(&s);
        }
    }
    logs.sort_by_key(|l| l.episode);
    let sim = sim.ok_or(EvalError::NoWorker)?;
    Ok(Evaluated { logs, sim, llm })
}
