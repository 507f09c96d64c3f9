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

/// Times of the environment's resets, seconds each.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ResetCosts {
    /// A reset with a seed: restart, warm-up, insert.
    pub seeded: f64,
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

/// Seconds bare SUMO spends simulating from 0 to `end`: its own account (simulated time over
/// its real-time factor), which leaves out process start-up and loading the network; the
/// wall time of the whole process if it prints none.
fn bare_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seed: u64,
    end: f64,
) -> Result<f64, BenchError> {
    let mut opts = launch_options(sumo, &scenario.sumocfg, false);
    opts.seed = seed;
    let mut cmd = Command::new(&opts.binary);
    crate::traci::launcher::die_with_parent(&mut cmd);
    let t = Instant::now();
    let out = cmd
        .args(opts.args())
        .envs(opts.env.iter().map(|(k, v)| (k, v)))
        .arg("--end")
        .arg(format!("{end}"))
        .args(["--duration-log.disable", "false", "--verbose", "true"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map_err(|e| BenchError::Bare(e.to_string()))?;
    let wall = t.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(BenchError::Bare(format!(
            "{} exited with {}",
            opts.binary.display(),
            out.status
        )));
    }
    Ok(simulation_seconds(&String::from_utf8_lossy(&out.stdout), end).unwrap_or(wall))
}

/// The simulation loop's seconds from SUMO's `Real time factor: X` line.
fn simulation_seconds(report: &str, end: f64) -> Option<f64> {
    let rtf: f64 = report
        .lines()
        .find_map(|l| l.trim().strip_prefix("Real time factor:"))?
        .trim()
        .parse()
        .ok()?;
    (rtf.is_finite() && rtf > 0.0).then(|| end / rtf)
}

/// The best (fastest) of repeated timings: this kind of machine slows down by up to 2x
/// from one run to the next, and the noise only ever adds time.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Best {
    pub steps: u64,
    pub seconds: f64,
}

impl Best {
    fn add(&mut self, steps: u64, seconds: f64) {
        if steps > 0 && (self.steps == 0 || seconds / (steps as f64) < self.per_step()) {
            *self = Best { steps, seconds };
        }
    }

    fn per_step(&self) -> f64 {
        self.seconds / self.steps.max(1) as f64
    }

    pub fn steps_per_s(&self) -> f64 {
        if self.seconds > 0.0 {
            self.steps as f64 / self.seconds
        } else {
            0.0
        }
    }
}

/// One backend's rows of a net.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BackendBench {
    pub backend: String,
    /// SUMO alone in the backend: the warmed-up traffic without the ego, advanced over the
    /// whole interval in one call.
    pub alone: Best,
    /// The environment with random actions, resets excluded; SUMO steps.
    pub env: Best,
    /// DQN training end to end (env, acting, replay, gradient steps, continued resets).
    pub train: Best,
    /// The same with the gradient steps overlapped with the simulation (`overlap`).
    pub train_overlap: Best,
    pub resets: ResetCosts,
}

/// Everything measured on one net.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NetBench {
    pub net: String,
    /// SUMO steps per policy step.
    pub substeps: u32,
    pub bare: Best,
    pub updates_per_s: f64,
    pub backends: Vec<BackendBench>,
}

/// Policy steps (1 s each) of each end-to-end training measurement. Bare SUMO and the
/// environment cover the same simulated interval, from the end of the warm-up: traffic grows
/// denser over a scenario's first minutes, and SUMO's step cost with it, so every rate is
/// taken over the same stretch of traffic.
const TRAIN_STEPS: u64 = 500;

/// Runs every measurement of one net `reps` times, interleaved (bare SUMO, then each backend),
/// and keeps the best of each.
pub fn bench_net(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    backends: &[crate::sim::Backend],
) -> Result<NetBench, BenchError> {
    let warm = scenario.ego.episode.warmup_s;
    let span = TRAIN_STEPS as f64;
    let dt = scenario.step_length;
    let mut out = NetBench {
        net: scenario.name.clone(),
        substeps: scenario.substeps_per_second(),
        updates_per_s: dqn_updates_per_s(300)?,
        ..NetBench::default()
    };
    let mut envs = Vec::new();
    for &b in backends {
        let sim = crate::sim::start(b, sumo, &scenario.sumocfg, 0, false)?;
        envs.push(Env::new(
            sim,
            scenario.clone(),
            EnvConfig::default(),
            StartKind::Main,
        )?);
        out.backends.push(BackendBench {
            backend: b.name().to_owned(),
            ..BackendBench::default()
        });
    }
    let mut bare_full = Best::default();
    let mut bare_base = Best::default();
    let mut seeded = vec![f64::INFINITY; envs.len()];
    let mut continued = vec![f64::INFINITY; envs.len()];
    let sim_steps = (span / dt).round() as u64;
    for rep in 0..reps.max(1) {
        let seed = rep;
        bare_full.add(1, bare_run(sumo, scenario, seed, warm + span)?);
        bare_base.add(1, bare_run(sumo, scenario, seed, warm)?);
        for (k, env) in envs.iter_mut().enumerate() {
            let b = &mut out.backends[k];
            env.load_traffic(seed)?;
            let t = Instant::now();
            env.sim_mut().run_until(warm + span)?;
            b.alone.add(sim_steps, t.elapsed().as_secs_f64());
            let t = Instant::now();
            let info = env.reset(seed)?;
            seeded[k] = seeded[k].min(t.elapsed().as_secs_f64());
            let mut policy = RandomPolicy::new(seed);
            policy.begin_episode(seed);
            let mut obs = info.observation;
            let (mut steps, mut secs) = (0u64, 0.0);
            let (mut cont_s, mut conts) = (0.0, 0u32);
            while env.sim_mut().time() < warm + span {
                let a = policy
                    .act(&obs)
                    .map_err(|e| BenchError::Run(e.to_string()))?;
                let before = env.sim_mut().time();
                let t = Instant::now();
                let o = env.step(a)?;
                secs += t.elapsed().as_secs_f64();
                steps += ((env.sim_mut().time() - before) / dt).round() as u64;
                obs = o.observation;
                if o.done.is_some() {
                    let t = Instant::now();
                    obs = env.reset_continue()?.observation;
                    cont_s += t.elapsed().as_secs_f64();
                    conts += 1;
                }
            }
            b.env.add(steps, secs);
            if conts > 0 {
                continued[k] = continued[k].min(cont_s / f64::from(conts));
            }

            // End-to-end DQN training: the paper's hyperparameters, learning from the start so
            // that every 4 environment steps carry 4 gradient steps, as in the bulk of a run;
            // in SB3's order, then with the gradient steps overlapped with the simulation.
            for overlap in [false, true] {
                let cfg = crate::agent::dqn::DqnConfig {
                    learning_starts: 64,
                    overlap,
                    ..Default::default()
                };
                let mut dqn =
                    crate::agent::dqn::Dqn::new(cfg).map_err(|e| BenchError::Run(e.to_string()))?;
                let mut adapter = crate::agent::train::EnvAdapter::new(env, seed);
                let t = Instant::now();
                crate::agent::train::train(
                    &mut dqn,
                    &mut adapter,
                    TRAIN_STEPS,
                    None,
                    &indicatif::ProgressBar::hidden(),
                )
                .map_err(|e| BenchError::Run(format!("training on {}: {e}", b.backend)))?;
                let secs = t.elapsed().as_secs_f64();
                // From the end of the seed's warm-up (the adapter's first reset).
                let steps = ((env.sim_mut().time() - warm) / dt).round().max(0.0) as u64;
                if overlap {
                    b.train_overlap.add(steps, secs);
                } else {
                    b.train.add(steps, secs);
                }
            }
        }
    }
    out.bare = Best {
        steps: sim_steps,
        seconds: (bare_full.seconds - bare_base.seconds).max(1e-9),
    };
    let episode_sim = out.bare.seconds * scenario.ego.episode.duration_s / span;
    for (k, b) in out.backends.iter_mut().enumerate() {
        b.resets = ResetCosts {
            seeded: seeded[k],
            continued: if continued[k].is_finite() {
                continued[k]
            } else {
                0.0
            },
            episode_sim,
        };
    }
    Ok(out)
}

/// One net's measurements as a Markdown table, rates as SUMO steps per second and as a ratio
/// to bare SUMO, then the resets.
pub fn format_table(b: &NetBench) -> String {
    let bare = b.bare.steps_per_s();
    let ratio = |r: f64| {
        if bare > 0.0 {
            format!("{:.2}", r / bare)
        } else {
            "-".into()
        }
    };
    let mut out = format!(
        "\n### {}\n\n| measurement | SUMO steps/s | x bare sumo |\n|---|---:|---:|\n",
        b.net
    );
    let mut row = |label: String, rate: f64| {
        out.push_str(&format!("| {label} | {rate:.0} | {} |\n", ratio(rate)));
    };
    row(
        format!("bare sumo (no client), {} steps", b.bare.steps),
        bare,
    );
    for be in &b.backends {
        row(
            format!(
                "sumo alone in the {} backend (no ego, one call for the interval)",
                be.backend
            ),
            be.alone.steps_per_s(),
        );
    }
    for be in &b.backends {
        row(
            format!("env ({}), random actions, resets excluded", be.backend),
            be.env.steps_per_s(),
        );
    }
    // One gradient step per policy step (4 every 4 environment steps).
    row(
        format!(
            "DQN gradient updates alone: {:.0}/s, one per policy step of {} SUMO steps",
            b.updates_per_s, b.substeps
        ),
        b.updates_per_s * f64::from(b.substeps),
    );
    for be in &b.backends {
        row(
            format!("DQN training end to end ({})", be.backend),
            be.train.steps_per_s(),
        );
        row(
            format!(
                "DQN training end to end ({}), gradient steps overlapped (`--dqn overlap=true`)",
                be.backend
            ),
            be.train_overlap.steps_per_s(),
        );
    }
    out.push('\n');
    for be in &b.backends {
        let c = &be.resets;
        let pct = |x: f64| {
            if c.episode_sim > 0.0 {
                format!("{:.0} %", 100.0 * x / c.episode_sim)
            } else {
                "-".into()
            }
        };
        out.push_str(&format!(
            "reset ({}): with a seed (restart, warm-up) {:.1} ms ({} of one episode's bare \
             simulation, {:.1} ms), continuing the traffic {:.1} ms ({})\n",
            be.backend,
            1e3 * c.seeded,
            pct(c.seeded),
            1e3 * c.episode_sim,
            1e3 * c.continued,
            pct(c.continued),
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
        dqn.record(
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

#[cfg(test)]
mod tests {
    #[test]
    fn sumo_performance_report_gives_simulation_seconds() {
        let r = "Performance:\n Duration: 2.17s\n Real time factor: 299.539\n UPS: 335657.6\n";
        let s = super::simulation_seconds(r, 650.0).unwrap();
        assert!((s - 650.0 / 299.539).abs() < 1e-9);
        assert_eq!(super::simulation_seconds("Duration: 1s", 650.0), None);
        assert_eq!(
            super::simulation_seconds(" Real time factor: inf", 650.0),
            None
        );
    }
}

/// The vector environment's rate with `n` environments.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct VecRate {
    pub n: usize,
    /// SUMO steps of all environments together per second of wall time.
    pub best: Best,
}

/// Environments in the vector rows of `bench`.
pub const VEC_SIZES: [usize; 3] = [1, 2, 4];

/// The vector environment (TraCI, one SUMO and one thread per environment) at each size in
/// `sizes`, `reps` times, the best kept: random actions over the same stretch as the other
/// rows (every environment simulates the `TRAIN_STEPS` seconds after its warm-up), resets
/// excluded (the vector steps in which an episode ended and its environment reset are left
/// out of both the time and the step count; later episodes continue the traffic, or start
/// fresh traffic where it has no gap for the ego).
pub fn bench_vector(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    sizes: &[usize],
) -> Result<Vec<VecRate>, BenchError> {
    let mut out: Vec<VecRate> = sizes
        .iter()
        .map(|&n| VecRate {
            n,
            best: Best::default(),
        })
        .collect();
    for rep in 0..reps.max(1) {
        for r in &mut out {
            let (steps, secs) = vector_run(sumo, scenario, r.n, rep)?;
            r.best.add(steps, secs);
        }
    }
    Ok(out)
}

/// One timed run of [`bench_vector`]: SUMO steps and seconds, resets excluded.
fn vector_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    n: usize,
    seed: u64,
) -> Result<(u64, f64), BenchError> {
    use crate::env::vector::{self, EpisodeStart, VecEnvSpec};
    let spec = VecEnvSpec {
        backend: crate::sim::Backend::Traci,
        sumo: sumo.clone(),
        scenario: scenario.clone(),
        cfg: EnvConfig::default(),
        start: StartKind::Main,
        log: None,
    };
    let plan = Box::new(move |i: usize, k: u64| {
        let s = seed + i as u64 + k * n as u64;
        match k {
            0 => EpisodeStart::Seed(s),
            _ => EpisodeStart::ContinueOr(s),
        }
    });
    let mut v = vector::launch(spec, n, seed)?.with_starts(plan);
    let mut obs: Vec<_> = v.reset()?.into_iter().map(|r| r.observation).collect();
    let mut policies: Vec<RandomPolicy> = (0..n)
        .map(|i| RandomPolicy::new(seed * 1000 + i as u64))
        .collect();
    let per_step = u64::from(scenario.substeps_per_second());
    let (mut steps, mut secs) = (0u64, 0.0);
    for _ in 0..TRAIN_STEPS {
        let actions = policies
            .iter_mut()
            .zip(&obs)
            .map(|(p, o)| p.act(o).map_err(|e| BenchError::Run(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let t = Instant::now();
        let out = v.step(&actions)?;
        let dt = t.elapsed().as_secs_f64();
        obs = out.observations;
        if out.infos.iter().all(|i| i.reset.is_none()) {
            // Every environment advanced one policy step and none reset.
            steps += per_step * n as u64;
            secs += dt;
        }
    }
    Ok((steps, secs))
}

/// The vector rows of one net's table: each size's rate, as a ratio to bare SUMO (`bare`,
/// SUMO steps/s) and its scaling, the N-environment rate over N times the one-environment
/// rate.
pub fn format_vector_rows(bare: f64, rows: &[VecRate]) -> String {
    let one = rows.iter().find(|r| r.n == 1).map(|r| r.best.steps_per_s());
    let mut out = String::from(
        "\n| vector env (traci), random actions, resets excluded | SUMO steps/s (all envs) | x bare sumo | scaling: rate / (N x rate at N = 1) |\n|---|---:|---:|---:|\n",
    );
    for r in rows {
        let rate = r.best.steps_per_s();
        let x_bare = if bare > 0.0 {
            format!("{:.2}", rate / bare)
        } else {
            "-".into()
        };
        let scaling = match one {
            Some(o) if o > 0.0 => format!("{:.2}", rate / (r.n as f64 * o)),
            _ => "-".into(),
        };
        out.push_str(&format!(
            "| N = {} | {rate:.0} | {x_bare} | {scaling} |\n",
            r.n
        ));
    }
    out
}

/// One row of `python/bench.py`: what was measured, on which net, and the value.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct PythonRow {
    pub net: String,
    pub measurement: String,
    pub value: f64,
}

/// Runs `python/bench.py` under `python` on `net` (`runs` random episodes for the
/// environment rows, 1000 x `runs` steps for each SB3 loop) and reads its JSON rows.
pub fn python_rows(
    python: &std::path::Path,
    root: &std::path::Path,
    sumo: &SumoInstall,
    net: &str,
    runs: u64,
) -> Result<Vec<PythonRow>, BenchError> {
    let script = root.join("python").join("bench.py");
    let mut cmd = Command::new(python);
    crate::traci::launcher::die_with_parent(&mut cmd);
    cmd.arg(&script)
        .args(["--net", net, "--episodes", &runs.to_string()])
        .args(["--sb3-steps", &(1000 * runs).to_string()]);
    if let Some(home) = &sumo.home {
        cmd.env("SUMO_HOME", home);
    }
    let out = cmd.stderr(Stdio::piped()).output().map_err(|e| {
        BenchError::Run(format!(
            "cannot run {} {}: {e}",
            python.display(),
            script.display()
        ))
    })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect();
        return Err(BenchError::Run(format!(
            "{} {} failed ({}); is the package installed there (pip install ./python)?\n{}",
            python.display(),
            script.display(),
            out.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        )));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        // SUMO's Python `traci` prints its connection retries on stdout too.
        .filter(|l| l.trim_start().starts_with('{'))
        .map(|l| {
            serde_json::from_str(l).map_err(|e| {
                BenchError::Run(format!("{}: not a bench row: {e}: {l}", script.display()))
            })
        })
        .collect()
}

/// The Python package's rows as a Markdown table.
pub fn format_python_rows(rows: &[PythonRow]) -> String {
    let mut out = String::from("| Python package | net | value |\n|---|---|---:|\n");
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.2} |\n",
            r.measurement, r.net, r.value
        ));
    }
    out
}
