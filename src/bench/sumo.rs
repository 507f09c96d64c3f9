//! The per-net rows of `bench`: bare SUMO, each backend's environment with random actions,
//! its resets and DQN training, as SUMO steps per second and as ratios to bare SUMO.

use std::process::{Command, Stdio};
use std::time::Instant;

use crate::agent::{Policy, RandomPolicy};
use crate::env::{Env, EnvConfig, Observation, StartKind};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;
use crate::sim::traci::launch_options;

use super::BenchError;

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
    pub(super) fn add(&mut self, steps: u64, seconds: f64) {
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
pub(super) const TRAIN_STEPS: u64 = 500;

/// The stretch of simulated time every measurement of a net covers: from the end of the
/// warm-up, `TRAIN_STEPS` seconds.
#[derive(Debug, Clone, Copy)]
struct Interval {
    warm: f64,
    end: f64,
    /// SUMO's step length, seconds.
    dt: f64,
    /// SUMO steps from `warm` to `end`.
    sim_steps: u64,
}

impl Interval {
    fn of(scenario: &Scenario) -> Interval {
        let warm = scenario.ego.episode.warmup_s;
        let span = TRAIN_STEPS as f64;
        let dt = scenario.step_length;
        Interval {
            warm,
            end: warm + span,
            dt,
            sim_steps: (span / dt).round() as u64,
        }
    }
}

/// The fastest resets of one backend seen so far, seconds (infinite: none yet).
#[derive(Debug, Clone, Copy)]
struct FastestResets {
    seeded: f64,
    continued: f64,
}

/// Runs every measurement of one net `reps` times, interleaved (bare SUMO, then each backend),
/// and keeps the best of each.
pub fn bench_net(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    backends: &[crate::sim::Backend],
) -> Result<NetBench, BenchError> {
    let iv = Interval::of(scenario);
    let mut out = NetBench {
        net: scenario.name.clone(),
        substeps: scenario.substeps_per_second(),
        updates_per_s: dqn_updates_per_s(300)?,
        ..NetBench::default()
    };
    let mut envs = Vec::new();
    for &b in backends {
        let sim = crate::sim::start(b, sumo, scenario, 0, false)?;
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
    let (mut bare_full, mut bare_base) = (Best::default(), Best::default());
    let none_yet = FastestResets {
        seeded: f64::INFINITY,
        continued: f64::INFINITY,
    };
    let mut resets = vec![none_yet; envs.len()];
    for seed in 0..reps.max(1) {
        bare_full.add(1, bare_run(sumo, scenario, seed, iv.end)?);
        bare_base.add(1, bare_run(sumo, scenario, seed, iv.warm)?);
        for (k, env) in envs.iter_mut().enumerate() {
            measure_backend(env, &mut out.backends[k], &mut resets[k], seed, iv)?;
        }
    }
    out.bare = Best {
        steps: iv.sim_steps,
        seconds: (bare_full.seconds - bare_base.seconds).max(1e-9),
    };
    let episode_sim = out.bare.seconds * scenario.ego.episode.duration_s / TRAIN_STEPS as f64;
    for (b, r) in out.backends.iter_mut().zip(&resets) {
        b.resets = ResetCosts {
            seeded: r.seeded,
            continued: if r.continued.is_finite() {
                r.continued
            } else {
                0.0
            },
            episode_sim,
        };
    }
    Ok(out)
}

/// One repetition of a backend's rows with `seed`: SUMO alone over the interval, a seeded
/// reset, the environment with random actions, DQN training without and with overlap.
fn measure_backend(
    env: &mut Env,
    b: &mut BackendBench,
    resets: &mut FastestResets,
    seed: u64,
    iv: Interval,
) -> Result<(), BenchError> {
    env.load_traffic(seed)?;
    let t = Instant::now();
    env.sim_mut().run_until(iv.end)?;
    b.alone.add(iv.sim_steps, t.elapsed().as_secs_f64());
    let t = Instant::now();
    let info = env.reset(seed)?;
    resets.seeded = resets.seeded.min(t.elapsed().as_secs_f64());
    let (steps, secs, continued) = random_steps(env, info.observation, seed, iv)?;
    b.env.add(steps, secs);
    if let Some(c) = continued {
        resets.continued = resets.continued.min(c);
    }
    for overlap in [false, true] {
        let (steps, secs) = time_training(env, seed, overlap, iv, &b.backend)?;
        if overlap {
            b.train_overlap.add(steps, secs);
        } else {
            b.train.add(steps, secs);
        }
    }
    Ok(())
}

/// The environment with random actions up to the interval's end: SUMO steps, seconds in
/// `step` (resets excluded) and the mean time of a continued reset, if any happened.
fn random_steps(
    env: &mut Env,
    first: Observation,
    seed: u64,
    iv: Interval,
) -> Result<(u64, f64, Option<f64>), BenchError> {
    let mut policy = RandomPolicy::new(seed);
    policy.begin_episode(seed);
    let mut obs = first;
    let (mut steps, mut secs) = (0u64, 0.0);
    let (mut cont_s, mut conts) = (0.0, 0u32);
    while env.sim_mut().time() < iv.end {
        let a = policy
            .act(&obs)
            .map_err(|e| BenchError::Run(e.to_string()))?;
        let before = env.sim_mut().time();
        let t = Instant::now();
        let o = env.step(a)?;
        secs += t.elapsed().as_secs_f64();
        steps += ((env.sim_mut().time() - before) / iv.dt).round() as u64;
        obs = o.observation;
        if o.done.is_some() {
            let t = Instant::now();
            obs = env.reset_continue()?.observation;
            cont_s += t.elapsed().as_secs_f64();
            conts += 1;
        }
    }
    let continued = (conts > 0).then(|| cont_s / f64::from(conts));
    Ok((steps, secs, continued))
}

/// End-to-end DQN training for `TRAIN_STEPS`: the paper's hyperparameters, learning from the
/// start so that every 4 environment steps carry 4 gradient steps, as in the bulk of a run;
/// in SB3's order, or with the gradient steps overlapped with the simulation. SUMO steps
/// from the end of the seed's warm-up (the adapter's first reset) and seconds.
fn time_training(
    env: &mut Env,
    seed: u64,
    overlap: bool,
    iv: Interval,
    backend: &str,
) -> Result<(u64, f64), BenchError> {
    let cfg = crate::agent::dqn::DqnConfig {
        learning_starts: 64,
        overlap,
        ..Default::default()
    };
    let mut dqn = crate::agent::dqn::Dqn::new(cfg).map_err(|e| BenchError::Run(e.to_string()))?;
    let mut adapter = crate::agent::train::EnvAdapter::new(env, seed);
    let t = Instant::now();
    crate::agent::train::train(
        &mut dqn,
        &mut adapter,
        TRAIN_STEPS,
        None,
        &indicatif::ProgressBar::hidden(),
    )
    .map_err(|e| BenchError::Run(format!("training on {backend}: {e}")))?;
    let secs = t.elapsed().as_secs_f64();
    let steps = ((env.sim_mut().time() - iv.warm) / iv.dt).round().max(0.0) as u64;
    Ok((steps, secs))
}

/// One net's measurements as a Markdown table, rates as SUMO steps per second and as a ratio
/// to bare SUMO, then the resets.
pub fn format_table(b: &NetBench) -> String {
    let mut out = format!(
        "\n### {}\n\n| measurement | SUMO steps/s | x bare sumo |\n|---|---:|---:|\n",
        b.net
    );
    let bare = b.bare.steps_per_s();
    for (label, rate) in rate_rows(b) {
        let ratio = if bare > 0.0 {
            format!("{:.2}", rate / bare)
        } else {
            "-".into()
        };
        out.push_str(&format!("| {label} | {rate:.0} | {ratio} |\n"));
    }
    out.push('\n');
    for be in &b.backends {
        out.push_str(&reset_line(be));
    }
    out
}

/// The table's rows: label and SUMO steps per second.
fn rate_rows(b: &NetBench) -> Vec<(String, f64)> {
    let mut rows = vec![(
        format!("bare sumo (no client), {} steps", b.bare.steps),
        b.bare.steps_per_s(),
    )];
    for be in &b.backends {
        rows.push((
            format!(
                "sumo alone in the {} backend (no ego, one call for the interval)",
                be.backend
            ),
            be.alone.steps_per_s(),
        ));
    }
    for be in &b.backends {
        rows.push((
            format!("env ({}), random actions, resets excluded", be.backend),
            be.env.steps_per_s(),
        ));
    }
    // One gradient step per policy step (4 every 4 environment steps).
    rows.push((
        format!(
            "DQN gradient updates alone: {:.0}/s, one per policy step of {} SUMO steps",
            b.updates_per_s, b.substeps
        ),
        b.updates_per_s * f64::from(b.substeps),
    ));
    for be in &b.backends {
        rows.push((
            format!("DQN training end to end ({})", be.backend),
            be.train.steps_per_s(),
        ));
        rows.push((
            format!(
                "DQN training end to end ({}), gradient steps overlapped (`--dqn overlap=true`)",
                be.backend
            ),
            be.train_overlap.steps_per_s(),
        ));
    }
    rows
}

/// A backend's reset times, each also as a share of one episode's bare simulation.
fn reset_line(be: &BackendBench) -> String {
    let c = &be.resets;
    let pct = |x: f64| {
        if c.episode_sim > 0.0 {
            format!("{:.0} %", 100.0 * x / c.episode_sim)
        } else {
            "-".into()
        }
    };
    format!(
        "reset ({}): with a seed (restart, warm-up) {:.1} ms ({} of one episode's bare \
         simulation, {:.1} ms), continuing the traffic {:.1} ms ({})\n",
        be.backend,
        1e3 * c.seeded,
        pct(c.seeded),
        1e3 * c.episode_sim,
        1e3 * c.continued,
        pct(c.continued),
    )
}

/// DQN gradient updates per second (batch 64, the paper's network), without SUMO.
pub fn dqn_updates_per_s(n: u32) -> Result<f64, BenchError> {
    use crate::agent::dqn::{padded, Dqn, DqnConfig, Step};
    let mut dqn = Dqn::new(DqnConfig::default()).map_err(|e| BenchError::Run(e.to_string()))?;
    for i in 0..2_000u32 {
        let f = i as f32;
        let step = Step {
            obs: padded([20.0 + f % 10.0, 10.0, 5.0, 1.0]),
            action: (i % 5) as usize,
            reward: 0.5,
            next: padded([21.0, 9.0, 5.0, 1.0]),
            terminated: i % 40 == 0,
            truncated: false,
        };
        dqn.record(0, step);
    }
    let t = Instant::now();
    for _ in 0..n {
        dqn.train_step()
            .map_err(|e| BenchError::Run(e.to_string()))?;
    }
    Ok(f64::from(n) / t.elapsed().as_secs_f64())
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
