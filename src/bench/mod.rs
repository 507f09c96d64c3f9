//! The `bench` subcommand: what it measures and how, printed as Markdown tables. The parts:
//! `sumo` (per net: bare SUMO against our client, the environment, its resets and DQN
//! training), `vector` (the vector environment at several sizes), `llm` (shaped training and
//! LLM-only evaluation against an LLM server, or `standin`, a loopback stand-in for a batching
//! GPU server) and `python` (the Python package's rows).
//!
//! Every SUMO measurement simulates the same interval: one episode after the warm-up, for the
//! same seeds. Bare SUMO is timed as `sumo --end warmup+duration` minus `sumo --end warmup`,
//! which cancels loading the network and the warm-up itself. Rates are SUMO steps per second
//! (a policy step is 1 s = 10 SUMO steps on highway and merge, 5 on highway-fast).

use std::path::PathBuf;
use std::process::Command;

use crate::agent::llm_policy::ReadMode;
use crate::env::EnvError;
use crate::llm::client::{Constraint, LlmError};
use crate::provision::{Discovery, ProvisionError, SumoInstall};
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::SimError;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Llm(#[from] LlmError),
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    #[error("finding SUMO")]
    FindSumo(#[source] ProvisionError),
    #[error("bare sumo run failed: {0}")]
    Bare(String),
    #[error("locating our own binary")]
    Exe(#[source] std::io::Error),
    #[error("running the bench of one net")]
    Spawn(#[source] std::io::Error),
    #[error("bench of {net} failed ({status})")]
    Child {
        net: String,
        status: std::process::ExitStatus,
    },
    /// Anything else a measurement ran into (the agent, the learner, the LLM).
    #[error("{0}")]
    Run(String),
}

/// What `bench` measures.
#[derive(Debug, Clone)]
pub enum Measure {
    /// One table per net: bare SUMO, each backend built in, the DQN, the vector environment.
    Nets,
    /// Shaped training against RL-only with an LLM, on the first net (default highway-fast).
    Llm(LlmBench),
    /// The Python package's rows (`python/bench.py` under this interpreter), on the first net.
    Python(PathBuf),
}

/// The LLM of [`Measure::Llm`] and how it is asked.
#[derive(Debug, Clone)]
pub struct LlmBench {
    /// `ollama:MODEL[@URL]` or `openai:MODEL@URL`, parsed once the header is printed.
    pub spec: String,
    pub allow_insecure_key: bool,
    pub proxy: Option<String>,
    pub constraint: Constraint,
    pub timeout_s: f64,
    pub retries: u32,
    /// The directory with `shaping.txt`.
    pub prompts: PathBuf,
    pub mode: ReadMode,
    /// Policy steps of each training.
    pub steps: u64,
    /// Episodes of each LLM-only evaluation row.
    pub episodes: u64,
    /// With `spec` `standin`: the stand-in's latency per request and requests served at once.
    pub standin_latency: std::time::Duration,
    pub standin_slots: usize,
}

/// Everything the `bench` command takes.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub root: PathBuf,
    pub sumo: Discovery,
    /// Nets to measure; empty: every net in `sumo_nets/`.
    pub nets: Vec<String>,
    /// Seeds (runs) per measurement.
    pub runs: u64,
    pub measure: Measure,
}

/// The `bench` command: what `opts.measure` asks for, printed as Markdown tables.
pub fn run(opts: &BenchOptions) -> Result<(), BenchError> {
    let sumo = opts.sumo.find().map_err(BenchError::FindSumo)?;
    let first_net = opts.nets.first().map_or("highway-fast", String::as_str);
    match &opts.measure {
        Measure::Python(python) => {
            let rows = python_rows(python, &opts.root, &sumo, first_net, opts.runs)?;
            print!("{}", format_python_rows(&rows));
            Ok(())
        }
        // With an LLM, only the LLM benchmark runs (the SUMO rows are measured without it).
        Measure::Llm(llm) => {
            print_header(&sumo, opts.runs);
            run_llm(&sumo, &opts.root, first_net, llm)
        }
        Measure::Nets => {
            print_header(&sumo, opts.runs);
            run_nets(&sumo, opts)
        }
    }
}

fn print_header(sumo: &SumoInstall, runs: u64) {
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
}

/// Every net's table and vector rows; with libsumo built in, one child process per net,
/// since libsumo runs one scenario per process.
fn run_nets(sumo: &SumoInstall, opts: &BenchOptions) -> Result<(), BenchError> {
    let names = if opts.nets.is_empty() {
        crate::scenario::available_nets(&opts.root)
    } else {
        opts.nets.clone()
    };
    if cfg!(feature = "libsumo") && names.len() > 1 {
        return run_children(&names, opts);
    }
    let mut backends = vec![crate::sim::Backend::Traci];
    if cfg!(feature = "libsumo") {
        backends.push(crate::sim::Backend::Libsumo);
    }
    let runs = opts.runs.max(1);
    for n in &names {
        let scenario = Scenario::load(n, &opts.root)?;
        let b = bench_net(sumo, &scenario, runs, &backends)?;
        println!("{}", format_table(&b));
        for &backend in &backends {
            let rows = bench_vector(sumo, &scenario, runs, &VEC_SIZES, backend)?;
            println!(
                "{}",
                format_vector_rows(b.bare.steps_per_s(), &rows, backend)
            );
        }
    }
    Ok(())
}

/// `bench --nets NET` of this binary for each net in turn.
fn run_children(names: &[String], opts: &BenchOptions) -> Result<(), BenchError> {
    let exe = std::env::current_exe().map_err(BenchError::Exe)?;
    for n in names {
        let mut cmd = Command::new(&exe);
        crate::traci::launcher::die_with_parent(&mut cmd);
        cmd.args(["bench", "--nets", n, "--runs", &opts.runs.to_string()]);
        if let Some(h) = &opts.sumo.sumo_home_flag {
            cmd.arg("--sumo-home").arg(h);
        }
        let status = cmd.status().map_err(BenchError::Spawn)?;
        if !status.success() {
            return Err(BenchError::Child {
                net: n.clone(),
                status,
            });
        }
    }
    Ok(())
}

mod llm;
mod python;
pub mod standin;
mod sumo;
mod vector;

use llm::run_llm;

pub use llm::{
    bench_llm, bench_llm_eval, format_eval_table, format_llm_table, LlmBenchRow, LlmEvalRow,
};
pub use python::{format_python_rows, python_rows, PythonRow};
pub use sumo::{
    bench_net, dqn_updates_per_s, format_table, BackendBench, Best, NetBench, ResetCosts,
};
pub use vector::{bench_vector, format_vector_rows, VecRate, VEC_SIZES};
