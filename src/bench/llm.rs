//! The LLM rows of `bench`: shaped training (sequential scoring against requests in flight,
//! on one environment and on vectors) and LLM-only evaluation at several `--jobs`, against a
//! real server or the loopback stand-in of a batching GPU server (`--llm standin`); then what
//! the paper's hybrid grid would take at 0.3 s per call.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::agent::llm_policy::{LlmPolicy, ReadMode};
use crate::agent::Policy;
use crate::env::{Env, EnvConfig, StartKind};
use crate::llm::cached::{CachedLlm, OnLlmError};
use crate::llm::client::LlmClient;
use crate::llm::prompt::{PromptKind, Template};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;
use crate::sim::traci::TraciSim;

use super::{standin, BenchError, LlmBench};

/// The requests in flight of the concurrent rows: what the stand-in serves at once by default.
const IN_FLIGHT: usize = 32;
/// Vector sizes of the shaped rows.
const ENVS: [usize; 4] = [1, 2, 4, 8];
/// `--jobs` of the LLM-only rows.
const JOBS: [usize; 4] = [1, 2, 4, 8];
/// The paper's hybrid grid: 2 LLMs x 3 schemes x 2 budgets, at 20k steps (the 50k budget
/// is more, so this is the lower bound the issue quotes), and its latency per call.
const PAPER_HYBRID_CELLS: f64 = 12.0;
const PAPER_CELL_STEPS: f64 = 20_000.0;
const PAPER_LATENCY_S: f64 = 0.3;

fn other(e: &dyn std::fmt::Display) -> BenchError {
    BenchError::Run(e.to_string())
}

pub(super) fn run_llm(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    llm: &LlmBench,
) -> Result<(), BenchError> {
    // The stand-in lives as long as the benchmark; its label says what it is.
    let server = (llm.spec == "standin")
        .then(|| standin::start(llm.standin_latency, llm.standin_slots))
        .transpose()
        .map_err(|e| other(&e))?;
    let spec_text = server
        .as_ref()
        .map_or_else(|| llm.spec.clone(), standin::StandIn::spec);
    let mut spec: crate::llm::client::LlmSpec = spec_text.parse()?;
    spec.allow_insecure_key = llm.allow_insecure_key;
    spec.proxy.clone_from(&llm.proxy);
    let label = match &server {
        Some(_) => format!(
            "the loopback stand-in of a batching server ({} ms per request, {} at once; \
             answers from a hash of the prompt, not a model)",
            llm.standin_latency.as_millis(),
            llm.standin_slots
        ),
        None => format!("{} at {}", spec.model, spec.url),
    };
    let decoding = crate::llm::client::Decoding {
        constraint: llm.constraint,
        ..Default::default()
    };
    let timeout = Duration::from_secs_f64(llm.timeout_s);
    let mut client = LlmClient::connect(spec, decoding, timeout)?;
    client.retry.retries = llm.retries;
    let scenario = Scenario::load(net, root)?;
    let rows = bench_llm(sumo, &scenario, &llm.prompts, &client, llm.mode, llm.steps)?;
    println!("{}", format_llm_table(net, &label, &rows));
    println!(
        "{}",
        paper_grid_line(&rows, server.as_ref().map(|_| llm.standin_latency))
    );
    let eval = bench_llm_eval(
        sumo,
        &scenario,
        &llm.prompts,
        &client,
        llm.mode,
        llm.episodes,
    )?;
    println!("{}", format_eval_table(net, &label, &eval));
    Ok(())
}

/// One configuration of the LLM-shaped training benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LlmBenchRow {
    pub setup: String,
    /// Environments trained on at once (0: RL-only, no LLM).
    pub envs: usize,
    /// Requests in flight (0: sequential; RL-only rows too).
    pub in_flight: usize,
    pub steps: u64,
    pub wall_s: f64,
    pub requests: u64,
    pub calls: u64,
    /// Time training was blocked waiting for answers.
    pub wait_s: f64,
}

/// How one shaped training of [`bench_llm`] asks its LLM.
#[derive(Clone, Copy)]
struct Scoring<'a> {
    client: &'a LlmClient,
    template: &'a Template,
    mode: ReadMode,
    /// Requests in flight (0: sequential).
    workers: usize,
    /// The answer cache, if any.
    cache: Option<&'a Path>,
}

/// Shaped training against RL-only training for `steps` policy steps (rounded up to whole
/// vector steps) on `scenario`, with the LLM `client`: sequential scoring, [`IN_FLIGHT`]
/// requests in flight on one environment and on vectors of [`ENVS`], and on one environment a
/// fresh cache and the cache the previous run filled.
pub fn bench_llm(
    sumo: &SumoInstall,
    scenario: &Scenario,
    prompts: &Path,
    client: &LlmClient,
    mode: ReadMode,
    steps: u64,
) -> Result<Vec<LlmBenchRow>, BenchError> {
    let template = Template::load(PromptKind::Shaping, prompts).map_err(|e| other(&e))?;
    let mut env = traci_env(sumo, scenario)?;
    // The first reset of a seed warms the traffic up; keep it out of every timing.
    env.reset(0)?;
    let cache_dir = tempfile::tempdir().map_err(|e| other(&e))?;
    let cache_path = cache_dir.path().join("bench-cache.sqlite");
    let scoring = |workers, cached: bool| Scoring {
        client,
        template: &template,
        mode,
        workers,
        cache: cached.then_some(cache_path.as_path()),
    };
    let mut rows = Vec::new();
    let mut single = |label: &str, sc: Option<Scoring>| -> Result<(), BenchError> {
        let mut row = single_run(&mut env, sc, steps)?;
        label.clone_into(&mut row.setup);
        rows.push(row);
        Ok(())
    };
    single("RL-only (no LLM)", None)?;
    single("shaped, sequential scoring", Some(scoring(0, false)))?;
    single(
        &format!("shaped, {IN_FLIGHT} in flight"),
        Some(scoring(IN_FLIGHT, false)),
    )?;
    single(
        &format!("shaped, {IN_FLIGHT} in flight, fresh cache"),
        Some(scoring(IN_FLIGHT, true)),
    )?;
    single(
        &format!("shaped, {IN_FLIGHT} in flight, the previous run's cache"),
        Some(scoring(IN_FLIGHT, true)),
    )?;
    for n in ENVS.into_iter().filter(|&n| n > 1) {
        let mut row = vector_run(sumo, scenario, n, scoring(IN_FLIGHT, false), steps)?;
        row.setup = format!("shaped, --envs {n}, {IN_FLIGHT} in flight");
        rows.push(row);
    }
    Ok(rows)
}

/// The environment every row runs on: `scenario` over TraCI, default settings and start.
fn traci_env(sumo: &SumoInstall, scenario: &Scenario) -> Result<Env, BenchError> {
    let sim = TraciSim::for_scenario(sumo, scenario, 0, false)?;
    let cfg = EnvConfig::default();
    Ok(Env::new(
        Box::new(sim),
        scenario.clone(),
        cfg,
        StartKind::default(),
    )?)
}

/// A fresh learner that starts learning early, so every stretch carries gradient steps.
fn learner() -> Result<crate::agent::dqn::Dqn, BenchError> {
    let cfg = crate::agent::dqn::DqnConfig {
        learning_starts: 64,
        ..Default::default()
    };
    crate::agent::dqn::Dqn::new(cfg).map_err(|e| other(&e))
}

/// The scorer of one shaped row.
fn scorer(sc: Scoring) -> Result<crate::agent::llm_scorer::LlmScorer, BenchError> {
    let cache = match sc.cache {
        Some(p) => Some(crate::llm::cache::AnswerCache::open(p).map_err(|e| other(&e))?),
        None => None,
    };
    let llm = CachedLlm::new(sc.client.clone(), cache).with_workers(sc.workers);
    Ok(crate::agent::llm_scorer::LlmScorer::new(
        llm,
        sc.template.clone(),
        sc.mode,
        OnLlmError::Stop,
    ))
}

/// One row on one environment: a training of `steps` policy steps, RL-only without
/// `scoring`; its `setup` is left for the caller to name.
fn single_run(
    env: &mut Env,
    scoring: Option<Scoring>,
    steps: u64,
) -> Result<LlmBenchRow, BenchError> {
    use crate::agent::shaping::{LlmShaper, Scheme};
    use crate::agent::train::{self, EnvAdapter, Shaper};

    let mut dqn = learner()?;
    let mut adapter = EnvAdapter::new(env, 0);
    let bar = indicatif::ProgressBar::hidden();
    let t = Instant::now();
    let Some(sc) = scoring else {
        train::train(&mut dqn, &mut adapter, steps, None, &bar).map_err(|e| other(&e))?;
        return Ok(row(0, 0, steps, t.elapsed().as_secs_f64(), None));
    };
    let mut scorer = scorer(sc)?;
    let mut shaper = LlmShaper::new(&mut scorer, Scheme::Dense);
    let shaper = Some(&mut shaper as &mut dyn Shaper);
    train::train_shaped(&mut dqn, &mut adapter, shaper, steps, None, &bar)
        .map_err(|e| other(&e))?;
    let wall = t.elapsed().as_secs_f64();
    Ok(row(1, sc.workers, steps, wall, Some(&scorer.llm.stats)))
}

fn row(
    envs: usize,
    in_flight: usize,
    steps: u64,
    wall_s: f64,
    stats: Option<&crate::llm::cached::LlmStats>,
) -> LlmBenchRow {
    let s = stats
        .map(crate::llm::cached::LlmStats::report)
        .unwrap_or_default();
    LlmBenchRow {
        setup: String::new(),
        envs,
        in_flight,
        steps,
        wall_s,
        requests: s.requests,
        calls: s.calls,
        wait_s: s.wait_s,
    }
}

/// One row on a vector of `n` environments (TraCI), the steps rounded up to whole vector
/// steps; every environment's first warm-up happens before the clock starts.
fn vector_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    n: usize,
    sc: Scoring,
    steps: u64,
) -> Result<LlmBenchRow, BenchError> {
    use crate::agent::shaping::{LlmShaper, Scheme};
    use crate::agent::train::{self, RlVecEnv, TrainResets, VecEnvAdapter};

    let spec = crate::env::vector::VecEnvSpec {
        backend: crate::sim::Backend::Traci,
        sumo: sumo.clone(),
        scenario: scenario.clone(),
        cfg: EnvConfig::default(),
        start: StartKind::default(),
        log: None,
    };
    let vector = crate::env::vector::launch(spec, n, 0)?;
    let mut adapter = VecEnvAdapter::new(vector, 0, TrainResets::Continue);
    adapter.reset().map_err(|e| other(&e))?;
    let steps = steps.div_ceil(n as u64) * n as u64;
    let mut dqn = learner()?;
    let mut scorer = scorer(sc)?;
    let mut shaper = LlmShaper::new(&mut scorer, Scheme::Dense);
    let bar = indicatif::ProgressBar::hidden();
    let t = Instant::now();
    train::train_vec_shaped(&mut dqn, &mut adapter, Some(&mut shaper), steps, None, &bar)
        .map_err(|e| other(&e))?;
    let wall = t.elapsed().as_secs_f64();
    Ok(row(n, sc.workers, steps, wall, Some(&scorer.llm.stats)))
}

/// Steps per second of a row.
fn rate(r: &LlmBenchRow) -> f64 {
    if r.wall_s > 0.0 {
        r.steps as f64 / r.wall_s
    } else {
        0.0
    }
}

/// The shaped-training rows as a Markdown table, each against sequential scoring's steps/s.
pub fn format_llm_table(net: &str, model: &str, rows: &[LlmBenchRow]) -> String {
    let sequential = rows
        .iter()
        .find(|r| r.envs == 1 && r.in_flight == 0)
        .map_or(0.0, rate);
    let mut out = format!(
        "\n### shaped training on {net} with {model}\n\n\
         | setup | policy steps | wall s | steps/s | x sequential | LLM requests | LLM calls | waiting for the LLM |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for r in rows {
        let x = if sequential > 0.0 {
            format!("{:.2}", rate(r) / sequential)
        } else {
            "-".into()
        };
        let share = if r.wall_s > 0.0 {
            100.0 * r.wait_s / r.wall_s
        } else {
            0.0
        };
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {x} | {} | {} | {:.1} s ({:.0} %) |\n",
            r.setup,
            r.steps,
            r.wall_s,
            rate(r),
            r.requests,
            r.calls,
            r.wait_s,
            share
        ));
    }
    out
}

/// Seconds per step of `r` with its LLM waiting scaled from `latency` to the paper's 0.3 s
/// per call (waiting grows in proportion to the latency; the rest is simulation and
/// learning). Without a known latency (a real server), the row's own.
fn seconds_per_step_at_paper_latency(r: &LlmBenchRow, latency: Option<Duration>) -> f64 {
    let scale = latency.map_or(1.0, |l| PAPER_LATENCY_S / l.as_secs_f64().max(1e-9));
    (r.wall_s - r.wait_s + r.wait_s * scale) / r.steps.max(1) as f64
}

/// What the paper's hybrid grid would take, sequential against the fastest shaped row.
fn paper_grid_line(rows: &[LlmBenchRow], latency: Option<Duration>) -> String {
    let shaped = |r: &&LlmBenchRow| r.envs > 0 && r.calls > 0;
    let Some(seq) = rows.iter().filter(shaped).find(|r| r.in_flight == 0) else {
        return String::new();
    };
    let best = rows
        .iter()
        .filter(shaped)
        .min_by(|a, b| {
            let (x, y) = (
                seconds_per_step_at_paper_latency(a, latency),
                seconds_per_step_at_paper_latency(b, latency),
            );
            x.total_cmp(&y)
        })
        .unwrap_or(seq);
    let hours = |r: &LlmBenchRow| {
        seconds_per_step_at_paper_latency(r, latency) * PAPER_HYBRID_CELLS * PAPER_CELL_STEPS
            / 3600.0
    };
    let how = match latency {
        Some(l) => format!(
            "this run's waiting scaled from {} ms to 300 ms per call",
            l.as_millis()
        ),
        None => "at this server's own latency".into(),
    };
    format!(
        "The paper's {PAPER_HYBRID_CELLS} hybrid cells at {PAPER_CELL_STEPS} steps ({how}): \
         sequential scoring {:.1} h, {} {:.1} h.\n",
        hours(seq),
        best.setup,
        hours(best)
    )
}

/// One LLM-only evaluation row.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LlmEvalRow {
    pub jobs: usize,
    pub episodes: u64,
    pub steps: u64,
    pub wall_s: f64,
    pub requests: u64,
    pub calls: u64,
}

/// LLM-only evaluation of `episodes` episodes (episode i seeded with i) at each of [`JOBS`],
/// every row with a fresh client and no cache, so every step asks the server.
pub fn bench_llm_eval(
    sumo: &SumoInstall,
    scenario: &Scenario,
    prompts: &Path,
    client: &LlmClient,
    mode: ReadMode,
    episodes: u64,
) -> Result<Vec<LlmEvalRow>, BenchError> {
    let template = Template::load(PromptKind::Action, prompts).map_err(|e| other(&e))?;
    let make = || -> Result<(Env, Box<dyn Policy>), BenchError> {
        let env = traci_env(sumo, scenario)?;
        let llm = CachedLlm::new(client.clone(), None);
        let policy = LlmPolicy::new(llm, template.clone(), mode, OnLlmError::Stop);
        Ok((env, Box::new(policy)))
    };
    let bar = indicatif::ProgressBar::hidden();
    JOBS.into_iter()
        .map(|jobs| {
            let t = Instant::now();
            let e = crate::eval::parallel::run_parallel(jobs, episodes, false, &bar, make)?;
            let s = e.llm.map(|s| s.report()).unwrap_or_default();
            Ok(LlmEvalRow {
                jobs,
                episodes,
                steps: e.logs.iter().map(|l| l.steps.len() as u64).sum(),
                wall_s: t.elapsed().as_secs_f64(),
                requests: s.requests,
                calls: s.calls,
            })
        })
        .collect()
}

/// The LLM-only rows as a Markdown table, each against `--jobs 1`.
pub fn format_eval_table(net: &str, model: &str, rows: &[LlmEvalRow]) -> String {
    let one = rows.first().map_or(0.0, |r| r.wall_s);
    let mut out = format!(
        "\n### LLM-only evaluation on {net} with {model}\n\n\
         | --jobs | episodes | policy steps | wall s | x --jobs 1 | LLM requests | LLM calls |\n\
         |---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for r in rows {
        let x = if r.wall_s > 0.0 { one / r.wall_s } else { 0.0 };
        out.push_str(&format!(
            "| {} | {} | {} | {:.1} | {x:.2} | {} | {} |\n",
            r.jobs, r.episodes, r.steps, r.wall_s, r.requests, r.calls
        ));
    }
    out
}
