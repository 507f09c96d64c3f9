//! The LLM rows of `bench`: shaped training against RL-only with a real LLM or the stand-in.

use std::path::Path;
use std::time::Instant;

use crate::agent::llm_policy::ReadMode;
use crate::env::{Env, EnvConfig, StartKind};
use crate::llm::client::LlmClient;
use crate::llm::prompt::Template;
use crate::provision::SumoInstall;
use crate::scenario::Scenario;
use crate::sim::traci::TraciSim;

use super::{BenchError, LlmBench};

pub(super) fn run_llm(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    llm: &LlmBench,
) -> Result<(), BenchError> {
    let mut spec: crate::llm::client::LlmSpec = llm.spec.parse()?;
    spec.allow_insecure_key = llm.allow_insecure_key;
    let model = spec.model.clone();
    let decoding = crate::llm::client::Decoding {
        constraint: llm.constraint,
        ..Default::default()
    };
    let timeout = std::time::Duration::from_secs_f64(llm.timeout_s);
    let mut client = LlmClient::connect(spec, decoding, timeout)?;
    client.retry.retries = llm.retries;
    let scenario = Scenario::load(net, root)?;
    let rows = bench_llm(sumo, &scenario, &llm.prompts, client, llm.mode, llm.steps)?;
    println!("{}", format_llm_table(net, &model, &rows));
    Ok(())
}

/// One configuration of the LLM-shaped training benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LlmBenchRow {
    pub setup: String,
    pub steps: u64,
    pub wall_s: f64,
    pub requests: u64,
    pub calls: u64,
    /// Time training was blocked waiting for answers.
    pub wait_s: f64,
}

/// How one shaped training of [`bench_llm`] asks its LLM.
struct Scoring<'a> {
    client: &'a LlmClient,
    template: &'a Template,
    mode: ReadMode,
    /// Requests in flight (0: sequential).
    workers: usize,
    /// The answer cache, if any.
    cache: Option<&'a Path>,
}

/// Shaped training against RL-only training for `steps` policy steps on `scenario`, with the
/// LLM `client`: sequential and concurrent scoring, without a cache, with a fresh cache and
/// with the cache the previous run filled.
pub fn bench_llm(
    sumo: &SumoInstall,
    scenario: &Scenario,
    prompts: &Path,
    client: LlmClient,
    mode: ReadMode,
    steps: u64,
) -> Result<Vec<LlmBenchRow>, BenchError> {
    use crate::llm::prompt::PromptKind;

    let other = |e: &dyn std::fmt::Display| BenchError::Run(e.to_string());
    let template = Template::load(PromptKind::Shaping, prompts).map_err(|e| other(&e))?;
    let sim = TraciSim::for_scenario(sumo, &scenario.sumocfg, 0, false)?;
    let mut env = Env::new(
        Box::new(sim),
        scenario.clone(),
        EnvConfig::default(),
        StartKind::default(),
    )?;
    // The first reset of a seed warms the traffic up; keep it out of every timing.
    env.reset(0)?;
    let cache_dir = tempfile::tempdir().map_err(|e| other(&e))?;
    let cache_path = cache_dir.path().join("bench-cache.sqlite");
    // (label, concurrency, cache); None concurrency = RL-only.
    let setups: [(&str, Option<usize>, bool); 5] = [
        ("RL-only (no LLM)", None, false),
        ("shaped, no cache, sequential", Some(0), false),
        ("shaped, no cache, 4 in flight", Some(4), false),
        ("shaped, fresh cache, 4 in flight", Some(4), true),
        (
            "shaped, cache of the previous run, 4 in flight",
            Some(4),
            true,
        ),
    ];
    let mut rows = Vec::new();
    for (label, concurrency, cached) in setups {
        let scoring = concurrency.map(|workers| Scoring {
            client: &client,
            template: &template,
            mode,
            workers,
            cache: cached.then_some(cache_path.as_path()),
        });
        let mut row = llm_setup_run(&mut env, scoring, steps)?;
        label.clone_into(&mut row.setup);
        rows.push(row);
    }
    Ok(rows)
}

/// One row of [`bench_llm`]: a training of `steps` policy steps, RL-only without `scoring`;
/// its `setup` is left for the caller to name.
fn llm_setup_run(
    env: &mut Env,
    scoring: Option<Scoring>,
    steps: u64,
) -> Result<LlmBenchRow, BenchError> {
    use crate::agent::dqn::{Dqn, DqnConfig};
    use crate::agent::llm_scorer::LlmScorer;
    use crate::agent::shaping::{LlmShaper, Scheme};
    use crate::agent::train::{self, EnvAdapter, Shaper};
    use crate::llm::cached::{CachedLlm, OnLlmError};

    let other = |e: &dyn std::fmt::Display| BenchError::Run(e.to_string());
    let cfg = DqnConfig {
        learning_starts: 64,
        ..Default::default()
    };
    let mut dqn = Dqn::new(cfg).map_err(|e| other(&e))?;
    let mut adapter = EnvAdapter::new(env, 0);
    let bar = indicatif::ProgressBar::hidden();
    let t = Instant::now();
    let (requests, calls, wait_s) = match scoring {
        None => {
            train::train(&mut dqn, &mut adapter, steps, None, &bar).map_err(|e| other(&e))?;
            (0, 0, 0.0)
        }
        Some(sc) => {
            let cache = match sc.cache {
                Some(p) => Some(crate::llm::cache::AnswerCache::open(p).map_err(|e| other(&e))?),
                None => None,
            };
            let llm = CachedLlm::new(sc.client.clone(), cache).with_workers(sc.workers);
            let mut scorer = LlmScorer::new(llm, sc.template.clone(), sc.mode, OnLlmError::Stop);
            let mut shaper = LlmShaper::new(&mut scorer, Scheme::Dense);
            let shaper = Some(&mut shaper as &mut dyn Shaper);
            train::train_shaped(&mut dqn, &mut adapter, shaper, steps, None, &bar)
                .map_err(|e| other(&e))?;
            let s = scorer.llm.stats.report();
            (s.requests, s.calls, s.wait_s)
        }
    };
    Ok(LlmBenchRow {
        setup: String::new(),
        steps,
        wall_s: t.elapsed().as_secs_f64(),
        requests,
        calls,
        wait_s,
    })
}

/// The LLM benchmark as a Markdown table, wall time relative to the RL-only run.
pub fn format_llm_table(net: &str, model: &str, rows: &[LlmBenchRow]) -> String {
    let base = rows.first().map_or(0.0, |r| r.wall_s);
    let mut out = format!(
        "\n### shaped training on {net} with {model}\n\n\
         | setup | policy steps | wall s | x RL-only | LLM requests | LLM calls | calls per step | waiting for the LLM |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for r in rows {
        let ratio = if base > 0.0 { r.wall_s / base } else { 0.0 };
        let per_step = r.calls as f64 / r.steps.max(1) as f64;
        let share = if r.wall_s > 0.0 {
            100.0 * r.wait_s / r.wall_s
        } else {
            0.0
        };
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.2} | {} | {} | {:.3} | {:.1} s ({:.0} %) |\n",
            r.setup, r.steps, r.wall_s, ratio, r.requests, r.calls, per_step, r.wait_s, share
        ));
    }
    out
}
