//! The simulator backend seen by the environment: the [`Simulator`] trait with the few calls an
//! episode needs, and the plain data it returns. Implementations: our TraCI client
//! ([`traci::TraciSim`], the default) and libsumo in-process (`libsumo::LibsumoSim`, cargo
//! feature `libsumo`); the environment never builds protocol bytes itself.

#[cfg(feature = "libsumo")]
pub mod libsumo;
pub mod remote;
pub mod traci;

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The vehicle id of the ego in every backend.
pub const EGO_ID: &str = "ego";

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Traci(#[from] crate::traci::TraciError),
    #[error(transparent)]
    Launch(#[from] crate::traci::LaunchError),
    #[error("{error}; SUMO's last output:\n{tail}")]
    Died {
        error: crate::traci::TraciError,
        tail: String,
    },
    #[error("SUMO sent an unexpected subscription result: {0}")]
    Subscription(String),
    /// SUMO refused a command (an unknown vehicle, an impossible lane): its own message.
    #[error("SUMO refused: {0}")]
    Refused(String),
    #[error("{0}")]
    Other(String),
}

pub type Result<T> = std::result::Result<T, SimError>;

impl SimError {
    /// SUMO answered that it cannot do what was asked, and the simulation goes on (as
    /// opposed to a broken connection or a dead simulator).
    pub fn is_refused(&self) -> bool {
        matches!(
            self,
            SimError::Refused(_) | SimError::Traci(crate::traci::TraciError::Sumo { .. })
        )
    }
}

/// What the backend says about itself, recorded next to results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimInfo {
    pub backend: &'static str,
    pub sumo_version: String,
    pub api_version: i32,
    pub step_length: f64,
}

/// The ego's state after a simulation step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoState {
    pub speed: f64,
    /// Front bumper, network coordinates.
    pub x: f64,
    pub y: f64,
    /// SUMO's heading: degrees, 0 = north, clockwise.
    pub angle: f64,
    pub length: f64,
    /// SUMO lane index (0 = rightmost).
    pub lane: i32,
    pub road: String,
    pub lane_pos: f64,
    /// Lateral offset from the lane's centre line (left positive).
    pub lane_pos_lat: f64,
}

/// A vehicle near the ego.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    pub id: String,
    pub speed: f64,
    pub x: f64,
    pub y: f64,
    pub angle: f64,
    pub length: f64,
    pub lane: i32,
    pub road: String,
    /// The speed it wants on its lane (limit x speed factor).
    pub allowed_speed: f64,
}

/// One collision as SUMO reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collision {
    pub collider: String,
    pub victim: String,
    /// SUMO's kind: `collision` (rear-end), `frontal`, `side`, `swap`, `crossing`, ...
    pub kind: String,
    pub lane: String,
}

impl Collision {
    /// Whether vehicle `id` took part.
    pub fn involves(&self, id: &str) -> bool {
        self.collider == id || self.victim == id
    }
}

/// Everything one simulation step reported about the ego's world.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub time: f64,
    /// `None` once the ego has left the simulation.
    pub ego: Option<EgoState>,
    pub neighbours: Vec<VehicleState>,
    pub collisions: Vec<Collision>,
    pub teleported: Vec<String>,
    pub arrived: Vec<String>,
    pub departed: Vec<String>,
}

/// A vehicle on a lane, for finding a gap to insert the ego into.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Occupant {
    pub id: String,
    /// Front bumper position along the lane.
    pub pos: f64,
    pub length: f64,
    pub speed: f64,
}

/// A vehicle to insert: the ego, or a scripted one in a test scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleInsert {
    pub id: String,
    pub vtype: String,
    /// Edges it drives; the backend defines a route `route_<id>` for them.
    pub route: Vec<String>,
    pub lane: u32,
    pub pos: f64,
    pub speed: f64,
}

/// Which simulator implementation runs a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// SUMO as a child process over our TraCI client (TCP).
    #[default]
    Traci,
    /// SUMO inside this process through libsumo (builds with `--features libsumo`).
    Libsumo,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Traci => "traci",
            Backend::Libsumo => "libsumo",
        }
    }
}

impl crate::named::Named for Backend {
    const ALL: &'static [Self] = &[Backend::Traci, Backend::Libsumo];

    fn name(self) -> &'static str {
        Backend::name(self)
    }
}

/// Starts `backend` on a scenario, SUMO's own output kept only for errors.
pub fn start(
    backend: Backend,
    sumo: &crate::provision::SumoInstall,
    scenario: &crate::scenario::Scenario,
    seed: u64,
    gui: bool,
) -> Result<Box<dyn Simulator>> {
    start_logged(backend, sumo, scenario, seed, gui, None)
}

/// Starts `backend` on a scenario. The traci backend appends SUMO's stdout and stderr to
/// `log` (a run's `sumo.log`); libsumo, in this process, runs with SUMO's warnings off.
pub fn start_logged(
    backend: Backend,
    sumo: &crate::provision::SumoInstall,
    scenario: &crate::scenario::Scenario,
    seed: u64,
    gui: bool,
    log: Option<&Path>,
) -> Result<Box<dyn Simulator>> {
    match backend {
        Backend::Traci => {
            let mut opts = traci::scenario_options(sumo, scenario, gui);
            opts.seed = seed;
            opts.log = log.map(Path::to_path_buf);
            Ok(Box::new(traci::TraciSim::start(sumo, opts)?))
        }
        #[cfg(feature = "libsumo")]
        Backend::Libsumo => {
            if gui {
                return Err(SimError::Other(
                    "--gui needs the traci backend (libsumo has no GUI)".into(),
                ));
            }
            Ok(Box::new(libsumo::LibsumoSim::for_scenario(
                sumo, scenario, seed, log,
            )?))
        }
        #[cfg(not(feature = "libsumo"))]
        Backend::Libsumo => Err(SimError::Other(
            "this build has no libsumo backend: rebuild with `cargo build --release --features \
             libsumo` (needs Python 3 with its shared library, libpython3.x) and provision the \
             pinned libsumo (`cargo run --release -- provision`)"
                .into(),
        )),
    }
}

/// The calls an episode needs. Implementations: TraCI over TCP, libsumo in-process.
pub trait Simulator {
    fn info(&self) -> &SimInfo;
    /// Current simulation time in seconds.
    fn time(&self) -> f64;
    /// Starts the scenario afresh at t = 0 with SUMO seeded with `seed`. What follows depends
    /// on `seed` alone, not on what this SUMO simulated before: SUMO re-seeds every generator
    /// on a load. (Saved states are deliberately not used: over TraCI, a load keeps the
    /// previous load's `--load-state`, and SUMO's random-number counts survive a reload, so a
    /// state saved after other simulations restores other random streams.)
    fn restart(&mut self, seed: u64) -> Result<()>;
    /// Advances to `t` seconds without reporting anything (warm-up).
    fn run_until(&mut self, t: f64) -> Result<()>;
    /// Vehicles on a lane right now.
    fn lane_occupants(&mut self, lane_id: &str) -> Result<Vec<Occupant>>;
    /// Queues a vehicle for insertion (SUMO may delay it while unsafe).
    fn add_vehicle(&mut self, spec: &VehicleInsert) -> Result<()>;
    /// Makes a vehicle drive at exactly `speed`, with no lane changes and no safety checks
    /// (scripted scenes).
    fn hold_speed(&mut self, id: &str, speed: f64) -> Result<()>;
    /// A vehicle's current state by plain getters, `None` if it is not in the simulation.
    fn vehicle_state(&mut self, id: &str) -> Result<Option<VehicleState>>;
    /// Removes a vehicle, inserted or still queued.
    fn remove_vehicle(&mut self, id: &str) -> Result<()>;
    /// Subscribes to the ego and everything within `range` metres; returns the current frame.
    fn watch_ego(&mut self, range: f64) -> Result<Frame>;
    fn set_ego_modes(&mut self, speed_mode: i32, lane_change_mode: i32) -> Result<()>;
    fn set_ego_speed(&mut self, speed: f64) -> Result<()>;
    /// Requests a change to SUMO lane index `lane`, held for `duration` seconds.
    fn change_ego_lane(&mut self, lane: u8, duration: f64) -> Result<()>;
    /// One simulation step; the frame carries the subscribed results.
    fn step(&mut self) -> Result<Frame>;
    /// sumo-gui only: follow vehicle `id` in the main view and colour it magenta, so a replay
    /// shows which one the ego is.
    fn gui_follow(&mut self, _id: &str) -> Result<()> {
        Err(SimError::Other(
            "this simulator has no GUI to follow a vehicle in".into(),
        ))
    }
    /// Ends the simulation and lets SUMO finish its output files (an FCD output is complete
    /// only after this); the simulator is unusable afterwards.
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
    /// Up to `n` steps, stopping after the step in which the ego collided or left the
    /// simulation; returns the steps run and the last step's frame. The steps in between are
    /// not reported, so a backend may skip reading them (libsumo does).
    fn advance(&mut self, n: u32) -> Result<(u32, Frame)> {
        let mut ran = 0;
        loop {
            let f = self.step()?;
            ran += 1;
            if ran >= n || ends_ego_step(&f) {
                return Ok((ran, f));
            }
        }
    }
}

/// The ego collided or is gone: the end of an episode, whatever step of a policy step it is.
pub fn ends_ego_step(f: &Frame) -> bool {
    f.ego.is_none() || f.collisions.iter().any(|c| c.involves(EGO_ID))
}
