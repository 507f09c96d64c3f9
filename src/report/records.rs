//! Reading a run directory's per-step and per-episode logs (`eval/<net>/episodes.csv`,
//! `train.csv`) for figures and replays, every bad row an error naming the file and the row.

use std::path::{Path, PathBuf};

use super::ReportError;
use crate::env::{StepRecord, Termination};

/// The rows of an `episodes.csv`, in file order.
pub fn read_steps(path: &Path) -> Result<Vec<StepRecord>, ReportError> {
    read_rows(path)
}

/// Reads every row of a CSV with a header, an error naming the row (1 = the first after the
/// header) and what is wrong with it.
fn read_rows<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, ReportError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| io_or_malformed(path, e))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.map_err(|e| ReportError::Malformed {
                path: path.to_path_buf(),
                field: format!("row {}", i + 1),
                message: e.to_string(),
            })
        })
        .collect()
}

fn io_or_malformed(path: &Path, e: csv::Error) -> ReportError {
    match e.into_kind() {
        csv::ErrorKind::Io(source) => ReportError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => ReportError::Malformed {
            path: path.to_path_buf(),
            field: ".".into(),
            message: format!("{other:?}"),
        },
    }
}

/// The steps of episode `episode` of an `episodes.csv`, in order; an episode that is not
/// there, or whose steps are not numbered 1, 2, ..., is an error naming the file.
pub fn episode_steps(path: &Path, episode: u64) -> Result<Vec<StepRecord>, ReportError> {
    let mut steps = read_steps(path)?;
    steps.retain(|s| s.episode == episode);
    let bad = |message: String| ReportError::Malformed {
        path: path.to_path_buf(),
        field: format!("episode {episode}"),
        message,
    };
    if steps.is_empty() {
        return Err(bad("no such episode in the file".into()));
    }
    for (i, s) in steps.iter().enumerate() {
        if s.step as usize != i + 1 {
            return Err(bad(format!(
                "step {} where step {} was expected",
                s.step,
                i + 1
            )));
        }
    }
    if steps.iter().any(|s| s.seed != steps[0].seed) {
        return Err(bad("its rows name different seeds".into()));
    }
    Ok(steps)
}

/// One evaluation episode in a few numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub episode: u64,
    pub seed: Option<u64>,
    pub steps: usize,
    pub ret: f64,
    pub mean_speed: f64,
    pub lc_commanded: u32,
    pub lc_executed: u32,
    /// The last row's `done` (`None`: the file ends mid-episode).
    pub termination: Option<Termination>,
}

/// The episodes of `steps` (rows of one `episodes.csv`), in order of appearance.
pub fn summarise(steps: &[StepRecord]) -> Vec<EpisodeSummary> {
    let mut out: Vec<EpisodeSummary> = Vec::new();
    for s in steps {
        let start = out.last().is_none_or(|e| e.episode != s.episode);
        if start {
            out.push(EpisodeSummary {
                episode: s.episode,
                seed: s.seed,
                steps: 0,
                ret: 0.0,
                mean_speed: 0.0,
                lc_commanded: 0,
                lc_executed: 0,
                termination: None,
            });
        }
        if let Some(e) = out.last_mut() {
            e.steps += 1;
            e.ret += s.reward;
            // A running mean, so no second pass is needed.
            e.mean_speed += (s.speed - e.mean_speed) / e.steps as f64;
            e.lc_commanded += u32::from(s.lc_commanded);
            e.lc_executed += u32::from(s.lc_executed);
            e.termination = s.done;
        }
    }
    out
}

/// A row of `train.csv`: the training loop's own row type, which lives apart from the
/// training code so that reading a log needs none of it.
pub use crate::agent::train_log::TrainEpisode as TrainRow;

/// `dir/train.csv`, or `None` when the run did not train.
pub fn read_train(dir: &Path) -> Result<Option<Vec<TrainRow>>, ReportError> {
    let path = dir.join(crate::agent::train_log::TRAIN_CSV);
    if !path.is_file() {
        return Ok(None);
    }
    read_rows(&path).map(Some)
}

/// The evaluation directories of a run (`eval/<net>/` holding an `episodes.csv`), sorted.
pub fn eval_dirs(run: &Path) -> Result<Vec<(String, PathBuf)>, ReportError> {
    let eval = run.join("eval");
    if !eval.is_dir() {
        return Ok(Vec::new());
    }
    let io = |source| ReportError::Io {
        path: eval.clone(),
        source,
    };
    let mut out = Vec::new();
    for e in std::fs::read_dir(&eval).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.join("episodes.csv").is_file() {
            if let Some(name) = p.file_name().and_then(|n| n.to_str()) {
                out.push((name.to_string(), p.clone()));
            }
        }
    }
    out.sort();
    Ok(out)
}

pub use crate::eval::NeighbourRow;

/// The rows of a `neighbours.csv` (an evaluation's, `--record neighbours`) or a
/// `neighbours-<K>.csv` (`show`'s).
pub fn read_neighbours(path: &Path) -> Result<Vec<NeighbourRow>, ReportError> {
    read_rows(path)
}
