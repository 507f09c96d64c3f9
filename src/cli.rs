//! Command-line interface: flags, subcommands, and the binary's error edge (`anyhow`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use serde::Serialize;

use crate::agent::{IdlePolicy, Policy, RandomPolicy};
use crate::env::{Env, EnvConfig, ObsMode, StartKind};
use crate::eval::{self, metrics};
use crate::provision::{self, Discovery, SumoInstall};
use crate::scenario::{self, Scenario};
use crate::sim::traci::TraciSim;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// Always IDLE (keep lane, keep 25 m/s).
    Idle,
    /// Uniformly random meta-actions.
    Random,
}

#[derive(Debug, Parser)]
#[command(
    name = "sumo-llm-rl",
    version,
    about = "SUMO + RL + local LLMs for highway driving"
)]
pub struct Cli {
    /// Scenario: a name in sumo_nets/ (e.g. merge.sumocfg, highway) or a path to a .sumocfg.
    #[arg(long, global = true)]
    pub net: Option<String>,
    /// Agent to evaluate.
    #[arg(long, global = true, value_enum, default_value_t = AgentKind::Idle)]
    pub agent: AgentKind,
    /// Evaluation episodes; episode i is seeded with i.
    #[arg(long, global = true, default_value_t = 10)]
    pub episodes: u64,
    /// Seed of the agent (and of SUMO's first start).
    #[arg(long, global = true, default_value_t = 42)]
    pub seed: u64,
    /// Environment settings (TOML); default: configs/env.toml.
    #[arg(long, global = true, value_name = "FILE")]
    pub env_config: Option<PathBuf>,
    /// Override the observation mode of the environment settings.
    #[arg(long, global = true, value_enum)]
    pub obs_mode: Option<ObsMode>,
    /// Where the ego starts (merge: `ramp` puts it on the on-ramp).
    #[arg(long, global = true, value_enum, default_value_t = StartKind::Main)]
    pub ego_start: StartKind,
    /// SUMO installation to use (a SUMO home with bin/sumo, or a directory holding sumo).
    #[arg(long, global = true, value_name = "DIR")]
    pub sumo_home: Option<PathBuf>,
    /// Fail instead of installing the pinned SUMO into .venv when none is found.
    #[arg(long, global = true)]
    pub no_provision: bool,
    /// Run sumo-gui instead of sumo.
    #[arg(long, global = true)]
    pub gui: bool,
    /// Output directory (default: runs/<net>-<agent>-<timestamp>/).
    #[arg(long, global = true, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// No progress bars; only results.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Option<Cmd>,
}

#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Network files: rebuild the committed .net.xml from their plain-XML sources.
    Nets {
        #[command(subcommand)]
        action: NetsCmd,
    },
    /// Speed of bare SUMO against our TraCI client and the environment, per net.
    Bench {
        /// Nets to measure (comma-separated); default: all in sumo_nets/.
        #[arg(long, value_delimiter = ',')]
        nets: Vec<String>,
        /// Seeds (runs) per measurement.
        #[arg(long, default_value_t = 3)]
        runs: u64,
    },
    /// Print where SUMO was found and its version.
    Sumo,
    /// Install the pinned SUMO into the project's .venv if it is not there yet (what tests
    /// and CI use, whatever else is on PATH).
    Provision,
}

#[derive(Debug, Subcommand)]
pub enum NetsCmd {
    /// Regenerate sumo_nets/*.net.xml with netconvert from the *.netccfg files.
    Build {
        /// Only check that the committed files are up to date; change nothing.
        #[arg(long)]
        check: bool,
    },
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(cli.quiet);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_tracing(quiet: bool) {
    let default = if quiet { "warn" } else { "info" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn find_sumo(cli: &Cli) -> Result<SumoInstall> {
    Discovery::from_env(cli.sumo_home.clone(), !cli.no_provision)
        .find()
        .context("finding SUMO")
}

pub fn run(cli: Cli) -> Result<()> {
    let root = provision::project_root();
    match &cli.command {
        None => main_job(&cli, &root),
        Some(Cmd::Sumo) => {
            let s = find_sumo(&cli)?;
            println!(
                "sumo {} ({:?}) at {}",
                s.version,
                s.origin,
                s.sumo().display()
            );
            Ok(())
        }
        Some(Cmd::Provision) => {
            let s = provision::pinned(&root).context("provisioning the pinned SUMO")?;
            println!(
                "sumo {} ({:?}) at {}",
                s.version,
                s.origin,
                s.sumo().display()
            );
            Ok(())
        }
        Some(Cmd::Nets {
            action: NetsCmd::Build { check },
        }) => nets_build(&cli, &root, *check),
        Some(Cmd::Bench { nets, runs }) => bench(&cli, &root, nets, *runs),
    }
}

fn out_dir(cli: &Cli, root: &Path, net: &str, job: &str) -> PathBuf {
    cli.out.clone().unwrap_or_else(|| {
        let ts = chrono::Local::now().format("%Y%m%d-%H%M%S");
        root.join("runs").join(format!("{net}-{job}-{ts}"))
    })
}

/// The environment settings: `--env-config`, else `configs/env.toml`, else the defaults;
/// then the flags that override them.
fn env_config(cli: &Cli, root: &Path) -> Result<EnvConfig> {
    let default_path = root.join("configs").join("env.toml");
    let mut cfg = match &cli.env_config {
        Some(p) => EnvConfig::load(p)?,
        None if default_path.is_file() => EnvConfig::load(&default_path)?,
        None => EnvConfig::default(),
    };
    if let Some(m) = cli.obs_mode {
        cfg.observation.mode = m;
    }
    Ok(cfg)
}

/// Everything a run was made with, written next to its results.
#[derive(Serialize)]
struct ResolvedConfig<'a> {
    net: &'a str,
    sumocfg: String,
    ego_file: String,
    agent: AgentKind,
    episodes: u64,
    seed: u64,
    ego_start: StartKind,
    backend: &'static str,
    sumo_version: &'a str,
    sumo_binary: String,
    env: &'a EnvConfig,
}

#[derive(Serialize)]
struct MetricsFile<'a> {
    net: &'a str,
    agent: AgentKind,
    backend: &'static str,
    sumo_version: &'a str,
    traci_api: i32,
    #[serde(flatten)]
    metrics: &'a metrics::Metrics,
}

fn main_job(cli: &Cli, root: &Path) -> Result<()> {
    let Some(net) = &cli.net else {
        bail!(
            "--net is required (one of: {}; or a path to a .sumocfg)",
            scenario::available_nets(root).join(", ")
        );
    };
    let scenario = Scenario::load(net, root)?;
    let cfg = env_config(cli, root)?;
    let sumo = find_sumo(cli)?;
    let sim = TraciSim::for_scenario(&sumo, &scenario.sumocfg, cli.seed, cli.gui)?;
    let info = crate::sim::Simulator::info(&sim).clone();
    let mut env = Env::new(Box::new(sim), scenario.clone(), cfg.clone(), cli.ego_start)?;
    let mut policy: Box<dyn Policy> = match cli.agent {
        AgentKind::Idle => Box::new(IdlePolicy),
        AgentKind::Random => Box::new(RandomPolicy::new(cli.seed)),
    };
    if !cli.quiet {
        eprintln!(
            "{} on {} ({} episodes, SUMO {} via {}, observation {:?})",
            policy.name(),
            scenario.name,
            cli.episodes,
            info.sumo_version,
            info.backend,
            cfg.observation.mode
        );
    }
    let dir = out_dir(cli, root, &scenario.name, policy.name());
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let resolved = ResolvedConfig {
        net,
        sumocfg: scenario.sumocfg.display().to_string(),
        ego_file: scenario.ego_file.display().to_string(),
        agent: cli.agent,
        episodes: cli.episodes,
        seed: cli.seed,
        ego_start: cli.ego_start,
        backend: info.backend,
        sumo_version: &info.sumo_version,
        sumo_binary: sumo.sumo().display().to_string(),
        env: &cfg,
    };
    let toml_text = toml::to_string_pretty(&resolved).context("serialising the resolved config")?;
    crate::fsutil::write_atomic(&dir.join("config.toml"), toml_text.as_bytes())
        .with_context(|| format!("writing {}", dir.join("config.toml").display()))?;

    let bar = eval::episode_bar(cli.episodes, &format!("eval {}", scenario.name), cli.quiet);
    let logs = eval::run_episodes(&mut env, policy.as_mut(), 0, cli.episodes, &bar)?;
    bar.finish_and_clear();
    let m = metrics::compute(&logs);
    eval::write_episodes_csv(&dir.join("episodes.csv"), &logs)
        .with_context(|| format!("writing {}", dir.join("episodes.csv").display()))?;
    let mf = MetricsFile {
        net: &scenario.name,
        agent: cli.agent,
        backend: info.backend,
        sumo_version: &info.sumo_version,
        traci_api: info.api_version,
        metrics: &m,
    };
    let json = serde_json::to_string_pretty(&mf).context("serialising metrics")?;
    crate::fsutil::write_atomic(&dir.join("metrics.json"), json.as_bytes())
        .with_context(|| format!("writing {}", dir.join("metrics.json").display()))?;
    println!(
        "| net | agent | episodes | success rate | 95% CI | lane changes | speed score | mean speed |"
    );
    println!("|---|---|---:|---:|---|---:|---:|---:|");
    println!(
        "| {} | {} | {} | {:.2} | [{:.2}, {:.2}] | {:.2} | {:.2} | {:.2} m/s |",
        scenario.name,
        policy.name(),
        m.episodes,
        m.success_rate,
        m.success_ci95[0],
        m.success_ci95[1],
        m.lane_changes_commanded,
        m.speed_score,
        m.mean_speed
    );
    println!(
        "terminations: {:?}; SUMO {}; results in {}",
        m.terminations,
        info.sumo_version,
        dir.display()
    );
    Ok(())
}

fn nets_build(cli: &Cli, root: &Path, check: bool) -> Result<()> {
    let sumo = find_sumo(cli)?;
    let dir = scenario::nets_dir(root);
    let configs = scenario::netconvert_configs(&dir);
    if configs.is_empty() {
        bail!("no *.netccfg in {}", dir.display());
    }
    let tmp = tempfile::tempdir().context("creating a temporary directory")?;
    let mut stale = Vec::new();
    for cfg in &configs {
        let name = cfg
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let committed = dir.join(format!("{name}.net.xml"));
        let fresh = tmp.path().join(format!("{name}.net.xml"));
        scenario::run_netconvert(&sumo.netconvert(), cfg, Some(&fresh))?;
        let new = std::fs::read_to_string(&fresh)
            .with_context(|| format!("reading {}", fresh.display()))?;
        let old = std::fs::read_to_string(&committed).unwrap_or_default();
        let same = scenario::strip_generated_header(&new) == scenario::strip_generated_header(&old);
        if same {
            println!("{}: up to date", committed.display());
        } else if check {
            stale.push(committed.display().to_string());
        } else {
            crate::fsutil::write_atomic(&committed, new.as_bytes())
                .with_context(|| format!("writing {}", committed.display()))?;
            println!(
                "{}: rebuilt with netconvert {}",
                committed.display(),
                sumo.version
            );
        }
    }
    if !stale.is_empty() {
        bail!(
            "out of date (run `cargo run -- nets build`): {}",
            stale.join(", ")
        );
    }
    Ok(())
}

fn bench(cli: &Cli, root: &Path, nets: &[String], runs: u64) -> Result<()> {
    let sumo = find_sumo(cli)?;
    let names: Vec<String> = if nets.is_empty() {
        scenario::available_nets(root)
    } else {
        nets.to_vec()
    };
    let seeds: Vec<u64> = (0..runs.max(1)).collect();
    println!(
        "bench: SUMO {} at {}, {} seed(s) per measurement, one episode each after warm-up",
        sumo.version,
        sumo.sumo().display(),
        seeds.len()
    );
    for n in &names {
        let scenario = Scenario::load(n, root)?;
        let (rows, costs) = crate::bench::bench_net(&sumo, &scenario, &seeds)?;
        println!("{}", crate::bench::format_table(&rows, Some(&costs)));
    }
    Ok(())
}
