//! The commands whose work is a library call plus what the terminal shows of it: training
//! and evaluation runs (their header, summary and resume hint), importing an SB3 model, the
//! report, replaying and showing an episode, rebuilding the nets.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::args::Cli;
use super::checks::{check_eval_jobs, check_train_envs};
use super::find_sumo;
use super::spec::{build_spec, CliJob};
use crate::agent::train::TrainError;
use crate::env::ObsMode;
use crate::provision::SumoInstall;
use crate::run::{self, AgentKind, RunSpec};
use crate::scenario;

/// No subcommand (train, then evaluate) or `train` (`train_only`).
pub fn train(cli: &Cli, root: &Path, train_only: bool) -> Result<()> {
    let agent = AgentKind::from(cli.agent);
    if cli.steps == 0 && agent.trains() {
        bail!("--steps 0: a trained agent needs at least 1 training step");
    }
    check_train_envs(cli)?;
    check_eval_jobs(cli, cli.jobs)?;
    let job = CliJob {
        agent,
        model: None,
        steps: cli.steps,
    };
    let mut spec = build_spec(cli, root, job)?;
    spec.jobs = cli.jobs;
    run_spec(cli, root, spec, train_only)
}

/// `eval`: a trained `model`, or an agent that needs none, on `jobs` environments at once.
pub fn eval(cli: &Cli, root: &Path, model: Option<&Path>, jobs: usize) -> Result<()> {
    let agent = AgentKind::from(cli.agent);
    if model.is_none() && agent.trains() {
        bail!("eval needs --model PATH for a trained agent (or --agent idle|random|llm)");
    }
    check_eval_jobs(cli, jobs)?;
    let job = CliJob {
        agent,
        model: model.map(Path::to_path_buf),
        steps: 0,
    };
    let mut spec = build_spec(cli, root, job)?;
    spec.jobs = jobs;
    run_spec(cli, root, spec, false)
}

fn run_spec(cli: &Cli, root: &Path, spec: RunSpec, train_only: bool) -> Result<()> {
    let sumo = find_sumo(cli)?;
    if !cli.quiet {
        print_header(&spec, &sumo);
    }
    let summary = match run::execute(&sumo, root, &spec, train_only) {
        Ok(s) => s,
        Err(run::RunError::Train(
            TrainError::Shaper {
                detail,
                steps,
                checkpoint: Some(dir),
            }
            | TrainError::Simulation {
                detail,
                steps,
                checkpoint: Some(dir),
            },
        )) => return Err(stopped(&detail, steps, &dir)),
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

fn print_header(spec: &RunSpec, sumo: &SumoInstall) {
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

/// A training stopped by its LLM or its simulation after saving a checkpoint in `dir`: the
/// error says how to resume, this process's own command line with `--resume` (and `--out`).
fn stopped(detail: &str, steps: u64, dir: &Path) -> anyhow::Error {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::anyhow!(
        "{detail}\nstopped at step {steps}; the checkpoint (and the LLM cache, if any) \
         is saved in {}.\nResume with: sumo-llm-rl {}",
        dir.display(),
        resume_command(&args, dir)
    )
}

/// `args` made a resume of the checkpoint in `dir`: `--resume` added, `--overwrite` (which
/// conflicts with it, and would replace the checkpoint) dropped, `--out` added if missing.
fn resume_command(args: &[String], dir: &Path) -> String {
    let mut again: Vec<String> = args
        .iter()
        .filter(|a| a.as_str() != "--overwrite")
        .cloned()
        .collect();
    if !again.iter().any(|a| a == "--resume") {
        again.push("--resume".into());
    }
    if !again
        .iter()
        .any(|a| a == "--out" || a.starts_with("--out="))
    {
        again.push("--out".into());
        again.push(dir.display().to_string());
    }
    again.join(" ")
}

/// `nets build [--check]`.
pub fn nets_build(cli: &Cli, root: &Path, check: bool) -> Result<()> {
    let sumo = find_sumo(cli)?;
    Ok(scenario::rebuild_nets(
        &sumo.netconvert(),
        &sumo.version,
        root,
        check,
    )?)
}

/// `import-sb3 MODEL`: the SB3 zip as our checkpoint in `--out`.
pub fn import_sb3(cli: &Cli, model: &Path) -> Result<()> {
    let Some(out) = &cli.out else {
        bail!("import-sb3 needs --out DIR for the checkpoint");
    };
    let mode = cli.obs_mode.map_or(ObsMode::Paper, ObsMode::from);
    let intent = if cli.overwrite {
        run::dir::Intent::Overwrite
    } else {
        run::dir::Intent::New
    };
    let dir = run::dir::RunDir::open(out)?;
    dir.claim(run::dir::Command::ImportSb3, "rl", intent)?;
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

/// `report DIR...`: the tables and figures of sweep results.
pub fn report(cli: &Cli, dirs: &[PathBuf]) -> Result<()> {
    // One directory: its report/ folder; several (shards): a report/ beside the first.
    let out = cli.out.clone().unwrap_or_else(|| match dirs {
        [one] => one.join("report"),
        _ => dirs[0]
            .parent()
            .map_or_else(|| PathBuf::from("report"), |p| p.join("report")),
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

/// `replay`: one evaluation episode re-simulated and checked against its record.
pub fn replay(cli: &Cli, root: &Path, opts: crate::replay::ReplayOptions) -> Result<()> {
    let sumo = find_sumo(cli)?;
    let r = crate::replay::replay(&sumo, root, &opts)?;
    println!(
        "episode {} (seed {}): {} steps replayed, every one equal to the record; ended by {}",
        opts.episode,
        r.seed,
        r.steps,
        r.termination.map_or("nothing (cut short)", |t| t.name())
    );
    if let Some(f) = r.fcd {
        println!("FCD output: {}", f.display());
    }
    Ok(())
}

/// `show`: the figures of one evaluation episode.
pub fn show(cli: &Cli, root: &Path, run: &Path, episode: u64, speedup: f64) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_resume_command_drops_overwrite_and_names_the_directory() {
        let args = |a: &str| a.split(' ').map(String::from).collect::<Vec<_>>();
        let d = Path::new("runs/x");
        assert_eq!(
            resume_command(&args("--net merge --overwrite --steps 9"), d),
            "--net merge --steps 9 --resume --out runs/x"
        );
        assert_eq!(
            resume_command(&args("train --out runs/y --resume"), d),
            "train --out runs/y --resume"
        );
    }
}
