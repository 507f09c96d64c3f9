//! IDLE, random and SUMO's own driver beside every result: their metrics on the run's eval
//! net with the same episode seeds, SUMO version and environment settings, computed once and
//! kept in the baseline cache (`--baseline-cache`, by default `baseline-cache/` in the run's
//! `--out`; a sweep's children share their sweep's) for every later run with the same key (a
//! hash of those inputs, the net by content).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::training::make_env;
use super::{AgentKind, Result, RunError, RunSpec};
use crate::agent::{IdlePolicy, Policy, RandomPolicy, SumoDriver};
pub use crate::eval::metrics::BaselinesFile;
use crate::eval::metrics::Metrics;
use crate::provision::SumoInstall;
use crate::scenario::Scenario;

/// The baselines, in the order they are shown: the floor (IDLE, random) and the ceiling
/// (SUMO's own driver).
pub const AGENTS: [AgentKind; 3] = [AgentKind::Idle, AgentKind::Random, AgentKind::Sumo];
/// The random baseline's seed: the same draws for every run it stands beside.
pub const RANDOM_SEED: u64 = 0;

/// One cached baseline: what it was computed on, and its metrics.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Kept {
    pub agent: String,
    pub net: String,
    pub episodes: u64,
    pub sumo_version: String,
    pub key: String,
    pub metrics: Metrics,
}

/// A hash of everything a baseline's result depends on (`net_sha256`: the net's content).
fn key(spec: &RunSpec, net_sha256: &str, sumo_version: &str, agent: AgentKind) -> Result<String> {
    let env = toml::to_string(&spec.env)
        .map_err(|e| RunError::Usage(format!("cannot serialise the environment settings: {e}")))?;
    let inputs = serde_json::json!({
        "net_sha256": net_sha256,
        "episodes": spec.episodes,
        "sumo_version": sumo_version,
        "env": env,
        "ego_start": spec.ego_start,
        "agent": agent.name(),
        "random_seed": RANDOM_SEED,
    });
    Ok(crate::fsutil::sha256_hex(inputs.to_string().as_bytes()))
}

/// IDLE's and random's metrics on `net` for `spec`'s episodes, from the cache or computed
/// (and kept); none for a run that is itself a baseline or asked for none.
pub fn for_net(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    net: &str,
    name: &str,
) -> Result<BaselinesFile> {
    let mut out = BaselinesFile::default();
    if !spec.baselines || AGENTS.contains(&spec.agent) {
        return Ok(out);
    }
    let net_sha256 = Scenario::load(net, root)?.content_hash()?;
    for agent in AGENTS {
        let key = key(spec, &net_sha256, &sumo.version, agent)?;
        let path = spec
            .baseline_cache
            .join(format!("{name}-{}-{}.json", agent.name(), &key[..16]));
        let kept = if let Some(k) = read(&path, &key) {
            k
        } else {
            let k = compute(sumo, root, spec, net, name, agent, key)?;
            let json = serde_json::to_string_pretty(&k)
                .map_err(|e| RunError::Usage(format!("cannot serialise a baseline: {e}")))?;
            super::write(&path, json.as_bytes())?;
            k
        };
        out.agents.insert(agent.name().into(), kept.metrics);
        out.kept_in.insert(agent.name().into(), path);
    }
    Ok(out)
}

/// A kept baseline, if the file is one for this key (anything else is recomputed).
fn read(path: &Path, key: &str) -> Option<Kept> {
    let k: Kept = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    (k.key == key).then_some(k)
}

fn compute(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    net: &str,
    name: &str,
    agent: AgentKind,
    key: String,
) -> Result<Kept> {
    let mut policy: Box<dyn Policy> = match agent {
        AgentKind::Random => Box::new(RandomPolicy::new(RANDOM_SEED)),
        AgentKind::Sumo => Box::new(SumoDriver),
        _ => Box::new(IdlePolicy),
    };
    let bar = crate::eval::episode_bar(
        spec.episodes,
        &format!("baseline {} on {name}", agent.name()),
        spec.quiet,
    );
    let mut env = make_env(sumo, root, net, spec)?;
    let logs = crate::eval::run_episodes(&mut env, policy.as_mut(), 0, spec.episodes, false, &bar)?;
    bar.finish_and_clear();
    Ok(Kept {
        agent: agent.name().into(),
        net: name.into(),
        episodes: spec.episodes,
        sumo_version: sumo.version.clone(),
        key,
        metrics: crate::eval::metrics::compute_in(&logs, env.scenario().speed_score_range()),
    })
}
