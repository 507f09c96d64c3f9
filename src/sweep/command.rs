//! The `sweep` command: a sweep file's grid, checked, then listed (`--dry-run`), written as
//! a Slurm job array (`--emit-slurm`) or run here, with its summary and, for a whole grid,
//! its report.

use std::path::{Path, PathBuf};

use super::grid::{self, Cell, GridError, SweepFile};
use super::runner::{self, CellOutcome, SweepError};
use super::slurm::{self, SlurmError, SlurmOptions};
use crate::provision::{Discovery, ProvisionError};

#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("{}: cell {cell}: its args {args:?}: {}", config.display(), detail.trim())]
    CellArgs {
        config: PathBuf,
        cell: String,
        args: Vec<String>,
        detail: String,
    },
    /// A bad `--shard`.
    #[error("{0}")]
    Shard(String),
    #[error("locating our own binary")]
    Exe(#[source] std::io::Error),
    /// Creating or writing `what` (the Slurm script, the summary, the output directory).
    #[error("{what}")]
    Io {
        what: String,
        #[source]
        error: std::io::Error,
    },
    #[error(transparent)]
    Slurm(#[from] SlurmError),
    #[error("finding SUMO")]
    FindSumo(#[source] ProvisionError),
    #[error(transparent)]
    Run(#[from] SweepError),
    #[error("{failed} of {total} cells failed (see above); rerun the same command to retry them")]
    Failed { failed: usize, total: usize },
    #[error("the sweep's report: {0}")]
    Report(String),
}

type Result<T> = std::result::Result<T, CommandError>;

/// What the command does with the grid.
#[derive(Debug, Clone)]
pub enum Mode {
    /// Run the cells (of `--shard`, if given) here.
    Run,
    /// List the cells, done or to do, and stop.
    DryRun,
    /// Write an sbatch script to `script` instead; `options.job_name` is set from the sweep.
    EmitSlurm {
        script: PathBuf,
        options: SlurmOptions,
    },
}

/// Everything the command takes.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The sweep file.
    pub config: PathBuf,
    /// The project root: relative `sweep.out` paths start there, and so does a Slurm job.
    pub root: PathBuf,
    /// `--out`; default: the file's `sweep.out`, else `runs/<sweep name>`.
    pub out: Option<PathBuf>,
    /// Cells at once; default: the number of cores.
    pub jobs: Option<usize>,
    /// `K/N`: only the K-th of N disjoint parts of the grid.
    pub shard: Option<String>,
    /// The URL every LLM of the grid gets instead of its own.
    pub llm_url: Option<String>,
    pub mode: Mode,
    /// How SUMO is found when the cells run here; its `--sumo-home` also goes to Slurm shards.
    pub sumo: Discovery,
    pub quiet: bool,
    /// Checks a cell's `args` as its child process will parse them, so that a bad value
    /// fails the sweep before any cell starts; the error is the message to show.
    pub check_cell: fn(&Cell) -> std::result::Result<(), String>,
    /// Writes the report of the results in the first directory into the second, and says
    /// what it wrote (the caller's report command: the sweep does not depend on it).
    pub report: fn(&Path, &Path) -> std::result::Result<String, String>,
    /// `--baseline-cache`: the cells' baselines kept there instead of in the sweep's `--out`.
    pub baseline_cache: Option<PathBuf>,
}

/// The grid as loaded, before a shard is taken of it.
struct Grid {
    file: SweepFile,
    cells: Vec<Cell>,
    out: PathBuf,
    exe: PathBuf,
}

/// Runs the command `opts` describes.
pub fn run(opts: &SweepOptions) -> Result<()> {
    let grid = load(opts)?;
    match &opts.mode {
        Mode::EmitSlurm { script, options } => emit_slurm(opts, &grid, script, options.clone()),
        Mode::DryRun | Mode::Run => run_here(opts, grid),
    }
}

fn load(opts: &SweepOptions) -> Result<Grid> {
    let mut file = SweepFile::load(&opts.config)?;
    if let Some(u) = &opts.llm_url {
        file.set_llm_url(u);
    }
    let mut cells = file.cells(&opts.config)?;
    for c in &mut cells {
        // Models are named relative to the project root, as `out` is.
        if let Some(m) = c.model.as_mut() {
            if m.is_relative() {
                *m = opts.root.join(&*m);
            }
            if !m.is_dir() {
                return Err(CommandError::CellArgs {
                    config: opts.config.clone(),
                    cell: c.name.clone(),
                    args: vec![m.display().to_string()],
                    detail: "models = [...]: no such checkpoint directory".into(),
                });
            }
        }
    }
    for c in &cells {
        (opts.check_cell)(c).map_err(|detail| CommandError::CellArgs {
            config: opts.config.clone(),
            cell: c.name.clone(),
            args: c.args.clone(),
            detail,
        })?;
    }
    let root = &opts.root;
    let out = opts.out.clone().unwrap_or_else(|| {
        file.sweep.out.clone().map_or_else(
            || root.join("runs").join(&file.sweep.name),
            |o| if o.is_absolute() { o } else { root.join(o) },
        )
    });
    let exe = std::env::current_exe().map_err(CommandError::Exe)?;
    Ok(Grid {
        file,
        cells,
        out,
        exe,
    })
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

fn io(what: String) -> impl FnOnce(std::io::Error) -> CommandError {
    move |error| CommandError::Io { what, error }
}

/// `--emit-slurm`: the sbatch script of the whole grid in `options.shards` array tasks.
fn emit_slurm(
    opts: &SweepOptions,
    grid: &Grid,
    script_path: &Path,
    mut options: SlurmOptions,
) -> Result<()> {
    options.job_name = format!("sumo-llm-rl-{}", grid.file.sweep.name);
    let mut extra = Vec::new();
    if let Some(u) = &opts.llm_url {
        extra.extend(["--llm-url".to_string(), u.to_owned()]);
    }
    if let Some(h) = &opts.sumo.sumo_home_flag {
        extra.extend(["--sumo-home".to_string(), absolute(h).display().to_string()]);
    }
    let (exe, root, config, out) = (
        absolute(&grid.exe),
        absolute(&opts.root),
        absolute(&opts.config),
        absolute(&grid.out),
    );
    let paths = slurm::Paths {
        exe: &exe,
        root: &root,
        config: &config,
        out: &out,
    };
    let text = slurm::script(paths, &extra, &options)?;
    std::fs::create_dir_all(&out).map_err(io(format!("creating {}", out.display())))?;
    crate::fsutil::write_atomic(script_path, text.as_bytes())
        .map_err(io(format!("writing {}", script_path.display())))?;
    println!(
        "wrote {} ({} cells in {} array tasks); submit with: sbatch {}\nthen: {} report {}/shard-*",
        script_path.display(),
        grid.cells.len(),
        options.shards,
        script_path.display(),
        exe.display(),
        out.display()
    );
    Ok(())
}

/// `--dry-run` or a run here, of the whole grid or of `--shard`.
fn run_here(opts: &SweepOptions, grid: Grid) -> Result<()> {
    let total = grid.cells.len();
    let mut cells = grid.cells.clone();
    let mut lock_name = "sweep.lock".to_string();
    if let Some(s) = &opts.shard {
        let (k, n) = grid::parse_shard(s).map_err(CommandError::Shard)?;
        cells = grid::shard(cells, k, n);
        lock_name = format!("sweep-{k}-of-{n}.lock");
    }
    if let Mode::DryRun = opts.mode {
        dry_run(&grid.out, &cells, total);
        return Ok(());
    }
    let outcomes = run_cells(opts, &grid, &cells, lock_name)?;
    finish(opts, &grid.out, &outcomes)
}

fn dry_run(out: &Path, cells: &[Cell], total: usize) {
    for c in cells {
        let state = if runner::is_done(out, c) {
            "done"
        } else {
            "todo"
        };
        println!("{state}\t{}", c.name);
    }
    println!(
        "{} of {} cells; results in {}",
        cells.len(),
        total,
        out.display()
    );
}

/// Runs `cells` as child processes of this binary, each told where SUMO is.
fn run_cells(
    opts: &SweepOptions,
    grid: &Grid,
    cells: &[Cell],
    lock_name: String,
) -> Result<Vec<CellOutcome>> {
    let sumo = opts.sumo.find().map_err(CommandError::FindSumo)?;
    let mut common_args = Vec::new();
    if let Some(h) = &sumo.home {
        common_args.extend(["--sumo-home".to_string(), absolute(h).display().to_string()]);
    }
    common_args.push("--no-provision".into());
    // Every cell's baselines in one cache: the one named, else inside the sweep's directory.
    let cache = opts.baseline_cache.as_deref().map_or_else(
        || absolute(&grid.out).join(crate::eval::metrics::BASELINE_CACHE_DIR),
        absolute,
    );
    common_args.extend(["--baseline-cache".into(), cache.display().to_string()]);
    let jobs = opts
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get));
    let out = &grid.out;
    if !opts.quiet {
        eprintln!(
            "sweep {}: {} cells ({} in the grid), {jobs} at a time; SUMO {}; results in {}",
            grid.file.sweep.name,
            cells.len(),
            grid.cells.len(),
            sumo.version,
            out.display()
        );
    }
    let run_opts = runner::RunOptions {
        exe: grid.exe.clone(),
        out: out.clone(),
        jobs,
        common_args,
        llm_cache: out.join("llm-cache.sqlite"),
        lock_name,
        quiet: opts.quiet,
    };
    Ok(runner::run(cells, &run_opts)?)
}

/// The summary (JSON beside the results, Markdown printed), then the report of a whole grid
/// or the hint to merge the shards.
fn finish(opts: &SweepOptions, out: &Path, outcomes: &[CellOutcome]) -> Result<()> {
    let json = serde_json::to_string_pretty(outcomes).unwrap_or_default();
    let summary_name = match &opts.shard {
        Some(s) => format!("sweep-summary-{}.json", s.replace('/', "-of-")),
        None => "sweep-summary.json".into(),
    };
    crate::fsutil::write_atomic(&out.join(summary_name), json.as_bytes())
        .map_err(io(format!("writing the summary in {}", out.display())))?;
    print!("{}", super::summary(outcomes));
    let failed = outcomes.iter().filter(|o| o.status == "failed").count();
    if failed > 0 {
        return Err(CommandError::Failed {
            failed,
            total: outcomes.len(),
        });
    }
    if opts.shard.is_none() {
        let dir = out.join("report");
        let wrote = (opts.report)(out, &dir).map_err(CommandError::Report)?;
        println!("report: {wrote}");
    } else {
        println!(
            "shard results in {}; merge the shards with: sumo-llm-rl report DIR...",
            out.display()
        );
    }
    Ok(())
}
