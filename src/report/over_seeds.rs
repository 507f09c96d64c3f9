//! The report's statistics over seeds (`seeds.md`, also at the end of `tables.md`): each
//! configuration's interquartile mean of the success rate over its seeds and eval nets with a
//! stratified bootstrap 95 % interval, and for chosen pairs the probability of improvement
//! with its interval and what that says of the pair's claim. Pairs: each RL-only budget
//! against the next smaller one, each hybrid against RL-only at its budget, every agent
//! against IDLE (the sweep's baseline group).

use std::collections::BTreeMap;
use std::fmt::Write;

use super::aggregate::{net_order, ConfigKey, Configuration};
use super::read::{Cell, Family};
use super::stats::{self, Verdict};
use super::tables::steps_label;

/// Each configuration's success rates by seed and net.
type Runs = BTreeMap<u64, BTreeMap<String, f64>>;

fn runs_by_config(cells: &[Cell]) -> BTreeMap<ConfigKey, Runs> {
    let mut out: BTreeMap<ConfigKey, Runs> = BTreeMap::new();
    for c in cells {
        let runs = out.entry(ConfigKey::of(c)).or_default();
        let by_net = runs.entry(c.spec.seed).or_default();
        for m in &c.evals {
            by_net.insert(m.net.clone(), m.success_rate);
        }
    }
    out
}

/// The nets every run of `a` and of `b` was evaluated on, in the tables' order.
fn common_nets(a: &Runs, b: &Runs) -> Vec<String> {
    let mut nets: Vec<String> = a
        .values()
        .chain(b.values())
        .flat_map(|n| n.keys().cloned())
        .collect();
    nets.sort_by(|x, y| net_order(x, y));
    nets.dedup();
    nets.retain(|n| a.values().chain(b.values()).all(|r| r.contains_key(n)));
    nets
}

/// The score matrix: a row per seed, a column per net.
fn matrix(runs: &Runs, nets: &[String]) -> Vec<Vec<f64>> {
    runs.values()
        .map(|r| nets.iter().map(|n| r[n]).collect())
        .collect()
}

fn label(k: &ConfigKey, configs: &[Configuration]) -> String {
    let llm = configs
        .iter()
        .find(|c| &c.key == k)
        .map(Configuration::llm_display)
        .filter(|l| l != "-");
    let mut parts = vec![k.family.as_str().to_string()];
    match k.family {
        Family::Baseline => parts.push(k.agent.clone()),
        _ => parts.extend(llm),
    }
    parts.extend(k.scheme.clone());
    if k.train_steps.is_some() {
        parts.push(steps_label(k.train_steps));
    }
    // Where the sweep trained on several nets, which one (a single net's sweep reads as before).
    let nets: std::collections::BTreeSet<&str> = configs
        .iter()
        .filter_map(|c| c.key.train_net.as_deref())
        .collect();
    if let (Some(net), true) = (&k.train_net, nets.len() > 1) {
        parts.push(format!("(trained on {net})"));
    }
    parts.join(" ")
}

/// The pairs compared: (x, y) reads "x beats y".
fn pairs(keys: &[&ConfigKey]) -> Vec<(ConfigKey, ConfigKey)> {
    let mut out = Vec::new();
    let rl: Vec<&ConfigKey> = keys
        .iter()
        .copied()
        .filter(|k| k.family == Family::Rl)
        .collect();
    for a in &rl {
        let smaller = rl
            .iter()
            .filter(|b| b.train_net == a.train_net && b.train_steps < a.train_steps)
            .max_by_key(|b| b.train_steps);
        if let Some(b) = smaller {
            out.push(((*a).clone(), (*b).clone()));
        }
    }
    for h in keys.iter().filter(|k| k.family == Family::Hybrid) {
        let same = rl
            .iter()
            .find(|r| r.train_net == h.train_net && r.train_steps == h.train_steps);
        if let Some(r) = same {
            out.push(((*h).clone(), (*r).clone()));
        }
    }
    let idle = keys
        .iter()
        .find(|k| k.family == Family::Baseline && k.agent == "idle");
    for k in keys.iter().filter(|k| k.family != Family::Baseline) {
        if let Some(i) = idle {
            out.push(((*k).clone(), (*i).clone()));
        }
    }
    out
}

fn verdict_text(v: Verdict) -> &'static str {
    match v {
        Verdict::Holds => "holds",
        Verdict::Reverses => "reverses",
        Verdict::Undecided => "the spread cannot decide",
    }
}

/// The two tables, in Markdown.
pub fn markdown(cells: &[Cell], configs: &[Configuration]) -> String {
    let by_config = runs_by_config(cells);
    let mut md = String::from(
        "## Statistics over seeds\n\nSuccess rate (%) as rliable computes it (Agarwal et al., \
         2021): the interquartile mean over every seed and eval net, with a stratified bootstrap \
         95% interval (seeds resampled within each net, 50,000 resamples).\n\n\
         | Configuration | Seeds | Nets | IQM SR (%) | 95% CI |\n|---|---:|---|---:|---|\n",
    );
    for (k, runs) in &by_config {
        let nets = common_nets(runs, runs);
        if nets.is_empty() {
            continue;
        }
        let m = matrix(runs, &nets);
        // One seed has no spread to resample: no interval.
        let ci = if m.len() < 2 {
            "-".to_string()
        } else {
            let (lo, hi) = stats::iqm_ci(&m, stats::REPS);
            format!("[{:.1}, {:.1}]", 100.0 * lo, 100.0 * hi)
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {ci} |",
            label(k, configs),
            m.len(),
            nets.join(", "),
            100.0 * stats::iqm(&m),
        );
    }
    md.push_str(
        "\nProbability of improvement: the chance that a run of X has a higher success rate than \
         a run of Y on a net, averaged over the nets both were evaluated on, with a 95% interval \
         (X and Y resampled independently). A claim \"X beats Y\" holds when the whole interval \
         is above 0.5, reverses when it is below, and otherwise the spread cannot decide.\n\n\
         | X | Y | Seeds X / Y | P(X > Y) | 95% CI | \"X beats Y\" |\n|---|---|---|---:|---|---|\n",
    );
    let keys: Vec<&ConfigKey> = by_config.keys().collect();
    for (x, y) in pairs(&keys) {
        let (rx, ry) = (&by_config[&x], &by_config[&y]);
        let nets = common_nets(rx, ry);
        if nets.is_empty() {
            continue;
        }
        let (mx, my) = (matrix(rx, &nets), matrix(ry, &nets));
        // IDLE is the same on every seed; any other side needs a spread to be judged.
        let judged =
            mx.len() >= 2 && (my.len() >= 2 || y.family == Family::Baseline && y.agent == "idle");
        let (ci, claim) = if judged {
            let ci = stats::probability_of_improvement_ci(&mx, &my, stats::REPS);
            let v = verdict_text(stats::verdict(ci));
            (format!("[{:.2}, {:.2}]", ci.0, ci.1), v)
        } else {
            ("-".to_string(), "too few seeds to judge (2 or more needed)")
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} / {} | {:.2} | {ci} | {claim} |",
            label(&x, configs),
            label(&y, configs),
            mx.len(),
            my.len(),
            stats::probability_of_improvement(&mx, &my),
        );
    }
    md
}
