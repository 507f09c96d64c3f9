//! Headless batch sweeps: a grid of cells from a TOML file ([`grid`]), run in parallel and
//! resumably ([`runner`]), optionally as one shard of many or as a Slurm job array
//! ([`slurm`]); [`command`] is the `sweep` command around them. The report module turns the
//! results into the paper's tables and figures.

pub mod command;
pub mod grid;
pub mod runner;
pub mod slurm;

pub use grid::{Cell, SweepFile};
pub use runner::{CellOutcome, RunOptions};

/// The summary printed at the end of a sweep (Markdown).
pub fn summary(outcomes: &[CellOutcome]) -> String {
    let count = |s: &str| outcomes.iter().filter(|o| o.status == s).count();
    let mut out = format!(
        "{} cells: {} finished now, {} finished before, {} failed\n",
        outcomes.len(),
        count("finished"),
        count("skipped"),
        count("failed")
    );
    for o in outcomes.iter().filter(|o| o.status == "failed") {
        out.push_str(&format!(
            "  FAILED {}: {} (log: {})\n",
            o.name,
            o.detail.as_deref().unwrap_or("?"),
            o.log.display()
        ));
    }
    out
}
