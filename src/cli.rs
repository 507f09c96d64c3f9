//! Command-line interface: flags, subcommands, and the binary's error edge (`anyhow`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde::Deserialize;

use crate::agent::dqn::{self, DqnConfig};
use crate::env::{EnvConfig, ObsMode, StartKind};
use crate::provision::{self, Discovery, SumoInstall};
use crate::run::{self, AgentKind, RunSpec};
use crate::scenario::{self, Scenario};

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
    /// Agent: `rl` trains a DQN on --net and evaluates it; `idle` and `random` only evaluate.
    #[arg(long, global = true, value_enum, default_value_t = AgentKind::Rl)]
    pub agent: AgentKind,
    /// The paper's protocol: train on highway-fast, evaluate on highway, highway-fast, merge,
    /// with `--profile paper`.
    #[arg(long, global = true)]
    pub paper: bool,
    /// Defaults for the flags where ours differ from the paper: `paper` gives the paper's
    /// (observation, training resets, LLM reading, no scoring lag); explicit flags win.
    #[arg(long, global = true, value_enum)]
    pub profile: Option<crate::run::Profile>,
    /// Training steps (rl).
    #[arg(long, global = true, default_value_t = 20_000)]
    pub steps: u64,
    /// Nets to evaluate on (comma-separated); default: the training net.
    #[arg(long, global = true, value_delimiter = ',')]
    pub eval_nets: Vec<String>,
    /// Evaluation episodes per net, episode i seeded with i (default 100; 10 for idle/random).
    #[arg(long, global = true)]
    pub episodes: Option<u64>,
    /// Seed of the agent (network, exploration) and of the first training reset.
    #[arg(long, global = true, default_value_t = 42)]
    pub seed: u64,
    /// DQN hyperparameters (TOML, keys of DqnConfig); default: configs/dqn.toml.
    #[arg(long, global = true, value_name = "FILE")]
    pub dqn_config: Option<PathBuf>,
    /// Override one DQN hyperparameter, e.g. `--dqn learning_rate=5e-4` (repeatable).
    #[arg(long = "dqn", global = true, value_name = "KEY=VALUE")]
    pub dqn_overrides: Vec<String>,
    /// The simulator backend: `traci` (SUMO as a child over TCP; default) or `libsumo` (SUMO
    /// in this process; needs a build with `--features libsumo`).
    #[arg(long, global = true, value_enum, default_value_t = crate::sim::Backend::Traci)]
    pub backend: crate::sim::Backend,
    /// The LLM of the llm agent: `ollama:MODEL[@URL]` (default URL http://127.0.0.1:11434) or
    /// `openai:MODEL@URL` (API key from $SUMO_LLM_RL_API_KEY).
    #[arg(long, global = true, value_name = "SPEC")]
    pub llm: Option<String>,
    /// How LLM answers are read: `paper` (the authors': the whole answer as one number, no
    /// token cap; the paper profile's), `text` (lenient: the first number; default) or
    /// `logprobs`.
    #[arg(long, global = true, value_enum)]
    pub llm_mode: Option<crate::agent::llm_policy::ReadMode>,
    /// Send $SUMO_LLM_RL_API_KEY even over plain http to a host other than this machine
    /// (by default the key goes only to https URLs and loopback hosts).
    #[arg(long, global = true)]
    pub llm_allow_insecure_key: bool,
    /// Seconds to wait for one LLM answer.
    #[arg(long, global = true, default_value_t = 60.0)]
    pub llm_timeout: f64,
    /// LLM scoring requests in flight while training goes on (shaped agent). A transition
    /// enters the replay buffer this many steps after it happened, whatever the latencies,
    /// so results stay deterministic. 0 scores each step before the next (the paper's;
    /// --paper's default). Default 4.
    #[arg(long, global = true, value_name = "N")]
    pub llm_concurrency: Option<usize>,
    /// Retries of an LLM request after a connection error, a timeout, HTTP 429 or 5xx
    /// (exponential backoff from 0.5 s).
    #[arg(long, global = true, default_value_t = 3)]
    pub llm_retries: u32,
    /// When an LLM request still fails after its retries: `stop` the run (training saves its
    /// checkpoint first; resume with --resume) or use the `fallback` answer (IDLE, score 0),
    /// counted in the metrics.
    #[arg(long, global = true, value_enum, default_value_t = crate::llm::cached::OnLlmError::Stop)]
    pub on_llm_error: crate::llm::cached::OnLlmError,
    /// Constrain the LLM's answers: `none` (the paper's), `json-schema` (an integer in range;
    /// Ollama and OpenAI-compatible servers) or `grammar` (GBNF; llama.cpp server).
    #[arg(long, global = true, value_enum, default_value_t = crate::llm::client::Constraint::None)]
    pub llm_constraint: crate::llm::client::Constraint,
    /// The LLM answer cache (SQLite, safe to share between runs); default `<out>/llm-cache.sqlite`.
    #[arg(long, global = true, value_name = "FILE")]
    pub llm_cache: Option<PathBuf>,
    /// Shaping scheme of the shaped agent.
    #[arg(long, global = true, value_enum, default_value_t = crate::agent::shaping::Scheme::Dense)]
    pub scheme: crate::agent::shaping::Scheme,
    /// Directory with the prompt templates action.txt and shaping.txt (default: prompts/).
    #[arg(long, global = true, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Save a checkpoint every N training steps (and at the end; 0: at the end only).
    #[arg(long, global = true, default_value_t = 5_000)]
    pub checkpoint_every: u64,
    /// How training episodes start: `continue` the running traffic (default) or `seeded` fresh
    /// warmed-up traffic per episode (highway-env's behaviour, slower; the paper profile's).
    #[arg(long, global = true, value_enum)]
    pub train_resets: Option<crate::agent::train::TrainResets>,
    /// Environments (SUMOs) to train on at once, Stable-Baselines3's `n_envs`: one
    /// transition per environment per vector step, `train_freq` counted in vector steps.
    /// TraCI only; the rl agent only. Default 1 (no vector).
    #[arg(long, global = true, value_name = "N", default_value_t = 1)]
    pub envs: usize,
    /// Continue training from the checkpoint in --out.
    #[arg(long, global = true)]
    pub resume: bool,
    /// Environment settings (TOML); default: configs/env.toml.
    #[arg(long, global = true, value_name = "FILE")]
    pub env_config: Option<PathBuf>,
    /// Override the observation mode of the environment settings.
    #[arg(long, global = true, value_enum)]
    pub obs_mode: Option<ObsMode>,
    /// Extra per-step records of evaluations: `neighbours` writes eval/<net>/neighbours.csv
    /// (ids, lane, position, speed of the vehicles around the ego), which `show` draws.
    #[arg(long, global = true, value_enum, value_delimiter = ',')]
    pub record: Vec<RecordKind>,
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

/// What `--record` adds to an evaluation's files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecordKind {
    Neighbours,
}

#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Train the DQN on --net (no evaluation).
    Train,
    /// Evaluate a trained model (or idle/random) on --net or --eval-nets.
    Eval {
        /// A checkpoint directory or its model.safetensors.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Environments (SUMOs) evaluating at once; every episode's results are those of
        /// --jobs 1 (episode i seeded with i whichever runs it). TraCI only; not the llm agent.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Turn a Stable-Baselines3 DQN model (a `model.save()` zip, e.g. the paper's own trained
    /// in highway-env) into our checkpoint in --out, for `eval --model`.
    ImportSb3 {
        /// The SB3 model zip.
        model: PathBuf,
    },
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
        /// Policy steps of each training in the LLM benchmark (which runs when --llm is
        /// given: shaped training against RL-only, with and without the cache).
        #[arg(long, default_value_t = 300)]
        llm_steps: u64,
        /// Time the Python package instead (`python/bench.py` under this interpreter, which
        /// must have the package installed): its environment against the crate's, and SB3's
        /// DQN through it against a plain Python TraCI environment, on the first of --nets.
        #[arg(long, value_name = "PYTHON")]
        python: Option<PathBuf>,
    },
    /// Run a grid of cells from a sweep file (e.g. configs/paper.toml) headless, in
    /// parallel and resumably; the same command continues a killed sweep.
    Sweep {
        /// The sweep file.
        config: PathBuf,
        /// Cells running at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only the K-th of N disjoint parts of the grid, e.g. 2/4.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Replace the URL of every LLM in the grid (e.g. another host's Ollama).
        #[arg(long, value_name = "URL")]
        llm_url: Option<String>,
        /// List the cells and exit.
        #[arg(long)]
        dry_run: bool,
        /// Write an sbatch job-array script (one task per shard) instead of running.
        #[arg(long, value_name = "FILE")]
        emit_slurm: Option<PathBuf>,
        /// Shards (array tasks) of the Slurm script.
        #[arg(long, default_value_t = 4)]
        shards: usize,
        /// CPUs per array task (also its --jobs).
        #[arg(long, default_value_t = 2)]
        slurm_cpus: usize,
        /// Memory per array task.
        #[arg(long, default_value = "8G")]
        slurm_mem: String,
        /// Time limit per array task.
        #[arg(long, default_value = "24:00:00")]
        slurm_time: String,
        #[arg(long)]
        slurm_partition: Option<String>,
    },
    /// Turn sweep results (one or more directories, e.g. Slurm shards) into the paper's
    /// tables (Markdown, LaTeX), figures (SVG, PNG) and a CSV.
    Report {
        /// Sweep output directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Re-simulate an evaluation episode of a run (--net: its eval net) from its seed and
    /// recorded actions, checking every step against episodes.csv; --gui shows it in
    /// sumo-gui, the ego tracked, pausing before a collision.
    Replay {
        /// The run directory.
        #[arg(long)]
        run: PathBuf,
        /// The episode number (its seed is recorded).
        #[arg(long)]
        episode: u64,
        /// With --gui: run the steps before S at full speed.
        #[arg(long, default_value_t = 0, value_name = "S")]
        from_step: u32,
        /// Write SUMO's FCD output of the episode to eval/<net>/replay-<K>.fcd.xml.
        #[arg(long)]
        record_fcd: bool,
    },
    /// Figures of one evaluation episode of a run (--net: its eval net): time series,
    /// space-time diagram and an animated top-down view (SVG), into eval/<net>/.
    Show {
        /// The run directory.
        #[arg(long)]
        run: PathBuf,
        /// The episode number.
        #[arg(long)]
        episode: u64,
        /// The animation's pace against real time (one step is a second).
        #[arg(long, default_value_t = 2.0)]
        speedup: f64,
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
    dqn::init_threads();
    let cli = Cli::parse();
    init_tracing(cli.quiet);
    let result = run(cli);
    #[cfg(feature = "libsumo")]
    crate::sim::libsumo::finish();
    match result {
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

fn print_sumo(s: &SumoInstall) {
    println!(
        "sumo {} ({:?}) at {}",
        s.version,
        s.origin,
        s.sumo().display()
    );
}

fn find_sumo(cli: &Cli) -> Result<SumoInstall> {
    Discovery::from_env(cli.sumo_home.clone(), !cli.no_provision)
        .find()
        .context("finding SUMO")
}

/// Longest wait for one LLM answer: a server silent for a day is dead, and
/// `Duration::from_secs_f64` has no value for much longer waits.
pub const MAX_LLM_TIMEOUT_S: f64 = 86_400.0;
/// LLM requests in flight at once: each holds a worker thread and a server slot.
pub const MAX_LLM_CONCURRENCY: usize = 1024;
/// Retries of one LLM request: the backoff caps at 30 s, so this is most of an hour.
pub const MAX_LLM_RETRIES: u32 = 100;

/// Checks the numeric flags before anything is read or started; the error names the flag,
/// its value and the accepted range.
pub fn validate_flags(cli: &Cli) -> Result<()> {
    let t = cli.llm_timeout;
    if !(t.is_finite() && t > 0.0 && t <= MAX_LLM_TIMEOUT_S) {
        bail!("--llm-timeout {t}: expected seconds in (0, {MAX_LLM_TIMEOUT_S}]");
    }
    if let Some(e) = cli.episodes {
        if !(1..=crate::eval::MAX_EPISODES).contains(&e) {
            bail!(
                "--episodes {e}: expected 1 ..= {} evaluation episodes per net",
                crate::eval::MAX_EPISODES
            );
        }
    }
    if let Some(n) = cli.llm_concurrency.filter(|n| *n > MAX_LLM_CONCURRENCY) {
        bail!("--llm-concurrency {n}: expected 0 ..= {MAX_LLM_CONCURRENCY} requests in flight");
    }
    if cli.llm_retries > MAX_LLM_RETRIES {
        bail!(
            "--llm-retries {}: expected 0 ..= {MAX_LLM_RETRIES}",
            cli.llm_retries
        );
    }
    match &cli.command {
        Some(Cmd::Sweep {
            jobs,
            shards,
            slurm_cpus,
            ..
        }) => {
            for (flag, n) in [
                ("--jobs", jobs.unwrap_or(1)),
                ("--shards", *shards),
                ("--slurm-cpus", *slurm_cpus),
            ] {
                if n == 0 {
                    bail!("{flag} 0: expected an integer >= 1");
                }
            }
        }
        Some(Cmd::Bench {
            runs, llm_steps, ..
        }) if *runs == 0 || *llm_steps == 0 => {
            bail!("bench --runs {runs} --llm-steps {llm_steps}: both must be >= 1");
        }
        _ => {}
    }
    Ok(())
}

pub fn run(cli: Cli) -> Result<()> {
    let root = provision::project_root();
    validate_flags(&cli)?;
    match &cli.command {
        None => main_job(&cli, &root, None, false),
        Some(Cmd::Train) => main_job(&cli, &root, None, true),
        Some(Cmd::Eval { model, jobs }) => {
            if model.is_none() && cli.agent.trains() {
                bail!("eval needs --model PATH for a trained agent (or --agent idle|random|llm)");
            }
            check_eval_jobs(&cli, *jobs)?;
            let job = CliJob {
                agent: cli.agent,
                model: model.clone(),
                steps: 0,
            };
            let mut spec = build_spec(&cli, &root, job)?;
            spec.jobs = *jobs;
            run_spec(&cli, &root, spec, false)
        }
        Some(Cmd::Sweep {
            config,
            jobs,
            shard,
            llm_url,
            dry_run,
            emit_slurm,
            shards,
            slurm_cpus,
            slurm_mem,
            slurm_time,
            slurm_partition,
        }) => {
            let slurm = emit_slurm.as_ref().map(|file| {
                (
                    file.clone(),
                    crate::sweep::slurm::SlurmOptions {
                        shards: *shards,
                        cpus: *slurm_cpus,
                        mem: slurm_mem.clone(),
                        time: slurm_time.clone(),
                        partition: slurm_partition.clone(),
                        job_name: String::new(),
                    },
                )
            });
            sweep(
                &cli,
                &root,
                config,
                *jobs,
                shard.as_deref(),
                llm_url.as_deref(),
                *dry_run,
                slurm,
            )
        }
        Some(Cmd::Report { dirs }) => report(&cli, dirs),
        Some(Cmd::ImportSb3 { model }) => import_sb3(&cli, model),
        Some(Cmd::Show {
            run,
            episode,
            speedup,
        }) => show(&cli, &root, run, *episode, *speedup),
        Some(Cmd::Replay {
            run,
            episode,
            from_step,
            record_fcd,
        }) => replay(&cli, &root, run, *episode, *from_step, *record_fcd),
        Some(Cmd::Sumo) => {
            print_sumo(&find_sumo(&cli)?);
            Ok(())
        }
        Some(Cmd::Provision) => {
            print_sumo(&provision::pinned(&root).context("provisioning the pinned SUMO")?);
            Ok(())
        }
        Some(Cmd::Nets {
            action: NetsCmd::Build { check },
        }) => nets_build(&cli, &root, *check),
        Some(Cmd::Bench {
            nets,
            runs,
            python: Some(python),
            ..
        }) => {
            let sumo = find_sumo(&cli)?;
            let net = nets.first().map_or("highway-fast", String::as_str);
            let rows = crate::bench::python_rows(python, &root, &sumo, net, *runs)?;
            print!("{}", crate::bench::format_python_rows(&rows));
            Ok(())
        }
        Some(Cmd::Bench {
            nets,
            runs,
            llm_steps,
            python: None,
        }) => bench(&cli, &root, nets, *runs, *llm_steps),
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
    } else if profile(cli) == crate::run::Profile::Paper {
        cfg.observation.mode = ObsMode::Paper;
    }
    cfg.validate("the environment settings")?;
    Ok(cfg)
}

/// DQN settings: `--dqn-config`, else `configs/dqn.toml`, else the defaults; then each
/// `--dqn KEY=VALUE`; then `--seed`.
fn dqn_config(cli: &Cli, root: &Path) -> Result<DqnConfig> {
    let default_path = root.join("configs").join("dqn.toml");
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
        let value: toml::Value = format!("x = {v}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("x"))
            .unwrap_or_else(|| toml::Value::String(v.to_owned()));
        table.insert(k.trim().to_owned(), value);
    }
    let where_ = path
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "--dqn".into());
    let context = || format!("DQN settings ({where_} and --dqn flags)");
    // `--seed` is set on the result: a u64 over i64::MAX has no TOML integer.
    let mut cfg = DqnConfig::deserialize(toml::Value::Table(table)).with_context(context)?;
    cfg.seed = cli.seed;
    cfg.validate().with_context(context)?;
    Ok(cfg)
}

struct CliJob {
    agent: AgentKind,
    model: Option<PathBuf>,
    steps: u64,
}

fn main_job(cli: &Cli, root: &Path, model: Option<PathBuf>, train_only: bool) -> Result<()> {
    if cli.steps == 0 && cli.agent.trains() {
        bail!("--steps 0: a trained agent needs at least 1 training step");
    }
    if model.is_none() && cli.agent.trains() {
        check_train_envs(cli)?;
    }
    let spec = build_spec(
        cli,
        root,
        CliJob {
            agent: cli.agent,
            model,
            steps: cli.steps,
        },
    )?;
    run_spec(cli, root, spec, train_only)
}

/// `--profile`, `paper` with `--paper`.
fn profile(cli: &Cli) -> crate::run::Profile {
    match cli.profile {
        Some(p) => p,
        None if cli.paper => crate::run::Profile::Paper,
        None => crate::run::Profile::Default,
    }
}

fn build_spec(cli: &Cli, root: &Path, job: CliJob) -> Result<RunSpec> {
    use crate::agent::llm_policy::ReadMode;
    let profile = profile(cli);
    let paper = profile == crate::run::Profile::Paper;
    let llm_mode = cli.llm_mode.unwrap_or(if paper {
        ReadMode::Paper
    } else {
        ReadMode::Text
    });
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
        let trains = job.agent.trains() && job.model.is_none();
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
        eval_nets = cli.eval_nets.clone();
    }
    // Fail on a bad net name before anything starts.
    for n in train_net.iter().chain(&eval_nets) {
        Scenario::load(n, root)?;
    }
    let env = env_config(cli, root)?;
    let dqn = dqn_config(cli, root)?;
    let label = train_net
        .as_deref()
        .or(eval_nets.first().map(String::as_str))
        .map(net_label)
        .unwrap_or_default();
    let out = out_dir(cli, root, &label, job.agent.name());
    let envs = if job.agent.trains() && job.model.is_none() {
        cli.envs
    } else {
        1
    };
    Ok(RunSpec {
        profile,
        agent: job.agent,
        train_net: (job.agent.trains() && job.model.is_none())
            .then_some(train_net)
            .flatten(),
        eval_nets,
        steps: job.steps,
        episodes: cli.episodes.unwrap_or(match job.agent {
            AgentKind::Rl | AgentKind::Shaped | AgentKind::Llm => 100,
            AgentKind::Idle | AgentKind::Random => 10,
        }),
        seed: cli.seed,
        ego_start: cli.ego_start,
        checkpoint_every: cli.checkpoint_every,
        train_resets: cli.train_resets.unwrap_or(if paper {
            crate::agent::train::TrainResets::Seeded
        } else {
            crate::agent::train::TrainResets::Continue
        }),
        resume: cli.resume,
        model: job.model,
        out,
        env,
        dqn,
        backend: cli.backend,
        llm: cli.llm.as_deref().map(|s| llm_spec(cli, s)).transpose()?,
        llm_mode,
        llm_decoding: crate::llm::client::Decoding {
            seed: cli.seed,
            constraint: cli.llm_constraint,
            // The authors set no cap.
            max_tokens: if llm_mode == ReadMode::Paper { 0 } else { 8 },
            ..Default::default()
        },
        llm_concurrency: cli.llm_concurrency.unwrap_or(if paper { 0 } else { 4 }),
        llm_retries: cli.llm_retries,
        on_llm_error: cli.on_llm_error,
        llm_timeout_s: cli.llm_timeout,
        prompts: cli.prompts.clone().unwrap_or_else(|| root.join("prompts")),
        scheme: cli.scheme,
        llm_cache: cli.llm_cache.clone(),
        quiet: cli.quiet,
        gui: cli.gui,
        jobs: 1,
        envs,
        record_neighbours: cli.record.contains(&RecordKind::Neighbours),
    })
}

/// Most environments `eval --jobs` runs at once: each is a SUMO process; beyond it a typo.
const MAX_EVAL_JOBS: usize = 256;

/// `eval --jobs`: in range, and only where every worker can hold its own copy of the policy
/// and its own SUMO.
fn check_eval_jobs(cli: &Cli, jobs: usize) -> Result<()> {
    if !(1..=MAX_EVAL_JOBS).contains(&jobs) {
        bail!("--jobs {jobs}: expected 1 ..= {MAX_EVAL_JOBS} environments at once");
    }
    if jobs > 1 && cli.backend == crate::sim::Backend::Libsumo {
        bail!("--jobs {jobs} needs --backend traci: libsumo runs one simulation per process");
    }
    if jobs > 1 && cli.agent == AgentKind::Llm {
        bail!("--jobs {jobs}: the llm agent evaluates with one environment (its LLM statistics are per client); use --jobs 1");
    }
    if jobs > 1 && cli.gui {
        bail!("--jobs {jobs}: --gui opens one sumo-gui; use --jobs 1");
    }
    Ok(())
}

/// `--envs`: in range, and only where N environments can train at once (each its own SUMO
/// over TraCI, no LLM shaping, no GUI), with the step count in whole vector steps.
fn check_train_envs(cli: &Cli) -> Result<()> {
    let n = cli.envs;
    if !(1..=MAX_EVAL_JOBS).contains(&n) {
        bail!("--envs {n}: expected 1 ..= {MAX_EVAL_JOBS} environments at once");
    }
    if n == 1 {
        return Ok(());
    }
    if cli.backend == crate::sim::Backend::Libsumo {
        bail!("--envs {n} needs --backend traci: libsumo runs one simulation per process");
    }
    if cli.agent != AgentKind::Rl {
        bail!(
            "--envs {n}: the {} agent trains with one environment (its LLM scores one \
             transition stream); use --envs 1",
            cli.agent.name()
        );
    }
    if cli.gui {
        bail!("--envs {n}: --gui opens one sumo-gui; use --envs 1");
    }
    if !cli.steps.is_multiple_of(n as u64) {
        bail!(
            "--steps {} with --envs {n}: expected a multiple of {n} (each vector step adds one \
             transition per environment)",
            cli.steps
        );
    }
    Ok(())
}

/// `--llm`, with what `--llm-allow-insecure-key` allows.
fn llm_spec(cli: &Cli, s: &str) -> Result<crate::llm::client::LlmSpec> {
    let mut spec: crate::llm::client::LlmSpec = s.parse()?;
    spec.allow_insecure_key = cli.llm_allow_insecure_key;
    Ok(spec)
}

fn net_label(net: &str) -> String {
    Path::new(net)
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".sumocfg").to_owned())
        .unwrap_or_else(|| net.to_owned())
}

fn run_spec(cli: &Cli, root: &Path, spec: RunSpec, train_only: bool) -> Result<()> {
    let sumo = find_sumo(cli)?;
    if cli.resume && !spec.out.join(crate::agent::train::META_FILE).is_file() {
        bail!(
            "--resume: no checkpoint in {} (pass the run's --out DIR)",
            spec.out.display()
        );
    }
    if !cli.quiet {
        eprintln!(
            "{} agent{}, evaluating on {} ({} episodes each); SUMO {} at {}; results in {}",
            spec.agent.name(),
            spec.train_net
                .as_deref()
                .map(|n| format!(" trained {} steps on {n}", spec.steps))
                .unwrap_or_default(),
            spec.eval_nets.join(", "),
            spec.episodes,
            sumo.version,
            sumo.sumo().display(),
            spec.out.display()
        );
    }
    let summary = match run::execute(&sumo, root, &spec, train_only) {
        Ok(s) => s,
        Err(run::RunError::Train(
            crate::agent::train::TrainError::Shaper {
                detail,
                steps,
                checkpoint: Some(dir),
            }
            | crate::agent::train::TrainError::Simulation {
                detail,
                steps,
                checkpoint: Some(dir),
            },
        )) => {
            let args: Vec<String> = std::env::args().skip(1).collect();
            let mut again = args.join(" ");
            if !args.iter().any(|a| a == "--resume") {
                again.push_str(" --resume");
            }
            if !args.iter().any(|a| a == "--out" || a.starts_with("--out=")) {
                again.push_str(&format!(" --out {}", dir.display()));
            }
            bail!(
                "{detail}\nstopped at step {steps}; the checkpoint (and the LLM cache, if any) \
                 is saved in {}.\nResume with: sumo-llm-rl {again}",
                dir.display()
            );
        }
        Err(e) => return Err(e.into()),
    };
    // Pictures are a convenience: a failure to draw one is reported, the results stand.
    if let Err(e) = crate::report::write_run_report(&spec.out) {
        tracing::warn!(error = %e, "could not write the run's figures and report.html");
    }
    print!("{}", run::summary_table(&spec, &summary));
    println!(
        "SUMO {}; results in {}",
        sumo.version,
        summary.dir.display()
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

fn bench(cli: &Cli, root: &Path, nets: &[String], runs: u64, llm_steps: u64) -> Result<()> {
    let sumo = find_sumo(cli)?;
    let names: Vec<String> = if nets.is_empty() {
        scenario::available_nets(root)
    } else {
        nets.to_vec()
    };
    // The DQN's update rate is one of each net's rows (measured in that net's process).
    println!(
        "bench: SUMO {} at {}; each measurement {} times (seeds 0..{}), the best kept; \
         DQN 4-256-256-5, batch 64, candle on {} thread(s)",
        sumo.version,
        sumo.sumo().display(),
        runs.max(1),
        runs.max(1),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "?".into())
    );
    if let Some(llm) = &cli.llm {
        // With an LLM, only the LLM benchmark runs (the SUMO rows are measured without it).
        let spec = llm_spec(cli, llm)?;
        let model = spec.model.clone();
        let mut client = crate::llm::client::LlmClient::connect(
            spec,
            crate::llm::client::Decoding {
                constraint: cli.llm_constraint,
                ..Default::default()
            },
            std::time::Duration::from_secs_f64(cli.llm_timeout),
        )?;
        client.retry.retries = cli.llm_retries;
        let prompts = cli.prompts.clone().unwrap_or_else(|| root.join("prompts"));
        let net = names
            .first()
            .cloned()
            .unwrap_or_else(|| "highway-fast".into());
        let net = if nets.is_empty() {
            "highway-fast".into()
        } else {
            net
        };
        let scenario = Scenario::load(&net, root)?;
        let rows = crate::bench::bench_llm(
            &sumo,
            &scenario,
            &prompts,
            client,
            cli.llm_mode.unwrap_or_default(),
            llm_steps,
        )?;
        println!("{}", crate::bench::format_llm_table(&net, &model, &rows));
        return Ok(());
    }
    if cfg!(feature = "libsumo") && names.len() > 1 {
        // libsumo runs one scenario per process: one child per net.
        let exe = std::env::current_exe().context("locating our own binary")?;
        for n in &names {
            let mut cmd = std::process::Command::new(&exe);
            crate::traci::launcher::die_with_parent(&mut cmd);
            cmd.args(["bench", "--nets", n, "--runs", &runs.to_string()]);
            if let Some(h) = &cli.sumo_home {
                cmd.arg("--sumo-home").arg(h);
            }
            let status = cmd.status().context("running the bench of one net")?;
            if !status.success() {
                bail!("bench of {n} failed ({status})");
            }
        }
        return Ok(());
    }
    let mut backends = vec![crate::sim::Backend::Traci];
    if cfg!(feature = "libsumo") {
        backends.push(crate::sim::Backend::Libsumo);
    }
    for n in &names {
        let scenario = Scenario::load(n, root)?;
        let b = crate::bench::bench_net(&sumo, &scenario, runs.max(1), &backends)?;
        println!("{}", crate::bench::format_table(&b));
        bench_vector_rows(&sumo, &scenario, runs.max(1), b.bare.steps_per_s())?;
    }
    Ok(())
}

/// The vector environment's rows of one net (`bench::VEC_SIZES` environments).
fn bench_vector_rows(sumo: &SumoInstall, scenario: &Scenario, runs: u64, bare: f64) -> Result<()> {
    let rows = crate::bench::bench_vector(sumo, scenario, runs, &crate::bench::VEC_SIZES)?;
    println!("{}", crate::bench::format_vector_rows(bare, &rows));
    Ok(())
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

#[allow(clippy::too_many_arguments)]
fn sweep(
    cli: &Cli,
    root: &Path,
    config: &Path,
    jobs: Option<usize>,
    shard: Option<&str>,
    llm_url: Option<&str>,
    dry_run: bool,
    slurm: Option<(PathBuf, crate::sweep::slurm::SlurmOptions)>,
) -> Result<()> {
    use crate::sweep::{grid, runner};
    let mut file = grid::SweepFile::load(config)?;
    if let Some(u) = llm_url {
        file.set_llm_url(u);
    }
    let mut cells = file.cells(config)?;
    check_cell_flags(config, &cells)?;
    let total = cells.len();
    let out = cli.out.clone().unwrap_or_else(|| {
        file.sweep
            .out
            .clone()
            .map(|o| if o.is_absolute() { o } else { root.join(o) })
            .unwrap_or_else(|| root.join("runs").join(&file.sweep.name))
    });
    let exe = std::env::current_exe().context("locating our own binary")?;
    if let Some((script_path, mut o)) = slurm {
        o.job_name = format!("sumo-llm-rl-{}", file.sweep.name);
        let mut extra = Vec::new();
        if let Some(u) = llm_url {
            extra.extend(["--llm-url".to_string(), u.to_owned()]);
        }
        if let Some(h) = &cli.sumo_home {
            extra.extend(["--sumo-home".to_string(), absolute(h).display().to_string()]);
        }
        let (exe, root, config, out) = (
            absolute(&exe),
            absolute(root),
            absolute(config),
            absolute(&out),
        );
        let paths = crate::sweep::slurm::Paths {
            exe: &exe,
            root: &root,
            config: &config,
            out: &out,
        };
        let text = crate::sweep::slurm::script(paths, &extra, &o)?;
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        crate::fsutil::write_atomic(&script_path, text.as_bytes())
            .with_context(|| format!("writing {}", script_path.display()))?;
        println!(
            "wrote {} ({} cells in {} array tasks); submit with: sbatch {}\nthen: {} report {}/shard-*",
            script_path.display(),
            total,
            o.shards,
            script_path.display(),
            exe.display(),
            out.display()
        );
        return Ok(());
    }
    let mut lock_name = "sweep.lock".to_string();
    if let Some(s) = shard {
        let (k, n) = grid::parse_shard(s).map_err(anyhow::Error::msg)?;
        cells = grid::shard(cells, k, n);
        lock_name = format!("sweep-{k}-of-{n}.lock");
    }
    if dry_run {
        for c in &cells {
            let state = if runner::is_done(&out, c) {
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
        return Ok(());
    }
    let sumo = find_sumo(cli)?;
    let mut common_args = Vec::new();
    if let Some(h) = &sumo.home {
        common_args.extend(["--sumo-home".to_string(), absolute(h).display().to_string()]);
    }
    common_args.push("--no-provision".into());
    let jobs = jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if !cli.quiet {
        eprintln!(
            "sweep {}: {} cells ({} in the grid), {jobs} at a time; SUMO {}; results in {}",
            file.sweep.name,
            cells.len(),
            total,
            sumo.version,
            out.display()
        );
    }
    let opts = runner::RunOptions {
        exe,
        out: out.clone(),
        jobs,
        common_args,
        llm_cache: out.join("llm-cache.sqlite"),
        lock_name,
        quiet: cli.quiet,
    };
    let outcomes = runner::run(&cells, &opts)?;
    let json = serde_json::to_string_pretty(&outcomes).unwrap_or_default();
    let summary_name = match shard {
        Some(s) => format!("sweep-summary-{}.json", s.replace('/', "-of-")),
        None => "sweep-summary.json".into(),
    };
    crate::fsutil::write_atomic(&out.join(summary_name), json.as_bytes())
        .with_context(|| format!("writing the summary in {}", out.display()))?;
    print!("{}", crate::sweep::summary(&outcomes));
    let failed = outcomes.iter().filter(|o| o.status == "failed").count();
    if failed > 0 {
        bail!(
            "{failed} of {} cells failed (see above); rerun the same command to retry them",
            outcomes.len()
        );
    }
    if shard.is_none() {
        let dir = out.join("report");
        let r = crate::report::report(std::slice::from_ref(&out), &dir)?;
        println!(
            "report: {} configurations, tables and figures in {}",
            r.configurations,
            dir.display()
        );
    } else {
        println!(
            "shard results in {}; merge the shards with: sumo-llm-rl report DIR...",
            out.display()
        );
    }
    Ok(())
}

/// Parses each cell's flags as its `eval` child will and checks them, so a bad value in a
/// sweep's `args` fails the sweep before any cell starts, naming the cell.
fn check_cell_flags(config: &Path, cells: &[crate::sweep::grid::Cell]) -> Result<()> {
    for c in cells {
        let mut argv: Vec<String> = ["sumo-llm-rl", "eval", "--agent", &c.agent]
            .map(String::from)
            .into();
        argv.extend(["--episodes".into(), c.episodes.to_string()]);
        argv.extend(c.args.iter().cloned());
        let checked = Cli::try_parse_from(&argv)
            .map_err(|e| anyhow::anyhow!("{}", e.render()))
            .and_then(|cli| validate_flags(&cli));
        if let Err(e) = checked {
            bail!(
                "{}: cell {}: its args {:?}: {}",
                config.display(),
                c.name,
                c.args,
                e.to_string().trim()
            );
        }
    }
    Ok(())
}

fn import_sb3(cli: &Cli, model: &Path) -> Result<()> {
    let Some(out) = &cli.out else {
        bail!("import-sb3 needs --out DIR for the checkpoint");
    };
    let mode = cli.obs_mode.unwrap_or(ObsMode::Paper);
    let i = crate::agent::sb3::import(model, out, mode)?;
    println!(
        "imported {} (SB3 {}, {} steps): MLP 4-{}-5{}, observation mode {mode:?}; checkpoint in {}\n\
         evaluate with: sumo-llm-rl eval --model {} --eval-nets highway,highway-fast,merge",
        model.display(),
        i.sb3_version.as_deref().unwrap_or("?"),
        i.num_timesteps,
        i.hidden
            .iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join("-"),
        if i.has_target { "" } else { " (no target network in the zip)" },
        out.display(),
        out.display()
    );
    Ok(())
}

fn report(cli: &Cli, dirs: &[PathBuf]) -> Result<()> {
    // One directory: its report/ folder; several (shards): a report/ beside the first.
    let out = cli.out.clone().unwrap_or_else(|| match dirs {
        [one] => one.join("report"),
        _ => dirs[0]
            .parent()
            .map(|p| p.join("report"))
            .unwrap_or_else(|| PathBuf::from("report")),
    });
    let s = crate::report::report(dirs, &out)?;
    println!(
        "{} cells read ({} unfinished skipped), {} configurations; {} files in {}",
        s.cells_read,
        s.cells_unfinished,
        s.configurations,
        s.files_written.len(),
        out.display()
    );
    for f in &s.files_written {
        println!("  {}", f.display());
    }
    Ok(())
}

fn replay(
    cli: &Cli,
    root: &Path,
    run: &Path,
    episode: u64,
    from_step: u32,
    record_fcd: bool,
) -> Result<()> {
    let net = cli
        .net
        .clone()
        .context("replay needs --net: the evaluation net of the episode (eval/<net>/)")?;
    let opts = crate::replay::ReplayOptions {
        run: run.to_path_buf(),
        net,
        episode,
        gui: cli.gui,
        from_step,
        record_fcd,
    };
    let sumo = find_sumo(cli)?;
    let r = crate::replay::replay(&sumo, root, &opts)?;
    println!(
        "episode {episode} (seed {}): {} steps replayed, every one equal to the record; ended by {}",
        r.seed,
        r.steps,
        r.termination.map_or("nothing (cut short)", |t| t.name())
    );
    if let Some(f) = r.fcd {
        println!("FCD output: {}", f.display());
    }
    Ok(())
}

fn show(cli: &Cli, root: &Path, run: &Path, episode: u64, speedup: f64) -> Result<()> {
    let net = cli
        .net
        .clone()
        .context("show needs --net: the evaluation net of the episode (eval/<net>/)")?;
    if !(speedup.is_finite() && (0.01..=1000.0).contains(&speedup)) {
        bail!("--speedup {speedup}: expected a pace between 0.01 and 1000 times real time");
    }
    let sumo = find_sumo(cli)?;
    for f in crate::show::show(&sumo, root, run, &net, episode, speedup)? {
        println!("{}", f.display());
    }
    Ok(())
}
