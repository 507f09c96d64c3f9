//! One run of the study: optionally train an agent on one net, then evaluate it on one or more
//! nets, writing everything into the run directory ([`dir`] owns it and says what it holds).
//! The rooms: `dir` (the directory and its files), `training`, `resume` (what a resume must
//! repeat), `selection` (the policy among the training's last snapshots), `evaluation`,
//! `llm_setup` (the LLM client and cache), `summary` (the table and its verdicts) and
//! `baselines` (IDLE, random and SUMO's driver beside the agent).

use std::path::{Path, PathBuf};

use serde::Serialize;

pub mod baselines;
pub mod dir;
mod evaluation;
mod llm_setup;
mod resume;
pub mod selection;
mod summary;
mod training;

pub use summary::{summary_md, summary_table};

use crate::agent::dqn::DqnConfig;
use crate::agent::train;
use crate::env::{EnvConfig, StartKind};
use crate::eval::metrics::Metrics;
use crate::provision::SumoInstall;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Env(#[from] crate::env::EnvError),
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    #[error(transparent)]
    Llm(#[from] crate::llm::client::LlmError),
    #[error(transparent)]
    Prompt(#[from] crate::llm::prompt::PromptError),
    #[error(transparent)]
    Train(#[from] crate::agent::train::TrainError),
    #[error(transparent)]
    Dqn(#[from] crate::agent::dqn::DqnError),
    #[error("writing {path}: {error}")]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{0}")]
    Usage(String),
    #[error(
        "{} is in use by {holder} (a train, resume or eval into it holds {}); wait for it to \
         finish or use another --out",
        dir.display(),
        dir.join(RUN_LOCK).display()
    )]
    InUse { dir: PathBuf, holder: String },
}

/// The lock a run holds on its directory for its lifetime (train, resume, eval).
pub const RUN_LOCK: &str = ".lock";

pub type Result<T> = std::result::Result<T, RunError>;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// DQN trained on the training net (the paper's RL-only agent).
    Rl,
    /// Always IDLE (keep lane, keep 25 m/s).
    Idle,
    /// Uniformly random meta-actions.
    Random,
    /// SUMO's own driver (the ego's vType models, SUMO's default modes): the ceiling.
    Sumo,
    /// The LLM picks the action from the paper's prompt (no training).
    Llm,
    /// DQN trained with rewards shaped by an LLM's score of each transition (hybrid).
    Shaped,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Rl => "rl",
            AgentKind::Idle => "idle",
            AgentKind::Random => "random",
            AgentKind::Sumo => "sumo",
            AgentKind::Llm => "llm",
            AgentKind::Shaped => "shaped",
        }
    }

    /// Whether this agent trains a DQN.
    pub fn trains(self) -> bool {
        matches!(self, AgentKind::Rl | AgentKind::Shaped)
    }
}

/// A set of defaults for the flags that differ from the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Ours (see the README's Differences table).
    #[default]
    Default,
    /// The paper's protocol wherever a flag gives it: highway-env's TTC observation, fresh
    /// traffic every training episode, the authors' reading of LLM answers with no token
    /// cap, LLM scores in the replay buffer before the next step. Flags given explicitly win.
    Paper,
}

/// Everything a run is made of.
#[derive(Debug, Clone, Serialize)]
pub struct RunSpec {
    /// The defaults the flags below were resolved from.
    pub profile: Profile,
    pub agent: AgentKind,
    /// The simulator implementation.
    pub backend: crate::sim::Backend,
    /// Net the agent trains on (rl only).
    pub train_net: Option<String>,
    pub eval_nets: Vec<String>,
    /// Training steps (rl).
    pub steps: u64,
    /// Evaluation episodes per net; episode i is seeded with i.
    pub episodes: u64,
    pub seed: u64,
    pub ego_start: StartKind,
    pub checkpoint_every: u64,
    pub train_resets: train::TrainResets,
    /// Continue training from the checkpoint in `out`.
    pub resume: bool,
    /// Replace what `out` holds (`--overwrite`); not in config.toml.
    #[serde(skip)]
    pub overwrite: bool,
    /// Evaluate this checkpoint instead of training.
    pub model: Option<PathBuf>,
    pub out: PathBuf,
    pub env: EnvConfig,
    pub dqn: DqnConfig,
    /// The LLM (llm agent): backend, model, URL.
    pub llm: Option<crate::llm::client::LlmSpec>,
    pub llm_mode: crate::agent::llm_policy::ReadMode,
    pub llm_decoding: crate::llm::client::Decoding,
    pub llm_timeout_s: f64,
    /// Scoring requests in flight at once during training (0: each scored before the next
    /// step); results do not depend on it.
    pub llm_in_flight: usize,
    pub llm_retries: u32,
    pub on_llm_error: crate::llm::cached::OnLlmError,
    /// Directory with action.txt and shaping.txt.
    pub prompts: PathBuf,
    /// The LLM answer cache (SQLite); default `<out>/llm-cache.sqlite`.
    pub llm_cache: Option<PathBuf>,
    /// `--llm-cache-only`: every answer from the cache, a miss an error.
    pub llm_cache_only: bool,
    /// Shaping scheme (shaped agent).
    pub scheme: crate::agent::shaping::Scheme,
    #[serde(skip)]
    pub quiet: bool,
    #[serde(skip)]
    pub gui: bool,
    /// `--record neighbours`: write `eval/<net>/neighbours.csv`, the vehicles around the ego
    /// after every step; not in config.toml, since the results are the same either way.
    #[serde(skip)]
    pub record_neighbours: bool,
    /// Evaluate IDLE, random and SUMO's driver beside the agent (`--no-baselines` skips
    /// them); not in config.toml, since the agent's results are the same either way.
    #[serde(skip)]
    pub baselines: bool,
    /// Where they are kept for reuse (`--baseline-cache`; default `<out>/baseline-cache/`).
    #[serde(skip)]
    pub baseline_cache: PathBuf,
    /// Evaluation environments at once (`eval --jobs`); not in config.toml, since the
    /// results are the same whatever it is.
    #[serde(skip)]
    pub jobs: usize,
    /// Environments trained on at once (`--envs`, SB3's `n_envs`; 1: no vector).
    pub envs: usize,
}

impl RunSpec {
    /// How this run means to use its directory.
    pub fn intent(&self) -> dir::Intent {
        match (self.resume, self.overwrite) {
            (true, _) => dir::Intent::Resume,
            (false, true) => dir::Intent::Overwrite,
            (false, false) => dir::Intent::New,
        }
    }
}

#[derive(Serialize)]
struct Resolved<'a> {
    sumo_version: &'a str,
    sumo_binary: String,
    #[serde(flatten)]
    spec: &'a RunSpec,
}

/// The outcome of a run: metrics per evaluation net.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub train: Option<train::TrainLog>,
    pub evals: Vec<(String, Metrics)>,
    /// IDLE and random on each eval net (by name), where computed.
    pub baselines: std::collections::BTreeMap<String, baselines::BaselinesFile>,
}

pub(crate) fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|error| RunError::Write {
            path: d.to_path_buf(),
            error,
        })?;
    }
    crate::fsutil::write_atomic(path, bytes).map_err(|error| RunError::Write {
        path: path.to_path_buf(),
        error,
    })
}

/// Runs `spec`: training if it is an rl run without `--model`, then evaluation on every net.
/// The run directory is claimed first ([`dir::RunDir`]); a resume is checked against its
/// checkpoint before anything there changes.
pub fn execute(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    train_only: bool,
) -> Result<RunSummary> {
    let resolved = Resolved {
        sumo_version: &sumo.version,
        sumo_binary: sumo.sumo().display().to_string(),
        spec,
    };
    let toml_text = toml::to_string_pretty(&resolved)
        .map_err(|e| RunError::Usage(format!("cannot serialise the configuration: {e}")))?;
    let trains = spec.agent.trains() && spec.model.is_none();
    let settings = if trains {
        Some(resume::training_settings(root, spec, &toml_text)?)
    } else {
        None
    };
    let dir = dir::RunDir::open(&spec.out)?;
    let resuming = spec.resume && train::has_checkpoint(&spec.out);
    if let (Some(settings), true) = (&settings, resuming) {
        resume::check_resume(root, spec, settings)?;
    }
    let command = if trains {
        dir::Command::Train
    } else {
        dir::Command::Eval
    };
    dir.claim(command, spec.agent.name(), spec.intent())?;
    if resuming {
        resume::keep_earlier_config(&spec.out)?;
    }
    write(&spec.out.join("config.toml"), toml_text.as_bytes())?;

    let (trained, log) = if let Some(settings) = settings {
        let (d, l) = training::train_rl(sumo, root, spec, settings)?;
        let d = selection::select_policy(sumo, root, spec, d)?;
        (Some(d), Some(l))
    } else {
        (None, None)
    };
    let mut summary = RunSummary {
        dir: spec.out.clone(),
        train: log,
        evals: Vec::new(),
        baselines: std::collections::BTreeMap::new(),
    };
    if train_only {
        return Ok(summary);
    }
    evaluate_all(sumo, root, spec, trained, &mut summary)?;
    write(
        &spec.out.join("summary.md"),
        summary_md(spec, &summary).as_bytes(),
    )?;
    Ok(summary)
}

/// The agent and its baselines on every evaluation net, into `summary`.
fn evaluate_all(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    trained: Option<crate::agent::dqn::Dqn>,
    summary: &mut RunSummary,
) -> Result<()> {
    let mut policy = evaluation::policy_for(spec, trained)?;
    for net in &spec.eval_nets {
        let (name, m) = evaluation::eval_net(sumo, root, spec, net, policy.as_mut())?;
        let b = baselines::for_net(sumo, root, spec, net, &name)?;
        if !b.agents.is_empty() {
            let json = serde_json::to_string_pretty(&b)
                .map_err(|e| RunError::Usage(format!("cannot serialise baselines: {e}")))?;
            let path = spec.out.join("eval").join(&name).join("baselines.json");
            write(&path, json.as_bytes())?;
            summary.baselines.insert(name.clone(), b);
        }
        summary.evals.push((name, m));
    }
    Ok(())
}
