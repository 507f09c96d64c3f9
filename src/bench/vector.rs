//! The vector rows of `bench`: the vector environment at several sizes against bare SUMO.

use std::time::Instant;

use crate::agent::{Policy, RandomPolicy};
use crate::env::{EnvConfig, StartKind};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;

use super::sumo::{Best, TRAIN_STEPS};
use super::BenchError;

/// The vector environment's rate with `n` environments.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct VecRate {
    pub n: usize,
    /// SUMO steps of all environments together per second of wall time.
    pub best: Best,
}

/// Environments in the vector rows of `bench`.
pub const VEC_SIZES: [usize; 3] = [1, 2, 4];

/// The vector environment on `backend` (one SUMO and one thread per environment; with
/// libsumo and N >= 2 each SUMO in a worker process) at each size in `sizes`, `reps` times,
/// the best kept: random actions over the same stretch as the other
/// rows (every environment simulates the `TRAIN_STEPS` seconds after its warm-up), resets
/// excluded (the vector steps in which an episode ended and its environment reset are left
/// out of both the time and the step count; later episodes continue the traffic, or start
/// fresh traffic where it has no gap for the ego).
pub fn bench_vector(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    sizes: &[usize],
    backend: crate::sim::Backend,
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
            let (steps, secs) = vector_run(sumo, scenario, (r.n, backend), rep)?;
            r.best.add(steps, secs);
        }
    }
    Ok(out)
}

/// One timed run of [`bench_vector`]: SUMO steps and seconds, resets excluded.
fn vector_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    (n, backend): (usize, crate::sim::Backend),
    seed: u64,
) -> Result<(u64, f64), BenchError> {
    use crate::env::vector::{self, EpisodeStart, VecEnvSpec};
    let spec = VecEnvSpec {
        backend,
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
pub fn format_vector_rows(bare: f64, rows: &[VecRate], backend: crate::sim::Backend) -> String {
    let one = rows.iter().find(|r| r.n == 1).map(|r| r.best.steps_per_s());
    let how = match backend {
        crate::sim::Backend::Traci => "traci",
        crate::sim::Backend::Libsumo => "libsumo, a worker process each from N = 2",
    };
    let mut out = format!(
        "\n| vector env ({how}), random actions, resets excluded | SUMO steps/s (all envs) | x bare sumo | scaling: rate / (N x rate at N = 1) |\n|---|---:|---:|---:|\n",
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
