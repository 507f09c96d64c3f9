//! Running a sweep's cells: each cell is our own binary in child processes (one SUMO, port and
//! output directory each; processes because libsumo allows one simulation per process), `--jobs`
//! at a time. Everything is resumable from the files: a phase whose result exists is skipped,
//! an interrupted training continues from its checkpoint, and a finished result is never
//! written again.
//!
//! ```text
//! <out>/sweep.lock            held while a sweep runs here (one per shard: shards may share it)
//! <out>/journal.jsonl         one line per cell event: started, finished, failed, skipped
//! <out>/locks/<name>.lock     held while a sweep runs the cell (whatever its shard)
//! <out>/cells/<name>/cell.json    what the cell is (the report reads it)
//!                    train/       the training run (checkpoint, train.csv, config.toml)
//!                    runs/<net>/  the evaluation run of each net
//!                    eval/<net>/  metrics.json + episodes.csv (+ baselines.json), copied
//!                                 when the run finished
//!                    log.txt      every child's output
//!                    failed.json  the last failure (removed when the cell is retried)
//!                    done.json    written last: the cell is finished
//! ```

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::grid::Cell;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{0}")]
    Busy(String),
    #[error("{path}: this directory holds a different cell {name:?} than the sweep file describes now ({detail}); use another --out or remove the cell")]
    Changed {
        path: PathBuf,
        name: String,
        detail: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |error| SweepError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// How cells are run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Our binary.
    pub exe: PathBuf,
    pub out: PathBuf,
    pub jobs: usize,
    /// Flags every child gets first (`--sumo-home ...`).
    pub common_args: Vec<String>,
    /// Shared LLM answer cache.
    pub llm_cache: PathBuf,
    /// The lock file's name (one per shard, so shards may share a directory).
    pub lock_name: String,
    pub quiet: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct CellOutcome {
    pub name: String,
    /// "finished", "skipped" (finished before) or "failed".
    pub status: &'static str,
    pub detail: Option<String>,
    pub log: PathBuf,
    pub wall_s: f64,
}

use crate::fsutil::{Lock, LockError};

/// Takes the lock on `path`: `None` if another process holds it and `wait` is false.
fn try_lock(path: &Path, wait: bool) -> Result<Option<Lock>, SweepError> {
    let wait = if wait {
        std::time::Duration::MAX
    } else {
        std::time::Duration::ZERO
    };
    match crate::fsutil::lock(path, wait) {
        Ok(l) => Ok(Some(l)),
        Err(LockError::Held { .. }) => Ok(None),
        Err(LockError::Io(error)) => Err(SweepError::Io {
            path: path.to_path_buf(),
            error,
        }),
    }
}

fn lock(path: &Path) -> Result<Lock, SweepError> {
    match crate::fsutil::lock(path, std::time::Duration::ZERO) {
        Ok(l) => Ok(l),
        Err(e @ LockError::Held { .. }) => Err(SweepError::Busy(format!(
            "another sweep is running in {} ({} holds {}); wait for it or use another --out",
            path.parent().unwrap_or(Path::new(".")).display(),
            e.holder(),
            path.display()
        ))),
        Err(LockError::Io(error)) => Err(SweepError::Io {
            path: path.to_path_buf(),
            error,
        }),
    }
}

fn journal(out: &Path, cell: &str, event: &str, detail: Option<&str>) {
    let line = serde_json::json!({
        "time": chrono::Local::now().to_rfc3339(),
        "cell": cell,
        "event": event,
        "detail": detail,
    });
    let path = out.join("journal.jsonl");
    // One short append per event: concurrent workers' lines do not interleave.
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
    {
        let _ = f.write_all(format!("{line}\n").as_bytes());
    }
}

/// The directory of a cell.
pub fn cell_dir(out: &Path, cell: &Cell) -> PathBuf {
    out.join("cells").join(&cell.name)
}

/// The lock a sweep holds while it runs a cell: per cell rather than per sweep, so a plain
/// sweep and shard sweeps of one directory run in parallel but never run one cell twice. It
/// lives outside the cell's directory, which the advice of [`SweepError::Changed`] removes:
/// removing it must not free a cell another sweep is running.
fn cell_lock_path(out: &Path, cell: &Cell) -> PathBuf {
    out.join("locks").join(format!("{}.lock", cell.name))
}

/// Whether a cell has finished (its `done.json` exists).
pub fn is_done(out: &Path, cell: &Cell) -> bool {
    cell_dir(out, cell).join("done.json").is_file()
}

/// Runs `cells`, skipping finished ones; returns one outcome per cell.
pub fn run(cells: &[Cell], opts: &RunOptions) -> Result<Vec<CellOutcome>, SweepError> {
    std::fs::create_dir_all(&opts.out).map_err(io(&opts.out))?;
    let locks = opts.out.join("locks");
    std::fs::create_dir_all(&locks).map_err(io(&locks))?;
    let _lock = lock(&opts.out.join(&opts.lock_name))?;
    // Check every cell against what is on disk before starting anything.
    for c in cells {
        prepare(&opts.out, c)?;
    }
    let pool = Pool {
        opts,
        bar: progress_bar(cells.len(), opts.quiet),
        queue: Mutex::new(cells.iter().cloned().collect()),
        outcomes: Mutex::new(Vec::new()),
        running: Mutex::new(Vec::new()),
        failed: Mutex::new(0),
    };
    // Scoped threads borrow the pool directly.
    std::thread::scope(|s| {
        for _ in 0..opts.jobs.max(1) {
            s.spawn(|| pool.work());
        }
    });
    pool.bar.finish_and_clear();
    let mut v = pool
        .outcomes
        .into_inner()
        .map_err(|_| SweepError::Busy("a sweep worker panicked".into()))?;
    v.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(v)
}

fn progress_bar(cells: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(cells as u64);
    b.set_style(
        ProgressStyle::with_template(
            "sweep [{bar:30}] {pos}/{len} cells {elapsed_precise} ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    b
}

/// What the workers of [`run`] share: the cells left, the outcomes so far, the cells running
/// and the failures (for the progress bar's message).
struct Pool<'a> {
    opts: &'a RunOptions,
    bar: ProgressBar,
    queue: Mutex<VecDeque<Cell>>,
    outcomes: Mutex<Vec<CellOutcome>>,
    running: Mutex<Vec<String>>,
    failed: Mutex<usize>,
}

impl Pool<'_> {
    /// One worker: takes cells from the queue until it is empty.
    fn work(&self) {
        let opts = self.opts;
        loop {
            let Some((cell, more)) = self
                .queue
                .lock()
                .ok()
                .and_then(|mut q| q.pop_front().map(|c| (c, !q.is_empty())))
            else {
                return;
            };
            // A cell another sweep is running waits at the back of the queue; when it is
            // the last, this worker waits for it (then finds it done, or takes it over).
            let path = cell_lock_path(&opts.out, &cell);
            let cell_lock = match try_lock(&path, !more) {
                Ok(Some(l)) => l,
                Ok(None) => {
                    if let Ok(mut q) = self.queue.lock() {
                        q.push_back(cell);
                    }
                    std::thread::sleep(std::time::Duration::from_millis(100));
                    continue;
                }
                Err(e) => {
                    push_outcome(&self.outcomes, failed_to_lock(&cell, opts, e));
                    self.bar.inc(1);
                    continue;
                }
            };
            let o = self.run_locked(&cell);
            drop(cell_lock);
            self.bar.inc(1);
            self.bar.set_message(self.status());
            push_outcome(&self.outcomes, o);
        }
    }

    /// Runs a cell whose lock this worker holds, showing it as running meanwhile.
    fn run_locked(&self, cell: &Cell) -> CellOutcome {
        if let Ok(mut r) = self.running.lock() {
            r.push(cell.name.clone());
        }
        self.bar.set_message(self.status());
        let o = run_cell(cell, self.opts);
        if o.status == "failed" {
            if let Ok(mut f) = self.failed.lock() {
                *f += 1;
            }
            self.bar.println(format!(
                "cell {} failed: {} (log: {})",
                o.name,
                o.detail.as_deref().unwrap_or("?"),
                o.log.display()
            ));
        }
        if let Ok(mut r) = self.running.lock() {
            r.retain(|n| *n != cell.name);
        }
        o
    }

    fn status(&self) -> String {
        let r = self
            .running
            .lock()
            .map(|r| r.join(", "))
            .unwrap_or_default();
        let f = self.failed.lock().map_or(0, |f| *f);
        format!("failed {f}; running: {r}")
    }
}

fn push_outcome(outcomes: &Mutex<Vec<CellOutcome>>, o: CellOutcome) {
    if let Ok(mut v) = outcomes.lock() {
        v.push(o);
    }
}

fn failed_to_lock(cell: &Cell, opts: &RunOptions, e: SweepError) -> CellOutcome {
    let dir = cell_dir(&opts.out, cell);
    CellOutcome {
        name: cell.name.clone(),
        status: "failed",
        detail: Some(format!("cannot lock the cell: {e}")),
        log: dir.join("log.txt"),
        wall_s: 0.0,
    }
}

/// Creates the cell's directory and `cell.json`, or checks the existing one describes the
/// same cell.
fn prepare(out: &Path, cell: &Cell) -> Result<(), SweepError> {
    let dir = cell_dir(out, cell);
    // A link would send the cell's results (and its removal) somewhere else.
    if std::fs::symlink_metadata(&dir).is_ok_and(|m| !m.is_dir()) {
        return Err(SweepError::Changed {
            path: dir,
            name: cell.name.clone(),
            detail: "it is a symbolic link or a file, not a directory the sweep made".into(),
        });
    }
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let path = dir.join("cell.json");
    let json = serde_json::to_string_pretty(cell).unwrap_or_default();
    match std::fs::read_to_string(&path) {
        Ok(old) => {
            let old_cell: Option<Cell> = serde_json::from_str(&old).ok();
            if old_cell.as_ref() != Some(cell) {
                return Err(SweepError::Changed {
                    path,
                    name: cell.name.clone(),
                    detail: "cell.json differs".into(),
                });
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            crate::fsutil::write_atomic(&path, json.as_bytes()).map_err(io(&path))
        }
        Err(e) => Err(SweepError::Io { path, error: e }),
    }
}

fn run_cell(cell: &Cell, opts: &RunOptions) -> CellOutcome {
    let dir = cell_dir(&opts.out, cell);
    let log = dir.join("log.txt");
    let t = Instant::now();
    let outcome = |status, detail: Option<String>| CellOutcome {
        name: cell.name.clone(),
        status,
        detail,
        log: log.clone(),
        wall_s: t.elapsed().as_secs_f64(),
    };
    if is_done(&opts.out, cell) {
        journal(&opts.out, &cell.name, "skipped", None);
        return outcome("skipped", None);
    }
    let _ = std::fs::remove_file(dir.join("failed.json"));
    journal(&opts.out, &cell.name, "started", None);
    match run_phases(cell, opts, &dir, &log) {
        Ok(()) => {
            let done = serde_json::json!({
                "finished": chrono::Local::now().to_rfc3339(),
                "wall_s": t.elapsed().as_secs_f64(),
            });
            let p = dir.join("done.json");
            match crate::fsutil::write_atomic(&p, done.to_string().as_bytes()) {
                Ok(()) => {
                    journal(&opts.out, &cell.name, "finished", None);
                    outcome("finished", None)
                }
                Err(e) => outcome("failed", Some(format!("writing {}: {e}", p.display()))),
            }
        }
        Err(detail) => {
            let tail = log_tail(&log, 20);
            let f = serde_json::json!({
                "failed": chrono::Local::now().to_rfc3339(),
                "detail": detail,
                "log_tail": tail,
            });
            let _ = crate::fsutil::write_atomic(
                &dir.join("failed.json"),
                serde_json::to_string_pretty(&f)
                    .unwrap_or_default()
                    .as_bytes(),
            );
            journal(&opts.out, &cell.name, "failed", Some(&detail));
            outcome("failed", Some(detail))
        }
    }
}

fn log_tail(log: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(std::string::ToString::to_string)
        .collect()
}

/// The training phase's state: finished when its checkpoint has all steps and train.csv every
/// episode the checkpoint counts (else the phase is resumed, which completes or rejects it).
fn training_finished(train: &Path, steps: u64) -> bool {
    use crate::agent::train;
    let Ok((_, meta)) = train::read_meta(train) else {
        return false;
    };
    let log_complete = match meta.logged_episodes {
        Some(n) => train::read_train_csv(&train.join(train::TRAIN_CSV))
            .is_ok_and(|rows| rows.len() as u64 == n && train::resumed_rows(train, &meta).is_ok()),
        None => train.join(train::TRAIN_CSV).is_file(),
    };
    meta.steps >= steps && log_complete
}

fn run_phases(cell: &Cell, opts: &RunOptions, dir: &Path, log: &Path) -> Result<(), String> {
    let train = dir.join("train");
    let mut base: Vec<String> = opts.common_args.clone();
    base.extend(["--agent".into(), cell.agent.clone()]);
    base.extend(["--seed".into(), cell.seed.to_string()]);
    // A given model's LLM and scheme only describe how it was trained.
    if let (Some(l), None) = (&cell.llm, &cell.model) {
        base.extend(["--llm".into(), l.clone()]);
        base.extend(["--llm-cache".into(), opts.llm_cache.display().to_string()]);
    }
    if let (Some(s), None) = (cell.scheme, &cell.model) {
        base.push("--scheme".into());
        base.push(format!("{s:?}").to_lowercase());
    }
    base.push("--quiet".into());
    if let (Some(steps), Some(net), true) = (cell.train_steps, &cell.train_net, cell.trains()) {
        if !training_finished(&train, steps) {
            let mut args = vec!["train".to_string()];
            args.extend(base.iter().cloned());
            args.extend([
                "--net".into(),
                net.clone(),
                "--steps".into(),
                steps.to_string(),
            ]);
            args.extend(["--out".into(), train.display().to_string()]);
            // No checkpoint yet: whatever an interrupted start left is the runner's to replace.
            if crate::agent::train::has_checkpoint(&train) {
                args.push("--resume".into());
            } else {
                args.push("--overwrite".into());
            }
            args.extend(cell.args.iter().cloned());
            child(opts, &args, log, "train")?;
        }
    }
    for (net, level, name) in cell.evals() {
        let final_dir = dir.join("eval").join(&name);
        if final_dir.join("metrics.json").is_file() {
            continue;
        }
        let run_dir = dir.join("runs").join(&name);
        let mut args = vec!["eval".to_string()];
        args.extend(base.iter().cloned());
        args.extend(["--net".into(), net.to_owned()]);
        args.extend(["--episodes".into(), cell.episodes.to_string()]);
        if let Some(m) = &cell.model {
            args.extend(["--model".into(), m.display().to_string()]);
        } else if cell.trains() {
            args.extend(["--model".into(), train.display().to_string()]);
        }
        args.extend(["--out".into(), run_dir.display().to_string()]);
        // The evaluation's directory is the runner's: what an interrupted one left is replaced.
        args.push("--overwrite".into());
        args.extend(cell.args.iter().cloned());
        args.extend(
            level
                .map(super::grid::TrafficLevel::args)
                .unwrap_or_default(),
        );
        child(opts, &args, log, &format!("eval {net}"))?;
        // The run names its eval directory after the scenario; copy metrics last, so a
        // metrics.json in eval/ always has its episodes.csv beside it.
        let produced = std::fs::read_dir(run_dir.join("eval"))
            .ok()
            .and_then(|mut d| d.find_map(std::result::Result::ok).map(|e| e.path()))
            .ok_or_else(|| format!("eval {net}: no results in {}", run_dir.display()))?;
        std::fs::create_dir_all(&final_dir).map_err(|e| e.to_string())?;
        // The baselines beside the agent, where the run computed them (not for IDLE or
        // random themselves).
        let b = produced.join("baselines.json");
        if let Ok(bytes) = std::fs::read(&b) {
            crate::fsutil::write_atomic(&final_dir.join("baselines.json"), &bytes)
                .map_err(|e| format!("writing {}: {e}", final_dir.display()))?;
        }
        for f in ["episodes.csv", "metrics.json"] {
            let bytes = std::fs::read(produced.join(f))
                .map_err(|e| format!("reading {}: {e}", produced.join(f).display()))?;
            crate::fsutil::write_atomic(&final_dir.join(f), &bytes)
                .map_err(|e| format!("writing {}: {e}", final_dir.join(f).display()))?;
        }
    }
    Ok(())
}

/// Runs our binary with `args`, appending its output to `log`; dies with this process.
fn child(opts: &RunOptions, args: &[String], log: &Path, phase: &str) -> Result<(), String> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(|e| format!("opening {}: {e}", log.display()))?;
    let _ = writeln!(
        f,
        "== {} {phase}: {} {}",
        chrono::Local::now().to_rfc3339(),
        opts.exe.display(),
        args.join(" ")
    );
    let err = f.try_clone().map_err(|e| e.to_string())?;
    let mut cmd = Command::new(&opts.exe);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(f))
        .stderr(Stdio::from(err));
    // The child gets SIGKILL when the thread that spawned it dies, which here is a worker that
    // waits for it: a killed sweep leaves no orphan writing into a cell a restarted sweep is
    // about to redo.
    crate::traci::launcher::die_with_parent(&mut cmd);
    let status = cmd
        .status()
        .map_err(|e| format!("{phase}: cannot start {}: {e}", opts.exe.display()))?;
    if status.success() {
        Ok(())
    } else {
        let last = log_tail(log, 3).join(" | ");
        Err(format!("{phase} exited with {status}: {last}"))
    }
}
