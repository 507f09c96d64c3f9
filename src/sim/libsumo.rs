//! The libsumo backend: SUMO inside this process, through the `libsumo` Python module of the
//! provisioned `.venv` (pyo3), with no sockets. It mirrors the TraCI backend call for call:
//! the same launch arguments, the same subscriptions, the same reload-with-`--load-state`
//! for exact state restores, so the same seed and actions give the same records on both.
//!
//! libsumo runs one simulation per process; a second `LibsumoSim` while one is alive is an
//! error (sweeps run cells as processes).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::{
    Collision, EgoState, Frame, Occupant, Result, SimError, SimInfo, Simulator, VehicleInsert,
    VehicleState, EGO_ID,
};
use crate::provision::SumoInstall;
use crate::traci::constants as tc;
use crate::traci::LaunchOptions;

static IN_USE: AtomicBool = AtomicBool::new(false);
/// SUMO has been started in this process. A closed libsumo simulation started again does not
/// reproduce a fresh process (continued traffic diverged in tests), while `load` does, so
/// SUMO stays up once started and later simulations reload it.
static STARTED: AtomicBool = AtomicBool::new(false);
/// The scenario SUMO was started on. Another scenario in the same process is refused: after a
/// reload onto a different network, vehicle numbering and insertion behaved differently from a
/// fresh SUMO in tests, and results must not depend on what ran before.
static SCENARIO: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

use super::traci::{CONTEXT_VARS, EGO_VARS};

fn py_err(what: &str) -> impl FnOnce(PyErr) -> SimError + '_ {
    move |e| SimError::Other(format!("libsumo {what}: {e}"))
}

/// Where the pinned `libsumo` module is: the site-packages next to SUMO's home in `.venv`.
fn site_packages(sumo: &SumoInstall) -> Option<PathBuf> {
    let home = sumo.home.as_ref()?;
    let sp = home.parent()?;
    sp.join("libsumo").is_dir().then(|| sp.to_path_buf())
}

/// The functions called on every step, looked up once: a `getattr` per call costs about as
/// much as the call.
struct StepFns {
    step: Py<PyAny>,
    time: Py<PyAny>,
    colliding_number: Py<PyAny>,
    arrived_number: Py<PyAny>,
    teleport_number: Py<PyAny>,
    teleported: Py<PyAny>,
    arrived: Py<PyAny>,
    departed: Py<PyAny>,
    collisions: Py<PyAny>,
    ego: Py<PyAny>,
    context: Py<PyAny>,
    subscribe_context: Py<PyAny>,
    unsubscribe_context: Py<PyAny>,
    /// `CONTEXT_VARS` as the Python list `subscribeContext` takes.
    context_vars: Py<PyAny>,
}

impl StepFns {
    fn new(m: &Bound<'_, PyModule>) -> Result<StepFns> {
        let get = |domain: &str, f: &str| -> Result<Py<PyAny>> {
            let d = if domain.is_empty() {
                m.clone().into_any()
            } else {
                m.getattr(domain).map_err(py_err(domain))?
            };
            Ok(d.getattr(f)
                .map_err(|e| SimError::Other(format!("libsumo {domain}.{f}: {e}")))?
                .unbind())
        };
        Ok(StepFns {
            step: get("", "simulationStep")?,
            time: get("simulation", "getTime")?,
            colliding_number: get("simulation", "getCollidingVehiclesNumber")?,
            arrived_number: get("simulation", "getArrivedNumber")?,
            teleport_number: get("simulation", "getStartingTeleportNumber")?,
            teleported: get("simulation", "getStartingTeleportIDList")?,
            arrived: get("simulation", "getArrivedIDList")?,
            departed: get("simulation", "getDepartedIDList")?,
            collisions: get("simulation", "getCollisions")?,
            ego: get("vehicle", "getSubscriptionResults")?,
            context: get("vehicle", "getContextSubscriptionResults")?,
            subscribe_context: get("vehicle", "subscribeContext")?,
            unsubscribe_context: get("vehicle", "unsubscribeContext")?,
            context_vars: PyList::new(m.py(), CONTEXT_VARS.iter().map(|v| i32::from(*v)))
                .map_err(py_err("subscribeContext"))?
                .into_any()
                .unbind(),
        })
    }
}

/// Calls a looked-up function; SUMO's own refusals (TraCIException) become `Refused`.
fn invoke<'py, A>(py: Python<'py>, f: &Py<PyAny>, what: &str, args: A) -> Result<Bound<'py, PyAny>>
where
    A: pyo3::call::PyCallArgs<'py>,
{
    f.bind(py).call1(args).map_err(|e| sumo_error(py, what, e))
}

/// Calls a looked-up function with no arguments and converts its result.
fn fetch<'py, T: FromPyObject<'py>>(py: Python<'py>, f: &Py<PyAny>, what: &str) -> Result<T> {
    invoke(py, f, what, ())?
        .extract()
        .map_err(|e| SimError::Other(format!("libsumo {what}: {e}")))
}

fn sumo_error(py: Python<'_>, what: &str, e: PyErr) -> SimError {
    let refused = e
        .get_type(py)
        .name()
        .is_ok_and(|n| n.to_string_lossy() == "TraCIException");
    let msg = format!("libsumo {what}: {e}");
    if refused {
        SimError::Refused(msg)
    } else {
        SimError::Other(msg)
    }
}

pub struct LibsumoSim {
    module: Py<PyModule>,
    fns: StepFns,
    opts: LaunchOptions,
    info: SimInfo,
    time: f64,
    watching: Option<f64>,
}

impl LibsumoSim {
    /// Starts SUMO in this process on a scenario.
    /// Starts SUMO in this process on a scenario; its warnings go to `log` when given.
    pub fn for_scenario(
        sumo: &SumoInstall,
        scenario: &crate::scenario::Scenario,
        seed: u64,
        log: Option<&Path>,
    ) -> Result<LibsumoSim> {
        let mut opts = super::traci::scenario_options(sumo, scenario, false);
        opts.seed = seed;
        opts.log = log.map(Path::to_path_buf);
        Self::start(sumo, opts)
    }

    pub fn start(sumo: &SumoInstall, opts: LaunchOptions) -> Result<LibsumoSim> {
        if IN_USE.swap(true, Ordering::SeqCst) {
            return Err(SimError::Other(
                "libsumo runs one simulation per process and one is running; use the traci \
                 backend or another process"
                    .into(),
            ));
        }
        match Self::start_inner(sumo, opts) {
            Ok(s) => Ok(s),
            Err(e) => {
                IN_USE.store(false, Ordering::SeqCst);
                Err(e)
            }
        }
    }

    fn start_inner(sumo: &SumoInstall, opts: LaunchOptions) -> Result<LibsumoSim> {
        {
            let mut first = SCENARIO
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            match first.as_ref() {
                Some(p) if *p != opts.config => {
                    return Err(SimError::Other(format!(
                        "libsumo runs one scenario per process and this one ran {}; run {} in \
                         another process (the sweep runs every training and evaluation in its \
                         own) or use --backend traci",
                        p.display(),
                        opts.config.display()
                    )))
                }
                Some(_) => {}
                None => *first = Some(opts.config.clone()),
            }
        }
        if let Some(home) = &sumo.home {
            // SUMO reads it for its schemas and data; this process is the simulator now.
            std::env::set_var("SUMO_HOME", home);
        }
        let site = site_packages(sumo);
        Python::with_gil(|py| -> Result<LibsumoSim> {
            if let Some(sp) = &site {
                let sys = py.import("sys").map_err(py_err("importing sys"))?;
                let path = sys.getattr("path").map_err(py_err("sys.path"))?;
                path.call_method1("insert", (0, sp.display().to_string()))
                    .map_err(py_err("sys.path.insert"))?;
            }
            let m = py.import("libsumo").map_err(|e| {
                SimError::Other(format!(
                    "cannot import the libsumo Python module ({e}); install it with \
                     `cargo run --release -- provision` (libsumo=={} into .venv) or \
                     `pip install libsumo=={}` for this Python ({})",
                    crate::provision::PINNED_VERSION,
                    crate::provision::PINNED_VERSION,
                    py.version()
                ))
            })?;
            let mut args = vec![opts.binary.display().to_string()];
            args.extend(opts.args());
            // In this process SUMO's warnings (every collision) would land between progress
            // bars; its errors still show.
            args.extend(["--no-warnings".into(), "true".into()]);
            let next = warnings_file(opts.log.as_deref());
            args.extend(next.iter().flat_map(Pending::args));
            let loaded = if STARTED.load(Ordering::SeqCst) {
                m.call_method1("load", (args[1..].to_vec(),))
                    .map_err(py_err("load"))
            } else {
                let r = m
                    .call_method1("start", (args.clone(),))
                    .map_err(py_err("start"));
                STARTED.store(r.is_ok(), Ordering::SeqCst);
                r
            };
            warnings_switch(next);
            if let Some(log) = &opts.log {
                warnings_header(log, &args);
            }
            loaded?;
            let (api, _version): (i32, String) = m
                .call_method0("getVersion")
                .and_then(|v| v.extract())
                .map_err(py_err("getVersion"))?;
            let step_length: f64 = m
                .getattr("simulation")
                .and_then(|s| s.call_method0("getDeltaT"))
                .and_then(|v| v.extract())
                .map_err(py_err("getDeltaT"))?;
            Ok(LibsumoSim {
                fns: StepFns::new(&m)?,
                module: m.unbind(),
                info: SimInfo {
                    backend: super::Backend::Libsumo.name(),
                    sumo_version: sumo.version.clone(),
                    api_version: api,
                    step_length,
                },
                opts,
                time: 0.0,
                watching: None,
            })
        })
    }

    /// Calls `domain.function(*args)` (`domain` "" for the module itself).
    fn call<'py, A>(
        &self,
        py: Python<'py>,
        domain: &str,
        function: &str,
        args: A,
    ) -> Result<Bound<'py, PyAny>>
    where
        A: pyo3::call::PyCallArgs<'py>,
    {
        let m = self.module.bind(py);
        let target = if domain.is_empty() {
            m.clone().into_any()
        } else {
            m.getattr(domain)
                .map_err(|e| SimError::Other(format!("libsumo {domain}: {e}")))?
        };
        target
            .call_method1(function, args)
            .map_err(|e| sumo_error(py, &format!("{domain}.{function}"), e))
    }

    fn refresh_time(&mut self) -> Result<()> {
        self.time = Python::with_gil(|py| fetch(py, &self.fns.time, "simulation.getTime"))?;
        Ok(())
    }

    fn reload(&mut self) -> Result<()> {
        let mut args = self.opts.args();
        args.extend(["--no-warnings".into(), "true".into()]);
        let next = warnings_file(self.opts.log.as_deref());
        args.extend(next.iter().flat_map(Pending::args));
        let loaded = Python::with_gil(|py| self.call(py, "", "load", (args,)).map(|_| ()));
        warnings_switch(next);
        loaded?;
        self.watching = None;
        self.refresh_time()
    }
}

impl Drop for LibsumoSim {
    fn drop(&mut self) {
        // SUMO stays loaded (see STARTED); the next simulation reloads it. It ends with the
        // process (see `finish`).
        IN_USE.store(false, Ordering::SeqCst);
    }
}

// SUMO's warnings for the run's log. In this process SUMO would print them between the
// progress bars, so `--no-warnings` keeps them off the terminal while `--error-log` still
// receives them. SUMO buffers that file until it closes it (at the next load, or at close) and
// empties it when it opens it, so every load gets a fresh file, and the one SUMO has just
// closed is moved into its run's log; `finish` closes SUMO at the end of the process for the
// last one.

/// The error log SUMO is writing to, and the run log it belongs to.
struct Pending {
    part: PathBuf,
    log: PathBuf,
}

impl Pending {
    fn args(&self) -> [String; 2] {
        ["--error-log".into(), self.part.display().to_string()]
    }
}

static WARNINGS: std::sync::Mutex<Option<Pending>> = std::sync::Mutex::new(None);
static WARNINGS_FILES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A fresh error-log file beside `log` for the next load.
fn warnings_file(log: Option<&Path>) -> Option<Pending> {
    let log = log?;
    let n = WARNINGS_FILES.fetch_add(1, Ordering::SeqCst);
    let mut name = std::ffi::OsString::from(".");
    name.push(log.file_name().unwrap_or_else(|| "sumo.log".as_ref()));
    name.push(format!(".libsumo-{}-{n}", std::process::id()));
    Some(Pending {
        part: log.with_file_name(name),
        log: log.to_path_buf(),
    })
}

/// After a load: the previous error log is closed, so its warnings move into their run log.
fn warnings_switch(next: Option<Pending>) {
    let done = {
        let mut current = WARNINGS
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        std::mem::replace(&mut *current, next)
    };
    if let Some(done) = done {
        if let Ok(text) = std::fs::read(&done.part) {
            append_log(&done.log, &text);
        }
        let _ = std::fs::remove_file(&done.part);
    }
}

/// Closes SUMO if this process started it, so its last warnings reach their run log. For the
/// end of the process: SUMO cannot be started again in it afterwards.
pub fn finish() {
    if STARTED.swap(false, Ordering::SeqCst) {
        Python::with_gil(|py| {
            if let Err(error) = py.import("libsumo").and_then(|m| m.call_method0("close")) {
                tracing::debug!(%error, "closing libsumo");
            }
        });
        warnings_switch(None);
    }
}

/// Appends `text` to the run's log; a log that cannot be written is reported, not fatal.
fn append_log(log: &Path, text: &[u8]) {
    use std::io::Write;
    let written = crate::fsutil::open_append(log).and_then(|mut f| f.write_all(text));
    if let Err(error) = written {
        tracing::warn!(log = %log.display(), %error, "cannot write SUMO's log");
    }
}

/// The run log's header for this simulation, as the TraCI launcher writes one per launch.
fn warnings_header(log: &Path, args: &[String]) {
    let header = format!(
        "== {} libsumo {}\n",
        chrono::Local::now().to_rfc3339(),
        args.join(" ")
    );
    append_log(log, header.as_bytes());
}

/// Variable `var` of a subscription result.
fn var_of<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, var: u8, who: &str) -> Result<T> {
    d.get_item(var)
        .ok()
        .flatten()
        .and_then(|v| v.extract::<T>().ok())
        .ok_or_else(|| SimError::Subscription(format!("{who}: variable 0x{var:02x}")))
}

fn pos_of(d: &Bound<'_, PyDict>, who: &str) -> Result<(f64, f64)> {
    d.get_item(tc::VAR_POSITION)
        .ok()
        .flatten()
        .and_then(|v| v.extract::<(f64, f64)>().ok())
        .ok_or_else(|| SimError::Subscription(format!("{who}: position")))
}

fn ego_of(d: &Bound<'_, PyDict>) -> Result<EgoState> {
    let (x, y) = pos_of(d, "ego")?;
    Ok(EgoState {
        speed: var_of::<f64>(d, tc::VAR_SPEED, "ego")?,
        x,
        y,
        angle: var_of::<f64>(d, tc::VAR_ANGLE, "ego")?,
        length: var_of::<f64>(d, tc::VAR_LENGTH, "ego")?,
        lane: var_of::<i32>(d, tc::VAR_LANE_INDEX, "ego")?,
        road: var_of::<String>(d, tc::VAR_ROAD_ID, "ego")?,
        lane_pos: var_of::<f64>(d, tc::VAR_LANEPOSITION, "ego")?,
        lane_pos_lat: var_of::<f64>(d, tc::VAR_LANEPOSITION_LAT, "ego")?,
    })
}

fn neighbour_of(id: String, d: &Bound<'_, PyDict>) -> Result<VehicleState> {
    let (x, y) = pos_of(d, &id)?;
    Ok(VehicleState {
        speed: var_of::<f64>(d, tc::VAR_SPEED, &id)?,
        x,
        y,
        angle: var_of::<f64>(d, tc::VAR_ANGLE, &id)?,
        length: var_of::<f64>(d, tc::VAR_LENGTH, &id)?,
        lane: var_of::<i32>(d, tc::VAR_LANE_INDEX, &id)?,
        road: var_of::<String>(d, tc::VAR_ROAD_ID, &id)?,
        allowed_speed: var_of::<f64>(d, tc::VAR_ALLOWED_SPEED, &id)?,
        id,
    })
}

impl LibsumoSim {
    /// The frame from the subscriptions and the simulation's step lists.
    fn frame(&self, py: Python<'_>) -> Result<Frame> {
        let fns = &self.fns;
        let mut frame = Frame {
            time: fetch(py, &fns.time, "simulation.getTime")?,
            teleported: fetch(py, &fns.teleported, "simulation.getStartingTeleportIDList")?,
            arrived: fetch(py, &fns.arrived, "simulation.getArrivedIDList")?,
            departed: fetch(py, &fns.departed, "simulation.getDepartedIDList")?,
            collisions: self.collisions(py)?,
            ..Frame::default()
        };
        // Once the ego has left, SUMO has dropped its subscriptions and reports nothing.
        let ego = invoke(py, &fns.ego, "vehicle.getSubscriptionResults", (EGO_ID,));
        if let (Some(_), Ok(ego)) = (self.watching, ego) {
            let ego = ego
                .downcast::<PyDict>()
                .map_err(|e| SimError::Subscription(format!("ego: {e}")))?;
            if ego.is_empty() {
                return Ok(frame);
            }
            frame.ego = Some(ego_of(ego)?);
            let ctx = self.context_now(py)?;
            let ctx = ctx
                .downcast::<PyDict>()
                .map_err(|e| SimError::Subscription(format!("context: {e}")))?;
            frame.neighbours.reserve(ctx.len());
            for (id, vars) in ctx.iter() {
                let id: String = id.extract().map_err(py_err("context id"))?;
                if id == EGO_ID {
                    continue;
                }
                let vars = vars
                    .downcast::<PyDict>()
                    .map_err(|e| SimError::Subscription(format!("{id}: {e}")))?;
                frame.neighbours.push(neighbour_of(id, vars)?);
            }
        }
        Ok(frame)
    }
}

impl LibsumoSim {
    /// Everything within the watched range of the ego now. A context subscription costs SUMO
    /// a search and a result per vehicle on every step it is active (about 15 % of a highway
    /// step), while frames are read once per policy step; so it is made, read and dropped
    /// here (SUMO evaluates a new subscription at once) instead of kept.
    fn context_now<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyAny>> {
        let fns = &self.fns;
        let range = self.watching.unwrap_or(0.0);
        let domain = i32::from(tc::CMD_GET_VEHICLE_VARIABLE);
        invoke(
            py,
            &fns.subscribe_context,
            "vehicle.subscribeContext",
            (EGO_ID, domain, range, fns.context_vars.bind(py)),
        )?;
        let ctx = invoke(
            py,
            &fns.context,
            "vehicle.getContextSubscriptionResults",
            (EGO_ID,),
        )?;
        invoke(
            py,
            &fns.unsubscribe_context,
            "vehicle.unsubscribeContext",
            (EGO_ID, domain, range),
        )?;
        Ok(ctx)
    }

    /// Whether the last step ended the ego's policy step (see `ends_ego_step`): a collision
    /// involving it, or its arrival or teleport, the only ways a running vehicle leaves.
    /// Counters first, one cheap call each; the lists only when one is non-zero.
    fn ego_event(&self, py: Python<'_>) -> Result<bool> {
        let fns = &self.fns;
        let has_ego = |f: &Py<PyAny>, what: &str| -> Result<bool> {
            let ids: Vec<String> = fetch(py, f, what)?;
            Ok(ids.iter().any(|v| v == EGO_ID))
        };
        let colliding: i64 = fetch(
            py,
            &fns.colliding_number,
            "simulation.getCollidingVehiclesNumber",
        )?;
        if colliding > 0 && self.collisions(py)?.iter().any(|c| c.involves(EGO_ID)) {
            return Ok(true);
        }
        let arrived: i64 = fetch(py, &fns.arrived_number, "simulation.getArrivedNumber")?;
        if arrived > 0 && has_ego(&fns.arrived, "simulation.getArrivedIDList")? {
            return Ok(true);
        }
        let teleporting: i64 = fetch(
            py,
            &fns.teleport_number,
            "simulation.getStartingTeleportNumber",
        )?;
        Ok(teleporting > 0 && has_ego(&fns.teleported, "simulation.getStartingTeleportIDList")?)
    }

    /// The last step's collisions.
    fn collisions(&self, py: Python<'_>) -> Result<Vec<Collision>> {
        let collisions = invoke(py, &self.fns.collisions, "simulation.getCollisions", ())?;
        let mut out = Vec::new();
        for c in collisions.try_iter().map_err(py_err("getCollisions"))? {
            let c = c.map_err(py_err("getCollisions"))?;
            let get = |a: &str| -> Result<String> {
                c.getattr(a)
                    .and_then(|v| v.extract())
                    .map_err(|e| SimError::Other(format!("libsumo collision.{a}: {e}")))
            };
            out.push(Collision {
                collider: get("collider")?,
                victim: get("victim")?,
                kind: get("type")?,
                lane: get("lane")?,
            });
        }
        Ok(out)
    }
}

impl Simulator for LibsumoSim {
    fn info(&self) -> &SimInfo {
        &self.info
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn restart(&mut self, seed: u64) -> Result<()> {
        self.opts.seed = seed;
        self.reload()
    }

    fn run_until(&mut self, t: f64) -> Result<()> {
        Python::with_gil(|py| self.call(py, "", "simulationStep", (t,)).map(|_| ()))?;
        self.refresh_time()
    }

    fn lane_occupants(&mut self, lane_id: &str) -> Result<Vec<Occupant>> {
        Python::with_gil(|py| {
            let ids: Vec<String> = self
                .call(py, "lane", "getLastStepVehicleIDs", (lane_id,))?
                .extract()
                .map_err(py_err("lane.getLastStepVehicleIDs"))?;
            ids.into_iter()
                .map(|id| {
                    let get = |f: &str| -> Result<f64> {
                        self.call(py, "vehicle", f, (id.as_str(),))?
                            .extract()
                            .map_err(|e| SimError::Other(format!("libsumo vehicle.{f}: {e}")))
                    };
                    Ok(Occupant {
                        pos: get("getLanePosition")?,
                        length: get("getLength")?,
                        speed: get("getSpeed")?,
                        id,
                    })
                })
                .collect()
        })
    }

    fn add_vehicle(&mut self, spec: &VehicleInsert) -> Result<()> {
        let route_id = format!("route_{}", spec.id);
        Python::with_gil(|py| {
            let routes: Vec<String> = self
                .call(py, "route", "getIDList", ())?
                .extract()
                .map_err(py_err("route.getIDList"))?;
            if !routes.contains(&route_id) {
                self.call(py, "route", "add", (route_id.as_str(), spec.route.clone()))?;
            }
            let kwargs = PyDict::new(py);
            let set = |k: &str, v: String| kwargs.set_item(k, v).map_err(py_err("vehicle.add"));
            set("routeID", route_id.clone())?;
            set("typeID", spec.vtype.clone())?;
            set("depart", "now".into())?;
            set("departLane", spec.lane.to_string())?;
            set("departPos", format!("{}", spec.pos))?;
            set("departSpeed", format!("{}", spec.speed))?;
            let vehicle = self
                .module
                .bind(py)
                .getattr("vehicle")
                .map_err(py_err("vehicle"))?;
            vehicle
                .call_method("add", (spec.id.as_str(),), Some(&kwargs))
                .map_err(py_err("vehicle.add"))?;
            Ok(())
        })
    }

    fn hold_speed(&mut self, id: &str, speed: f64) -> Result<()> {
        Python::with_gil(|py| {
            self.call(py, "vehicle", "setSpeedMode", (id, 0))?;
            self.call(py, "vehicle", "setLaneChangeMode", (id, 0))?;
            self.call(py, "vehicle", "setSpeed", (id, speed))?;
            Ok(())
        })
    }

    fn vehicle_state(&mut self, id: &str) -> Result<Option<VehicleState>> {
        Python::with_gil(|py| {
            let ids: Vec<String> = self
                .call(py, "vehicle", "getIDList", ())?
                .extract()
                .map_err(py_err("vehicle.getIDList"))?;
            if !ids.iter().any(|v| v == id) {
                return Ok(None);
            }
            let num = |f: &str| -> Result<f64> {
                self.call(py, "vehicle", f, (id,))?
                    .extract()
                    .map_err(|e| SimError::Other(format!("libsumo vehicle.{f}: {e}")))
            };
            let (x, y): (f64, f64) = self
                .call(py, "vehicle", "getPosition", (id,))?
                .extract()
                .map_err(py_err("vehicle.getPosition"))?;
            Ok(Some(VehicleState {
                id: id.to_owned(),
                speed: num("getSpeed")?,
                x,
                y,
                angle: num("getAngle")?,
                length: num("getLength")?,
                lane: self
                    .call(py, "vehicle", "getLaneIndex", (id,))?
                    .extract()
                    .map_err(py_err("vehicle.getLaneIndex"))?,
                road: self
                    .call(py, "vehicle", "getRoadID", (id,))?
                    .extract()
                    .map_err(py_err("vehicle.getRoadID"))?,
                allowed_speed: num("getAllowedSpeed")?,
            }))
        })
    }

    fn remove_vehicle(&mut self, id: &str) -> Result<()> {
        Python::with_gil(|py| {
            if let (EGO_ID, Some(_)) = (id, self.watching) {
                // As over TraCI: drop the ego's subscription before removing it (its context
                // is never kept, see `context_now`).
                let _ = self.call(py, "vehicle", "unsubscribe", (EGO_ID,));
            }
            self.call(py, "vehicle", "remove", (id,)).map(|_| ())
        })?;
        if id == EGO_ID {
            self.watching = None;
        }
        Ok(())
    }

    fn watch_ego(&mut self, range: f64) -> Result<Frame> {
        Python::with_gil(|py| -> Result<()> {
            let ego = PyList::new(py, EGO_VARS.iter().map(|v| i32::from(*v)))
                .map_err(py_err("subscribe"))?;
            self.call(py, "vehicle", "subscribe", (EGO_ID, ego))?;
            Ok(())
        })?;
        self.watching = Some(range);
        let mut f = Python::with_gil(|py| self.frame(py))?;
        // The step lists belong to the step that happened before the subscription.
        f.collisions.clear();
        f.teleported.clear();
        f.arrived.clear();
        f.departed.clear();
        f.time = self.time;
        Ok(f)
    }

    fn set_ego_modes(&mut self, speed_mode: i32, lane_change_mode: i32) -> Result<()> {
        Python::with_gil(|py| {
            self.call(py, "vehicle", "setSpeedMode", (EGO_ID, speed_mode))?;
            self.call(
                py,
                "vehicle",
                "setLaneChangeMode",
                (EGO_ID, lane_change_mode),
            )?;
            Ok(())
        })
    }

    fn set_ego_speed(&mut self, speed: f64) -> Result<()> {
        Python::with_gil(|py| {
            self.call(py, "vehicle", "setSpeed", (EGO_ID, speed))
                .map(|_| ())
        })
    }

    fn change_ego_lane(&mut self, lane: u8, duration: f64) -> Result<()> {
        Python::with_gil(|py| {
            self.call(
                py,
                "vehicle",
                "changeLane",
                (EGO_ID, i32::from(lane), duration),
            )
            .map(|_| ())
        })
    }

    fn step(&mut self) -> Result<Frame> {
        let f = Python::with_gil(|py| -> Result<Frame> {
            invoke(py, &self.fns.step, "simulationStep", (0.0,))?;
            self.frame(py)
        })?;
        self.time = f.time;
        Ok(f)
    }

    fn advance(&mut self, n: u32) -> Result<(u32, Frame)> {
        if n <= 1 || self.watching.is_none() {
            return Ok((1, self.step()?));
        }
        let (ran, f) = Python::with_gil(|py| -> Result<(u32, Frame)> {
            let mut ran = 0;
            loop {
                invoke(py, &self.fns.step, "simulationStep", (0.0,))?;
                ran += 1;
                if ran >= n || self.ego_event(py)? {
                    break;
                }
            }
            Ok((ran, self.frame(py)?))
        })?;
        self.time = f.time;
        Ok((ran, f))
    }
}
