//! `results.csv` (one row per cell and eval net, every scalar metric) and
//! `configurations.csv` (one row per configuration and eval net, aggregated across seeds).

use serde::Serialize;

use super::aggregate::Configuration;
use super::read::Cell;

#[derive(Debug, Serialize)]
pub struct ResultRow<'a> {
    pub cell: &'a str,
    pub family: &'a str,
    pub agent: &'a str,
    pub llm: Option<&'a str>,
    pub llm_label: Option<&'a str>,
    pub scheme: Option<&'a str>,
    pub train_steps: Option<u64>,
    pub train_net: Option<&'a str>,
    pub seed: u64,
    pub eval_net: &'a str,
    pub episodes: u64,
    pub success_rate: f64,
    pub sr_ci_low: f64,
    pub sr_ci_high: f64,
    /// No collision: the paper's success rate.
    pub success_rate_paper: Option<f64>,
    pub lc_commanded: f64,
    pub lc_executed: Option<f64>,
    pub speed_score: f64,
    pub speed_score_success: Option<f64>,
    pub mean_speed: Option<f64>,
    pub mean_return: Option<f64>,
    pub mean_length: Option<f64>,
    pub collisions_rear_end: Option<u64>,
    pub collisions_lane_change: Option<u64>,
    pub collisions_other: Option<u64>,
    pub min_ttc_p5: Option<f64>,
    pub llm_requests: Option<u64>,
    pub llm_calls: Option<u64>,
    pub llm_cache_hit_rate: Option<f64>,
    pub llm_fallbacks: Option<u64>,
    pub llm_latency_p50_ms: Option<f64>,
    pub llm_latency_p95_ms: Option<f64>,
    /// The paper's values, SR in percent as the paper prints it.
    pub paper_sr_pct: Option<f64>,
    pub paper_lc: Option<f64>,
    pub paper_speed: Option<f64>,
}

pub fn result_rows(cells: &[Cell]) -> Vec<ResultRow<'_>> {
    let mut rows = Vec::new();
    for c in cells {
        let s = &c.spec;
        for m in &c.evals {
            let paper = s.paper.get(&m.net).copied().unwrap_or_default();
            let llm = m.llm.unwrap_or_default();
            rows.push(ResultRow {
                cell: &s.name,
                family: s.family.as_str(),
                agent: &s.agent,
                llm: s.llm.as_deref(),
                llm_label: s.llm_label.as_deref(),
                scheme: s.scheme.as_deref(),
                train_steps: s.train_steps,
                train_net: s.train_net.as_deref(),
                seed: s.seed,
                eval_net: &m.net,
                episodes: m.episodes,
                success_rate: m.success_rate,
                sr_ci_low: m.success_ci95[0],
                sr_ci_high: m.success_ci95[1],
                success_rate_paper: m.success_rate_paper,
                lc_commanded: m.lane_changes_commanded,
                lc_executed: m.lane_changes_executed,
                speed_score: m.speed_score,
                speed_score_success: m.speed_score_success,
                mean_speed: m.mean_speed,
                mean_return: m.mean_return,
                mean_length: m.mean_length,
                collisions_rear_end: m.collisions_by_kind.map(|k| k.rear_end),
                collisions_lane_change: m.collisions_by_kind.map(|k| k.lane_change),
                collisions_other: m.collisions_by_kind.map(|k| k.other),
                min_ttc_p5: m.min_ttc_p5,
                llm_requests: llm.requests,
                llm_calls: llm.calls,
                llm_cache_hit_rate: llm.cache_hit_rate,
                llm_fallbacks: llm.fallbacks,
                llm_latency_p50_ms: llm.latency_p50_ms,
                llm_latency_p95_ms: llm.latency_p95_ms,
                paper_sr_pct: paper.sr,
                paper_lc: paper.lc,
                paper_speed: paper.speed,
            });
        }
    }
    rows
}

#[derive(Debug, Serialize)]
pub struct ConfigRow {
    pub family: &'static str,
    pub agent: String,
    pub llm: Option<String>,
    pub llm_label: Option<String>,
    pub scheme: Option<String>,
    pub train_steps: Option<u64>,
    pub train_net: Option<String>,
    pub eval_net: String,
    pub n_seeds: usize,
    /// Space-separated, so the column stays one CSV field.
    pub seeds: String,
    pub episodes: u64,
    pub sr_pct_mean: f64,
    pub sr_pct_std: Option<f64>,
    pub sr_pct_ci_low: f64,
    pub sr_pct_ci_high: f64,
    /// No collision (the paper's SR), percent.
    pub sr_paper_pct_mean: Option<f64>,
    pub sr_paper_pct_std: Option<f64>,
    pub lc_mean: f64,
    pub lc_std: Option<f64>,
    pub lc_executed_mean: Option<f64>,
    pub speed_mean: f64,
    pub speed_std: Option<f64>,
    pub paper_sr_pct: Option<f64>,
    pub paper_lc: Option<f64>,
    pub paper_speed: Option<f64>,
}

pub fn config_rows(configs: &[Configuration]) -> Vec<ConfigRow> {
    let mut rows = Vec::new();
    for c in configs {
        for n in &c.nets {
            let seeds: Vec<String> = n.seeds.iter().map(u64::to_string).collect();
            rows.push(ConfigRow {
                family: c.key.family.as_str(),
                agent: c.key.agent.clone(),
                llm: c.key.llm.clone(),
                llm_label: c.llm_label.clone(),
                scheme: c.key.scheme.clone(),
                train_steps: c.key.train_steps,
                train_net: c.key.train_net.clone(),
                eval_net: n.net.clone(),
                n_seeds: n.seeds.len(),
                seeds: seeds.join(" "),
                episodes: n.episodes,
                sr_pct_mean: round4(n.sr.mean),
                sr_pct_std: n.sr.std.map(round4),
                sr_pct_ci_low: round4(n.sr_ci.0),
                sr_pct_ci_high: round4(n.sr_ci.1),
                sr_paper_pct_mean: n.sr_paper.map(|s| round4(s.mean)),
                sr_paper_pct_std: n.sr_paper.and_then(|s| s.std.map(round4)),
                lc_mean: round4(n.lc.mean),
                lc_std: n.lc.std.map(round4),
                lc_executed_mean: n.lc_executed.map(|s| round4(s.mean)),
                speed_mean: round4(n.speed.mean),
                speed_std: n.speed.std.map(round4),
                paper_sr_pct: n.paper.sr,
                paper_lc: n.paper.lc,
                paper_speed: n.paper.speed,
            });
        }
    }
    rows
}

/// Aggregates carry float noise (70.02000000000001) that only clutters the file.
fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}
