//! Command-line interface: flags, subcommands, and the binary's error edge (`anyhow`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};

use crate::drive::{self, EgoStartKind};
use crate::provision::{self, Discovery, SumoInstall};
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
    /// SUMO installation to use (a SUMO home with bin/sumo, or a directory holding sumo).
    #[arg(long, global = true, value_name = "DIR")]
    pub sumo_home: Option<PathBuf>,
    /// Fail instead of installing the pinned SUMO into .venv when none is found.
    #[arg(long, global = true)]
    pub no_provision: bool,
    /// Random seed passed to SUMO.
    #[arg(long, global = true, default_value_t = 42)]
    pub seed: u64,
    /// Run sumo-gui instead of sumo.
    #[arg(long, global = true)]
    pub gui: bool,
    /// Where the ego starts (merge: `ramp` puts it on the on-ramp).
    #[arg(long, global = true, value_enum, default_value_t = EgoStartKind::Main)]
    pub ego_start: EgoStartKind,
    /// Output directory (default: runs/<net>-<job>-<timestamp>/).
    #[arg(long, global = true, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print only results, no per-step output.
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
    /// Speed of bare SUMO against our TraCI client, per net.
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

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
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

fn main_job(cli: &Cli, root: &Path) -> Result<()> {
    let Some(net) = &cli.net else {
        bail!(
            "--net is required (one of: {}; or a path to a .sumocfg)",
            scenario::available_nets(root).join(", ")
        );
    };
    let scenario = Scenario::load(net, root)?;
    let sumo = find_sumo(cli)?;
    if !cli.quiet {
        eprintln!(
            "scenario {} (step {} s, warm-up {} s, ego on {:?}); SUMO {} at {}",
            scenario.name,
            scenario.step_length,
            scenario.ego.episode.warmup_s,
            cli.ego_start,
            sumo.version,
            sumo.sumo().display()
        );
        println!("  time  speed lane road             lane_pos   leader_gap nearby");
    }
    let quiet = cli.quiet;
    let report = runtime()?.block_on(drive::scripted_drive(
        &sumo,
        &scenario,
        cli.seed,
        cli.ego_start,
        cli.gui,
        |v| {
            if !quiet {
                println!(
                    "{:6.1} {:6.2} {:4} {:16} {:9.1} {:>12} {:6}",
                    v.time,
                    v.speed,
                    v.lane,
                    v.road,
                    v.lane_pos,
                    v.leader_gap
                        .map(|g| format!("{g:.1}"))
                        .unwrap_or_else(|| "-".into()),
                    v.nearby
                );
            }
        },
    ))?;
    let dir = out_dir(cli, root, &scenario.name, "drive");
    drive::write_report(&dir, &report).with_context(|| format!("writing {}", dir.display()))?;
    let mean_speed = if report.views.is_empty() {
        0.0
    } else {
        report.views.iter().map(|v| v.speed).sum::<f64>() / report.views.len() as f64
    };
    println!(
        "drove {} s on {} (ended: {}), mean speed {:.2} m/s; SUMO {}; results in {}",
        report.views.len(),
        report.scenario,
        report.ended,
        mean_speed,
        report.sumo_version,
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
    let tmp = tempdir_in(root)?;
    let mut stale = Vec::new();
    for cfg in &configs {
        let name = cfg
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let committed = dir.join(format!("{name}.net.xml"));
        let fresh = tmp.join(format!("{name}.net.xml"));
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
    let _ = std::fs::remove_dir_all(&tmp);
    if !stale.is_empty() {
        bail!(
            "out of date (run `cargo run -- nets build`): {}",
            stale.join(", ")
        );
    }
    Ok(())
}

fn tempdir_in(root: &Path) -> Result<PathBuf> {
    let d = root
        .join("target")
        .join(format!("nets-build-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    Ok(d)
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
    let rt = runtime()?;
    for n in &names {
        let scenario = Scenario::load(n, root)?;
        let rows = rt.block_on(crate::bench::bench_net(&sumo, &scenario, &seeds))?;
        println!("{}", crate::bench::format_table(&rows));
    }
    Ok(())
}
