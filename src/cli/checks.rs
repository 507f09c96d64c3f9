//! Checks of flag values clap cannot make (ranges, combinations), before anything is read or
//! started; each error names the flag, its value and what it accepts.

use anyhow::{bail, Result};

use super::args::{BenchArgs, Cli, Cmd, SweepArgs};
use super::values::{AgentKind, Backend};

/// Longest wait for one LLM answer: a server silent for a day is dead, and
/// `Duration::from_secs_f64` has no value for much longer waits.
pub const MAX_LLM_TIMEOUT_S: f64 = 86_400.0;
/// LLM requests in flight at once: each holds a worker thread and a server slot.
pub const MAX_LLM_IN_FLIGHT: usize = 1024;
/// Retries of one LLM request: the backoff caps at 30 s, so this is most of an hour.
pub const MAX_LLM_RETRIES: u32 = 100;
/// The largest seed: `config.toml`'s integers are signed 64-bit.
pub const MAX_SEED: u64 = i64::MAX as u64;
/// Most environments `eval --jobs` runs at once: each is a SUMO process; beyond it a typo.
const MAX_EVAL_JOBS: usize = 256;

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
    if cli.llm_in_flight > MAX_LLM_IN_FLIGHT {
        bail!(
            "--llm-in-flight {}: expected 0 ..= {MAX_LLM_IN_FLIGHT} requests in flight",
            cli.llm_in_flight
        );
    }
    let most = crate::agent::dqn::MAX_STEP_COUNT;
    for (flag, n) in [
        ("--steps", cli.steps),
        ("--checkpoint-every", cli.checkpoint_every),
    ] {
        if n > most {
            bail!("{flag} {n}: expected at most {most} environment steps");
        }
    }
    // Seeds are written to config.toml, whose integers are signed 64-bit.
    if cli.seed > MAX_SEED {
        bail!("--seed {}: expected 0 ..= {MAX_SEED}", cli.seed);
    }
    if cli.llm_retries > MAX_LLM_RETRIES {
        bail!(
            "--llm-retries {}: expected 0 ..= {MAX_LLM_RETRIES}",
            cli.llm_retries
        );
    }
    match &cli.command {
        Some(Cmd::Sweep(s)) => check_sweep_counts(s),
        Some(Cmd::Bench(b)) => check_bench(b),
        _ => Ok(()),
    }
}

/// Most policy steps or episodes a benchmark row may ask for: a day of LLM calls at 0.3 s.
const MAX_BENCH_COUNT: u64 = 300_000;

fn check_bench(b: &BenchArgs) -> Result<()> {
    for (flag, n) in [
        ("--runs", b.runs),
        ("--llm-steps", b.llm_steps),
        ("--llm-episodes", b.llm_episodes),
    ] {
        if !(1..=MAX_BENCH_COUNT).contains(&n) {
            bail!("bench {flag} {n}: expected 1 ..= {MAX_BENCH_COUNT}");
        }
    }
    let ms = b.standin_latency_ms;
    if !(ms.is_finite() && (0.0..=60_000.0).contains(&ms)) {
        bail!("bench --standin-latency-ms {ms}: expected 0 ..= 60000 milliseconds");
    }
    if !(1..=MAX_LLM_IN_FLIGHT).contains(&b.standin_slots) {
        bail!(
            "bench --standin-slots {}: expected 1 ..= {MAX_LLM_IN_FLIGHT}",
            b.standin_slots
        );
    }
    Ok(())
}

/// Cells a sweep runs at once, shards and CPUs per Slurm task: each cell is a thread, a
/// process and a SUMO, so beyond this is a typo.
const MAX_SWEEP_JOBS: usize = 256;

fn check_sweep_counts(s: &SweepArgs) -> Result<()> {
    for (flag, n, most) in [
        ("--jobs", s.jobs.unwrap_or(1), MAX_SWEEP_JOBS),
        ("--shards", s.shards, 100_000),
        ("--slurm-cpus", s.slurm_cpus, MAX_SWEEP_JOBS),
    ] {
        if !(1..=most).contains(&n) {
            bail!("sweep {flag} {n}: expected 1 ..= {most}");
        }
    }
    Ok(())
}

/// `eval --jobs`: in range, and only where every worker can hold its own copy of the policy
/// and its own SUMO.
pub fn check_eval_jobs(cli: &Cli, jobs: usize) -> Result<()> {
    if !(1..=MAX_EVAL_JOBS).contains(&jobs) {
        bail!("--jobs {jobs}: expected 1 ..= {MAX_EVAL_JOBS} environments at once");
    }
    if jobs > 1 && cli.backend == Backend::Libsumo {
        bail!("--jobs {jobs} needs --backend traci: libsumo runs one simulation per process");
    }
    if jobs > 1 && cli.gui {
        bail!("--jobs {jobs}: --gui opens one sumo-gui; use --jobs 1");
    }
    Ok(())
}

/// `--envs`: in range, and only where N environments can train at once (each its own SUMO
/// over TraCI, no GUI), with the step count in whole vector steps.
pub fn check_train_envs(cli: &Cli) -> Result<()> {
    let n = cli.envs;
    if !(1..=MAX_EVAL_JOBS).contains(&n) {
        bail!("--envs {n}: expected 1 ..= {MAX_EVAL_JOBS} environments at once");
    }
    if n == 1 {
        return Ok(());
    }
    if !matches!(cli.agent, AgentKind::Rl | AgentKind::Shaped) {
        bail!(
            "--envs {n}: the {} agent does not train; --envs is for rl and shaped",
            crate::run::AgentKind::from(cli.agent).name()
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
