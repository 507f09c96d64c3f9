//! The flags and subcommands, as clap parses them; what they mean is mapped onto the
//! library's option structs in the sibling modules.

// The doc comments here are clap's help text, where `<net>` is a placeholder, not HTML.
#![allow(rustdoc::invalid_html_tags)]

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use super::values::{
    AgentKind, Backend, Constraint, LlmDecoding, ObsMode, OnLlmError, Profile, ReadMode,
    RecordKind, Scheme, StartKind, TrainResets,
};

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
    /// Agent: `rl` trains a DQN on --net and evaluates it; `idle`, `random` and `sumo` only
    /// evaluate.
    #[arg(long, global = true, value_enum, default_value_t = AgentKind::Rl)]
    pub agent: AgentKind,
    /// The paper's protocol: train on highway-fast, evaluate on highway, highway-fast, merge,
    /// with `--profile paper`.
    #[arg(long, global = true)]
    pub paper: bool,
    /// Defaults for the flags where ours differ from the paper: `paper` gives the paper's
    /// (observation, training resets, LLM reading and decoding); explicit flags win.
    #[arg(long, global = true, value_enum)]
    pub profile: Option<Profile>,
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
    /// DQN hyperparameters (TOML, keys of DqnConfig); default: configs/dqn.toml (ours),
    /// configs/paper/dqn.toml under --profile paper.
    #[arg(long, global = true, value_name = "FILE")]
    pub dqn_config: Option<PathBuf>,
    /// Override one DQN hyperparameter, e.g. `--dqn learning_rate=5e-4` (repeatable).
    #[arg(long = "dqn", global = true, value_name = "KEY=VALUE")]
    pub dqn_overrides: Vec<String>,
    /// The simulator backend: `traci` (SUMO as a child over TCP; default) or `libsumo` (SUMO
    /// in this process; needs a build with `--features libsumo`).
    #[arg(long, global = true, value_enum, default_value_t = Backend::Traci)]
    pub backend: Backend,
    /// The LLM of the llm agent: `ollama:MODEL[@URL]` (default URL http://127.0.0.1:11434) or
    /// `openai:MODEL@URL` (API key from $SUMO_LLM_RL_API_KEY).
    #[arg(long, global = true, value_name = "SPEC")]
    pub llm: Option<String>,
    /// How LLM answers are read: `paper` (the authors': the whole answer as one number, no
    /// token cap; the paper profile's), `text` (lenient: the first number; default) or
    /// `logprobs`.
    #[arg(long, global = true, value_enum)]
    pub llm_mode: Option<ReadMode>,
    /// Send $SUMO_LLM_RL_API_KEY even over plain http to a host other than this machine
    /// (by default the key goes only to https URLs and loopback hosts).
    #[arg(long, global = true)]
    pub llm_allow_insecure_key: bool,
    /// Send LLM requests through this proxy (http://HOST:PORT). Without it, requests that
    /// carry $SUMO_LLM_RL_API_KEY ignore HTTP_PROXY/ALL_PROXY; with the key, a plain-http URL
    /// goes only through a loopback proxy.
    #[arg(long, global = true, value_name = "URL")]
    pub llm_proxy: Option<String>,
    /// Seconds to wait for one LLM answer.
    #[arg(long, global = true, default_value_t = 60.0)]
    pub llm_timeout: f64,
    /// LLM scoring requests in flight at once (shaped agent): the most a stretch of training
    /// steps sends before it waits for their scores, which it does before the next gradient
    /// step. Results do not depend on it (the replay buffer at every gradient step is
    /// sequential scoring's); cap it at what the server serves at once. 0 scores each step
    /// before the next, in this thread.
    #[arg(long, global = true, value_name = "N", default_value_t = 16)]
    pub llm_in_flight: usize,
    /// How the LLM decodes: `deterministic` (temperature 0 and --seed, answers cached and
    /// reused; default) or `sampled` (the authors' `ollama.generate(model, prompt)`: no
    /// temperature or seed sent, the model's own sampling defaults, a fresh sample per call,
    /// the cache not read; the paper profile's).
    #[arg(long, global = true, value_enum)]
    pub llm_decoding: Option<LlmDecoding>,
    /// Retries of an LLM request after a connection error, a timeout, HTTP 429 or 5xx
    /// (exponential backoff from 0.5 s).
    #[arg(long, global = true, default_value_t = 3)]
    pub llm_retries: u32,
    /// When an LLM request still fails after its retries: `stop` the run (training saves its
    /// checkpoint first; resume with --resume) or use the `fallback` answer (IDLE, score 0),
    /// counted in the metrics.
    #[arg(long, global = true, value_enum, default_value_t = OnLlmError::Stop)]
    pub on_llm_error: OnLlmError,
    /// Constrain the LLM's answers: `none` (the paper's), `json-schema` (an integer in range;
    /// Ollama and OpenAI-compatible servers) or `grammar` (GBNF; llama.cpp server).
    #[arg(long, global = true, value_enum, default_value_t = Constraint::None)]
    pub llm_constraint: Constraint,
    /// The LLM answer cache (SQLite, safe to share between runs); default `<out>/llm-cache.sqlite`.
    #[arg(long, global = true, value_name = "FILE")]
    pub llm_cache: Option<PathBuf>,
    /// Answer every LLM request from the cache and never call the server: a prompt the cache
    /// lacks stops the run. Replays a run bit for bit from the answers it received (not with
    /// sampled decoding, whose answers are not read back).
    #[arg(long, global = true)]
    pub llm_cache_only: bool,
    /// Shaping scheme of the shaped agent.
    #[arg(long, global = true, value_enum, default_value_t = Scheme::Dense)]
    pub scheme: Scheme,
    /// Directory with the prompt templates action.txt and shaping.txt (default: prompts/).
    #[arg(long, global = true, value_name = "DIR")]
    pub prompts: Option<PathBuf>,
    /// Save a checkpoint every N training steps (and at the end; 0: at the end only).
    #[arg(long, global = true, default_value_t = 5_000)]
    pub checkpoint_every: u64,
    /// How training episodes start: `seeded` fresh warmed-up traffic per episode (default;
    /// highway-env's behaviour) or `continue` the running traffic (faster, but it trains on
    /// traffic unlike evaluation's).
    #[arg(long, global = true, value_enum)]
    pub train_resets: Option<TrainResets>,
    /// Environments (SUMOs) to train on at once, Stable-Baselines3's `n_envs`: one
    /// transition per environment per vector step, `train_freq` counted in vector steps.
    /// The rl and shaped agents; with libsumo, each environment in a worker process of its
    /// own. Default 1 (no vector).
    #[arg(long, global = true, value_name = "N", default_value_t = 1)]
    pub envs: usize,
    /// Environments (SUMOs) evaluating at once after training (no subcommand; `eval` has its
    /// own --jobs); every episode's results are those of --jobs 1. TraCI only.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub jobs: usize,
    /// Skip evaluating IDLE, random and SUMO's driver beside the agent (they are computed
    /// once per net, episodes, SUMO version and environment settings, and kept in the
    /// baseline cache).
    #[arg(long, global = true)]
    pub no_baselines: bool,
    /// Where the baselines are kept for reuse (default: baseline-cache/ in --out; without
    /// --out, runs/baseline-cache/ in the checkout, beside the default run directories).
    #[arg(long, global = true, value_name = "DIR")]
    pub baseline_cache: Option<PathBuf>,
    /// Continue training from the checkpoint in --out.
    #[arg(long, global = true)]
    pub resume: bool,
    /// Train into an --out that already holds a checkpoint or results, replacing them
    /// (without it such a training is refused).
    #[arg(long, global = true, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Environment settings (TOML); default: configs/env.toml (ours), configs/paper/env.toml
    /// under --profile paper.
    #[arg(long, global = true, value_name = "FILE")]
    pub env_config: Option<PathBuf>,
    /// Override the observation mode of the environment settings.
    #[arg(long, global = true, value_enum)]
    pub obs_mode: Option<ObsMode>,
    /// Background traffic: multiply every flow's demand (SUMO's --scale), 0 < x <= 4.
    #[arg(long, global = true, value_name = "X", allow_negative_numbers = true)]
    pub demand_scale: Option<f64>,
    /// Background traffic: share of trucks, 0 ..= 1 (default: the net's own, 15 %).
    #[arg(long, global = true, value_name = "P", allow_negative_numbers = true)]
    pub truck_share: Option<f64>,
    /// Background traffic: Krauss sigma (driver imperfection) of every background type, 0 ..= 1.
    #[arg(long, global = true, value_name = "S", allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Background traffic: multiply the spread of desired speeds, 0 ..= 4 (0: all alike).
    #[arg(long, global = true, value_name = "K", allow_negative_numbers = true)]
    pub speed_spread: Option<f64>,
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
        /// --jobs 1 (episode i seeded with i whichever runs it). TraCI only.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Turn a Stable-Baselines3 DQN model (a `model.save()` zip, e.g. the paper's own trained
    /// in highway-env) into our checkpoint in --out, for `eval --model`.
    ImportSb3 {
        /// The SB3 model zip.
        model: PathBuf,
    },
    /// A scenario brought from elsewhere: `init` proposes and writes its ego file from the
    /// network and the demand, `check` validates one (fields, permissions, speeds, demand).
    Scenario {
        #[command(subcommand)]
        action: ScenarioCmd,
    },
    /// Network files: rebuild the committed .net.xml from their plain-XML sources.
    Nets {
        #[command(subcommand)]
        action: NetsCmd,
    },
    /// Speed of bare SUMO against our TraCI client and the environment, per net.
    Bench(BenchArgs),
    /// Run a grid of cells from a sweep file (e.g. configs/paper.toml) headless, in
    /// parallel and resumably; the same command continues a killed sweep.
    Sweep(SweepArgs),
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
    /// A simulator worker of a libsumo vector (started by the vector itself; speaks JSON
    /// lines on stdin and stdout).
    #[command(hide = true)]
    SimWorker,
    /// Install the pinned SUMO into the project's .venv if it is not there yet (what tests
    /// and CI use, whatever else is on PATH).
    Provision,
}

// The flags of `bench`. No doc comment: clap would take it for the subcommand's about.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Nets to measure (comma-separated); default: all in sumo_nets/.
    #[arg(long, value_delimiter = ',')]
    pub nets: Vec<String>,
    /// Seeds (runs) per measurement.
    #[arg(long, default_value_t = 3)]
    pub runs: u64,
    /// Policy steps of each training in the LLM benchmark (which runs when --llm is given:
    /// shaped training, sequential against requests in flight and --envs 2, 4, 8, and
    /// LLM-only evaluation at --jobs 1, 2, 4, 8). `--llm standin` benchmarks against a loopback
    /// stand-in of a batching GPU server (see --standin-latency-ms and --standin-slots).
    #[arg(long, default_value_t = 320)]
    pub llm_steps: u64,
    /// Episodes of each LLM-only evaluation row of the LLM benchmark.
    #[arg(long, default_value_t = 16)]
    pub llm_episodes: u64,
    /// `--llm standin`: milliseconds the stand-in takes per request.
    #[arg(long, default_value_t = 200.0)]
    pub standin_latency_ms: f64,
    /// `--llm standin`: requests the stand-in serves at once (the rest wait for a slot).
    #[arg(long, default_value_t = 32)]
    pub standin_slots: usize,
    /// Time the Python package instead (`python/bench.py` under this interpreter, which
    /// must have the package installed): its environment against the crate's, and SB3's
    /// DQN through it against a plain Python TraCI environment, on the first of --nets.
    #[arg(long, value_name = "PYTHON")]
    pub python: Option<PathBuf>,
}

// The flags of `sweep` (no doc comment, as for `BenchArgs`).
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The sweep file.
    pub config: PathBuf,
    /// Cells running at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only the K-th of N disjoint parts of the grid, e.g. 2/4.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Replace the URL of every LLM in the grid (e.g. another host's Ollama).
    #[arg(long, value_name = "URL")]
    pub llm_url: Option<String>,
    /// List the cells and exit.
    #[arg(long)]
    pub dry_run: bool,
    /// Write an sbatch job-array script (one task per shard) instead of running.
    #[arg(long, value_name = "FILE")]
    pub emit_slurm: Option<PathBuf>,
    /// Shards (array tasks) of the Slurm script.
    #[arg(long, default_value_t = 4)]
    pub shards: usize,
    /// CPUs per array task (also its --jobs).
    #[arg(long, default_value_t = 2)]
    pub slurm_cpus: usize,
    /// Memory per array task.
    #[arg(long, default_value = "8G")]
    pub slurm_mem: String,
    /// Time limit per array task.
    #[arg(long, default_value = "24:00:00")]
    pub slurm_time: String,
    #[arg(long)]
    pub slurm_partition: Option<String>,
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

#[derive(Debug, Subcommand)]
pub enum ScenarioCmd {
    /// Propose an ego file for a .sumocfg (main start, ramp start and [merge] where an on-ramp
    /// joins, goal, target speeds within the road's limit), write it beside the .sumocfg as
    /// NAME.ego.toml, say why, and check it.
    Init {
        /// The .sumocfg (or .cfg), or a name in sumo_nets/.
        sumocfg: String,
        /// Replace an existing ego file.
        #[arg(long)]
        force: bool,
    },
    /// An OpenStreetMap extract (.osm, .osm.xml, .pbf) to a scenario in --out (default: a
    /// folder beside the file, named after it): netconvert with SUMO's OSM type map and ramp
    /// guessing, flows from every entry edge, the shipped nets' vehicle types, a .sumocfg, and
    /// the ego file `init` proposes.
    FromOsm {
        /// The OpenStreetMap file.
        osm: PathBuf,
        /// Keep every road open to cars, not only motorways and trunk roads with their links.
        #[arg(long)]
        all_roads: bool,
        /// Replace a scenario already written there.
        #[arg(long)]
        force: bool,
    },
    /// Check a scenario's ego file against its network and demand (with --steps and
    /// --train-resets: whether the demand lasts the training); exits non-zero on an error.
    Check {
        /// The .sumocfg (or .cfg), or a name in sumo_nets/.
        sumocfg: String,
    },
}
