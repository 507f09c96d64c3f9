//! `show`: the figures of one evaluation episode (time series, space-time diagram, animated
//! top-down view) from its records. The neighbours' positions are not in `episodes.csv`; they
//! come from the evaluation's `eval/<net>/neighbours.csv` (`--record neighbours`), else from
//! `eval/<net>/neighbours-<K>.csv`, which `show` writes the first time by replaying the
//! episode (checked step by step against its record, so they are the recorded episode's).

use std::path::{Path, PathBuf};

use crate::provision::SumoInstall;
use crate::replay::{self, ReplayError, ReplayOptions, RunConfig};
use crate::report::records::{self, NeighbourRow};

/// Where the neighbours of episode `k` are kept, beside the episode's records.
pub fn neighbours_path(net_dir: &Path, k: u64) -> PathBuf {
    net_dir.join(format!("neighbours-{k}.csv"))
}

/// Writes the figures of episode `episode` of `run` on `net`; `speedup` is the animation's
/// pace against real time. Returns the files written.
pub fn show(
    sumo: &SumoInstall,
    root: &Path,
    run: &Path,
    net: &str,
    episode: u64,
    speedup: f64,
) -> Result<Vec<PathBuf>, ReplayError> {
    let entry = RunConfig::read(run)?.net_entry(run, net)?;
    let dir = run.join("eval").join(crate::eval::net_dir_name(&entry));
    let steps = records::episode_steps(&dir.join("episodes.csv"), episode)?;
    let path = neighbours_path(&dir, episode);
    let recorded = dir.join("neighbours.csv");
    let mut written = Vec::new();
    let neighbours = if recorded.is_file() {
        let mut rows = records::read_neighbours(&recorded)?;
        rows.retain(|r| r.episode == episode);
        rows
    } else if path.is_file() {
        records::read_neighbours(&path)?
    } else {
        let rows = record_neighbours(sumo, root, run, net, episode)?;
        crate::fsutil::write_csv(&path, &rows).map_err(|source| ReplayError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
        rows
    };
    written.extend(crate::report::episode_plots::write_episode_figures(
        &dir,
        &steps,
        &neighbours,
        speedup,
    )?);
    Ok(written)
}

/// The vehicles around the ego after every step of the episode, from a checked replay.
fn record_neighbours(
    sumo: &SumoInstall,
    root: &Path,
    run: &Path,
    net: &str,
    episode: u64,
) -> Result<Vec<NeighbourRow>, ReplayError> {
    let opts = ReplayOptions {
        run: run.to_path_buf(),
        net: net.to_string(),
        episode,
        gui: false,
        from_step: 0,
        record_fcd: false,
    };
    let mut rows = Vec::new();
    replay::replay_observed(sumo, root, &opts, &mut |rec, _, around| {
        rows.extend(NeighbourRow::rows(rec, around));
    })?;
    Ok(rows)
}
