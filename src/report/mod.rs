//! The `report` step: turns a sweep's result directories (possibly several Slurm shards) into
//! the paper's tables (Markdown and LaTeX), CSVs and figures.
//!
//! Submodules: `read` (result files -> cells), `aggregate` (cells -> configurations across
//! seeds), `tables`, `results_csv` and `plots` (configurations -> files); `records` and
//! `run_dir` draw one run directory's own figures and `report.html`.

mod aggregate;
mod curves;
pub mod episode_plots;
mod over_seeds;
mod plots;
mod read;
pub mod records;
mod results_csv;
pub mod run_dir;
pub mod stats;
mod tables;
mod traffic;

pub use run_dir::write_run_report;

use std::fs;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `field` is a dotted path into the JSON, or "." for the whole document (a syntax error
    /// or a missing field, which the message names).
    #[error("{}: {}", path.display(), describe(field, message))]
    Malformed {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(
        "cell {name:?} appears in {} and {} with different content",
        first.display(),
        second.display()
    )]
    Duplicate {
        name: String,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("{} is neither a result directory (with cells/) nor a cell (with cell.json)", path.display())]
    NotResultDir { path: PathBuf },
    #[error("drawing {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}

fn describe(field: &str, message: &str) -> String {
    if field == "." {
        message.to_string()
    } else {
        format!("field `{field}`: {message}")
    }
}

/// What a report read and wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportSummary {
    /// Finished cells read, each cell counted once however many inputs hold it.
    pub cells_read: usize,
    /// Cells without `done.json`, skipped.
    pub cells_unfinished: usize,
    /// Distinct configurations (all cell fields but the seed).
    pub configurations: usize,
    pub files_written: Vec<PathBuf>,
}

/// Reads every cell under `inputs`, merges them and writes into `out` (created if missing):
/// `tables.md`, `seeds.md` (statistics over seeds), `table_{rl,llm,hybrid,baseline}.tex`,
/// `results.csv`, `configurations.csv`
/// `fig_{tradeoff,schemes,rl_steps,learning}.{svg,png}`, `worst_episodes.md` and, for a
/// sweep with a traffic axis, `traffic.md` and `fig_traffic.{svg,png}`. Each file is
/// written atomically.
pub fn report(inputs: &[PathBuf], out: &Path) -> Result<ReportSummary, ReportError> {
    let sweep = read::read_inputs(inputs)?;
    let configs = aggregate::configurations(&sweep.cells);
    fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> Result<(), ReportError> {
        let path = out.join(name);
        crate::fsutil::write_atomic(&path, bytes).map_err(|source| ReportError::Io {
            path: path.clone(),
            source,
        })?;
        written.push(path);
        Ok(())
    };

    let rl = tables::rl_table(&configs);
    let llm = tables::llm_table(&configs);
    let hybrid = tables::hybrid_table(&configs);
    let baseline = tables::baseline_table(&configs);
    let all = tables::all_configurations_table(&configs);
    let mut md = format!(
        "# Results\n\n{} finished cells ({} unfinished skipped), {} configurations.\n\n",
        sweep.cells.len(),
        sweep.unfinished,
        configs.len()
    );
    for t in [&rl, &llm, &hybrid, &baseline, &all] {
        md.push_str(&t.markdown());
        md.push('\n');
    }
    md.push_str(&tables::same_episode_baselines(&sweep.cells));
    let seeds = over_seeds::markdown(&sweep.cells, &configs);
    md.push_str(&seeds);
    write("tables.md", md.as_bytes())?;
    write(
        "seeds.md",
        format!("# Results over seeds\n\n{seeds}").as_bytes(),
    )?;
    write("table_rl.tex", rl.latex().as_bytes())?;
    write("table_llm.tex", llm.latex().as_bytes())?;
    write("table_hybrid.tex", hybrid.latex().as_bytes())?;
    write("table_baseline.tex", baseline.latex().as_bytes())?;
    write(
        "results.csv",
        &csv_bytes(out, "results.csv", results_csv::result_rows(&sweep.cells))?,
    )?;
    write(
        "configurations.csv",
        &csv_bytes(
            out,
            "configurations.csv",
            results_csv::config_rows(&configs),
        )?,
    )?;
    written.extend(plots::write_figures(out, &configs)?);
    written.extend(curves::write_cell_views(out, &sweep.cells)?);
    written.extend(traffic::write(out, &sweep.cells)?);

    Ok(ReportSummary {
        cells_read: sweep.cells.len(),
        cells_unfinished: sweep.unfinished,
        configurations: configs.len(),
        files_written: written,
    })
}

fn csv_bytes<T: serde::Serialize>(
    out: &Path,
    name: &str,
    rows: Vec<T>,
) -> Result<Vec<u8>, ReportError> {
    let err = |e: String| ReportError::Io {
        path: out.join(name),
        source: std::io::Error::other(e),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| err(e.to_string()))?;
    }
    w.into_inner().map_err(|e| err(e.to_string()))
}
