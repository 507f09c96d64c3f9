//! The flags of a training or evaluation run mapped onto a [`RunSpec`]: the profile's
//! defaults, the nets, the environment and DQN settings files with their overriding flags,
//! and the LLM.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

use super::args::Cli;
use super::values::{LlmDecoding, RecordKind};
use crate::agent::dqn::DqnConfig;
use crate::agent::llm_policy::ReadMode;
use crate::agent::train::TrainResets;
use crate::env::{EnvConfig, ObsMode};
use crate::run::{AgentKind, Profile, RunSpec};
use crate::scenario::{self, Scenario};

/// What a command asks of a run besides the flags: the agent, a trained model to evaluate,
/// the training steps.
pub struct CliJob {
    pub agent: AgentKind,
    pub model: Option<PathBuf>,
    pub steps: u64,
}

/// The run `cli` and `job` describe, every net checked to exist.
pub fn build_spec(cli: &Cli, root: &Path, job: CliJob) -> Result<RunSpec> {
    let profile = profile(cli);
    let paper = profile == Profile::Paper;
    let llm_mode = cli.llm_mode.map_or(
        if paper {
            ReadMode::Paper
        } else {
            ReadMode::Text
        },
        ReadMode::from,
    );
    let trains = job.agent.trains() && job.model.is_none();
    let (train_net, eval_nets) = nets(cli, root, trains)?;
    let env = env_config(cli, root)?;
    let mut dqn = dqn_config(cli, root)?;
    dqn.obs_dim = observation_width(&dqn, &env)?;
    let label = train_net
        .as_deref()
        .or(eval_nets.first().map(String::as_str))
        .map(net_label)
        .unwrap_or_default();
    let out = out_dir(cli, root, &label, job.agent.name());
    let llm = cli.llm.as_deref().map(|s| llm_spec(cli, s)).transpose()?;
    Ok(RunSpec {
        profile,
        agent: job.agent,
        train_net: train_net.filter(|_| trains),
        eval_nets,
        steps: job.steps,
        episodes: cli.episodes.unwrap_or(default_episodes(job.agent)),
        seed: cli.seed,
        ego_start: cli.ego_start.into(),
        checkpoint_every: cli.checkpoint_every,
        // Ours is the paper's since issue 31: continued traffic trains on other traffic than
        // evaluation's (docs/results.md, the diagnosis).
        train_resets: cli
            .train_resets
            .map_or(TrainResets::Seeded, TrainResets::from),
        resume: cli.resume,
        overwrite: cli.overwrite,
        model: job.model,
        out,
        env,
        dqn,
        backend: cli.backend.into(),
        llm,
        llm_mode,
        llm_decoding: decoding(cli, llm_mode, paper),
        llm_in_flight: cli.llm_in_flight,
        llm_retries: cli.llm_retries,
        on_llm_error: cli.on_llm_error.into(),
        llm_timeout_s: cli.llm_timeout,
        prompts: prompts_dir(cli, root),
        scheme: cli.scheme.into(),
        llm_cache: cli.llm_cache.clone(),
        llm_cache_only: cli.llm_cache_only,
        quiet: cli.quiet,
        gui: cli.gui,
        jobs: 1,
        envs: if trains { cli.envs } else { 1 },
        record_neighbours: cli.record.contains(&RecordKind::Neighbours),
        baselines: !cli.no_baselines,
        baseline_cache: baseline_cache(cli, root),
    })
}

/// `--baseline-cache`, else inside `--out` (a run writes nothing outside it), else the
/// checkout's `runs/`, where the default run directories go too.
fn baseline_cache(cli: &Cli, root: &Path) -> PathBuf {
    let dir = crate::eval::metrics::BASELINE_CACHE_DIR;
    cli.baseline_cache
        .clone()
        .unwrap_or_else(|| match &cli.out {
            Some(out) => out.join(dir),
            None => root.join("runs").join(dir),
        })
}

/// The DQN and environment settings `cli` resolves to, checked as a run checks them (for a
/// sweep's `args`, before any cell starts).
pub fn check_settings(cli: &Cli, root: &Path) -> Result<()> {
    dqn_config(cli, root)?;
    env_config(cli, root)?;
    Ok(())
}

/// Evaluation episodes per net without `--episodes` (its help: 100; 10 for idle/random).
fn default_episodes(agent: AgentKind) -> u64 {
    match agent {
        AgentKind::Rl | AgentKind::Shaped | AgentKind::Llm => 100,
        AgentKind::Idle | AgentKind::Random | AgentKind::Sumo => 10,
    }
}

/// The LLM's decoding: `--llm-decoding`, the authors' sampling under the paper profile.
fn decoding(cli: &Cli, llm_mode: ReadMode, paper: bool) -> crate::llm::client::Decoding {
    let sampled = cli
        .llm_decoding
        .map_or(paper, |d| d == LlmDecoding::Sampled);
    crate::llm::client::Decoding {
        seed: cli.seed,
        sampled,
        constraint: cli.llm_constraint.into(),
        // The authors set no cap.
        max_tokens: if llm_mode == ReadMode::Paper { 0 } else { 8 },
        ..Default::default()
    }
}

/// `--profile`, `paper` with `--paper`.
fn profile(cli: &Cli) -> Profile {
    match cli.profile {
        Some(p) => p.into(),
        None if cli.paper => Profile::Paper,
        None => Profile::Default,
    }
}

/// The training net and the evaluation nets (`--paper`'s, else `--net`, then
/// `--eval-nets`), each loaded once so that a bad name fails before anything starts.
fn nets(cli: &Cli, root: &Path, trains: bool) -> Result<(Option<String>, Vec<String>)> {
    let (train_net, mut eval_nets) = if cli.paper {
        (
            Some("highway-fast".to_owned()),
            vec![
                "highway".to_owned(),
                "highway-fast".to_owned(),
                "merge".to_owned(),
            ],
        )
    } else {
        match &cli.net {
            Some(net) => (Some(net.clone()), vec![net.clone()]),
            // Evaluation only: the evaluation nets are all it needs.
            None if !trains && !cli.eval_nets.is_empty() => (None, Vec::new()),
            None => bail!(
                "--net is required (one of: {}; or a path to a .sumocfg), or --paper{}",
                scenario::available_nets(root).join(", "),
                if trains { "" } else { ", or --eval-nets" }
            ),
        }
    };
    if !cli.eval_nets.is_empty() {
        eval_nets.clone_from(&cli.eval_nets);
    }
    for n in train_net.iter().chain(&eval_nets) {
        Scenario::load(n, root)?;
    }
    Ok((train_net, eval_nets))
}

fn out_dir(cli: &Cli, root: &Path, net: &str, job: &str) -> PathBuf {
    cli.out.clone().unwrap_or_else(|| {
        // The pid makes the name unique among runs started in the same second (the lock
        // taken on it keeps out any other that names it with --out).
        let ts = chrono::Local::now().format("%Y%m%d-%H%M%S");
        let pid = std::process::id();
        root.join("runs").join(format!("{net}-{job}-{ts}-{pid}"))
    })
}

/// `--prompts`, else the project's `prompts/`.
pub fn prompts_dir(cli: &Cli, root: &Path) -> PathBuf {
    cli.prompts.clone().unwrap_or_else(|| root.join("prompts"))
}

/// The settings file `name` of the profile: `configs/NAME` (ours), `configs/paper/NAME`
/// under `--profile paper`.
pub fn profile_file(cli: &Cli, root: &Path, name: &str) -> PathBuf {
    let dir = root.join("configs");
    match profile(cli) {
        Profile::Default => dir.join(name),
        Profile::Paper => dir.join("paper").join(name),
    }
}

/// The environment settings: `--env-config`, else the profile's `env.toml`, else the
/// defaults; then the flags that override them.
pub(super) fn env_config(cli: &Cli, root: &Path) -> Result<EnvConfig> {
    let default_path = profile_file(cli, root, "env.toml");
    let mut cfg = match &cli.env_config {
        Some(p) => EnvConfig::load(p)?,
        None if default_path.is_file() => EnvConfig::load(&default_path)?,
        None => EnvConfig::default(),
    };
    if let Some(m) = cli.obs_mode {
        cfg.observation.mode = m.into();
    } else if profile(cli) == Profile::Paper {
        cfg.observation.mode = ObsMode::Paper;
    }
    let t = &mut cfg.traffic;
    t.demand_scale = cli.demand_scale.unwrap_or(t.demand_scale);
    t.truck_share = cli.truck_share.or(t.truck_share);
    t.sigma = cli.sigma.or(t.sigma);
    t.speed_spread = cli.speed_spread.unwrap_or(t.speed_spread);
    if let Err((field, detail)) = cfg.traffic.validate() {
        let given = match field {
            "traffic.demand_scale" => cli.demand_scale.is_some(),
            "traffic.truck_share" => cli.truck_share.is_some(),
            "traffic.sigma" => cli.sigma.is_some(),
            _ => cli.speed_spread.is_some(),
        };
        if given {
            bail!(
                "{} {detail}",
                field.replace("traffic.", "--").replace('_', "-")
            );
        }
    }
    cfg.validate("the environment settings")?;
    Ok(cfg)
}

/// DQN settings: `--dqn-config`, else the profile's `dqn.toml`, else the defaults; then each
/// `--dqn KEY=VALUE`; then `--seed`.
fn dqn_config(cli: &Cli, root: &Path) -> Result<DqnConfig> {
    let default_path = profile_file(cli, root, "dqn.toml");
    let path = cli
        .dqn_config
        .clone()
        .or_else(|| default_path.is_file().then_some(default_path));
    let mut table: toml::Table = match &path {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            text.parse()
                .with_context(|| format!("{}: not valid TOML", p.display()))?
        }
        None => toml::Table::new(),
    };
    for kv in &cli.dqn_overrides {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--dqn {kv:?}: expected KEY=VALUE, e.g. --dqn learning_rate=5e-4");
        };
        table.insert(k.trim().to_owned(), toml_value(v));
    }
    let where_ = path
        .as_ref()
        .map_or_else(|| "--dqn".into(), |p| p.display().to_string());
    let context = || format!("DQN settings ({where_} and --dqn flags)");
    // `--seed` is set on the result: a u64 over i64::MAX has no TOML integer.
    let mut cfg = DqnConfig::deserialize(toml::Value::Table(table)).with_context(context)?;
    cfg.seed = cli.seed;
    cfg.validate().with_context(context)?;
    Ok(cfg)
}

/// The width the Q-network takes: the environment's observation's. A DQN setting of its own
/// (`obs_dim`, which a config rarely names) must agree.
fn observation_width(dqn: &DqnConfig, env: &EnvConfig) -> Result<usize> {
    let width = env.observation.width();
    let paper = crate::env::observation::PAPER_FEATURES;
    if dqn.obs_dim != paper && dqn.obs_dim != width {
        bail!(
            "DQN setting `obs_dim` = {}: the observation has {width} values \
             (`[observation] kinematics` in the env config sets 4 or 16)",
            dqn.obs_dim
        );
    }
    Ok(width)
}

/// The value of `--dqn KEY=VALUE` as TOML reads it (`5e-4`, `true`, `[256, 256]`), else as
/// the plain string.
fn toml_value(v: &str) -> toml::Value {
    format!("x = {v}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("x"))
        .unwrap_or_else(|| toml::Value::String(v.to_owned()))
}

/// `--llm`, with what `--llm-allow-insecure-key` allows.
pub fn llm_spec(cli: &Cli, s: &str) -> Result<crate::llm::client::LlmSpec> {
    let mut spec: crate::llm::client::LlmSpec = s.parse()?;
    spec.allow_insecure_key = cli.llm_allow_insecure_key;
    spec.proxy.clone_from(&cli.llm_proxy);
    Ok(spec)
}

fn net_label(net: &str) -> String {
    Path::new(net).file_name().map_or_else(
        || net.to_owned(),
        |n| n.to_string_lossy().trim_end_matches(".sumocfg").to_owned(),
    )
}
