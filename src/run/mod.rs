//! One run of the study: optionally train an agent on one net, then evaluate it on one or more
//! nets, writing everything into the run directory:
//!
//! ```text
//! config.toml                 the fully resolved configuration (SUMO version included)
//! model.safetensors, model.json   the trained Q-network and its metadata (rl)
//! train.csv                   one row per training episode (rl)
//! eval/<net>/episodes.csv     one row per evaluation step
//! eval/<net>/metrics.json     the metrics of that net
//! eval/<net>/neighbours.csv   the vehicles around the ego per step (--record neighbours)
//! summary.md                  the table printed at the end
//! ```

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

pub mod baselines;

use crate::agent::dqn::{Dqn, DqnConfig, DqnPolicy};
use crate::agent::train::{self, CheckpointMeta, CheckpointPlan, EnvAdapter};
use crate::agent::{IdlePolicy, Policy, RandomPolicy, SumoDriver};
use crate::env::{Env, EnvConfig, StartKind};
use crate::eval::{self, metrics::Metrics, EpisodeLog};
use crate::provision::SumoInstall;
use crate::scenario::Scenario;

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
    /// Evaluate IDLE and random beside the agent (kept in `runs/baseline-cache/`; `--no-baselines`
    /// skips them); not in config.toml, since the agent's results are the same either way.
    #[serde(skip)]
    pub baselines: bool,
    /// Evaluation environments at once (`eval --jobs`); not in config.toml, since the
    /// results are the same whatever it is.
    #[serde(skip)]
    pub jobs: usize,
    /// Environments trained on at once (`--envs`, SB3's `n_envs`; 1: no vector).
    pub envs: usize,
}

#[derive(Serialize)]
struct Resolved<'a> {
    sumo_version: &'a str,
    sumo_binary: String,
    #[serde(flatten)]
    spec: &'a RunSpec,
}

#[derive(Serialize)]
struct MetricsFile<'a> {
    net: &'a str,
    agent: &'static str,
    train_net: Option<&'a str>,
    train_steps: Option<u64>,
    seed: u64,
    backend: &'static str,
    sumo_version: &'a str,
    traci_api: i32,
    /// The background traffic the episodes ran in.
    traffic: &'a crate::traffic::Traffic,
    #[serde(flatten)]
    metrics: &'a Metrics,
    /// LLM calls, fallbacks and latency (llm agent).
    #[serde(skip_serializing_if = "Option::is_none")]
    llm: Option<serde_json::Value>,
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

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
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

fn make_env(sumo: &SumoInstall, root: &Path, net: &str, spec: &RunSpec) -> Result<Env> {
    let scenario = Scenario::load(net, root)?.with_traffic(&spec.env.traffic)?;
    // SUMO's warnings (one per collision) go to the run's log, not the terminal.
    let log = spec.out.join("sumo.log");
    let sim = crate::sim::start_logged(
        spec.backend,
        sumo,
        &scenario,
        spec.seed,
        spec.gui,
        Some(&log),
    )?;
    Ok(Env::new(sim, scenario, spec.env.clone(), spec.ego_start)?)
}

fn steps_bar(total: u64, done: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_position(done);
    pb.set_style(
        ProgressStyle::with_template(
            "train [{bar:30}] {pos}/{len} steps {per_sec} ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb
}

/// Trains (or resumes) the DQN on `spec.train_net`; returns the learner and its log.
fn train_rl(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    settings: Settings,
) -> Result<(Dqn, train::TrainLog)> {
    let net = spec
        .train_net
        .as_deref()
        .ok_or_else(|| RunError::Usage("a trained agent needs a training net (--net)".into()))?;
    // A vector's environments start in their own threads; this one is only for one.
    let mut env = match spec.envs {
        1 => Some(make_env(sumo, root, net, spec)?),
        _ => None,
    };
    let train_net = Scenario::load(net, root)?.name;
    let (mut dqn, mut plan) = checkpoint_plan(spec, train_net)?;
    plan.meta.settings = Some(settings);
    let bar = steps_bar(spec.steps, dqn.steps(), spec.quiet);
    let Some(env) = env.as_mut() else {
        let log = train_vector(sumo, root, net, spec, &mut dqn, &mut plan, &bar)?;
        bar.finish_and_clear();
        return Ok((dqn, log));
    };
    let started = plan
        .meta
        .env_episodes
        .as_ref()
        .map_or(0, |e| e.iter().sum());
    let mut adapter =
        EnvAdapter::with_resets(env, spec.seed, spec.train_resets).resumed_after(started);
    let log = if spec.agent == AgentKind::Shaped {
        train_shaped_agent(spec, &mut dqn, &mut plan, |dqn, shaper, plan| {
            train::train_shaped(
                dqn,
                &mut adapter,
                Some(shaper),
                spec.steps,
                Some(plan),
                &bar,
            )
        })?
    } else {
        train::train(&mut dqn, &mut adapter, spec.steps, Some(&mut plan), &bar)?
    };
    bar.finish_and_clear();
    Ok((dqn, log))
}

/// The learner and its checkpoint plan: from the checkpoint in `spec.out` when resuming
/// (with the rows of `train.csv` written before), else new; the plan's metadata describes
/// this run.
fn checkpoint_plan(spec: &RunSpec, train_net: String) -> Result<(Dqn, CheckpointPlan)> {
    let mut earlier = Vec::new();
    let (dqn, meta) = if resuming(spec) {
        let (dqn, meta) = train::load_checkpoint(&spec.out, spec.env.observation.mode)?;
        earlier = train::resumed_rows(&spec.out, &meta)?;
        (dqn, meta)
    } else {
        let dqn = Dqn::new(spec.dqn.clone())?;
        let meta = CheckpointMeta {
            format: train::CHECKPOINT_FORMAT,
            config: spec.dqn.clone(),
            steps: 0,
            total_steps: spec.steps,
            gradient_steps: 0,
            episodes: 0,
            obs_mode: spec.env.observation.mode,
            train_net,
            logged_episodes: None,
            agent: None,
            scheme: None,
            envs: None,
            env_episodes: None,
            llm: None,
            settings: None,
        };
        (dqn, meta)
    };
    let mut plan = CheckpointPlan {
        dir: spec.out.clone(),
        every: spec.checkpoint_every,
        meta,
        train_csv: true,
        earlier,
    };
    plan.meta.total_steps = spec.steps;
    plan.meta.agent = Some(spec.agent.name().into());
    plan.meta.scheme = (spec.agent == AgentKind::Shaped).then_some(spec.scheme);
    plan.meta.envs = Some(spec.envs as u64);
    plan.meta.llm = (spec.agent == AgentKind::Shaped).then(|| llm_settings(spec));
    Ok((dqn, plan))
}

/// The shaping LLM's settings that a resume must repeat, by name: what scores the
/// transitions (model, URL, reading mode, decoding, constraint, prompts).
fn llm_settings(spec: &RunSpec) -> std::collections::BTreeMap<String, String> {
    let (backend, model, url) = spec.llm.as_ref().map_or_else(
        || (String::new(), String::new(), String::new()),
        |l| (by_name(&l.backend), l.model.clone(), l.url.clone()),
    );
    let d = &spec.llm_decoding;
    let decoding = if d.sampled {
        "sampled".to_owned()
    } else {
        format!(
            "deterministic (temperature {}, seed {})",
            d.temperature, d.seed
        )
    };
    [
        ("backend", backend),
        ("model", model),
        ("url", url),
        ("mode", by_name(&spec.llm_mode)),
        ("constraint", by_name(&d.constraint)),
        (
            "decoding",
            format!("{decoding}, max_tokens {}", d.max_tokens),
        ),
        ("prompts", spec.prompts.display().to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}

/// A value's serialised name (`logprobs`, `json_schema`), for settings compared by name.
fn by_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => String::new(),
    }
}

/// The shaped agent's training (`train` runs it with the shaper), its LLM's statistics
/// written to `train-llm.json` whether it finished or stopped: what was spent is worth
/// knowing.
fn train_shaped_agent(
    spec: &RunSpec,
    dqn: &mut Dqn,
    plan: &mut CheckpointPlan,
    train: impl FnOnce(
        &mut Dqn,
        &mut dyn train::Shaper,
        &mut CheckpointPlan,
    ) -> train::Result<train::TrainLog>,
) -> Result<train::TrainLog> {
    let mut scorer = crate::agent::llm_scorer::LlmScorer::new(
        cached_llm(spec)?.with_workers(spec.llm_in_flight),
        crate::llm::prompt::Template::load(crate::llm::prompt::PromptKind::Shaping, &spec.prompts)?,
        spec.llm_mode,
        spec.on_llm_error,
    );
    let started = std::time::Instant::now();
    let mut shaper = crate::agent::shaping::LlmShaper::new(&mut scorer, spec.scheme);
    let result = train(dqn, &mut shaper, plan);
    let wall_s = result
        .as_ref()
        .map_or(started.elapsed().as_secs_f64(), |l| l.wall_s);
    let stats = scorer.llm.stats.report();
    let mut json = serde_json::json!({
        "llm": stats,
        "scheme": spec.scheme,
        "in_flight": spec.llm_in_flight,
        "envs": spec.envs,
        "finished": result.is_ok(),
        "train_steps": dqn.steps(),
        "train_wall_s": wall_s,
        "llm_calls_per_step": if dqn.steps() > 0 { stats.calls as f64 / dqn.steps() as f64 } else { 0.0 },
        "llm_wait_s": stats.wait_s,
        "llm_wait_share": if wall_s > 0.0 { stats.wait_s / wall_s } else { 0.0 },
    });
    json["earlier"] = earlier_llm_stats(&spec.out.join("train-llm.json"), spec.resume);
    write(
        &spec.out.join("train-llm.json"),
        json.to_string().as_bytes(),
    )?;
    Ok(result?)
}

/// `--envs N` (N > 1): RL-only DQN training on a vector of N TraCI environments.
fn train_vector(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    spec: &RunSpec,
    dqn: &mut Dqn,
    plan: &mut CheckpointPlan,
    bar: &ProgressBar,
) -> Result<train::TrainLog> {
    if !matches!(spec.agent, AgentKind::Rl | AgentKind::Shaped) || spec.gui {
        return Err(RunError::Usage(format!(
            "--envs {} trains the rl and shaped agents without --gui; use --envs 1",
            spec.envs
        )));
    }
    let vspec = crate::env::vector::VecEnvSpec {
        backend: spec.backend,
        sumo: sumo.clone(),
        scenario: Scenario::load(net, root)?.with_traffic(&spec.env.traffic)?,
        cfg: spec.env.clone(),
        start: spec.ego_start,
        log: Some(spec.out.join("sumo.log")),
    };
    let vector = crate::env::vector::launch(vspec, spec.envs, spec.seed)?;
    let started = plan.meta.env_episodes.clone().unwrap_or_default();
    let mut adapter =
        train::VecEnvAdapter::resumed_after(vector, spec.seed, spec.train_resets, started);
    if spec.agent == AgentKind::Shaped {
        return train_shaped_agent(spec, dqn, plan, |dqn, shaper, plan| {
            let total = spec.steps;
            train::train_vec_shaped(dqn, &mut adapter, Some(shaper), total, Some(plan), bar)
        });
    }
    Ok(train::train_vec(
        dqn,
        &mut adapter,
        spec.steps,
        Some(plan),
        bar,
    )?)
}

/// Whether this run continues the training whose checkpoint is in `spec.out`.
fn resuming(spec: &RunSpec) -> bool {
    spec.resume && spec.out.join(train::META_FILE).is_file()
}

/// The LLM statistics of the processes a resumed run continues (their `train-llm.json`s, the
/// oldest first), so a resume adds its own instead of replacing them.
fn earlier_llm_stats(path: &Path, resume: bool) -> serde_json::Value {
    let previous = std::fs::read(path)
        .ok()
        .filter(|_| resume)
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok());
    let Some(mut previous) = previous else {
        return serde_json::json!([]);
    };
    let mut earlier = match previous.get_mut("earlier").map(serde_json::Value::take) {
        Some(serde_json::Value::Array(a)) => a,
        _ => Vec::new(),
    };
    if let Some(o) = previous.as_object_mut() {
        o.remove("earlier");
    }
    earlier.push(previous);
    serde_json::Value::Array(earlier)
}

/// Settings by their dotted names in `config.toml`.
type Settings = std::collections::BTreeMap<String, String>;

/// Top-level keys of `config.toml` that do not change what training does: where results go,
/// how long it runs and how it is evaluated, the machine's paths, the simulator
/// implementation (TraCI and libsumo give the same records), the profile (its effect is in
/// the resolved values), the LLM's transport, and the net's name (its content is compared).
const NOT_TRAINING: &[&str] = &[
    "out",
    "steps",
    "episodes",
    "eval_nets",
    "resume",
    "model",
    "checkpoint_every",
    "llm_timeout_s",
    "llm_in_flight",
    "llm_retries",
    "llm_cache",
    "sumo_binary",
    "prompts",
    "profile",
    "backend",
    "train_net",
];
/// Keys that matter to the shaped agent only.
const SHAPED_ONLY: &[&str] = &["llm", "llm_mode", "llm_decoding", "on_llm_error", "scheme"];

/// Every setting of this run that determines training, from its resolved `config.toml`,
/// with the training net's files and (shaped) the scoring prompt by content hash.
fn training_settings(root: &Path, spec: &RunSpec, toml_text: &str) -> Result<Settings> {
    let table: toml::Table = toml_text
        .parse()
        .map_err(|e| RunError::Usage(format!("cannot read back the configuration: {e}")))?;
    let mut out = Settings::new();
    for (k, v) in &table {
        flatten(k, v, &mut out);
    }
    let shaped = spec.agent == AgentKind::Shaped;
    out.retain(|k, _| {
        let top = k.split('.').next().unwrap_or(k);
        !NOT_TRAINING.contains(&top) && (shaped || !SHAPED_ONLY.contains(&top))
    });
    if let Some(net) = &spec.train_net {
        out.insert(
            "train_net_sha256".into(),
            Scenario::load(net, root)?.content_hash()?,
        );
    }
    if shaped {
        let prompt = spec
            .prompts
            .join(crate::llm::prompt::PromptKind::Shaping.file_name());
        let bytes = std::fs::read(&prompt).unwrap_or_default();
        out.insert(
            "shaping_prompt_sha256".into(),
            crate::fsutil::sha256_hex(&bytes),
        );
    }
    Ok(out)
}

fn flatten(key: &str, v: &toml::Value, out: &mut Settings) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&format!("{key}.{k}"), v, out);
            }
        }
        other => {
            out.insert(key.to_owned(), other.to_string());
        }
    }
}

/// Before a resume rewrites `config.toml`, the part that wrote it keeps its own copy as
/// `config.part-N.toml` (N = 1, 2, ...), so every part's settings stay on record.
fn keep_earlier_config(dir: &Path) -> Result<()> {
    let current = dir.join("config.toml");
    if !current.is_file() {
        return Ok(());
    }
    let n = (1..=u32::MAX)
        .find(|n| !dir.join(format!("config.part-{n}.toml")).exists())
        .unwrap_or(u32::MAX);
    let kept = dir.join(format!("config.part-{n}.toml"));
    std::fs::copy(&current, &kept).map_err(|error| RunError::Write { path: kept, error })?;
    Ok(())
}

/// The settings that differ between a checkpoint's and this run's, each named with both
/// values (`(none)` where one side lacks it).
fn differing(theirs: &Settings, ours: &Settings) -> Vec<String> {
    let keys: std::collections::BTreeSet<&String> = theirs.keys().chain(ours.keys()).collect();
    let show = |m: &Settings, k: &String| m.get(k).map_or("(none)".to_owned(), Clone::clone);
    keys.into_iter()
        .filter(|k| theirs.get(*k) != ours.get(*k))
        .map(|k| format!("{k}: {} -> {}", show(theirs, k), show(ours, k)))
        .collect()
}

/// Refuses a `--resume` whose checkpoint was trained on another net, by another agent or
/// scheme, or with other settings, before anything in the run directory is written.
fn check_resume(root: &Path, spec: &RunSpec, settings: &Settings) -> Result<()> {
    let (dir, meta) = train::read_meta(&spec.out)?;
    let net = spec
        .train_net
        .as_deref()
        .ok_or_else(|| RunError::Usage("a trained agent needs a training net (--net)".into()))?;
    let net = Scenario::load(net, root)?.name;
    let scheme = |agent: &str, scheme: Option<crate::agent::shaping::Scheme>| match scheme {
        Some(s) if agent == "shaped" => format!(" (scheme {})", by_name(&s)),
        _ => String::new(),
    };
    let asked_scheme = (spec.agent == AgentKind::Shaped).then_some(spec.scheme);
    // Older checkpoints do not record their agent: only their net can be compared.
    let same = meta.train_net == net
        && meta.agent.as_deref().is_none_or(|a| a == spec.agent.name())
        && (meta.agent.is_none() || meta.scheme == asked_scheme);
    if !same {
        let theirs = meta.agent.as_deref().unwrap_or("rl or shaped");
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained on {} with agent {theirs}{}; this run asks for {net} \
             with agent {}{}; resume with the same settings or use another --out",
            dir.display(),
            meta.train_net,
            scheme(theirs, meta.scheme),
            spec.agent.name(),
            scheme(spec.agent.name(), asked_scheme),
        )));
    }
    if meta.obs_mode != spec.env.observation.mode {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with observation mode {:?}, but this run uses {:?} \
             (pass --obs-mode)",
            dir.display(),
            meta.obs_mode,
            spec.env.observation.mode
        )));
    }
    let theirs = meta.envs.unwrap_or(1);
    if theirs != spec.envs as u64 {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with --envs {theirs}, but this run asks for --envs {}; \
             resume with --envs {theirs}",
            dir.display(),
            spec.envs
        )));
    }
    check_resume_llm(&dir, &meta, spec)?;
    // Older checkpoints do not record their settings: only the DQN's can be compared then.
    let diff = meta
        .settings
        .as_ref()
        .map_or_else(Vec::new, |theirs| differing(theirs, settings));
    if !diff.is_empty() {
        return Err(RunError::Usage(format!(
            "checkpoint in {} was trained with other settings than this run asks for \
             (checkpoint -> this run):\n  {}\nresume with the same settings or use another --out",
            dir.display(),
            diff.join("\n  ")
        )));
    }
    if meta.config != spec.dqn {
        return Err(RunError::Usage(format!(
            "{} was trained with other DQN settings than this run's; resume with the same \
             configuration (theirs: {:?})",
            dir.join(train::META_FILE).display(),
            meta.config
        )));
    }
    Ok(())
}

/// A shaped resume must score with what the checkpoint scored with: the first setting that
/// differs is named with both values. Checkpoints that do not record it are not compared.
fn check_resume_llm(dir: &Path, meta: &CheckpointMeta, spec: &RunSpec) -> Result<()> {
    let (Some(theirs), AgentKind::Shaped) = (&meta.llm, spec.agent) else {
        return Ok(());
    };
    let ours = llm_settings(spec);
    for (name, value) in theirs {
        let asked = ours.get(name).map_or("(none)", String::as_str);
        if asked != value {
            return Err(RunError::Usage(format!(
                "checkpoint in {} was shaped with LLM {name} {value:?}, but this run asks for \
                 {asked:?}; resume with the same LLM settings or use another --out",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// The LLM client with its cache (`--llm-cache`, default `<out>/llm-cache.sqlite`).
fn cached_llm(spec: &RunSpec) -> Result<crate::llm::cached::CachedLlm> {
    let path = spec
        .llm_cache
        .clone()
        .unwrap_or_else(|| spec.out.join("llm-cache.sqlite"));
    let cache =
        crate::llm::cache::AnswerCache::open(&path).map_err(|e| RunError::Usage(e.to_string()))?;
    Ok(crate::llm::cached::CachedLlm::new(
        llm_client(spec)?,
        Some(cache),
    ))
}

fn llm_client(spec: &RunSpec) -> Result<crate::llm::client::LlmClient> {
    let llm = spec.llm.clone().ok_or_else(|| {
        RunError::Usage(format!(
            "the {} agent needs --llm ollama:MODEL[@URL] or openai:MODEL@URL",
            spec.agent.name()
        ))
    })?;
    let mut c = crate::llm::client::LlmClient::connect(
        llm,
        spec.llm_decoding.clone(),
        std::time::Duration::from_secs_f64(spec.llm_timeout_s),
    )?;
    c.retry.retries = spec.llm_retries;
    Ok(c)
}

fn policy_for(spec: &RunSpec, trained: Option<Dqn>) -> Result<Box<dyn Policy>> {
    Ok(match spec.agent {
        AgentKind::Idle => Box::new(IdlePolicy),
        AgentKind::Random => Box::new(RandomPolicy::new(spec.seed)),
        AgentKind::Sumo => Box::new(SumoDriver),
        AgentKind::Rl | AgentKind::Shaped => {
            let dqn = match (trained, &spec.model) {
                (Some(d), _) => d,
                (None, Some(m)) => train::load_checkpoint(m, spec.env.observation.mode)?.0,
                (None, None) => {
                    return Err(RunError::Usage(
                        "nothing to evaluate: train first or pass --model".into(),
                    ))
                }
            };
            Box::new(DqnPolicy::from_dqn(dqn))
        }
        AgentKind::Llm => {
            let template = crate::llm::prompt::Template::load(
                crate::llm::prompt::PromptKind::Action,
                &spec.prompts,
            )?;
            Box::new(crate::agent::llm_policy::LlmPolicy::new(
                cached_llm(spec)?,
                template,
                spec.llm_mode,
                spec.on_llm_error,
            ))
        }
    })
}

/// Runs `spec`: training if it is an rl run without `--model`, then evaluation on every net.
pub fn execute(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    train_only: bool,
) -> Result<RunSummary> {
    std::fs::create_dir_all(&spec.out).map_err(|error| RunError::Write {
        path: spec.out.clone(),
        error,
    })?;
    let _lock = lock_run_dir(&spec.out)?;
    let resolved = Resolved {
        sumo_version: &sumo.version,
        sumo_binary: sumo.sumo().display().to_string(),
        spec,
    };
    let toml_text = toml::to_string_pretty(&resolved)
        .map_err(|e| RunError::Usage(format!("cannot serialise the configuration: {e}")))?;
    let trains = spec.agent.trains() && spec.model.is_none();
    let settings = if trains {
        Some(training_settings(root, spec, &toml_text)?)
    } else {
        None
    };
    if let (Some(settings), true) = (&settings, resuming(spec)) {
        check_resume(root, spec, settings)?;
        keep_earlier_config(&spec.out)?;
    }
    write(&spec.out.join("config.toml"), toml_text.as_bytes())?;

    let (trained, log) = if let Some(settings) = settings {
        let (d, l) = train_rl(sumo, root, spec, settings)?;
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
    let mut policy = policy_for(spec, trained)?;
    for net in &spec.eval_nets {
        let (name, m) = eval_net(sumo, root, spec, net, policy.as_mut())?;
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
    write(
        &spec.out.join("summary.md"),
        summary_md(spec, &summary).as_bytes(),
    )?;
    Ok(summary)
}

/// Takes the run directory's lock, or names the process that holds it.
fn lock_run_dir(dir: &Path) -> Result<crate::fsutil::Lock> {
    let path = dir.join(RUN_LOCK);
    crate::fsutil::lock(&path, std::time::Duration::ZERO).map_err(|e| match e {
        crate::fsutil::LockError::Held { .. } => RunError::InUse {
            dir: dir.to_path_buf(),
            holder: e.holder(),
        },
        crate::fsutil::LockError::Io(error) => RunError::Write { path, error },
    })
}

/// Evaluates `policy` on `net` and writes `eval/<name>/` (episodes, metrics, neighbours);
/// returns the name and the metrics.
fn eval_net(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    net: &str,
    policy: &mut dyn Policy,
) -> Result<(String, Metrics)> {
    // Not the scenario's file stem: two nets may share one, and the report finds the
    // results by this name.
    let name = eval::net_dir_name(net);
    let bar = eval::episode_bar(spec.episodes, &format!("eval {name}"), spec.quiet);
    let mut llm = None;
    let (logs, info) = if spec.jobs > 1 {
        let e = eval_parallel(sumo, root, net, spec, &bar)?;
        llm = e
            .llm
            .map(|s| serde_json::to_value(s.report()).unwrap_or_default());
        (e.logs, e.sim)
    } else {
        let mut env = make_env(sumo, root, net, spec)?;
        let logs = eval::run_episodes(
            &mut env,
            policy,
            0,
            spec.episodes,
            spec.record_neighbours,
            &bar,
        )?;
        (logs, env.sim_info().clone())
    };
    bar.finish_and_clear();
    let m = eval::metrics::compute(&logs);
    let dir = spec.out.join("eval").join(&name);
    write_eval_records(spec, &dir, &logs)?;
    let mf = MetricsFile {
        net: &name,
        agent: spec.agent.name(),
        train_net: spec.train_net.as_deref().filter(|_| spec.agent.trains()),
        train_steps: spec.agent.trains().then_some(spec.steps),
        seed: spec.seed,
        backend: info.backend,
        sumo_version: &info.sumo_version,
        traci_api: info.api_version,
        traffic: &spec.env.traffic,
        metrics: &m,
        llm: llm.or_else(|| policy.stats()),
    };
    let json = serde_json::to_string_pretty(&mf)
        .map_err(|e| RunError::Usage(format!("cannot serialise metrics: {e}")))?;
    write(&dir.join("metrics.json"), json.as_bytes())?;
    Ok((name, m))
}

/// `episodes.csv` and, with `--record neighbours`, `neighbours.csv` in `dir`.
fn write_eval_records(spec: &RunSpec, dir: &Path, logs: &[EpisodeLog]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|error| RunError::Write {
        path: dir.to_path_buf(),
        error,
    })?;
    eval::write_episodes_csv(&dir.join("episodes.csv"), logs).map_err(|error| RunError::Write {
        path: dir.join("episodes.csv"),
        error,
    })?;
    if spec.record_neighbours {
        let path = dir.join("neighbours.csv");
        eval::write_neighbours_csv(&path, logs).map_err(|error| RunError::Write { path, error })?;
    }
    Ok(())
}

/// `eval --jobs N` (see [`eval::parallel`]): each worker builds its own SUMO and its own copy
/// of the policy.
fn eval_parallel(
    sumo: &SumoInstall,
    root: &Path,
    net: &str,
    spec: &RunSpec,
    bar: &ProgressBar,
) -> Result<eval::parallel::Evaluated> {
    eval::parallel::run_parallel(
        spec.jobs,
        spec.episodes,
        spec.record_neighbours,
        bar,
        || Ok((make_env(sumo, root, net, spec)?, policy_for(spec, None)?)),
    )
}

/// The table printed at the end of a run (Markdown), the verdicts last, where the terminal
/// leaves them in sight.
pub fn summary_table(spec: &RunSpec, s: &RunSummary) -> String {
    with_verdicts(spec, s, false)
}

/// `summary.md`: the verdicts first (what a reader looks for), then the table.
pub fn summary_md(spec: &RunSpec, s: &RunSummary) -> String {
    with_verdicts(spec, s, true)
}

/// The metrics table with the verdicts before it (`first`) or after it.
fn with_verdicts(spec: &RunSpec, s: &RunSummary, first: bool) -> String {
    let (verdicts, table) = (verdicts(spec, s), metrics_table(spec, s));
    match (verdicts.is_empty(), first) {
        (true, _) => table,
        (false, true) => format!("{verdicts}\n{table}"),
        (false, false) => format!("{table}\n{verdicts}"),
    }
}

/// The training line and the agent's and its baselines' rows.
fn metrics_table(spec: &RunSpec, s: &RunSummary) -> String {
    let mut out = String::new();
    if let Some(l) = &s.train {
        out.push_str(&format!(
            "trained {} steps on {} in {:.0} s ({:.0} steps/s, {:.0} % in gradient updates), {} episodes\n\n",
            l.steps,
            spec.train_net.as_deref().unwrap_or("?"),
            l.wall_s,
            if l.wall_s > 0.0 { l.steps as f64 / l.wall_s } else { 0.0 },
            if l.wall_s > 0.0 { 100.0 * l.learn_s / l.wall_s } else { 0.0 },
            l.episodes.len()
        ));
    }
    out.push_str("| eval net | agent | episodes | SR | 95% CI | SR no coll. | LC | speed | speed (success) | mean speed | collisions | mean return |\n");
    out.push_str("|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for (net, m) in &s.evals {
        out.push_str(&summary_row(net, spec.agent.name(), m));
        for (agent, b) in s
            .baselines
            .get(net)
            .map(|b| &b.agents)
            .into_iter()
            .flatten()
        {
            out.push_str(&summary_row(net, &format!("{agent} (baseline)"), b));
        }
    }
    out
}

/// One verdict line per net that has IDLE beside it.
fn verdicts(spec: &RunSpec, s: &RunSummary) -> String {
    s.evals
        .iter()
        .filter_map(|(net, m)| {
            crate::eval::metrics::verdict(net, spec.agent.name(), m, s.baselines.get(net)?)
        })
        .map(|v| v + "\n")
        .collect()
}

fn summary_row(net: &str, agent: &str, m: &Metrics) -> String {
    let c = &m.collisions_by_kind;
    format!(
        "| {} | {} | {} | {:.2} | [{:.2}, {:.2}] | {:.2} | {:.2} | {:.2} | {} | {:.2} m/s | {} | {:.2} |\n",
        net,
        agent,
        m.episodes,
        m.success_rate,
        m.success_ci95[0],
        m.success_ci95[1],
        m.success_rate_paper,
        m.lane_changes_commanded,
        m.speed_score,
        m.speed_score_success.map_or_else(|| "-".into(), |v| format!("{v:.2}")),
        m.mean_speed,
        c.rear_end + c.lane_change + c.other,
        m.mean_return
    )
}
