//! The run's summary: the table printed at the end and `summary.md`, with a verdict per net
//! against IDLE, random and SUMO's driver.

use super::{RunSpec, RunSummary};
use crate::eval::metrics::Metrics;

/// The table printed at the end of a run (Markdown), the verdicts last, where the terminal
/// leaves them in sight.
pub fn summary_table(spec: &RunSpec, s: &RunSummary) -> String {
    with_verdicts(spec, s, false)
}

/// `summary.md`: the verdicts first (what a reader looks for), then the table.
pub fn summary_md(spec: &RunSpec, s: &RunSummary) -> String {
    with_verdicts(spec, s, true)
}

/// The metrics table with the verdicts before it (`first`) or after it.
pub(super) fn with_verdicts(spec: &RunSpec, s: &RunSummary, first: bool) -> String {
    let (verdicts, table) = (verdicts(spec, s), metrics_table(spec, s));
    match (verdicts.is_empty(), first) {
        (true, _) => table,
        (false, true) => format!("{verdicts}\n{table}"),
        (false, false) => format!("{table}\n{verdicts}"),
    }
}

/// The training line and the agent's and its baselines' rows.
pub(super) fn metrics_table(spec: &RunSpec, s: &RunSummary) -> String {
    let mut out = String::new();
    if let Some(l) = &s.train {
        out.push_str(&format!(
            "trained {} steps on {} in {:.0} s ({:.0} steps/s, {:.0} % in gradient updates), {} episodes\n\n",
            l.steps,
            spec.train_net.as_deref().unwrap_or("?"),
            l.wall_s,
            if l.wall_s > 0.0 { l.steps as f64 / l.wall_s } else { 0.0 },
            if l.wall_s > 0.0 { 100.0 * l.learn_s / l.wall_s } else { 0.0 },
            l.episodes.len()
        ));
        if let Some(line) = alone_line(&l.episodes) {
            out.push_str(&line);
        }
        if let Some(sel) = super::selection::read_selection(&s.dir) {
            out.push_str(&selection_line(&sel));
        }
    }
    // A training alone (`train`) has no table to show.
    if s.evals.is_empty() {
        return out;
    }
    out.push_str("| eval net | agent | episodes | SR | 95% CI | SR no coll. | LC | speed | speed (success) | mean speed | collisions | mean return |\n");
    out.push_str("|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for (net, m) in &s.evals {
        out.push_str(&summary_row(net, spec.agent.name(), m));
        for (agent, b) in s
            .baselines
            .get(net)
            .map(|b| &b.agents)
            .into_iter()
            .flatten()
        {
            out.push_str(&summary_row(net, &format!("{agent} (baseline)"), b));
        }
    }
    out
}

/// Training episodes in which no other vehicle came near the ego: the scenario's demand ran
/// out, or never reaches the ego's road, and the agent learnt on an empty road.
fn alone_line(episodes: &[crate::agent::train::TrainEpisode]) -> Option<String> {
    let alone = episodes.iter().filter(|e| e.alone == Some(true)).count();
    (alone > 0).then(|| {
        format!(
            "warning: {alone} of {} training episodes had the ego alone on the road (no vehicle \
             within the nearby radius at any step): the demand ran out or misses the ego's \
             route; `scenario check NET --steps N` shows the demand over time\n\n",
            episodes.len()
        )
    })
}

/// Which snapshot is the policy, beside the final weights it was preferred to.
fn selection_line(sel: &super::selection::Selection) -> String {
    let of = |step: u64| sel.candidates.iter().find(|c| c.step == step);
    let last = sel
        .candidates
        .iter()
        .map(|c| c.step)
        .max()
        .unwrap_or(sel.chosen);
    let (Some(c), Some(f)) = (of(sel.chosen), of(last)) else {
        return String::new();
    };
    format!(
        "policy: the snapshot at step {} (SR {:.2}, speed {:.2}), the best of {} on {} \
         validation episodes on {} (the final weights: SR {:.2}, speed {:.2})\n\n",
        c.step,
        c.success_rate,
        c.speed_score,
        sel.candidates.len(),
        sel.episodes,
        sel.net,
        f.success_rate,
        f.speed_score
    )
}

/// One verdict line per net that has IDLE beside it.
pub(super) fn verdicts(spec: &RunSpec, s: &RunSummary) -> String {
    s.evals
        .iter()
        .filter_map(|(net, m)| {
            crate::eval::metrics::verdict(net, spec.agent.name(), m, s.baselines.get(net)?)
        })
        .map(|v| v + "\n")
        .collect()
}

pub(super) fn summary_row(net: &str, agent: &str, m: &Metrics) -> String {
    let c = &m.collisions_by_kind;
    format!(
        "| {} | {} | {} | {:.2} | [{:.2}, {:.2}] | {:.2} | {:.2} | {:.2} | {} | {:.2} m/s | {} | {:.2} |\n",
        net,
        agent,
        m.episodes,
        m.success_rate,
        m.success_ci95[0],
        m.success_ci95[1],
        m.success_rate_paper,
        m.lane_changes_commanded,
        m.speed_score,
        m.speed_score_success.map_or_else(|| "-".into(), |v| format!("{v:.2}")),
        m.mean_speed,
        c.rear_end + c.lane_change + c.other,
        m.mean_return
    )
}
