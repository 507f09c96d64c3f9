//! The run directory's owner: what a run writes there, which command owns it (`run.json`),
//! what `--overwrite` removes, what a resume keeps, and what is refused. Every command that
//! writes a run directory (train, eval, the main command, `import-sb3`) claims it here first
//! and holds its lock for as long as it writes.
//!
//! ```text
//! run.json                     the owner: {"command": "train" | "eval" | "import-sb3", "agent"}
//! .lock                        held by the writing process (never followed if a link)
//! config.toml, config.part-N.toml   the resolved configuration (and a resume's earlier parts)
//! model.safetensors, model.json     the checkpoint (the weights carry their own description)
//! candidates/, policy.safetensors, selection.json   the snapshots, the chosen policy, the choice
//! train.csv, train-llm.json, train.png, train.svg   the training's log and figures
//! llm-cache.sqlite[-wal|-shm|-journal]   LLM answers (a cache: kept by --overwrite)
//! baseline-cache/              IDLE's, random's and SUMO's driver's results (a cache: kept)
//! eval/                        the evaluation's results per net (show and replay add theirs)
//! summary.md, report.html, sumo.log
//! ```
//!
//! Rules: a directory holding anything not in that list is refused, naming it. A directory
//! without `run.json` that holds anything is refused unless `--overwrite` (or a `--resume` of
//! a checkpoint from before `run.json`). A training is refused where a training or results
//! are (`--resume` continues, `--overwrite` replaces); an evaluation is refused where a
//! training is, and replaces an earlier evaluation. `--overwrite` and a new evaluation
//! remove every result the directory holds but the LLM cache; a resume removes the earlier
//! part's evaluation and summary, which it writes anew.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Result, RunError, RUN_LOCK};

/// The owner's record.
pub const MANIFEST: &str = "run.json";

/// The commands that write a run directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Command {
    Train,
    Eval,
    ImportSb3,
}

impl Command {
    fn name(self) -> &'static str {
        match self {
            Command::Train => "train",
            Command::Eval => "eval",
            Command::ImportSb3 => "import-sb3",
        }
    }

    /// Whether the command leaves a checkpoint (a training to continue or evaluate).
    fn trains(self) -> bool {
        matches!(self, Command::Train | Command::ImportSb3)
    }
}

/// What `run.json` holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub command: Command,
    pub agent: String,
}

/// How the command means to use the directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Intent {
    /// A new run: refused where a training or results are (an evaluation replaces an
    /// earlier evaluation).
    New,
    /// `--resume`: continue the checkpoint there.
    Resume,
    /// `--overwrite`: replace whatever results are there.
    Overwrite,
}

/// A claimed run directory: its lock is held until this is dropped.
#[derive(Debug)]
pub struct RunDir {
    path: PathBuf,
    _lock: crate::fsutil::Lock,
}

/// Top-level names a run writes (the cache's are kept by `--overwrite`).
const RESULTS: &[&str] = &[
    "config.toml",
    crate::agent::train::WEIGHTS_FILE,
    crate::agent::train::META_FILE,
    crate::agent::train::CANDIDATES_DIR,
    crate::agent::train::POLICY_FILE,
    super::selection::SELECTION_FILE,
    crate::agent::train::TRAIN_CSV,
    "train-llm.json",
    "train.png",
    "train.svg",
    "eval",
    "summary.md",
    "report.html",
    "sumo.log",
];
const CACHE: &[&str] = &[
    crate::eval::metrics::BASELINE_CACHE_DIR,
    "llm-cache.sqlite",
    "llm-cache.sqlite-wal",
    "llm-cache.sqlite-shm",
    "llm-cache.sqlite-journal",
];
/// What a run killed before its first checkpoint leaves: a new training may take it.
const UNFINISHED: &[&str] = &["config.toml", crate::agent::train::TRAIN_CSV, "sumo.log"];
/// What a resume writes anew: the earlier part's choice of policy, evaluation and summary.
const RESUME_REWRITES: &[&str] = &[
    crate::agent::train::POLICY_FILE,
    super::selection::SELECTION_FILE,
    "eval",
    "summary.md",
    "report.html",
];

/// Whether `name` is one a run writes: a result, the cache, the owner's files, an earlier
/// part's configuration, or a temporary beside one of them (`.NAME.tmp-...`).
fn ours(name: &str) -> bool {
    let plain = |n: &str| {
        RESULTS.contains(&n)
            || CACHE.contains(&n)
            || n == MANIFEST
            || n == RUN_LOCK
            || n.strip_prefix("config.part-")
                .and_then(|r| r.strip_suffix(".toml"))
                .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
    };
    plain(name)
        || name.strip_prefix('.').is_some_and(|rest| {
            rest.split_once(".tmp-")
                .or_else(|| rest.split_once(".libsumo-"))
                .is_some_and(|(n, _)| plain(n))
        })
}

impl RunDir {
    /// Creates the directory `path` and takes its lock, or names the process holding it.
    pub fn open(path: &Path) -> Result<RunDir> {
        std::fs::create_dir_all(path).map_err(|error| RunError::Write {
            path: path.to_path_buf(),
            error,
        })?;
        Ok(RunDir {
            path: path.to_path_buf(),
            _lock: lock(path)?,
        })
    }

    /// Claims the directory for `command` (run by `agent`) as `intent` says, or refuses,
    /// naming what is in the way; then removes what the claim replaces and writes `run.json`.
    pub fn claim(&self, command: Command, agent: &str, intent: Intent) -> Result<()> {
        let entries = self.entries()?;
        let foreign: Vec<&String> = entries.iter().filter(|n| !ours(n)).collect();
        if !foreign.is_empty() {
            return Err(self.refused(&format!(
                "holds files a run does not write ({}); use another --out",
                join(&foreign)
            )));
        }
        let held: Vec<&String> = entries
            .iter()
            .filter(|n| n.as_str() != RUN_LOCK && !n.starts_with('.'))
            .collect();
        let owner = self.manifest()?;
        for name in self.decide(command, intent, owner.as_ref(), &held)? {
            self.remove(name)?;
        }
        let manifest = Manifest {
            command,
            agent: agent.to_owned(),
        };
        let json = serde_json::to_string_pretty(&manifest)
            .map_err(|e| RunError::Usage(format!("cannot serialise {MANIFEST}: {e}")))?;
        super::write(&self.path.join(MANIFEST), json.as_bytes())
    }

    /// The names to remove before `command` writes, or the refusal.
    fn decide<'a>(
        &self,
        command: Command,
        intent: Intent,
        owner: Option<&Manifest>,
        held: &[&'a String],
    ) -> Result<Vec<&'a str>> {
        let names = || held.iter().map(|n| n.as_str());
        // Everything but the cache and the owner's record.
        let results = || {
            names()
                .filter(|n| !CACHE.contains(n) && *n != MANIFEST)
                .collect::<Vec<_>>()
        };
        let checkpoint = crate::agent::train::has_checkpoint(&self.path);
        if intent == Intent::Resume && !checkpoint {
            return Err(RunError::Usage(format!(
                "--resume: no checkpoint in {} (pass the run's --out DIR)",
                self.path.display()
            )));
        }
        if held
            .iter()
            .all(|n| n.as_str() == MANIFEST || CACHE.contains(&n.as_str()))
        {
            return Ok(results());
        }
        if intent == Intent::Overwrite {
            return Ok(results());
        }
        let Some(owner) = owner else {
            if intent == Intent::Resume && checkpoint {
                return Ok(names().filter(|n| RESUME_REWRITES.contains(n)).collect());
            }
            return Err(self.refused(&format!(
                "holds {} but no {MANIFEST} (not a directory this version's runs made); \
                 replace it with --overwrite or use another --out",
                join(held)
            )));
        };
        match (command, intent) {
            (Command::Train, Intent::Resume) if owner.command.trains() && checkpoint => {
                Ok(names().filter(|n| RESUME_REWRITES.contains(n)).collect())
            }
            (_, Intent::Resume) => Err(self.refused(&format!(
                "holds a {} run, which has nothing to resume",
                owner.command.name()
            ))),
            (Command::Eval, _) if owner.command == Command::Eval => Ok(results()),
            (Command::Train | Command::ImportSb3, _)
                if owner.command.trains()
                    && !checkpoint
                    && names().all(|n| UNFINISHED.contains(&n) || n == MANIFEST) =>
            {
                Ok(results())
            }
            _ => Err(self.refused(&owner_refusal(&self.path, command, owner, held))),
        }
    }

    fn entries(&self) -> Result<Vec<String>> {
        let read = std::fs::read_dir(&self.path).map_err(|error| RunError::Write {
            path: self.path.clone(),
            error,
        })?;
        let mut names: Vec<String> = read
            .filter_map(std::result::Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        Ok(names)
    }

    fn manifest(&self) -> Result<Option<Manifest>> {
        let path = self.path.join(MANIFEST);
        let Ok(bytes) = std::fs::read(&path) else {
            return Ok(None);
        };
        serde_json::from_slice(&bytes).map(Some).map_err(|e| {
            RunError::Usage(format!(
                "{}: not a run directory's owner record ({e}); remove it or use another --out",
                path.display()
            ))
        })
    }

    fn remove(&self, name: &str) -> Result<()> {
        let path = self.path.join(name);
        let meta = std::fs::symlink_metadata(&path);
        let result = match meta {
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(&path),
            Ok(_) => std::fs::remove_file(&path),
            Err(_) => Ok(()),
        };
        result.map_err(|error| RunError::Write { path, error })
    }

    fn refused(&self, why: &str) -> RunError {
        RunError::Usage(format!("{} {why}", self.path.display()))
    }
}

/// Why `command` may not write the directory `dir` that `owner` made.
fn owner_refusal(dir: &Path, command: Command, owner: &Manifest, held: &[&String]) -> String {
    let what = format!(
        "holds a {} run of agent {} ({})",
        owner.command.name(),
        owner.agent,
        join(held)
    );
    match command {
        _ if command != Command::Eval && owner.command == Command::Eval => {
            format!("{what}; use another --out, or replace it with --overwrite")
        }
        Command::Train => format!(
            "{what}; continue it with --resume, train into another --out, or replace it with \
             --overwrite"
        ),
        Command::Eval => format!(
            "{what}; an evaluation there would replace its config.toml and summary: evaluate \
             into another --out (with --model {} for its checkpoint)",
            dir.display()
        ),
        Command::ImportSb3 => {
            format!("{what}; import into another --out, or replace it with --overwrite")
        }
    }
}

fn join(names: &[&String]) -> String {
    const SHOWN: usize = 8;
    let mut s = names
        .iter()
        .take(SHOWN)
        .map(|n| n.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        s.push_str(&format!(" and {} more", names.len() - SHOWN));
    }
    s
}

/// Takes the run directory's lock, or names the process that holds it.
fn lock(dir: &Path) -> Result<crate::fsutil::Lock> {
    let path = dir.join(RUN_LOCK);
    crate::fsutil::lock(&path, std::time::Duration::ZERO).map_err(|e| match e {
        crate::fsutil::LockError::Held { .. } => RunError::InUse {
            dir: dir.to_path_buf(),
            holder: e.holder(),
        },
        crate::fsutil::LockError::Io(error) => RunError::Write { path, error },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ours_are_the_results_the_cache_and_their_temporaries() {
        for n in [
            "config.toml",
            "config.part-12.toml",
            "eval",
            ".model.json.tmp-3-0.json",
            ".sumo.log.libsumo-9-1",
            "llm-cache.sqlite-wal",
            MANIFEST,
        ] {
            assert!(ours(n), "{n}");
        }
        for n in [
            "notes.txt",
            "config.part-.toml",
            "config.part-x.toml",
            ".bashrc",
            "Eval",
        ] {
            assert!(!ours(n), "{n}");
        }
    }
}
