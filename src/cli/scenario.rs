//! `scenario init NET` and `scenario check NET`: an ego file proposed for a scenario brought
//! from elsewhere, and an existing one checked against its network and demand. What they print
//! is the library's proposal and findings; this module reads the files and writes the one.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::args::Cli;
use super::spec::env_config;
use super::values::TrainResets;
use crate::scenario::check::{self, Finding, Horizon, Severity};
use crate::scenario::demand::Demand;
use crate::scenario::{self as sc, ego_type, osm, propose};

/// What a scenario's files say, before any ego file.
struct Parts {
    sumocfg: PathBuf,
    net: sc::NetInfo,
    demand: Demand,
    vclass: String,
}

fn read_parts(net: &str, root: &Path) -> Result<Parts> {
    let sumocfg = sc::resolve_sumocfg(net, root)?;
    let cfg = sc::parse_sumocfg(&sumocfg)?;
    let info = sc::parse_net(&cfg.net_file)?;
    let demand = Demand::read(&cfg.routes, &info)?;
    let files: Vec<PathBuf> = cfg.routes.iter().chain(&cfg.additional).cloned().collect();
    let vclass = ego_type::class_in(&files)?.unwrap_or_else(|| ego_type::OUR_VCLASS.to_owned());
    Ok(Parts {
        sumocfg,
        net: info,
        demand,
        vclass,
    })
}

/// `scenario init NET [--force]`.
pub fn init(cli: &Cli, root: &Path, net: &str, force: bool) -> Result<()> {
    let p = read_parts(net, root)?;
    let out = sc::ego_file_beside(&p.sumocfg);
    if out.exists() && !force {
        bail!(
            "{} exists; `scenario check {net}` checks it, `--force` replaces it",
            out.display()
        );
    }
    let proposal = propose::propose(&p.net, &p.demand, &p.vclass)
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.sumocfg.display()))?;
    let text = propose::render(&proposal, &p.sumocfg.display().to_string())
        .context("writing the proposal as TOML")?;
    crate::fsutil::write_atomic(&out, text.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}:", out.display());
    for r in &proposal.reasons {
        println!("  - {r}");
    }
    report(cli, root, &p, &out, &proposal.ego)
}

/// `scenario check NET`.
pub fn check(cli: &Cli, root: &Path, net: &str) -> Result<()> {
    let p = read_parts(net, root)?;
    let path = sc::ego_file_for(&p.sumocfg, root)?;
    let ego = sc::parse_ego_file(&path)?;
    report(cli, root, &p, &path, &ego)
}

/// Prints the findings and the demand table; an error finding fails the command.
fn report(cli: &Cli, root: &Path, p: &Parts, path: &Path, ego: &sc::EgoFile) -> Result<()> {
    let env = env_config(cli, root)?;
    let h = Horizon {
        default_targets: env.actions.target_speeds.clone(),
        steps: cli.steps,
        continued: matches!(cli.train_resets, Some(TrainResets::Continue)),
    };
    let findings: Vec<Finding> = check::check(path, ego, &p.net, &p.demand, &p.vclass, &h);
    let horizon = (ego.episode.warmup_s + ego.episode.duration_s).max(if h.continued {
        h.steps as f64
    } else {
        0.0
    });
    println!(
        "\ndemand onto the ego's route:\n{}",
        check::demand_table(&p.demand, &ego.ego.route, horizon)
    );
    for f in &findings {
        println!("{f}");
    }
    let errors = findings
        .iter()
        .filter(|f| f.severity == Severity::Error)
        .count();
    if errors > 0 {
        bail!("{}: {errors} error(s)", path.display());
    }
    println!(
        "{}: ok ({} warning(s)); run it with --net {}",
        path.display(),
        findings.len(),
        p.sumocfg.display()
    );
    Ok(())
}

/// How long the written flows run, seconds: past any training (the shipped nets' 100,000).
const OSM_DEMAND_END_S: f64 = 100_000.0;

/// `scenario from-osm FILE [--out DIR] [--all-roads] [--force]`.
pub fn from_osm(cli: &Cli, root: &Path, file: &Path, all_roads: bool, force: bool) -> Result<()> {
    let (dir, name) = osm::names(file, cli.out.as_deref());
    let sumocfg = dir.join(format!("{name}.sumocfg"));
    if sumocfg.exists() && !force {
        bail!("{} exists; `--force` replaces it", sumocfg.display());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let sumo = super::find_sumo(cli)?;
    // A SUMO found on PATH has no home of its own; Debian's keeps its data in share/sumo.
    let shared = sumo.bin_dir.parent().map(|p| p.join("share/sumo"));
    let typemap = sumo
        .home
        .iter()
        .chain(shared.iter())
        .map(|h| h.join("data/typemap/osmNetconvert.typ.xml"))
        .find(|p| p.is_file())
        .context("this SUMO has no data/typemap/osmNetconvert.typ.xml (set --sumo-home)")?;
    let net_file = dir.join(format!("{name}.net.xml"));
    let types = (!all_roads).then_some(osm::MOTORWAY_TYPES);
    osm::convert(
        &sumo.netconvert(),
        &osm::netconvert_args(file, &net_file, &typemap, types),
        file,
    )?;
    let net = sc::parse_net(&net_file)?;
    let routes = osm::routes_xml(&net, OSM_DEMAND_END_S)
        .map_err(|e| anyhow::anyhow!("{}: {e}", net_file.display()))?;
    let write = |f: String, text: &str| -> Result<()> {
        let p = dir.join(f);
        crate::fsutil::write_atomic(&p, text.as_bytes())
            .with_context(|| format!("writing {}", p.display()))
    };
    write(format!("{name}.rou.xml"), &routes)?;
    write("vtypes.add.xml".into(), osm::VTYPES_XML)?;
    write(format!("{name}.sumocfg"), &osm::sumocfg_xml(&name))?;
    println!(
        "wrote {} ({} edges from {})",
        sumocfg.display(),
        net.edges.len(),
        file.display()
    );
    init(cli, root, &sumocfg.display().to_string(), force)
}
