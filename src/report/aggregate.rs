//! Grouping cells into configurations (everything but the seed) and summarising each
//! configuration per eval net across seeds: mean, sample spread and a pooled Wilson CI.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BTreeSet};

use super::read::{Cell, Family, Metrics, PaperValues};

/// What identifies a configuration: a cell's fields except its seed.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ConfigKey {
    pub family: Family,
    pub agent: String,
    pub llm: Option<String>,
    pub scheme: Option<String>,
    pub train_steps: Option<u64>,
    pub train_net: Option<String>,
}

impl ConfigKey {
    /// The configuration cell `c` belongs to.
    pub fn of(c: &Cell) -> ConfigKey {
        let s = &c.spec;
        ConfigKey {
            family: s.family,
            agent: s.agent.clone(),
            llm: s.llm.clone(),
            scheme: s.scheme.clone(),
            train_steps: s.train_steps,
            train_net: s.train_net.clone(),
        }
    }
}

/// A mean across seeds, with the sample standard deviation when there are two or more.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub std: Option<f64>,
}

impl Stat {
    fn of(values: &[f64]) -> Stat {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.len() >= 2).then(|| {
            let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
            (ss / (n - 1.0)).sqrt()
        });
        Stat { mean, std }
    }
}

/// One configuration on one eval net.
#[derive(Debug, Clone, PartialEq)]
pub struct NetSummary {
    pub net: String,
    pub seeds: Vec<u64>,
    pub episodes: u64,
    /// Success rate in percent.
    pub sr: Stat,
    /// 95% CI of the success rate in percent: the evaluation's own for one seed, a Wilson
    /// interval over the pooled episodes for several.
    pub sr_ci: (f64, f64),
    /// Success without a collision (the paper's SR) in percent, where every run has it.
    pub sr_paper: Option<Stat>,
    pub lc: Stat,
    pub lc_executed: Option<Stat>,
    pub speed: Stat,
    pub paper: PaperValues,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    pub key: ConfigKey,
    /// How the LLM is shown in tables and legends.
    pub llm_label: Option<String>,
    /// Per eval net, in `net_order`.
    pub nets: Vec<NetSummary>,
    /// IDLE's and random's results on the same episodes as this configuration's cells (from
    /// their `baselines.json`), by agent, per eval net.
    pub baselines: BTreeMap<String, Vec<NetSummary>>,
}

impl Configuration {
    pub fn net(&self, net: &str) -> Option<&NetSummary> {
        self.nets.iter().find(|n| n.net == net)
    }

    pub fn llm_display(&self) -> String {
        self.llm_label
            .clone()
            .or_else(|| self.key.llm.clone())
            .unwrap_or_else(|| "-".into())
    }

    /// Its shaping scheme, `none` for a hybrid configuration that does not name one.
    pub fn scheme_name(&self) -> String {
        self.key.scheme.clone().unwrap_or_else(|| "none".into())
    }
}

/// The distinct shaping schemes of `configs`, in the paper's order.
pub fn schemes_of(configs: &[&Configuration]) -> Vec<String> {
    let mut schemes: Vec<String> = configs
        .iter()
        .map(|c| c.scheme_name())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    schemes.sort_by(|a, b| scheme_order(a, b));
    schemes
}

/// Groups `cells` (each cell once) into configurations, sorted by key.
pub fn configurations(cells: &[Cell]) -> Vec<Configuration> {
    let mut groups: BTreeMap<ConfigKey, Vec<&Cell>> = BTreeMap::new();
    for c in cells {
        groups.entry(ConfigKey::of(c)).or_default().push(c);
    }
    let mut configs: Vec<Configuration> = groups
        .into_iter()
        .map(|(key, cells)| summarise(key, &cells))
        .collect();
    // Schemes in the paper's order rather than alphabetical.
    configs.sort_by(|a, b| {
        let (a, b) = (&a.key, &b.key);
        (a.family, &a.agent, &a.llm)
            .cmp(&(b.family, &b.agent, &b.llm))
            .then_with(|| {
                scheme_order(
                    a.scheme.as_deref().unwrap_or(""),
                    b.scheme.as_deref().unwrap_or(""),
                )
            })
            .then_with(|| (a.train_steps, &a.train_net).cmp(&(b.train_steps, &b.train_net)))
    });
    configs
}

fn summarise(key: ConfigKey, cells: &[&Cell]) -> Configuration {
    let llm_label = cells.iter().find_map(|c| c.spec.llm_label.clone());
    let mut per_net: BTreeMap<&str, Vec<(&Cell, &Metrics)>> = BTreeMap::new();
    for c in cells {
        for m in &c.evals {
            per_net.entry(m.net.as_str()).or_default().push((c, m));
        }
    }
    let mut nets: Vec<NetSummary> = per_net
        .into_iter()
        .map(|(net, runs)| net_summary(net, &runs))
        .collect();
    nets.sort_by(|a, b| net_order(&a.net, &b.net));
    let baselines = baseline_summaries(cells);
    Configuration {
        key,
        llm_label,
        nets,
        baselines,
    }
}

impl Configuration {
    /// The baseline `agent`'s results on `net` beside this configuration.
    pub fn baseline(&self, agent: &str, net: &str) -> Option<&NetSummary> {
        self.baselines.get(agent)?.iter().find(|n| n.net == net)
    }
}

/// A cell's evaluations of one net: (cell, metrics) per cell.
type Runs<'a> = Vec<(&'a Cell, &'a Metrics)>;

/// IDLE's and random's summaries per net over `cells`' `baselines.json`, by agent.
fn baseline_summaries(cells: &[&Cell]) -> BTreeMap<String, Vec<NetSummary>> {
    let mut by_agent: BTreeMap<&str, BTreeMap<&str, Runs>> = BTreeMap::new();
    for c in cells {
        for (net, agents) in &c.baselines {
            for (agent, m) in agents {
                let runs = by_agent
                    .entry(agent.as_str())
                    .or_default()
                    .entry(net.as_str())
                    .or_default();
                // Cells on the same episodes share one cached baseline: count it once.
                if !runs.iter().any(|(_, seen)| *seen == m) {
                    runs.push((c, m));
                }
            }
        }
    }
    by_agent
        .into_iter()
        .map(|(agent, per_net)| {
            let mut v: Vec<NetSummary> = per_net
                .into_iter()
                .map(|(net, runs)| NetSummary {
                    // The paper's numbers are the agent's, not its baselines'.
                    paper: PaperValues::default(),
                    ..net_summary(net, &runs)
                })
                .collect();
            v.sort_by(|a, b| net_order(&a.net, &b.net));
            (agent.to_owned(), v)
        })
        .collect()
}

fn net_summary(net: &str, runs: &[(&Cell, &Metrics)]) -> NetSummary {
    let col = |f: fn(&Metrics) -> f64| runs.iter().map(|(_, m)| f(m)).collect::<Vec<_>>();
    let episodes: u64 = runs.iter().map(|(_, m)| m.episodes).sum();
    let sr_ci = if let [(_, m)] = runs {
        (m.success_ci95[0] * 100.0, m.success_ci95[1] * 100.0)
    } else {
        let successes: u64 = runs.iter().map(|(_, m)| m.successes()).sum();
        let (lo, hi) = wilson(successes, episodes);
        (lo * 100.0, hi * 100.0)
    };
    let executed: Option<Vec<f64>> = runs.iter().map(|(_, m)| m.lane_changes_executed).collect();
    let no_collision: Option<Vec<f64>> = runs
        .iter()
        .map(|(_, m)| m.success_rate_paper.map(|v| v * 100.0))
        .collect();
    let mut seeds: Vec<u64> = runs.iter().map(|(c, _)| c.spec.seed).collect();
    seeds.sort_unstable();
    // Seeds of one configuration share the paper's reference; take whichever cell names it.
    let paper = PaperValues {
        sr: runs
            .iter()
            .find_map(|(c, _)| c.spec.paper.get(net).and_then(|p| p.sr)),
        lc: runs
            .iter()
            .find_map(|(c, _)| c.spec.paper.get(net).and_then(|p| p.lc)),
        speed: runs
            .iter()
            .find_map(|(c, _)| c.spec.paper.get(net).and_then(|p| p.speed)),
    };
    NetSummary {
        net: net.to_string(),
        seeds,
        episodes,
        sr: Stat::of(&col(|m| m.success_rate * 100.0)),
        sr_ci,
        sr_paper: no_collision.map(|v| Stat::of(&v)),
        lc: Stat::of(&col(|m| m.lane_changes_commanded)),
        lc_executed: executed.map(|v| Stat::of(&v)),
        speed: Stat::of(&col(|m| m.speed_score)),
        paper,
    }
}

/// Wilson score interval at 95% for `successes` out of `n`, as fractions.
pub fn wilson(successes: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    const Z: f64 = 1.959_963_984_540_054;
    let n = n as f64;
    let p = successes as f64 / n;
    let z2 = Z * Z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = Z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The paper's order of eval nets, then any others by name.
pub fn net_order(a: &str, b: &str) -> Ordering {
    fn rank(n: &str) -> usize {
        match n {
            "highway" => 0,
            "highway-fast" => 1,
            "merge" => 2,
            _ => 3,
        }
    }
    // `merge@1.5x`: the net, then its traffic level by the number it starts with.
    fn level(l: Option<&str>) -> (f64, &str) {
        let l = l.unwrap_or("");
        let digits = l
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(l.len());
        (l[..digits].parse().unwrap_or(f64::INFINITY), l)
    }
    let (an, al) = a.split_once('@').map_or((a, None), |(n, l)| (n, Some(l)));
    let (bn, bl) = b.split_once('@').map_or((b, None), |(n, l)| (n, Some(l)));
    let (la, lb) = (level(al), level(bl));
    rank(an)
        .cmp(&rank(bn))
        .then_with(|| an.cmp(bn))
        .then_with(|| al.is_some().cmp(&bl.is_some()))
        .then_with(|| la.0.total_cmp(&lb.0))
        .then_with(|| la.1.cmp(lb.1))
}

/// The paper's order of shaping schemes, then any others by name.
pub fn scheme_order(a: &str, b: &str) -> Ordering {
    fn rank(s: &str) -> usize {
        match s {
            "dense" => 0,
            "averaged" => 1,
            "centered" => 2,
            _ => 3,
        }
    }
    rank(a).cmp(&rank(b)).then_with(|| a.cmp(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_evaluations_interval() {
        // The sweep's metrics.json reports [0.7002, 0.8583] for 79 of 100.
        let (lo, hi) = wilson(79, 100);
        assert!((lo - 0.7002).abs() < 1e-4, "{lo}");
        assert!((hi - 0.8583).abs() < 1e-4, "{hi}");
        // All or no successes: the interval reaches the bound.
        assert!(wilson(0, 10).0.abs() < 1e-12);
        assert!((1.0 - wilson(10, 10).1).abs() < 1e-12);
    }

    #[test]
    fn sample_std_needs_two_values() {
        assert_eq!(Stat::of(&[3.0]).std, None);
        let s = Stat::of(&[85.0, 89.0]);
        assert_eq!(s.mean, 87.0);
        assert!((s.std.unwrap() - 8f64.sqrt()).abs() < 1e-12);
    }
}
