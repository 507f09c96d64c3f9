//! `replay`: one recorded evaluation episode of a run re-simulated from its seed and its
//! recorded actions, in a SUMO started for this replay alone (optionally sumo-gui, optionally
//! writing SUMO's own FCD output), checking at every step that the ego's state is exactly the
//! recorded one. Runs are deterministic, so any difference is a finding: a tampered record,
//! another SUMO, or changed code.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use crate::env::{Action, Env, EnvConfig, StartKind, StepRecord, Termination};
use crate::provision::SumoInstall;
use crate::report::{records, ReportError};
use crate::scenario::Scenario;
use crate::sim::{EgoState, VehicleState};
use crate::traci::LaunchOptions;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Records(#[from] ReportError),
    #[error("{}: {message}", path.display())]
    Config { path: PathBuf, message: String },
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Env(#[from] crate::env::EnvError),
    #[error("{0}")]
    Differs(Box<Difference>),
    #[error("{}: episode {episode}: {message}", file.display())]
    Record {
        file: PathBuf,
        episode: u64,
        message: String,
    },
    #[error("writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The first step at which a replay left its record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    pub file: PathBuf,
    pub episode: u64,
    pub step: u32,
    pub field: String,
    pub recorded: String,
    pub replayed: String,
    /// Why it may differ, when something is known (another SUMO version).
    pub note: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: episode {} differs from its replay at step {}: `{}` was recorded as {}, the \
             replay gives {}{}",
            self.file.display(),
            self.episode,
            self.step,
            self.field,
            self.recorded,
            self.replayed,
            self.note
        )
    }
}

/// What to replay and how.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub run: PathBuf,
    /// The evaluation directory's name (`eval/<net>/`) or the `--eval-nets` entry.
    pub net: String,
    pub episode: u64,
    pub gui: bool,
    /// With `gui`: the steps before this one run at full speed, the rest at half real time.
    pub from_step: u32,
    pub record_fcd: bool,
}

/// A replay that matched its record at every step.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub seed: u64,
    pub steps: usize,
    pub termination: Option<Termination>,
    /// SUMO's FCD output of the episode (`--record-fcd`).
    pub fcd: Option<PathBuf>,
}

/// The parts of a run's `config.toml` a replay needs.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub env: EnvConfig,
    pub ego_start: StartKind,
    pub eval_nets: Vec<String>,
    /// The SUMO version the run used (absent in hand-written configurations).
    pub sumo_version: Option<String>,
    /// Who drove the ego: SUMO's own driver for a run of `--agent sumo`, whose recorded
    /// actions describe what SUMO did and are not applied.
    pub driver: crate::env::Driver,
}

impl RunConfig {
    /// Reads `<run>/config.toml`, errors naming the file and the field.
    pub fn read(run: &Path) -> Result<RunConfig, ReplayError> {
        let path = run.join("config.toml");
        let bad = |message: String| ReplayError::Config {
            path: path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path)
            .map_err(|e| bad(format!("cannot read the run's configuration: {e}")))?;
        let table: toml::Table = text.parse().map_err(|e| bad(format!("not TOML: {e}")))?;
        let env: EnvConfig = table
            .get("env")
            .cloned()
            .ok_or_else(|| bad("no [env] table".into()))?
            .try_into()
            .map_err(|e| bad(format!("field `env`: {e}")))?;
        // The checks a run applies: a replay must not trust what a run would refuse.
        env.validate("[env]")
            .map_err(|e| bad(format!("field `env`: {e}")))?;
        let ego_start = match table.get("ego_start").and_then(|v| v.as_str()) {
            Some(s) => crate::named::Named::from_name(s)
                .ok_or_else(|| bad(format!("field `ego_start`: {s:?} is neither main nor ramp")))?,
            None => StartKind::default(),
        };
        let driver = match table.get("agent").and_then(|v| v.as_str()) {
            Some("sumo") => crate::env::Driver::Sumo,
            _ => crate::env::Driver::Agent,
        };
        let eval_nets = table
            .get("eval_nets")
            .and_then(|v| v.as_array())
            .ok_or_else(|| bad("field `eval_nets`: missing or not a list".into()))?
            .iter()
            .map(|v| v.as_str().map(str::to_owned))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| bad("field `eval_nets`: not a list of names".into()))?;
        let sumo_version = table
            .get("sumo_version")
            .and_then(|v| v.as_str())
            .map(str::to_owned);
        Ok(RunConfig {
            env,
            ego_start,
            eval_nets,
            sumo_version,
            driver,
        })
    }

    /// The `--eval-nets` entry whose results are in `eval/<net>/`.
    pub fn net_entry(&self, run: &Path, net: &str) -> Result<String, ReplayError> {
        let want = crate::eval::net_dir_name(net);
        let dir_of = |e: &String| crate::eval::net_dir_name(e);
        self.eval_nets
            .iter()
            .find(|e| dir_of(e) == net || dir_of(e) == want)
            .cloned()
            .ok_or_else(|| ReplayError::Config {
                path: run.join("config.toml"),
                message: format!(
                    "the run was not evaluated on {net:?}; its evaluation nets are {}",
                    self.eval_nets
                        .iter()
                        .map(dir_of)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
    }
}

/// SUMO's launch for a replay: sumo-gui with `gui`, and with `fcd` SUMO's FCD output from the
/// end of the warm-up on. Named in the launch, the FCD option is part of every load of this
/// SUMO (a load keeps only what it names).
pub fn launch_options(
    sumo: &SumoInstall,
    sumocfg: &Path,
    seed: u64,
    gui: bool,
    fcd: Option<(&Path, f64)>,
) -> LaunchOptions {
    let mut o = crate::sim::traci::launch_options(sumo, sumocfg, gui);
    o.seed = seed;
    if let Some((path, begin)) = fcd {
        o.extra_args.extend([
            "--fcd-output".into(),
            path.display().to_string(),
            "--device.fcd.begin".into(),
            format!("{begin}"),
        ]);
    }
    o
}

/// The first field in which `replayed` differs from `recorded` (the episode number aside):
/// its name and both values as written in JSON.
pub fn first_difference(
    recorded: &StepRecord,
    replayed: &StepRecord,
) -> Option<(String, String, String)> {
    let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) = (
        serde_json::to_value(recorded),
        serde_json::to_value(replayed),
    ) else {
        return (recorded != replayed).then(|| ("record".into(), String::new(), String::new()));
    };
    a.iter()
        .filter(|(k, _)| k.as_str() != "episode")
        .find(|(k, v)| b.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            let other = b
                .get(k.as_str())
                .map_or("nothing".into(), std::string::ToString::to_string);
            (k.clone(), v.to_string(), other)
        })
}

/// The FCD file of a replay, beside the episode's records.
pub fn fcd_path(run: &Path, net: &str, episode: u64) -> PathBuf {
    run.join("eval")
        .join(net)
        .join(format!("replay-{episode}.fcd.xml"))
}

/// Waits for Enter when a person is at the terminal (a GUI replay); never blocks a script.
fn wait_for_enter(message: &str) {
    if std::io::stdin().is_terminal() {
        eprintln!("{message} (press Enter)");
        let mut line = String::new();
        let _ = std::io::stdin().read_line(&mut line);
    }
}

/// Sees every replayed step: its record and the ego's surroundings after it.
pub type Observer<'a> = &'a mut dyn FnMut(&StepRecord, &EgoState, &[VehicleState]);

/// Replays episode `opts.episode` of `opts.run`'s evaluation on `opts.net`.
pub fn replay(
    sumo: &SumoInstall,
    root: &Path,
    opts: &ReplayOptions,
) -> Result<Replayed, ReplayError> {
    replay_observed(sumo, root, opts, &mut |_, _, _| {})
}

/// [`replay`], showing every step to `observe`.
pub fn replay_observed(
    sumo: &SumoInstall,
    root: &Path,
    opts: &ReplayOptions,
    observe: Observer<'_>,
) -> Result<Replayed, ReplayError> {
    let cfg = RunConfig::read(&opts.run)?;
    let entry = cfg.net_entry(&opts.run, &opts.net)?;
    let net = crate::eval::net_dir_name(&entry);
    let file = opts.run.join("eval").join(&net).join("episodes.csv");
    let (recorded, seed) = recorded_episode(&file, opts)?;
    let scenario = Scenario::load(&entry, root)?.with_traffic(&cfg.env.traffic)?;
    let fcd = opts
        .record_fcd
        .then(|| fcd_path(&opts.run, &net, opts.episode));
    // SUMO writes the FCD file itself: into a temporary name, renamed once it is complete.
    let fcd_tmp = fcd.as_ref().map(|p| p.with_extension("xml.part"));
    let mut launch = launch_options(
        sumo,
        &scenario.sumocfg,
        seed,
        opts.gui,
        fcd_tmp
            .as_deref()
            .map(|p| (p, scenario.ego.episode.warmup_s)),
    );
    launch.extra_args.extend(scenario.sumo_args.iter().cloned());
    let sim = crate::sim::traci::TraciSim::start(sumo, launch)?;
    let mut env = Env::new(Box::new(sim), scenario, cfg.env, cfg.ego_start)?;
    env.set_driver(cfg.driver);
    let result = drive(&mut env, opts, (&file, &recorded), seed, observe);
    let finished = env.sim_mut().finish();
    let termination = result.map_err(|e| name_other_sumo(e, cfg.sumo_version.as_deref(), sumo))?;
    finished?;
    if let (Some(tmp), Some(path)) = (&fcd_tmp, &fcd) {
        std::fs::rename(tmp, path).map_err(|source| ReplayError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok(Replayed {
        seed,
        steps: recorded.len(),
        termination,
        fcd,
    })
}

/// Episode `opts.episode`'s records in `file` and its seed; `--from-step` must lie within it.
fn recorded_episode(
    file: &Path,
    opts: &ReplayOptions,
) -> Result<(Vec<StepRecord>, u64), ReplayError> {
    let recorded = records::episode_steps(file, opts.episode)?;
    let bad = |message: String| ReplayError::Record {
        file: file.to_path_buf(),
        episode: opts.episode,
        message,
    };
    let seed = recorded[0]
        .seed
        .ok_or_else(|| bad("no seed recorded (a training episode?)".into()))?;
    if opts.from_step as usize > recorded.len() {
        return Err(bad(format!(
            "--from-step {} is past its last step, {}",
            opts.from_step,
            recorded.len()
        )));
    }
    Ok((recorded, seed))
}

/// A difference found by a SUMO other than the run's own names both versions: the likeliest
/// cause, and how to replay with the run's.
fn name_other_sumo(e: ReplayError, run_sumo: Option<&str>, sumo: &SumoInstall) -> ReplayError {
    match (e, run_sumo) {
        (ReplayError::Differs(mut d), Some(v)) if v != sumo.version => {
            d.note = format!(
                " (the run used SUMO {v}, this replay SUMO {}: pass the run's with --sumo-home)",
                sumo.version
            );
            ReplayError::Differs(d)
        }
        (e, _) => e,
    }
}

/// Steps `env` through the recorded actions from the seeded start, comparing every step.
fn drive(
    env: &mut Env,
    opts: &ReplayOptions,
    (file, recorded): (&Path, &[StepRecord]),
    seed: u64,
    observe: Observer<'_>,
) -> Result<Option<Termination>, ReplayError> {
    env.reset(seed)?;
    if opts.gui {
        env.sim_mut().gui_follow(crate::sim::EGO_ID)?;
        wait_for_enter(&format!(
            "episode {} (seed {seed}) is ready in sumo-gui, {} steps",
            opts.episode,
            recorded.len()
        ));
    }
    for rec in recorded {
        if opts.gui && rec.step >= opts.from_step {
            if rec.collision {
                wait_for_enter(&format!("the ego collides in step {}", rec.step));
            } else {
                std::thread::sleep(std::time::Duration::from_millis(500));
            }
        }
        let action =
            Action::from_index(usize::from(rec.action)).ok_or_else(|| ReplayError::Record {
                file: file.to_path_buf(),
                episode: opts.episode,
                message: format!(
                    "step {}: action {} is not one of 0..4",
                    rec.step, rec.action
                ),
            })?;
        let out = env.step(action)?;
        let mut got = out.record;
        got.episode = rec.episode;
        if let Some((field, recorded, replayed)) = first_difference(rec, &got) {
            return Err(ReplayError::Differs(Box::new(Difference {
                file: file.to_path_buf(),
                episode: opts.episode,
                step: rec.step,
                field,
                recorded,
                replayed,
                note: String::new(),
            })));
        }
        if let Some((ego, around)) = env.surroundings() {
            observe(&got, ego, around);
        }
        if out.done.is_some() {
            break;
        }
    }
    if opts.gui {
        wait_for_enter("the episode is over; sumo-gui closes");
    }
    Ok(recorded.last().and_then(|r| r.done))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fcd_output_is_named_in_the_launch_and_the_gui_runs_sumo_gui() {
        let sumo = SumoInstall {
            home: None,
            bin_dir: PathBuf::from("/opt/sumo/bin"),
            version: "1.28.0".into(),
            origin: crate::provision::Origin::Explicit,
            python: None,
        };
        let o = launch_options(
            &sumo,
            Path::new("x.sumocfg"),
            7,
            true,
            Some((Path::new("/r/f.xml"), 150.0)),
        );
        assert!(o.binary.ends_with("sumo-gui"), "{:?}", o.binary);
        let args = o.args();
        let at = args.iter().position(|a| a == "--fcd-output").unwrap();
        assert_eq!(args[at + 1], "/r/f.xml");
        let at = args.iter().position(|a| a == "--device.fcd.begin").unwrap();
        assert_eq!(args[at + 1], "150");
        assert!(
            args.windows(2).any(|w| w[0] == "--seed" && w[1] == "7"),
            "{args:?}"
        );
        let plain = launch_options(&sumo, Path::new("x.sumocfg"), 7, false, None);
        assert!(plain.binary.ends_with("sumo"));
        assert!(!plain.args().iter().any(|a| a.starts_with("--fcd")));
    }
}
