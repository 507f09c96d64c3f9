//! The `bench` subcommand: SUMO's own speed against our client, per net, as a table.
//!
//! Every measurement simulates the same interval: the episode's duration after the warm-up,
//! with the same seeds. Bare SUMO is timed as `sumo --end warmup+duration` minus
//! `sumo --end warmup`, which cancels loading the network and the warm-up itself.

use std::process::{Command, Stdio};
use std::time::Instant;

use crate::drive::{ego_view, launch_options, DriveError, Session};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;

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

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Drive(#[from] DriveError),
    #[error("bare sumo run failed: {0}")]
    Bare(String),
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
            sumo.sumo().display()
        )));
    }
    Ok(t.elapsed().as_secs_f64())
}

/// Runs the three measurements of one net over `seeds` and returns one row for each.
pub async fn bench_net(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seeds: &[u64],
) -> Result<Vec<BenchRow>, BenchError> {
    let warm = scenario.ego.episode.warmup_s;
    let dur = scenario.ego.episode.duration_s;
    let steps_per_run = (dur / scenario.step_length).round() as u64;
    let row = |m: &str, steps: u64, seconds: f64| BenchRow {
        net: scenario.name.clone(),
        measurement: m.to_owned(),
        steps,
        seconds,
    };

    let mut bare_s = 0.0;
    for &seed in seeds {
        let full = bare_run(sumo, scenario, seed, warm + dur)?;
        let base = bare_run(sumo, scenario, seed, warm)?;
        bare_s += (full - base).max(0.0);
    }

    let mut step_s = 0.0;
    for &seed in seeds {
        let mut s = Session::start(sumo, scenario, seed, false).await?;
        s.run_until(warm).await?;
        let t = Instant::now();
        for _ in 0..steps_per_run {
            s.client
                .simulation_step(0.0)
                .await
                .map_err(DriveError::from)?;
        }
        step_s += t.elapsed().as_secs_f64();
        s.close().await;
    }

    let mut ego_s = 0.0;
    let mut ego_steps = 0;
    for &seed in seeds {
        let mut s = Session::start(sumo, scenario, seed, false).await?;
        s.run_until(warm).await?;
        s.insert_ego(&scenario.ego.ego.main_start(), 30.0).await?;
        s.subscribe_ego().await?;
        let t = Instant::now();
        for _ in 0..steps_per_run {
            let subs = s
                .client
                .simulation_step(0.0)
                .await
                .map_err(DriveError::from)?;
            ego_steps += 1;
            // Decoding into the ego's view is part of what a client pays per step.
            if ego_view(0.0, &subs)?.is_none() {
                break;
            }
        }
        ego_s += t.elapsed().as_secs_f64();
        s.close().await;
    }

    let total = steps_per_run * seeds.len() as u64;
    Ok(vec![
        row("bare sumo (no client)", total, bare_s),
        row("TraCI client, stepping only", total, step_s),
        row("TraCI client, ego + context subscription", ego_steps, ego_s),
    ])
}

/// Formats one net's rows as a Markdown table with the ratio to bare SUMO.
pub fn format_table(rows: &[BenchRow]) -> String {
    let bare = rows
        .iter()
        .find(|r| r.measurement.starts_with("bare"))
        .map(BenchRow::steps_per_s);
    let mut out = String::new();
    if let Some(first) = rows.first() {
        out.push_str(&format!("\n### {}\n\n", first.net));
    }
    out.push_str("| measurement | steps | seconds | steps/s | x bare sumo |\n");
    out.push_str("|---|---:|---:|---:|---:|\n");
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
    out
}
