//! The command line: flags and subcommands (`args`) and their values (`values`), checked
//! (`checks`) and mapped onto the library's option structs (`spec`, `options`), then one call
//! per command; the binary's error edge (`anyhow`).

mod args;
mod checks;
mod commands;
mod options;
mod scenario;
mod spec;
pub mod values;

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;

pub use args::{BenchArgs, Cli, Cmd, NetsCmd, ScenarioCmd, SweepArgs};
pub use checks::{validate_flags, MAX_LLM_IN_FLIGHT, MAX_LLM_RETRIES, MAX_LLM_TIMEOUT_S};
pub use values::RecordKind;

use crate::provision::{self, Discovery, SumoInstall};

pub fn main() -> ExitCode {
    crate::agent::dqn::init_threads();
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
    // Colour codes only where a terminal shows them, not in a piped log.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs the command `cli` names (no command: train, then evaluate).
pub fn run(cli: Cli) -> Result<()> {
    let root = provision::project_root();
    validate_flags(&cli)?;
    match &cli.command {
        None => commands::train(&cli, &root, false),
        Some(Cmd::Train) => commands::train(&cli, &root, true),
        Some(Cmd::Eval { model, jobs }) => commands::eval(&cli, &root, model.as_deref(), *jobs),
        Some(Cmd::Sweep(s)) => Ok(crate::sweep::command::run(&options::sweep(&cli, &root, s))?),
        Some(Cmd::Bench(b)) => Ok(crate::bench::run(&options::bench(&cli, &root, b))?),
        Some(Cmd::Report { dirs }) => commands::report(&cli, dirs),
        Some(Cmd::ImportSb3 { model }) => commands::import_sb3(&cli, model),
        Some(Cmd::Show {
            run,
            episode,
            speedup,
        }) => commands::show(&cli, &root, run, *episode, *speedup),
        Some(Cmd::Replay {
            run,
            episode,
            from_step,
            record_fcd,
        }) => {
            let opts = options::replay(&cli, run, *episode, *from_step, *record_fcd)?;
            commands::replay(&cli, &root, opts)
        }
        Some(Cmd::SimWorker) => crate::env::remote::serve().context("simulator worker"),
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
        }) => commands::nets_build(&cli, &root, *check),
        Some(Cmd::Scenario {
            action: ScenarioCmd::Init { sumocfg, force },
        }) => scenario::init(&cli, &root, sumocfg, *force),
        Some(Cmd::Scenario {
            action: ScenarioCmd::Check { sumocfg },
        }) => scenario::check(&cli, &root, sumocfg),
        Some(Cmd::Scenario {
            action:
                ScenarioCmd::FromOsm {
                    osm,
                    all_roads,
                    force,
                },
        }) => scenario::from_osm(&cli, &root, osm, *all_roads, *force),
    }
}

fn print_sumo(s: &SumoInstall) {
    println!(
        "sumo {} ({:?}) at {}",
        s.version,
        s.origin,
        s.sumo().display()
    );
}

/// How SUMO is looked for: `--sumo-home`, else the environment, else the pinned one
/// (installed unless `--no-provision`).
fn discovery(cli: &Cli) -> Discovery {
    Discovery::from_env(cli.sumo_home.clone(), !cli.no_provision)
}

fn find_sumo(cli: &Cli) -> Result<SumoInstall> {
    discovery(cli).find().context("finding SUMO")
}
