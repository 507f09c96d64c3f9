//! The `bench` subcommand: SUMO's own speed against our client and the environment, per net,
//! as a table.
//!
//! Every measurement simulates the same interval: one episode after the warm-up, for the same
//! seeds. Bare SUMO is timed as `sumo --end warmup+duration` minus `sumo --end warmup`, which
//! cancels loading the network and the warm-up itself. Rates are SUMO steps per second
//! (a policy step is 1 s = 10 SUMO steps on highway and merge, 5 on highway-fast).

use std::process::{Command, Stdio};
use std::time::Instant;

use crate::agent::{Policy, RandomPolicy};
use crate::env::{Env, EnvConfig, EnvError, StartKind};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;
use crate::sim::traci::{launch_options, TraciSim};
use crate::sim::SimError;
use crate::traci::launch;

#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchRow {
    pub net: String,
    pub measurement: String,
    pub steps: u64,
    pub seconds: f64,
}

impl BenchRow {
    pub fn steps_per_s(&self) -> f64 {
        if self.seconds > 0.0 {
            self.steps as f64 / self.seconds
        } else {
            f64::INFINITY
        }
    }
}

/// Times of the environment's resets, seconds each.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ResetCosts {
    /// First reset of a seed: restart, warm-up, save, load, insert.
    pub first: f64,
    /// A later reset of the same seed: load the saved state, insert.
    pub cached: f64,
    /// Continuing the running traffic: remove and re-insert the ego.
    pub continued: f64,
    /// Bare SUMO's time for one episode's simulation.
    pub episode_sim: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("bare sumo run failed: {0}")]
    Bare(String),
    /// Anything else a measurement ran into (the agent, the learner, the LLM).
    #[error("{0}")]
    Run(String),
}

fn bare_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seed: u64,
    end: f64,
) -> Result<f64, BenchError> {
    let mut opts = launch_options(sumo, &scenario.sumocfg, false);
    opts.seed = seed;
    let t = Instant::now();
    let status = Command::new(&opts.binary)
        .args(opts.args())
        .envs(opts.env.iter().map(|(k, v)| (k, v)))
        .arg("--end")
        .arg(format!("{end}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map_err(|e| BenchError::Bare(e.to_string()))?;
    if !status.success() {
        return Err(BenchError::Bare(format!(
            "{} exited with {status}",
            opts.binary.display()
        )));
    }
    Ok(t.elapsed().as_secs_f64())
}

fn client_stepping(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seed: u64,
    steps: u64,
) -> Result<f64, BenchError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| BenchError::Run(e.to_string()))?;
    rt.block_on(async {
        let mut opts = launch_options(sumo, &scenario.sumocfg, false);
        opts.seed = seed;
        let (proc, mut c) = launch(&opts).await.map_err(SimError::from)?;
        c.simulation_step(scenario.ego.episode.warmup_s)
            .await
            .map_err(SimError::from)?;
        let t = Instant::now();
        for _ in 0..steps {
            c.simulation_step(0.0).await.map_err(SimError::from)?;
        }
        let s = t.elapsed().as_secs_f64();
        let _ = c.close().await;
        proc.shutdown(std::time::Duration::from_secs(2));
        Ok(s)
    })
}

/// Runs every measurement of one net over `seeds`.
pub fn bench_net(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seeds: &[u64],
    backend: crate::sim::Backend,
) -> Result<(Vec<BenchRow>, ResetCosts), BenchError> {
    let tcp = backend == crate::sim::Backend::Traci;
    let warm = scenario.ego.episode.warmup_s;
    let dur = scenario.ego.episode.duration_s;
    let substeps = u64::from(scenario.substeps_per_second());
    let steps_per_run = (dur / scenario.step_length).round() as u64;
    let row = |m: &str, steps: u64, seconds: f64| BenchRow {
        net: scenario.name.clone(),
        measurement: m.to_owned(),
        steps,
        seconds,
    };

    // Bare SUMO and the bare client once, with the TraCI rows.
    let mut bare_s = 0.0;
    let mut step_s = 0.0;
    if tcp {
        for &seed in seeds {
            let full = bare_run(sumo, scenario, seed, warm + dur)?;
            let base = bare_run(sumo, scenario, seed, warm)?;
            bare_s += (full - base).max(0.0);
        }
        for &seed in seeds {
            step_s += client_stepping(sumo, scenario, seed, steps_per_run)?;
        }
    }

    // The environment on the backend: subscriptions only, then random actions.
    let sim = crate::sim::start(backend, sumo, &scenario.sumocfg, seeds[0], false)?;
    let mut env = Env::new(sim, scenario.clone(), EnvConfig::default(), StartKind::Main)?;
    let mut policy = RandomPolicy::new(42);
    let (mut sub_s, mut sub_steps) = (0.0, 0u64);
    let (mut env_s, mut env_steps) = (0.0, 0u64);
    let mut costs = ResetCosts::default();
    let mut total_s = 0.0;
    for &seed in seeds {
        let t = Instant::now();
        let info = env.reset(seed)?;
        costs.first += t.elapsed().as_secs_f64();
        total_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        for _ in 0..steps_per_run {
            let f = env.sim_mut().step()?;
            sub_steps += 1;
            if f.ego.is_none() {
                break;
            }
        }
        sub_s += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let info2 = env.reset(seed)?;
        costs.cached += t.elapsed().as_secs_f64();
        debug_assert_eq!(info.inserted_pos, info2.inserted_pos);
        policy.begin_episode(seed);
        let mut obs = info2.observation;
        let t = Instant::now();
        loop {
            let out = env.step(
                policy
                    .act(&obs)
                    .map_err(|e| BenchError::Run(e.to_string()))?,
            )?;
            obs = out.observation;
            env_steps += substeps;
            if out.done.is_some() {
                break;
            }
        }
        env_s += t.elapsed().as_secs_f64();
        total_s += t.elapsed().as_secs_f64();

        let t = Instant::now();
        env.reset_continue()?;
        costs.continued += t.elapsed().as_secs_f64();
    }
    let n = seeds.len() as f64;
    costs.first /= n;
    costs.cached /= n;
    costs.continued /= n;
    costs.episode_sim = bare_s / n;

    // End-to-end DQN training: the paper's hyperparameters, learning from the start so that
    // every 4 environment steps carry 4 gradient steps, as in the bulk of a real run.
    let train_steps = 1_000u64;
    let cfg = crate::agent::dqn::DqnConfig {
        learning_starts: 64,
        ..Default::default()
    };
    let mut dqn = crate::agent::dqn::Dqn::new(cfg).map_err(|e| BenchError::Run(e.to_string()))?;
    let mut adapter = crate::agent::train::EnvAdapter::new(&mut env, seeds[0]);
    let t = Instant::now();
    crate::agent::train::train(
        &mut dqn,
        &mut adapter,
        train_steps,
        None,
        &indicatif::ProgressBar::hidden(),
    )
    .map_err(|e| BenchError::Run(format!("training on {}: {e}", backend.name())))?;
    let train_s = t.elapsed().as_secs_f64();

    let total = steps_per_run * seeds.len() as u64;
    let b = if tcp { "TraCI" } else { "libsumo" };
    let mut rows = Vec::new();
    if tcp {
        rows.push(row("bare sumo (no client)", total, bare_s));
        rows.push(row("TraCI client, stepping only", total, step_s));
    }
    rows.extend([
        row(
            &format!("{b} backend, ego + context + simulation subscriptions"),
            sub_steps,
            sub_s,
        ),
        row(
            &format!("env ({b}), random actions, resets excluded"),
            env_steps,
            env_s,
        ),
        row(
            &format!("env ({b}), random actions, resets included (one first reset per episode)"),
            env_steps,
            total_s,
        ),
        row(
            &format!("DQN training end to end ({b}; env + 4 gradient steps per 4 env steps)"),
            train_steps * substeps,
            train_s,
        ),
    ]);
    Ok((rows, costs))
}

/// Formats one net's rows as a Markdown table with the ratio to bare SUMO.
pub fn format_table(rows: &[BenchRow], costs: Option<&ResetCosts>) -> String {
    let bare = rows
        .iter()
        .find(|r| r.measurement.starts_with("bare"))
        .map(BenchRow::steps_per_s);
    let mut out = String::new();
    if let Some(first) = rows.first() {
        out.push_str(&format!("\n### {}\n\n", first.net));
        out.push_str("| measurement | SUMO steps | seconds | steps/s | x bare sumo |\n");
        out.push_str("|---|---:|---:|---:|---:|\n");
    }
    for r in rows {
        let ratio = match bare {
            Some(b) if b.is_finite() && b > 0.0 => format!("{:.2}", r.steps_per_s() / b),
            _ => "-".into(),
        };
        out.push_str(&format!(
            "| {} | {} | {:.3} | {:.0} | {} |\n",
            r.measurement,
            r.steps,
            r.seconds,
            r.steps_per_s(),
            ratio
        ));
    }
    if let Some(c) = costs {
        let pct = |x: f64| {
            if c.episode_sim > 0.0 {
                format!("{:.0} %", 100.0 * x / c.episode_sim)
            } else {
                "-".into()
            }
        };
        out.push_str(&format!(
            "\nreset: first of a seed {:.1} ms ({} of one episode's bare simulation), \
             from the saved state {:.1} ms ({}), continuing the traffic {:.1} ms ({}); \
             one episode simulates in {:.1} ms bare\n",
            1e3 * c.first,
            pct(c.first),
            1e3 * c.cached,
            pct(c.cached),
            1e3 * c.continued,
            pct(c.continued),
            1e3 * c.episode_sim
        ));
    }
    out
}

/// DQN gradient updates per second (batch 64, the paper's network), without SUMO.
pub fn dqn_updates_per_s(n: u32) -> Result<f64, BenchError> {
    use crate::agent::dqn::{Dqn, DqnConfig};
    let mut dqn = Dqn::new(DqnConfig::default()).map_err(|e| BenchError::Run(e.to_string()))?;
    for i in 0..2_000u32 {
        let f = i as f32;
        dqn.buffer.push(
            [20.0 + f % 10.0, 10.0, 5.0, 1.0],
            (i % 5) as usize,
            0.5,
            [21.0, 9.0, 5.0, 1.0],
            i % 40 == 0,
        );
    }
    let t = Instant::now();
    for _ in 0..n {
        dqn.train_step()
            .map_err(|e| BenchError::Run(e.to_string()))?;
    }
    Ok(f64::from(n) / t.elapsed().as_secs_f64())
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

/// Shaped training against RL-only training for `steps` policy steps on `scenario`, with the
/// LLM `client`: sequential and concurrent scoring, without a cache, with a fresh cache and
/// with the cache the previous run filled.
pub fn bench_llm(
    sumo: &SumoInstall,
    scenario: &Scenario,
    prompts: &std::path::Path,
    client: crate::llm::client::LlmClient,
    mode: crate::agent::llm_policy::ReadMode,
    steps: u64,
) -> Result<Vec<LlmBenchRow>, BenchError> {
    use crate::agent::dqn::{Dqn, DqnConfig};
    use crate::agent::llm_scorer::LlmScorer;
    use crate::agent::shaping::{LlmShaper, Scheme};
    use crate::agent::train::{self, EnvAdapter, Shaper};
    use crate::llm::cached::{CachedLlm, OnLlmError};
    use crate::llm::prompt::{PromptKind, Template};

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
    let cfg = DqnConfig {
        learning_starts: 64,
        ..Default::default()
    };
    let mut rows = Vec::new();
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
    for (label, concurrency, cached) in setups {
        let mut dqn = Dqn::new(cfg.clone()).map_err(|e| other(&e))?;
        let mut adapter = EnvAdapter::new(&mut env, 0);
        let bar = indicatif::ProgressBar::hidden();
        let t = Instant::now();
        let (requests, calls, wait_s) = match concurrency {
            None => {
                train::train(&mut dqn, &mut adapter, steps, None, &bar).map_err(|e| other(&e))?;
                (0, 0, 0.0)
            }
            Some(n) => {
                let cache = if cached {
                    Some(crate::llm::cache::AnswerCache::open(&cache_path).map_err(|e| other(&e))?)
                } else {
                    None
                };
                let llm = CachedLlm::new(client.clone(), cache).with_workers(n);
                let mut scorer = LlmScorer::new(llm, template.clone(), mode, OnLlmError::Stop);
                let mut shaper = LlmShaper::new(&mut scorer, Scheme::Dense, n);
                train::train_shaped(
                    &mut dqn,
                    &mut adapter,
                    Some(&mut shaper as &mut dyn Shaper),
                    steps,
                    None,
                    &bar,
                )
                .map_err(|e| other(&e))?;
                let s = scorer.llm.stats.report();
                (s.requests, s.calls, s.wait_s)
            }
        };
        rows.push(LlmBenchRow {
            setup: label.to_owned(),
            steps,
            wall_s: t.elapsed().as_secs_f64(),
            requests,
            calls,
            wait_s,
        });
    }
    Ok(rows)
}

/// The LLM benchmark as a Markdown table, wall time relative to the RL-only run.
pub fn format_llm_table(net: &str, model: &str, rows: &[LlmBenchRow]) -> String {
    let base = rows.first().map(|r| r.wall_s).unwrap_or(0.0);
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
