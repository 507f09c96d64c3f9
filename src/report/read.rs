//! Reading a sweep's result directories: finding cells, parsing `cell.json` and each eval
//! net's `metrics.json`, skipping unfinished cells and merging shards.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Deserialize;

use super::ReportError;

/// Which of the paper's agent families a cell belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    Rl,
    Llm,
    Hybrid,
    Baseline,
}

impl Family {
    pub fn as_str(self) -> &'static str {
        match self {
            Family::Rl => "rl",
            Family::Llm => "llm",
            Family::Hybrid => "hybrid",
            Family::Baseline => "baseline",
        }
    }
}

/// The paper's published numbers for one eval net; any of them may be missing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
pub struct PaperValues {
    /// Success rate in percent.
    pub sr: Option<f64>,
    pub lc: Option<f64>,
    pub speed: Option<f64>,
}

/// `cell.json`: what was run.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CellSpec {
    pub name: String,
    pub family: Family,
    pub agent: String,
    pub llm: Option<String>,
    pub llm_label: Option<String>,
    pub scheme: Option<String>,
    pub train_steps: Option<u64>,
    pub train_net: Option<String>,
    pub seed: u64,
    pub eval_nets: Vec<String>,
    #[serde(default)]
    pub paper: BTreeMap<String, PaperValues>,
    /// The evaluation's traffic levels (empty: the nets' own traffic).
    #[serde(default)]
    pub traffic: Vec<crate::sweep::grid::TrafficLevel>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
pub struct Collisions {
    #[serde(default)]
    pub rear_end: u64,
    #[serde(default)]
    pub lane_change: u64,
    #[serde(default)]
    pub other: u64,
}

/// The LLM counters an LLM agent's evaluation reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
pub struct LlmStats {
    pub requests: Option<u64>,
    pub calls: Option<u64>,
    pub cache_hits: Option<u64>,
    pub cache_hit_rate: Option<f64>,
    pub fallbacks: Option<u64>,
    pub latency_p50_ms: Option<f64>,
    pub latency_p95_ms: Option<f64>,
}

/// `eval/<net>/metrics.json`. Only what the report uses is required; the rest may be absent
/// in older or partial evaluations, and unknown fields are ignored.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Metrics {
    pub net: String,
    pub episodes: u64,
    pub success_rate: f64,
    pub success_ci95: [f64; 2],
    /// No collision (the paper's SR); absent in evaluations made before it existed.
    pub success_rate_paper: Option<f64>,
    pub lane_changes_commanded: f64,
    pub lane_changes_executed: Option<f64>,
    pub speed_score: f64,
    pub speed_score_success: Option<f64>,
    pub mean_speed: Option<f64>,
    pub mean_return: Option<f64>,
    pub mean_length: Option<f64>,
    pub collisions_by_kind: Option<Collisions>,
    pub min_ttc_p5: Option<f64>,
    pub llm: Option<LlmStats>,
    /// The traffic the episodes ran in (absent before traffic could vary: the net's own).
    #[serde(default)]
    pub traffic: Option<crate::traffic::Traffic>,
}

impl Metrics {
    /// Successful episodes, recovered from the rate (the rate is successes / episodes).
    pub fn successes(&self) -> u64 {
        (self.success_rate * self.episodes as f64).round() as u64
    }
}

/// One finished cell with its metrics per eval net, in `spec.eval_nets` order.
#[derive(Debug, Clone)]
pub struct Cell {
    pub dir: PathBuf,
    pub spec: CellSpec,
    pub evals: Vec<Metrics>,
    /// IDLE's and random's metrics on the same episodes, by eval net and agent, where the
    /// cell's runs wrote `eval/<net>/baselines.json`.
    pub baselines: BTreeMap<String, BTreeMap<String, Metrics>>,
    /// The raw files, so that a cell seen in two shards can be compared by content.
    raw: Vec<serde_json::Value>,
}

/// All finished cells of the inputs, sorted by name, and how many were skipped unfinished.
#[derive(Debug)]
pub struct Sweep {
    pub cells: Vec<Cell>,
    pub unfinished: usize,
}

/// Reads and merges `inputs`; a cell present in several inputs must be identical in each.
pub fn read_inputs(inputs: &[PathBuf]) -> Result<Sweep, ReportError> {
    let mut by_name: BTreeMap<String, Cell> = BTreeMap::new();
    let mut unfinished = 0;
    for input in inputs {
        for dir in cell_dirs(input)? {
            if !dir.join("done.json").is_file() {
                unfinished += 1;
                continue;
            }
            let cell = read_cell(&dir)?;
            match by_name.get(&cell.spec.name) {
                Some(seen) if seen.raw == cell.raw => {}
                Some(seen) => {
                    return Err(ReportError::Duplicate {
                        name: cell.spec.name.clone(),
                        first: seen.dir.clone(),
                        second: cell.dir.clone(),
                    })
                }
                None => {
                    by_name.insert(cell.spec.name.clone(), cell);
                }
            }
        }
    }
    Ok(Sweep {
        cells: by_name.into_values().collect(),
        unfinished,
    })
}

/// The cell directories of one input: the input itself if it is a cell, else `cells/*/`.
fn cell_dirs(input: &Path) -> Result<Vec<PathBuf>, ReportError> {
    if input.join("cell.json").is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let cells = input.join("cells");
    if !cells.is_dir() {
        return Err(ReportError::NotResultDir {
            path: input.to_path_buf(),
        });
    }
    let io = |source| ReportError::Io {
        path: cells.clone(),
        source,
    };
    let mut dirs = Vec::new();
    for entry in fs::read_dir(&cells).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_dir() {
            dirs.push(path);
        }
    }
    // Directory order is arbitrary; sorting makes which duplicate is named "first" stable.
    dirs.sort();
    Ok(dirs)
}

fn read_cell(dir: &Path) -> Result<Cell, ReportError> {
    let done: serde_json::Value = read_json(&dir.join("done.json"))?;
    if !done.is_object() {
        return Err(ReportError::Malformed {
            path: dir.join("done.json"),
            field: ".".into(),
            message: "expected a JSON object".into(),
        });
    }
    let spec_path = dir.join("cell.json");
    let spec_raw: serde_json::Value = read_json(&spec_path)?;
    let spec: CellSpec = from_value(&spec_path, spec_raw.clone())?;
    let mut evals = Vec::with_capacity(spec.eval_nets.len());
    let mut baselines = BTreeMap::new();
    let mut raw = vec![spec_raw];
    for (net, name) in eval_dirs(&spec) {
        let path = dir.join("eval").join(&name).join("metrics.json");
        let value: serde_json::Value = read_json(&path)?;
        let mut m: Metrics = from_value(&path, value.clone())?;
        check_metrics(&path, &net, &m)?;
        // A traffic level is a column of its own: `merge@1.5x`.
        m.net.clone_from(&name);
        let b = dir.join("eval").join(&name).join("baselines.json");
        if b.is_file() {
            baselines.insert(m.net.clone(), read_baselines(&b, &net, &name)?);
        }
        raw.push(value);
        evals.push(m);
    }
    Ok(Cell {
        dir: dir.to_path_buf(),
        spec,
        evals,
        baselines,
        raw,
    })
}

/// A cell's evaluations: (net as metrics.json names it, directory under `eval/`).
fn eval_dirs(spec: &CellSpec) -> Vec<(String, String)> {
    crate::sweep::grid::evaluations(&spec.eval_nets, &spec.traffic)
        .into_iter()
        .map(|(net, _, dir)| (crate::eval::net_dir_name(net), dir))
        .collect()
}

/// `baselines.json`'s metrics per agent, checked as a cell's own are, under the name `as_net`.
fn read_baselines(
    path: &Path,
    net: &str,
    as_net: &str,
) -> Result<BTreeMap<String, Metrics>, ReportError> {
    let value: serde_json::Value = read_json(path)?;
    let agents = value
        .get("agents")
        .and_then(serde_json::Value::as_object)
        .ok_or_else(|| ReportError::Malformed {
            path: path.to_path_buf(),
            field: "agents".into(),
            message: "expected an object of metrics by agent".into(),
        })?;
    let mut out = BTreeMap::new();
    for (agent, v) in agents {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            o.insert("net".into(), serde_json::Value::String(net.to_owned()));
        }
        let mut m: Metrics = from_value(path, v)?;
        check_metrics(path, net, &m)?;
        as_net.clone_into(&mut m.net);
        out.insert(agent.clone(), m);
    }
    Ok(out)
}

/// Rejects values that parse but would make every derived number wrong.
fn check_metrics(path: &Path, net: &str, m: &Metrics) -> Result<(), ReportError> {
    let bad = |field: &str, message: String| ReportError::Malformed {
        path: path.to_path_buf(),
        field: field.into(),
        message,
    };
    if m.net != net {
        return Err(bad(
            "net",
            format!("is {:?}, the directory says {net:?}", m.net),
        ));
    }
    let max = crate::eval::MAX_EPISODES;
    if !(1..=max).contains(&m.episodes) {
        return Err(bad(
            "episodes",
            format!("{} is not in 1 ..= {max}", m.episodes),
        ));
    }
    let [lo, hi] = m.success_ci95;
    // Rates and scores are fractions; the rest are counts or means, never negative.
    let fractions = [
        ("success_rate", Some(m.success_rate)),
        ("success_rate_paper", m.success_rate_paper),
        ("success_ci95", Some(lo)),
        ("success_ci95", Some(hi)),
        ("speed_score", Some(m.speed_score)),
        ("speed_score_success", m.speed_score_success),
    ];
    for (field, x) in fractions {
        if let Some(x) = x.filter(|x| !(0.0..=1.0).contains(x)) {
            return Err(bad(field, format!("{x} is not a fraction in [0, 1]")));
        }
    }
    if lo > hi {
        return Err(bad(
            "success_ci95",
            format!("[{lo}, {hi}] is not an interval"),
        ));
    }
    let non_negative = [
        ("lane_changes_commanded", Some(m.lane_changes_commanded)),
        ("lane_changes_executed", m.lane_changes_executed),
        ("mean_speed", m.mean_speed),
        ("mean_length", m.mean_length),
        ("min_ttc_p5", m.min_ttc_p5),
    ];
    for (field, x) in non_negative {
        if let Some(x) = x.filter(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(bad(field, format!("{x}; expected a finite number >= 0")));
        }
    }
    Ok(())
}

fn read_json(path: &Path) -> Result<serde_json::Value, ReportError> {
    let bytes = fs::read(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| ReportError::Malformed {
        path: path.to_path_buf(),
        field: ".".into(),
        message: e.to_string(),
    })
}

/// Deserializes with the path of the offending field in the error, e.g. `seed` or
/// `collisions_by_kind.rear_end`.
fn from_value<T: DeserializeOwned>(
    path: &Path,
    value: serde_json::Value,
) -> Result<T, ReportError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner().to_string();
        ReportError::Malformed {
            path: path.to_path_buf(),
            // A missing field is reported at its parent; the message names it.
            field,
            message: inner,
        }
    })
}
