//! The flags of `sweep`, `bench` and `replay` mapped onto those commands' option structs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Parser;

use super::args::{BenchArgs, Cli, SweepArgs};
use super::checks::validate_flags;
use super::discovery;
use super::spec::prompts_dir;
use crate::bench::{BenchOptions, LlmBench, Measure};
use crate::sweep::command::{Mode, SweepOptions};
use crate::sweep::grid::Cell;
use crate::sweep::slurm::SlurmOptions;

pub fn sweep(cli: &Cli, root: &Path, s: &SweepArgs) -> SweepOptions {
    let mode = match &s.emit_slurm {
        Some(script) => Mode::EmitSlurm {
            script: script.clone(),
            options: SlurmOptions {
                shards: s.shards,
                cpus: s.slurm_cpus,
                mem: s.slurm_mem.clone(),
                time: s.slurm_time.clone(),
                partition: s.slurm_partition.clone(),
                job_name: String::new(),
            },
        },
        None if s.dry_run => Mode::DryRun,
        None => Mode::Run,
    };
    SweepOptions {
        config: s.config.clone(),
        root: root.to_path_buf(),
        out: cli.out.clone(),
        jobs: s.jobs,
        shard: s.shard.clone(),
        llm_url: s.llm_url.clone(),
        mode,
        sumo: discovery(cli),
        quiet: cli.quiet,
        check_cell: check_cell_flags,
        report: sweep_report,
        baseline_cache: cli.baseline_cache.clone(),
    }
}

/// A whole sweep's report, once its cells finished.
fn sweep_report(results: &Path, dir: &Path) -> std::result::Result<String, String> {
    let r = crate::report::report(&[results.to_path_buf()], dir).map_err(|e| e.to_string())?;
    Ok(format!(
        "{} configurations, tables and figures in {}",
        r.configurations,
        dir.display()
    ))
}

/// The flags the sweep runner gives every cell itself, with the grid field that sets each:
/// in a grid's `args` they would repeat the runner's (every cell failing) or point a cell at
/// other nets than the ones whose results the runner collects.
const RUNNER_FLAGS: [(&str, &str); 14] = [
    ("--agent", "the group's `family` or `agents`"),
    ("--seed", "the grid's `seeds`"),
    ("--episodes", "the grid's `episodes`"),
    ("--net", "the grid's `train_net` and `eval_nets`"),
    ("--eval-nets", "the grid's `eval_nets`"),
    (
        "--paper",
        "`args = [\"--profile\", \"paper\"]` with the paper's nets in the grid",
    ),
    ("--steps", "the group's `steps`"),
    ("--llm", "the group's `llms`"),
    ("--scheme", "the group's `schemes`"),
    ("--out", "the sweep's `out`"),
    ("--model", "(the runner evaluates the cell's own training)"),
    ("--resume", "(the runner resumes a cell by itself)"),
    (
        "--overwrite",
        "(the runner restarts a cell's unfinished training by itself)",
    ),
    (
        "--llm-cache",
        "(the runner shares one cache in the sweep's directory)",
    ),
];

/// Parses a cell's flags as its children will (the runner's own flags, then the grid's
/// `args`: the `train` child's where the cell trains, and the `eval` child's) and checks
/// them as those runs do, DQN and environment settings and `--envs` against the steps
/// included, so a bad value in a sweep's `args` fails the sweep before any cell starts.
fn check_cell_flags(c: &Cell) -> std::result::Result<(), String> {
    for a in &c.args {
        let flag = a.split_once('=').map_or(a.as_str(), |(f, _)| f);
        if let Some((f, instead)) = RUNNER_FLAGS.iter().find(|(f, _)| *f == flag) {
            return Err(format!(
                "{f} is set by the sweep runner for every cell; use {instead} instead"
            ));
        }
    }
    let base = |command: &str| -> Vec<String> {
        let mut argv: Vec<String> = ["sumo-llm-rl", command, "--agent", &c.agent]
            .map(String::from)
            .into();
        argv.extend(["--seed".into(), c.seed.to_string(), "--quiet".into()]);
        argv
    };
    if let (Some(steps), Some(net), true) = (c.train_steps, &c.train_net, c.trains()) {
        let mut argv = base("train");
        argv.extend([
            "--net".into(),
            net.clone(),
            "--steps".into(),
            steps.to_string(),
        ]);
        argv.extend(c.args.iter().cloned());
        check_child(&argv, true).map_err(|e| format!("as its training would run: {e}"))?;
    }
    let mut argv = base("eval");
    argv.extend(["--episodes".into(), c.episodes.to_string()]);
    argv.extend(c.args.iter().cloned());
    check_child(&argv, false)
}

/// One child's command line, parsed and checked as that command checks it.
fn check_child(argv: &[String], trains: bool) -> std::result::Result<(), String> {
    let cli = Cli::try_parse_from(argv).map_err(|e| e.render().to_string())?;
    validate_flags(&cli).map_err(|e| e.to_string())?;
    if trains {
        super::checks::check_train_envs(&cli).map_err(|e| e.to_string())?;
    }
    let root = crate::provision::project_root();
    super::spec::check_settings(&cli, &root).map_err(|e| format!("{e:#}"))
}

pub fn bench(cli: &Cli, root: &Path, b: &BenchArgs) -> BenchOptions {
    let measure = match (&b.python, &cli.llm) {
        (Some(python), _) => Measure::Python(python.clone()),
        (None, Some(spec)) => Measure::Llm(LlmBench {
            spec: spec.clone(),
            allow_insecure_key: cli.llm_allow_insecure_key,
            proxy: cli.llm_proxy.clone(),
            constraint: cli.llm_constraint.into(),
            timeout_s: cli.llm_timeout,
            retries: cli.llm_retries,
            prompts: prompts_dir(cli, root),
            mode: cli.llm_mode.map(Into::into).unwrap_or_default(),
            steps: b.llm_steps,
            episodes: b.llm_episodes,
            standin_latency: std::time::Duration::from_secs_f64(b.standin_latency_ms / 1e3),
            standin_slots: b.standin_slots,
        }),
        (None, None) => Measure::Nets,
    };
    BenchOptions {
        root: root.to_path_buf(),
        sumo: discovery(cli),
        nets: b.nets.clone(),
        runs: b.runs,
        measure,
    }
}

pub fn replay(
    cli: &Cli,
    run: &Path,
    episode: u64,
    from_step: u32,
    record_fcd: bool,
) -> Result<crate::replay::ReplayOptions> {
    let net = cli
        .net
        .clone()
        .context("replay needs --net: the evaluation net of the episode (eval/<net>/)")?;
    Ok(crate::replay::ReplayOptions {
        run: PathBuf::from(run),
        net,
        episode,
        gui: cli.gui,
        from_step,
        record_fcd,
    })
}
