//! Evaluating a run's agent on each net: its policy (in memory, or loaded by each of
//! `--jobs N`'s workers), the episodes, and `eval/<net>/` (records and `metrics.json`).

use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use serde::Serialize;

use super::llm_setup::cached_llm;
use super::training::make_env;
use super::{write, AgentKind, Result, RunError, RunSpec};
use crate::agent::dqn::{Dqn, DqnPolicy};
use crate::agent::train;
use crate::agent::{IdlePolicy, Policy, RandomPolicy, SumoDriver};
use crate::eval::{self, metrics::Metrics, EpisodeLog};
use crate::provision::SumoInstall;

#[derive(Serialize)]
pub(super) struct MetricsFile<'a> {
    net: &'a str,
    agent: &'static str,
    train_net: Option<&'a str>,
    train_steps: Option<u64>,
    seed: u64,
    backend: &'static str,
    sumo_version: &'a str,
    traci_api: i32,
    /// The background traffic the episodes ran in.
    traffic: &'a crate::traffic::Traffic,
    #[serde(flatten)]
    metrics: &'a Metrics,
    /// LLM calls, fallbacks and latency (llm agent).
    #[serde(skip_serializing_if = "Option::is_none")]
    llm: Option<serde_json::Value>,
}

pub(super) fn policy_for(spec: &RunSpec, trained: Option<Dqn>) -> Result<Box<dyn Policy>> {
    Ok(match spec.agent {
        AgentKind::Idle => Box::new(IdlePolicy),
        AgentKind::Random => Box::new(RandomPolicy::new(spec.seed)),
        AgentKind::Sumo => Box::new(SumoDriver),
        AgentKind::Rl | AgentKind::Shaped => {
            let dqn = match (trained, model_source(spec)) {
                (Some(d), _) => d,
                (None, Some(m)) => train::load_policy(&m, &spec.env.observation)?,
                (None, None) => {
                    return Err(RunError::Usage(
                        "nothing to evaluate: train first or pass --model".into(),
                    ))
                }
            };
            Box::new(DqnPolicy::from_dqn(dqn))
        }
        AgentKind::Llm => {
            let template = crate::llm::prompt::Template::load(
                crate::llm::prompt::PromptKind::Action,
                &spec.prompts,
            )?;
            Box::new(crate::agent::llm_policy::LlmPolicy::new(
                cached_llm(spec)?,
                template,
                spec.llm_mode,
                spec.on_llm_error,
            ))
        }
    })
}

/// Where a trained agent's weights are read from when they are not in memory (each of
/// `--jobs N`'s workers loads its own copy): `--model`, else the checkpoint this run's
/// training wrote into its directory.
pub(super) fn model_source(spec: &RunSpec) -> Option<PathBuf> {
    spec.model
        .clone()
        .or_else(|| spec.agent.trains().then(|| spec.out.clone()))
}

/// Evaluates `policy` on `net` and writes `eval/<name>/` (episodes, metrics, neighbours);
/// returns the name and the metrics.
pub(super) fn eval_net(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    net: &str,
    policy: &mut dyn Policy,
) -> Result<(String, Metrics)> {
    // Not the scenario's file stem: two nets may share one, and the report finds the
    // results by this name.
    let name = eval::net_dir_name(net);
    let bar = eval::episode_bar(spec.episodes, &format!("eval {name}"), spec.quiet);
    let mut llm = None;
    let (logs, info, range) = if spec.jobs > 1 {
        let e = eval_parallel(sumo, root, net, spec, &bar)?;
        llm = e
            .llm
            .map(|s| serde_json::to_value(s.report()).unwrap_or_default());
        // The workers' environments are gone; the scenario says the range.
        let range = crate::scenario::Scenario::load(net, root)?.speed_score_range();
        (e.logs, e.sim, range)
    } else {
        let mut env = make_env(sumo, root, net, spec)?;
        let logs = eval::run_episodes(
            &mut env,
            policy,
            0,
            spec.episodes,
            spec.record_neighbours,
            &bar,
        )?;
        (
            logs,
            env.sim_info().clone(),
            env.scenario().speed_score_range(),
        )
    };
    bar.finish_and_clear();
    let m = eval::metrics::compute_in(&logs, range);
    let dir = spec.out.join("eval").join(&name);
    write_eval_records(spec, &dir, &logs)?;
    let mf = MetricsFile {
        net: &name,
        agent: spec.agent.name(),
        train_net: spec.train_net.as_deref().filter(|_| spec.agent.trains()),
        train_steps: spec.agent.trains().then_some(spec.steps),
        seed: spec.seed,
        backend: info.backend,
        sumo_version: &info.sumo_version,
        traci_api: info.api_version,
        traffic: &spec.env.traffic,
        metrics: &m,
        llm: llm.or_else(|| policy.stats()),
    };
    let json = serde_json::to_string_pretty(&mf)
        .map_err(|e| RunError::Usage(format!("cannot serialise metrics: {e}")))?;
    write(&dir.join("metrics.json"), json.as_bytes())?;
    Ok((name, m))
}

/// `episodes.csv` and, with `--record neighbours`, `neighbours.csv` in `dir`.
pub(super) fn write_eval_records(spec: &RunSpec, dir: &Path, logs: &[EpisodeLog]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|error| RunError::Write {
        path: dir.to_path_buf(),
        error,
    })?;
    eval::write_episodes_csv(&dir.join("episodes.csv"), logs).map_err(|error| RunError::Write {
        path: dir.join("episodes.csv"),
        error,
    })?;
    if spec.record_neighbours {
        let path = dir.join("neighbours.csv");
        eval::write_neighbours_csv(&path, logs).map_err(|error| RunError::Write { path, error })?;
    }
    Ok(())
}

/// `eval --jobs N` (see [`eval::parallel`]): each worker builds its own SUMO and its own copy
/// of the policy.
pub(super) fn eval_parallel(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    spec: &RunSpec,
    bar: &ProgressBar,
) -> Result<eval::parallel::Evaluated> {
    eval::parallel::run_parallel(
        spec.jobs,
        spec.episodes,
        spec.record_neighbours,
        bar,
        || Ok((make_env(sumo, root, net, spec)?, policy_for(spec, None)?)),
    )
}
