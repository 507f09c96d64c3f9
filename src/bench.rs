//! The `bench` subcommand: SUMO's own speed against our client and the environment, per net,
//! as a table.
//!
//! Every measurement simulates the same interval: one episode after the warm-up, for the same
//! seeds. Bare SUMO is timed as `sumo --end warmup+duration` minus `sumo --end warmup`, which
//! cancels loading the network and the warm-up itself. Rates are SUMO steps per second
//! (a policy step is 1 s = 10 SUMO steps on highway and merge, 5 on highway-fast).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use crate::agent::llm_policy::ReadMode;
use crate::agent::{Policy, RandomPolicy};
use crate::env::{Env, EnvConfig, EnvError, Observation, StartKind};
use crate::llm::client::{Constraint, LlmClient, LlmError};
use crate::llm::prompt::Template;
use crate::provision::{Discovery, ProvisionError, SumoInstall};
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::traci::{launch_options, TraciSim};
use crate::sim::SimError;

/// Times of the environment's resets, seconds each.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ResetCosts {
    /// A reset with a seed: restart, warm-up, insert.
    pub seeded: f64,
    /// Continuing the running traffic: remove and re-insert the ego.
    pub continued: f64,
    /// Bare SUMO's time for one episode's simulation.
    pub episode_sim: f64,
}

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
    pub constraint: Constraint,
    pub timeout_s: f64,
    pub retries: u32,
    /// The directory with `shaping.txt`.
    pub prompts: PathBuf,
    pub mode: ReadMode,
    /// Policy steps of each training.
    pub steps: u64,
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

fn run_llm(sumo: &SumoInstall, root: &Path, net: &str, llm: &LlmBench) -> Result<(), BenchError> {
    let mut spec: crate::llm::client::LlmSpec = llm.spec.parse()?;
    spec.allow_insecure_key = llm.allow_insecure_key;
    let model = spec.model.clone();
    let decoding = crate::llm::client::Decoding {
        constraint: llm.constraint,
        ..Default::default()
    };
    let timeout = std::time::Duration::from_secs_f64(llm.timeout_s);
    let mut client = LlmClient::connect(spec, decoding, timeout)?;
    client.retry.retries = llm.retries;
    let scenario = Scenario::load(net, root)?;
    let rows = bench_llm(sumo, &scenario, &llm.prompts, client, llm.mode, llm.steps)?;
    println!("{}", format_llm_table(net, &model, &rows));
    Ok(())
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
        let rows = bench_vector(sumo, &scenario, runs, &VEC_SIZES)?;
        println!("{}", format_vector_rows(b.bare.steps_per_s(), &rows));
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

/// Seconds bare SUMO spends simulating from 0 to `end`: its own account (simulated time over
/// its real-time factor), which leaves out process start-up and loading the network; the
/// wall time of the whole process if it prints none.
fn bare_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seed: u64,
    end: f64,
) -> Result<f64, BenchError> {
    let mut opts = launch_options(sumo, &scenario.sumocfg, false);
    opts.seed = seed;
    let mut cmd = Command::new(&opts.binary);
    crate::traci::launcher::die_with_parent(&mut cmd);
    let t = Instant::now();
    let out = cmd
        .args(opts.args())
        .envs(opts.env.iter().map(|(k, v)| (k, v)))
        .arg("--end")
        .arg(format!("{end}"))
        .args(["--duration-log.disable", "false", "--verbose", "true"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map_err(|e| BenchError::Bare(e.to_string()))?;
    let wall = t.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(BenchError::Bare(format!(
            "{} exited with {}",
            opts.binary.display(),
            out.status
        )));
    }
    Ok(simulation_seconds(&String::from_utf8_lossy(&out.stdout), end).unwrap_or(wall))
}

/// The simulation loop's seconds from SUMO's `Real time factor: X` line.
fn simulation_seconds(report: &str, end: f64) -> Option<f64> {
    let rtf: f64 = report
        .lines()
        .find_map(|l| l.trim().strip_prefix("Real time factor:"))?
        .trim()
        .parse()
        .ok()?;
    (rtf.is_finite() && rtf > 0.0).then(|| end / rtf)
}

/// The best (fastest) of repeated timings: this kind of machine slows down by up to 2x
/// from one run to the next, and the noise only ever adds time.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Best {
    pub steps: u64,
    pub seconds: f64,
}

impl Best {
    fn add(&mut self, steps: u64, seconds: f64) {
        if steps > 0 && (self.steps == 0 || seconds / (steps as f64) < self.per_step()) {
            *self = Best { steps, seconds };
        }
    }

    fn per_step(&self) -> f64 {
        self.seconds / self.steps.max(1) as f64
    }

    pub fn steps_per_s(&self) -> f64 {
        if self.seconds > 0.0 {
            self.steps as f64 / self.seconds
        } else {
            0.0
        }
    }
}

/// One backend's rows of a net.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BackendBench {
    pub backend: String,
    /// SUMO alone in the backend: the warmed-up traffic without the ego, advanced over the
    /// whole interval in one call.
    pub alone: Best,
    /// The environment with random actions, resets excluded; SUMO steps.
    pub env: Best,
    /// DQN training end to end (env, acting, replay, gradient steps, continued resets).
    pub train: Best,
    /// The same with the gradient steps overlapped with the simulation (`overlap`).
    pub train_overlap: Best,
    pub resets: ResetCosts,
}

/// Everything measured on one net.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NetBench {
    pub net: String,
    /// SUMO steps per policy step.
    pub substeps: u32,
    pub bare: Best,
    pub updates_per_s: f64,
    pub backends: Vec<BackendBench>,
}

/// Policy steps (1 s each) of each end-to-end training measurement. Bare SUMO and the
/// environment cover the same simulated interval, from the end of the warm-up: traffic grows
/// denser over a scenario's first minutes, and SUMO's step cost with it, so every rate is
/// taken over the same stretch of traffic.
const TRAIN_STEPS: u64 = 500;

/// The stretch of simulated time every measurement of a net covers: from the end of the
/// warm-up, `TRAIN_STEPS` seconds.
#[derive(Debug, Clone, Copy)]
struct Interval {
    warm: f64,
    end: f64,
    /// SUMO's step length, seconds.
    dt: f64,
    /// SUMO steps from `warm` to `end`.
    sim_steps: u64,
}

impl Interval {
    fn of(scenario: &Scenario) -> Interval {
        let warm = scenario.ego.episode.warmup_s;
        let span = TRAIN_STEPS as f64;
        let dt = scenario.step_length;
        Interval {
            warm,
            end: warm + span,
            dt,
            sim_steps: (span / dt).round() as u64,
        }
    }
}

/// The fastest resets of one backend seen so far, seconds (infinite: none yet).
#[derive(Debug, Clone, Copy)]
struct FastestResets {
    seeded: f64,
    continued: f64,
}

/// Runs every measurement of one net `reps` times, interleaved (bare SUMO, then each backend),
/// and keeps the best of each.
pub fn bench_net(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    backends: &[crate::sim::Backend],
) -> Result<NetBench, BenchError> {
    let iv = Interval::of(scenario);
    let mut out = NetBench {
        net: scenario.name.clone(),
        substeps: scenario.substeps_per_second(),
        updates_per_s: dqn_updates_per_s(300)?,
        ..NetBench::default()
    };
    let mut envs = Vec::new();
    for &b in backends {
        let sim = crate::sim::start(b, sumo, &scenario.sumocfg, 0, false)?;
        envs.push(Env::new(
            sim,
            scenario.clone(),
            EnvConfig::default(),
            StartKind::Main,
        )?);
        out.backends.push(BackendBench {
            backend: b.name().to_owned(),
            ..BackendBench::default()
        });
    }
    let (mut bare_full, mut bare_base) = (Best::default(), Best::default());
    let none_yet = FastestResets {
        seeded: f64::INFINITY,
        continued: f64::INFINITY,
    };
    let mut resets = vec![none_yet; envs.len()];
    for seed in 0..reps.max(1) {
        bare_full.add(1, bare_run(sumo, scenario, seed, iv.end)?);
        bare_base.add(1, bare_run(sumo, scenario, seed, iv.warm)?);
        for (k, env) in envs.iter_mut().enumerate() {
            measure_backend(env, &mut out.backends[k], &mut resets[k], seed, iv)?;
        }
    }
    out.bare = Best {
        steps: iv.sim_steps,
        seconds: (bare_full.seconds - bare_base.seconds).max(1e-9),
    };
    let episode_sim = out.bare.seconds * scenario.ego.episode.duration_s / TRAIN_STEPS as f64;
    for (b, r) in out.backends.iter_mut().zip(&resets) {
        b.resets = ResetCosts {
            seeded: r.seeded,
            continued: if r.continued.is_finite() {
                r.continued
            } else {
                0.0
            },
            episode_sim,
        };
    }
    Ok(out)
}

/// One repetition of a backend's rows with `seed`: SUMO alone over the interval, a seeded
/// reset, the environment with random actions, DQN training without and with overlap.
fn measure_backend(
    env: &mut Env,
    b: &mut BackendBench,
    resets: &mut FastestResets,
    seed: u64,
    iv: Interval,
) -> Result<(), BenchError> {
    env.load_traffic(seed)?;
    let t = Instant::now();
    env.sim_mut().run_until(iv.end)?;
    b.alone.add(iv.sim_steps, t.elapsed().as_secs_f64());
    let t = Instant::now();
    let info = env.reset(seed)?;
    resets.seeded = resets.seeded.min(t.elapsed().as_secs_f64());
    let (steps, secs, continued) = random_steps(env, info.observation, seed, iv)?;
    b.env.add(steps, secs);
    if let Some(c) = continued {
        resets.continued = resets.continued.min(c);
    }
    for overlap in [false, true] {
        let (steps, secs) = time_training(env, seed, overlap, iv, &b.backend)?;
        if overlap {
            b.train_overlap.add(steps, secs);
        } else {
            b.train.add(steps, secs);
        }
    }
    Ok(())
}

/// The environment with random actions up to the interval's end: SUMO steps, seconds in
/// `step` (resets excluded) and the mean time of a continued reset, if any happened.
fn random_steps(
    env: &mut Env,
    first: Observation,
    seed: u64,
    iv: Interval,
) -> Result<(u64, f64, Option<f64>), BenchError> {
    let mut policy = RandomPolicy::new(seed);
    policy.begin_episode(seed);
    let mut obs = first;
    let (mut steps, mut secs) = (0u64, 0.0);
    let (mut cont_s, mut conts) = (0.0, 0u32);
    while env.sim_mut().time() < iv.end {
        let a = policy
            .act(&obs)
            .map_err(|e| BenchError::Run(e.to_string()))?;
        let before = env.sim_mut().time();
        let t = Instant::now();
        let o = env.step(a)?;
        secs += t.elapsed().as_secs_f64();
        steps += ((env.sim_mut().time() - before) / iv.dt).round() as u64;
        obs = o.observation;
        if o.done.is_some() {
            let t = Instant::now();
            obs = env.reset_continue()?.observation;
            cont_s += t.elapsed().as_secs_f64();
            conts += 1;
        }
    }
    let continued = (conts > 0).then(|| cont_s / f64::from(conts));
    Ok((steps, secs, continued))
}

/// End-to-end DQN training for `TRAIN_STEPS`: the paper's hyperparameters, learning from the
/// start so that every 4 environment steps carry 4 gradient steps, as in the bulk of a run;
/// in SB3's order, or with the gradient steps overlapped with the simulation. SUMO steps
/// from the end of the seed's warm-up (the adapter's first reset) and seconds.
fn time_training(
    env: &mut Env,
    seed: u64,
    overlap: bool,
    iv: Interval,
    backend: &str,
) -> Result<(u64, f64), BenchError> {
    let cfg = crate::agent::dqn::DqnConfig {
        learning_starts: 64,
        overlap,
        ..Default::default()
    };
    let mut dqn = crate::agent::dqn::Dqn::new(cfg).map_err(|e| BenchError::Run(e.to_string()))?;
    let mut adapter = crate::agent::train::EnvAdapter::new(env, seed);
    let t = Instant::now();
    crate::agent::train::train(
        &mut dqn,
        &mut adapter,
        TRAIN_STEPS,
        None,
        &indicatif::ProgressBar::hidden(),
    )
    .map_err(|e| BenchError::Run(format!("training on {backend}: {e}")))?;
    let secs = t.elapsed().as_secs_f64();
    let steps = ((env.sim_mut().time() - iv.warm) / iv.dt).round().max(0.0) as u64;
    Ok((steps, secs))
}

/// One net's measurements as a Markdown table, rates as SUMO steps per second and as a ratio
/// to bare SUMO, then the resets.
pub fn format_table(b: &NetBench) -> String {
    let mut out = format!(
        "\n### {}\n\n| measurement | SUMO steps/s | x bare sumo |\n|---|---:|---:|\n",
        b.net
    );
    let bare = b.bare.steps_per_s();
    for (label, rate) in rate_rows(b) {
        let ratio = if bare > 0.0 {
            format!("{:.2}", rate / bare)
        } else {
            "-".into()
        };
        out.push_str(&format!("| {label} | {rate:.0} | {ratio} |\n"));
    }
    out.push('\n');
    for be in &b.backends {
        out.push_str(&reset_line(be));
    }
    out
}

/// The table's rows: label and SUMO steps per second.
fn rate_rows(b: &NetBench) -> Vec<(String, f64)> {
    let mut rows = vec![(
        format!("bare sumo (no client), {} steps", b.bare.steps),
        b.bare.steps_per_s(),
    )];
    for be in &b.backends {
        rows.push((
            format!(
                "sumo alone in the {} backend (no ego, one call for the interval)",
                be.backend
            ),
            be.alone.steps_per_s(),
        ));
    }
    for be in &b.backends {
        rows.push((
            format!("env ({}), random actions, resets excluded", be.backend),
            be.env.steps_per_s(),
        ));
    }
    // One gradient step per policy step (4 every 4 environment steps).
    rows.push((
        format!(
            "DQN gradient updates alone: {:.0}/s, one per policy step of {} SUMO steps",
            b.updates_per_s, b.substeps
        ),
        b.updates_per_s * f64::from(b.substeps),
    ));
    for be in &b.backends {
        rows.push((
            format!("DQN training end to end ({})", be.backend),
            be.train.steps_per_s(),
        ));
        rows.push((
            format!(
                "DQN training end to end ({}), gradient steps overlapped (`--dqn overlap=true`)",
                be.backend
            ),
            be.train_overlap.steps_per_s(),
        ));
    }
    rows
}

/// A backend's reset times, each also as a share of one episode's bare simulation.
fn reset_line(be: &BackendBench) -> String {
    let c = &be.resets;
    let pct = |x: f64| {
        if c.episode_sim > 0.0 {
            format!("{:.0} %", 100.0 * x / c.episode_sim)
        } else {
            "-".into()
        }
    };
    format!(
        "reset ({}): with a seed (restart, warm-up) {:.1} ms ({} of one episode's bare \
         simulation, {:.1} ms), continuing the traffic {:.1} ms ({})\n",
        be.backend,
        1e3 * c.seeded,
        pct(c.seeded),
        1e3 * c.episode_sim,
        1e3 * c.continued,
        pct(c.continued),
    )
}

/// DQN gradient updates per second (batch 64, the paper's network), without SUMO.
pub fn dqn_updates_per_s(n: u32) -> Result<f64, BenchError> {
    use crate::agent::dqn::{Dqn, DqnConfig};
    let mut dqn = Dqn::new(DqnConfig::default()).map_err(|e| BenchError::Run(e.to_string()))?;
    for i in 0..2_000u32 {
        let f = i as f32;
        dqn.record(
            [20.0 + f % 10.0, 10.0, 5.0, 1.0],
            (i % 5) as usize,
            0.5,
            [21.0, 9.0, 5.0, 1.0],
            i % 40 == 0,
        );
    }
    let t = Instant::now();
    for _ in 0..n {
        dqn.train_step()
            .map_err(|e| BenchError::Run(e.to_string()))?;
    }
    Ok(f64::from(n) / t.elapsed().as_secs_f64())
}

/// One configuration of the LLM-shaped training benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LlmBenchRow {
    pub setup: String,
    pub steps: u64,
    pub wall_s: f64,
    pub requests: u64,
    pub calls: u64,
    /// Time training was blocked waiting for answers.
    pub wait_s: f64,
}

/// How one shaped training of [`bench_llm`] asks its LLM.
struct Scoring<'a> {
    client: &'a LlmClient,
    template: &'a Template,
    mode: ReadMode,
    /// Requests in flight (0: sequential).
    workers: usize,
    /// The answer cache, if any.
    cache: Option<&'a Path>,
}

/// Shaped training against RL-only training for `steps` policy steps on `scenario`, with the
/// LLM `client`: sequential and concurrent scoring, without a cache, with a fresh cache and
/// with the cache the previous run filled.
pub fn bench_llm(
    sumo: &SumoInstall,
    scenario: &Scenario,
    prompts: &Path,
    client: LlmClient,
    mode: ReadMode,
    steps: u64,
) -> Result<Vec<LlmBenchRow>, BenchError> {
    use crate::llm::prompt::PromptKind;

    let other = |e: &dyn std::fmt::Display| BenchError::Run(e.to_string());
    let template = Template::load(PromptKind::Shaping, prompts).map_err(|e| other(&e))?;
    let sim = TraciSim::for_scenario(sumo, &scenario.sumocfg, 0, false)?;
    let mut env = Env::new(
        Box::new(sim),
        scenario.clone(),
        EnvConfig::default(),
        StartKind::default(),
    )?;
    // The first reset of a seed warms the traffic up; keep it out of every timing.
    env.reset(0)?;
    let cache_dir = tempfile::tempdir().map_err(|e| other(&e))?;
    let cache_path = cache_dir.path().join("bench-cache.sqlite");
    // (label, concurrency, cache); None concurrency = RL-only.
    let setups: [(&str, Option<usize>, bool); 5] = [
        ("RL-only (no LLM)", None, false),
        ("shaped, no cache, sequential", Some(0), false),
        ("shaped, no cache, 4 in flight", Some(4), false),
        ("shaped, fresh cache, 4 in flight", Some(4), true),
        (
            "shaped, cache of the previous run, 4 in flight",
            Some(4),
            true,
        ),
    ];
    let mut rows = Vec::new();
    for (label, concurrency, cached) in setups {
        let scoring = concurrency.map(|workers| Scoring {
            client: &client,
            template: &template,
            mode,
            workers,
            cache: cached.then_some(cache_path.as_path()),
        });
        let mut row = llm_setup_run(&mut env, scoring, steps)?;
        label.clone_into(&mut row.setup);
        rows.push(row);
    }
    Ok(rows)
}

/// One row of [`bench_llm`]: a training of `steps` policy steps, RL-only without `scoring`;
/// its `setup` is left for the caller to name.
fn llm_setup_run(
    env: &mut Env,
    scoring: Option<Scoring>,
    steps: u64,
) -> Result<LlmBenchRow, BenchError> {
    use crate::agent::dqn::{Dqn, DqnConfig};
    use crate::agent::llm_scorer::LlmScorer;
    use crate::agent::shaping::{LlmShaper, Scheme};
    use crate::agent::train::{self, EnvAdapter, Shaper};
    use crate::llm::cached::{CachedLlm, OnLlmError};

    let other = |e: &dyn std::fmt::Display| BenchError::Run(e.to_string());
    let cfg = DqnConfig {
        learning_starts: 64,
        ..Default::default()
    };
    let mut dqn = Dqn::new(cfg).map_err(|e| other(&e))?;
    let mut adapter = EnvAdapter::new(env, 0);
    let bar = indicatif::ProgressBar::hidden();
    let t = Instant::now();
    let (requests, calls, wait_s) = match scoring {
        None => {
            train::train(&mut dqn, &mut adapter, steps, None, &bar).map_err(|e| other(&e))?;
            (0, 0, 0.0)
        }
        Some(sc) => {
            let cache = match sc.cache {
                Some(p) => Some(crate::llm::cache::AnswerCache::open(p).map_err(|e| other(&e))?),
                None => None,
            };
            let llm = CachedLlm::new(sc.client.clone(), cache).with_workers(sc.workers);
            let mut scorer = LlmScorer::new(llm, sc.template.clone(), sc.mode, OnLlmError::Stop);
            let mut shaper = LlmShaper::new(&mut scorer, Scheme::Dense, sc.workers);
            let shaper = Some(&mut shaper as &mut dyn Shaper);
            train::train_shaped(&mut dqn, &mut adapter, shaper, steps, None, &bar)
                .map_err(|e| other(&e))?;
            let s = scorer.llm.stats.report();
            (s.requests, s.calls, s.wait_s)
        }
    };
    Ok(LlmBenchRow {
        setup: String::new(),
        steps,
        wall_s: t.elapsed().as_secs_f64(),
        requests,
        calls,
        wait_s,
    })
}

/// The LLM benchmark as a Markdown table, wall time relative to the RL-only run.
pub fn format_llm_table(net: &str, model: &str, rows: &[LlmBenchRow]) -> String {
    let base = rows.first().map_or(0.0, |r| r.wall_s);
    let mut out = format!(
        "\n### shaped training on {net} with {model}\n\n\
         | setup | policy steps | wall s | x RL-only | LLM requests | LLM calls | calls per step | waiting for the LLM |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for r in rows {
        let ratio = if base > 0.0 { r.wall_s / base } else { 0.0 };
        let per_step = r.calls as f64 / r.steps.max(1) as f64;
        let share = if r.wall_s > 0.0 {
            100.0 * r.wait_s / r.wall_s
        } else {
            0.0
        };
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.2} | {} | {} | {:.3} | {:.1} s ({:.0} %) |\n",
            r.setup, r.steps, r.wall_s, ratio, r.requests, r.calls, per_step, r.wait_s, share
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn sumo_performance_report_gives_simulation_seconds() {
        let r = "Performance:\n Duration: 2.17s\n Real time factor: 299.539\n UPS: 335657.6\n";
        let s = super::simulation_seconds(r, 650.0).unwrap();
        assert!((s - 650.0 / 299.539).abs() < 1e-9);
        assert_eq!(super::simulation_seconds("Duration: 1s", 650.0), None);
        assert_eq!(
            super::simulation_seconds(" Real time factor: inf", 650.0),
            None
        );
    }
}

/// The vector environment's rate with `n` environments.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct VecRate {
    pub n: usize,
    /// SUMO steps of all environments together per second of wall time.
    pub best: Best,
}

/// Environments in the vector rows of `bench`.
pub const VEC_SIZES: [usize; 3] = [1, 2, 4];

/// The vector environment (TraCI, one SUMO and one thread per environment) at each size in
/// `sizes`, `reps` times, the best kept: random actions over the same stretch as the other
/// rows (every environment simulates the `TRAIN_STEPS` seconds after its warm-up), resets
/// excluded (the vector steps in which an episode ended and its environment reset are left
/// out of both the time and the step count; later episodes continue the traffic, or start
/// fresh traffic where it has no gap for the ego).
pub fn bench_vector(
    sumo: &SumoInstall,
    scenario: &Scenario,
    reps: u64,
    sizes: &[usize],
) -> Result<Vec<VecRate>, BenchError> {
    let mut out: Vec<VecRate> = sizes
        .iter()
        .map(|&n| VecRate {
            n,
            best: Best::default(),
        })
        .collect();
    for rep in 0..reps.max(1) {
        for r in &mut out {
            let (steps, secs) = vector_run(sumo, scenario, r.n, rep)?;
            r.best.add(steps, secs);
        }
    }
    Ok(out)
}

/// One timed run of [`bench_vector`]: SUMO steps and seconds, resets excluded.
fn vector_run(
    sumo: &SumoInstall,
    scenario: &Scenario,
    n: usize,
    seed: u64,
) -> Result<(u64, f64), BenchError> {
    use crate::env::vector::{self, EpisodeStart, VecEnvSpec};
    let spec = VecEnvSpec {
        backend: crate::sim::Backend::Traci,
        sumo: sumo.clone(),
        scenario: scenario.clone(),
        cfg: EnvConfig::default(),
        start: StartKind::Main,
        log: None,
    };
    let plan = Box::new(move |i: usize, k: u64| {
        let s = seed + i as u64 + k * n as u64;
        match k {
            0 => EpisodeStart::Seed(s),
            _ => EpisodeStart::ContinueOr(s),
        }
    });
    let mut v = vector::launch(spec, n, seed)?.with_starts(plan);
    let mut obs: Vec<_> = v.reset()?.into_iter().map(|r| r.observation).collect();
    let mut policies: Vec<RandomPolicy> = (0..n)
        .map(|i| RandomPolicy::new(seed * 1000 + i as u64))
        .collect();
    let per_step = u64::from(scenario.substeps_per_second());
    let (mut steps, mut secs) = (0u64, 0.0);
    for _ in 0..TRAIN_STEPS {
        let actions = policies
            .iter_mut()
            .zip(&obs)
            .map(|(p, o)| p.act(o).map_err(|e| BenchError::Run(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let t = Instant::now();
        let out = v.step(&actions)?;
        let dt = t.elapsed().as_secs_f64();
        obs = out.observations;
        if out.infos.iter().all(|i| i.reset.is_none()) {
            // Every environment advanced one policy step and none reset.
            steps += per_step * n as u64;
            secs += dt;
        }
    }
    Ok((steps, secs))
}

/// The vector rows of one net's table: each size's rate, as a ratio to bare SUMO (`bare`,
/// SUMO steps/s) and its scaling, the N-environment rate over N times the one-environment
/// rate.
pub fn format_vector_rows(bare: f64, rows: &[VecRate]) -> String {
    let one = rows.iter().find(|r| r.n == 1).map(|r| r.best.steps_per_s());
    let mut out = String::from(
        "\n| vector env (traci), random actions, resets excluded | SUMO steps/s (all envs) | x bare sumo | scaling: rate / (N x rate at N = 1) |\n|---|---:|---:|---:|\n",
    );
    for r in rows {
        let rate = r.best.steps_per_s();
        let x_bare = if bare > 0.0 {
            format!("{:.2}", rate / bare)
        } else {
            "-".into()
        };
        let scaling = match one {
            Some(o) if o > 0.0 => format!("{:.2}", rate / (r.n as f64 * o)),
            _ => "-".into(),
        };
        out.push_str(&format!(
            "| N = {} | {rate:.0} | {x_bare} | {scaling} |\n",
            r.n
        ));
    }
    out
}

/// One row of `python/bench.py`: what was measured, on which net, and the value.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct PythonRow {
    pub net: String,
    pub measurement: String,
    pub value: f64,
}

/// Runs `python/bench.py` under `python` on `net` (`runs` random episodes for the
/// environment rows, 1000 x `runs` steps for each SB3 loop) and reads its JSON rows.
pub fn python_rows(
    python: &Path,
    root: &Path,
    sumo: &SumoInstall,
    net: &str,
    runs: u64,
) -> Result<Vec<PythonRow>, BenchError> {
    let script = root.join("python").join("bench.py");
    let mut cmd = Command::new(python);
    crate::traci::launcher::die_with_parent(&mut cmd);
    cmd.arg(&script)
        .args(["--net", net, "--episodes", &runs.to_string()])
        .args(["--sb3-steps", &(1000 * runs).to_string()]);
    if let Some(home) = &sumo.home {
        cmd.env("SUMO_HOME", home);
    }
    let out = cmd.stderr(Stdio::piped()).output().map_err(|e| {
        BenchError::Run(format!(
            "cannot run {} {}: {e}",
            python.display(),
            script.display()
        ))
    })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect();
        return Err(BenchError::Run(format!(
            "{} {} failed ({}); is the package installed there (pip install ./python)?\n{}",
            python.display(),
            script.display(),
            out.status,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        )));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        // SUMO's Python `traci` prints its connection retries on stdout too.
        .filter(|l| l.trim_start().starts_with('{'))
        .map(|l| {
            serde_json::from_str(l).map_err(|e| {
                BenchError::Run(format!("{}: not a bench row: {e}: {l}", script.display()))
            })
        })
        .collect()
}

/// The Python package's rows as a Markdown table.
pub fn format_python_rows(rows: &[PythonRow]) -> String {
    let mut out = String::from("| Python package | net | value |\n|---|---|---:|\n");
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.2} |\n",
            r.measurement, r.net, r.value
        ));
    }
    out
}
