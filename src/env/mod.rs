//! The driving environment every agent uses: `reset` with a seed, `step` with a meta-action,
//! the paper's 4-value observation, highway-env's reward, and why the episode ended.
//!
//! A reset restarts SUMO with the episode's seed and warms the traffic up, so an episode depends
//! on its seed alone, whatever the environment ran before. Training can instead keep the
//! traffic running and re-insert the ego (`reset_continue`), which costs no warm-up at all.

pub mod actions;
pub mod config;
pub mod episode;
pub mod insert;
mod merge;
pub mod observation;
pub mod remote;
pub mod render;
pub mod reward;
mod step;
pub mod ttc_grid;
pub mod vector;

use serde::{Deserialize, Serialize};

pub use actions::Action;
pub use config::{EnvConfig, ObsMode};
pub use episode::{StepRecord, Termination};
pub use observation::Observation;

use crate::scenario::{EgoStart, Scenario};
use crate::sim::{EgoState, SimError, SimInfo, Simulator, VehicleState, EGO_ID};

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(
        "could not insert the ego on {lane} near {pos} m after {attempts} attempts \
         (no safe gap within {search} m): widen the search (`[ego] insert_search_m`, \
         `insert_attempts` in the env config), move the start (`depart_lane`, `depart_pos` in \
         the ego file) or thin the traffic (`--demand-scale`)"
    )]
    NoGap {
        lane: String,
        pos: f64,
        attempts: u32,
        search: f64,
    },
    #[error("{0}")]
    Usage(String),
}

pub type Result<T> = std::result::Result<T, EnvError>;

/// Seeds tried, in order, when the traffic of seed `s` leaves the ego no gap to enter:
/// `s + k * NO_GAP_STRIDE` for k = 1 ..= [`NO_GAP_TRIES`]: above every evaluation seed
/// (below `eval::MAX_EPISODES`) and training seed (below 101,000,000), below SUMO's largest
/// (`--seed` is a 32-bit int).
pub const NO_GAP_STRIDE: u64 = 200_000_000;
pub const NO_GAP_TRIES: u64 = 4;

/// Which start of the scenario's ego file an environment uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    #[default]
    Main,
    Ramp,
}

impl crate::named::Named for StartKind {
    const ALL: &'static [Self] = &[StartKind::Main, StartKind::Ramp];

    fn name(self) -> &'static str {
        match self {
            StartKind::Main => "main",
            StartKind::Ramp => "ramp",
        }
    }
}

/// Who drives the ego.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Driver {
    /// The agent's meta-actions, through the configured speed and lane-change modes.
    #[default]
    Agent,
    /// SUMO's own models of the ego's vType (car-following and lane changing) with SUMO's
    /// default speed and lane-change modes; the agent's actions are ignored and each step
    /// records what SUMO did instead.
    Sumo,
}

/// SUMO's default speed mode (every safety check on) and lane-change mode (strategic,
/// cooperative, speed-gain and keep-right changes, none overriding safety): what a vehicle
/// runs with when no TraCI client touched it.
pub const SUMO_DEFAULT_SPEED_MODE: i32 = 31;
pub const SUMO_DEFAULT_LANE_CHANGE_MODE: i32 = 1621;

/// Where the ego went in at the start of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResetInfo {
    /// `None` for a continued (unseeded) reset.
    pub seed: Option<u64>,
    pub time: f64,
    pub lane: String,
    pub requested_pos: f64,
    pub inserted_pos: f64,
    pub attempts: u32,
    /// The ego's true speed at the start (the observation's may be rounded).
    pub speed: f64,
    pub observation: Observation,
}

/// The outcome of one `step`.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    pub observation: Observation,
    /// The evaluation reward (the one every return is reported in).
    pub reward: f64,
    /// What training optimises (`[training]`; `reward` where that is unset).
    pub train_reward: f64,
    pub done: Option<Termination>,
    pub record: StepRecord,
}

struct EpisodeState {
    number: u64,
    seed: Option<u64>,
    steps: u32,
    target_idx: usize,
    ego: EgoState,
    neighbours: Vec<VehicleState>,
    lanes: u32,
    stuck_s: f64,
    done: Option<Termination>,
}

pub struct Env {
    sim: Box<dyn Simulator>,
    scenario: Scenario,
    cfg: EnvConfig,
    start: EgoStart,
    /// Some traffic is loaded (a reset ran), so `reset_continue` can keep it running.
    traffic: bool,
    ep: Option<EpisodeState>,
    episodes_begun: u64,
    driver: Driver,
}

impl Env {
    pub fn new(
        sim: Box<dyn Simulator>,
        scenario: Scenario,
        cfg: EnvConfig,
        start: StartKind,
    ) -> Result<Env> {
        // The simulator was started with the scenario's traffic options; settings naming
        // other traffic would be recorded beside results of the net's own.
        if scenario.traffic != cfg.traffic {
            return Err(EnvError::Usage(format!(
                "the environment settings ask for traffic {} but {} was started with {}",
                cfg.traffic.label(),
                scenario.name,
                scenario.traffic.label()
            )));
        }
        let start = match start {
            StartKind::Main => scenario.ego.ego.main_start(),
            StartKind::Ramp => scenario.ego.ego.ramp.clone().ok_or_else(|| {
                EnvError::Usage(format!(
                    "{} has no [ego.ramp] section for --ego-start ramp",
                    scenario.ego_file.display()
                ))
            })?,
        };
        // An ego file's `[speeds]` replaces the settings' targets and the reward's range.
        let cfg = match scenario.ego.target_speeds(&scenario.net) {
            Some(t) => cfg.with_target_speeds(t),
            None => cfg,
        };
        Ok(Env {
            sim,
            scenario,
            cfg,
            start,
            traffic: false,
            ep: None,
            episodes_begun: 0,
            driver: Driver::Agent,
        })
    }

    /// Who drives the ego from the next episode on.
    pub fn set_driver(&mut self, driver: Driver) {
        self.driver = driver;
    }

    pub fn driver(&self) -> Driver {
        self.driver
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    pub fn sim_info(&self) -> &SimInfo {
        self.sim.info()
    }

    /// The backend, for tests and benchmarks that set scenes up by hand.
    pub fn sim_mut(&mut self) -> &mut dyn Simulator {
        self.sim.as_mut()
    }

    /// The ego and the vehicles around it after the last step (`None` before an episode).
    pub fn surroundings(&self) -> Option<(&EgoState, &[VehicleState])> {
        self.ep.as_ref().map(|e| (&e.ego, e.neighbours.as_slice()))
    }

    /// Policy steps in one episode (one per simulated second).
    pub fn max_steps(&self) -> u32 {
        self.scenario.ego.episode.duration_s.ceil() as u32
    }

    /// Starts an episode on the warmed-up traffic of `seed`: SUMO restarted with the seed and
    /// run to the end of the warm-up. The same seed gives the same start in any environment,
    /// after any history (`eval --jobs` relies on it), on both backends.
    pub fn reset(&mut self, seed: u64) -> Result<ResetInfo> {
        self.load_traffic(seed)?;
        self.begin(Some(seed))
    }

    /// [`Env::reset`] on `seed`, or, where dense traffic leaves no gap for the ego, on the next
    /// substitute seed that does (`seed + k NO_GAP_STRIDE`); returns the seed that ran. Which
    /// seeds are replaced depends on the traffic alone, never on the agent, so every agent
    /// (and the baselines beside it) drives the same episodes.
    pub fn reset_with_a_gap(&mut self, seed: u64) -> Result<(u64, ResetInfo)> {
        let mut s = seed;
        for k in 1..=NO_GAP_TRIES {
            match self.reset(s) {
                Err(EnvError::NoGap { .. }) => {
                    let next = seed.saturating_add(k * NO_GAP_STRIDE);
                    tracing::warn!(
                        "seed {s}: no gap for the ego in this traffic; seed {next} instead"
                    );
                    s = next;
                }
                other => return other.map(|info| (s, info)),
            }
        }
        Ok((s, self.reset(s)?))
    }

    /// The warmed-up traffic of `seed` with no ego and no episode (for timing SUMO alone on
    /// the same traffic as the episodes).
    pub fn load_traffic(&mut self, seed: u64) -> Result<()> {
        self.ep = None;
        self.sim.restart(seed)?;
        self.sim.run_until(self.scenario.ego.episode.warmup_s)?;
        self.traffic = true;
        Ok(())
    }

    /// Starts an episode in the running traffic: the ego (if still there) is removed and
    /// inserted again at its start. Deterministic given the seed of the last `reset`.
    pub fn reset_continue(&mut self) -> Result<ResetInfo> {
        if !self.traffic {
            return self.reset(0);
        }
        self.remove_ego_if_present()?;
        self.begin(None)
    }

    /// Removes the ego unless SUMO already did (collision, arrival).
    fn remove_ego_if_present(&mut self) -> Result<()> {
        match self.sim.remove_vehicle(EGO_ID) {
            Err(e) if e.is_refused() => Ok(()),
            Ok(()) => Ok(()),
            Err(e) => Err(e.into()),
        }
    }

    fn begin(&mut self, seed: Option<u64>) -> Result<ResetInfo> {
        self.ep = None;
        let (lane_id, pos, attempts) = self.insert_ego()?;
        let speeds = &self.cfg.actions.target_speeds;
        let target_idx = actions::nearest_index(speeds, self.start.depart_speed);
        let target = speeds[target_idx];
        match self.driver {
            Driver::Agent => {
                self.sim
                    .set_ego_modes(self.cfg.ego.speed_mode, self.cfg.ego.lane_change_mode)?;
                self.sim.set_ego_speed(target)?;
            }
            Driver::Sumo => self
                .sim
                .set_ego_modes(SUMO_DEFAULT_SPEED_MODE, SUMO_DEFAULT_LANE_CHANGE_MODE)?,
        }
        let frame = self.sim.watch_ego(self.cfg.observation.context_range_m)?;
        self.episodes_begun += 1;
        let ego = frame
            .ego
            .clone()
            .ok_or_else(|| SimError::Other("the ego vanished right after insertion".into()))?;
        let lanes = self.lanes_of(&ego.road, self.start.route[0].as_str());
        let (obs, _) = self.observe(&ego, &frame.neighbours, lanes, target);
        let speed = ego.speed;
        self.ep = Some(EpisodeState {
            number: self.episodes_begun,
            seed,
            steps: 0,
            target_idx,
            ego,
            neighbours: frame.neighbours,
            lanes,
            stuck_s: 0.0,
            done: None,
        });
        Ok(ResetInfo {
            seed,
            time: self.sim.time(),
            lane: lane_id,
            requested_pos: self.start.depart_pos,
            inserted_pos: pos,
            attempts,
            speed,
            observation: obs,
        })
    }

    /// Lanes of `road`, or of `fallback` on internal junction edges that the net file
    /// does not list.
    fn lanes_of(&self, road: &str, fallback: &str) -> u32 {
        let e = &self.scenario.net.edges;
        e.get(road)
            .or_else(|| e.get(fallback))
            .map_or(1, |i| i.lanes)
    }

    fn lane_width(&self, road: &str) -> f64 {
        self.scenario.net.edges.get(road).map_or(3.2, |e| e.width)
    }

    /// The observation in the configured mode, and the exact geometric TTCs (recorded in
    /// every mode). `target` is the ego's target speed, highway-env's ego speed in paper mode.
    fn observe(
        &self,
        ego: &EgoState,
        neighbours: &[VehicleState],
        lanes: u32,
        target: f64,
    ) -> (Observation, observation::LaneTtc) {
        let o = &self.cfg.observation;
        let class = &self.scenario.ego_class;
        let exist = self
            .scenario
            .net
            .neighbours_usable(&ego.road, ego.lane, lanes, class);
        let exact = observation::exact_ttc(
            ego,
            neighbours,
            exist,
            self.lane_width(&ego.road),
            o.horizon_s,
            o.missing_lane_ttc,
        );
        let paper = (o.mode == ObsMode::Paper).then(|| self.paper_ttc(ego, neighbours, target));
        let capped = o.headway_factor.is_some() || o.side_headway_factor.is_some();
        let headways = if capped {
            observation::lane_headways(ego, neighbours, self.lane_width(&ego.road))
        } else {
            [None; 3]
        };
        let mut obs = observation::observe(ego.speed, exact, paper, exist, headways, o);
        if o.kinematics {
            obs.lanes = Some(observation::lane_kinematics(
                ego,
                neighbours,
                exist,
                self.lane_width(&ego.road),
                o.horizon_s,
            ));
        }
        (obs, exact)
    }

    /// highway-env's TTC grid for the ego's speed index, decoded as the authors did.
    fn paper_ttc(
        &self,
        ego: &EgoState,
        neighbours: &[VehicleState],
        target: f64,
    ) -> observation::LaneTtc {
        let net = &self.scenario.net;
        let road = ttc_grid::EgoRoad::of(net, ego);
        let heading = if ego.road.starts_with(':') {
            None
        } else {
            net.lane_heading(&format!("{}_{}", ego.road, ego.lane), ego.lane_pos)
        };
        let vehicles =
            ttc_grid::grid_vehicles(net, ego, &road, heading.unwrap_or(ego.angle), neighbours);
        let o = &self.cfg.observation;
        ttc_grid::decode(
            target,
            &vehicles,
            road.exists(net, &self.scenario.ego_class),
            o.horizon_s,
            o.missing_lane_ttc,
        )
    }

    /// Applies `action` for one policy step (1 s of simulated time).
    pub fn step(&mut self, action: Action) -> Result<StepOutcome> {
        let mut ep = self
            .ep
            .take()
            .ok_or_else(|| EnvError::Usage("step() before reset()".into()))?;
        if ep.done.is_some() {
            self.ep = Some(ep);
            return Err(EnvError::Usage(
                "step() after the episode ended; call reset()".into(),
            ));
        }
        let result = self.step_inner(&mut ep, action);
        self.ep = Some(ep);
        result
    }

    /// One policy step as highway-env's `AbstractEnv.step` reads (src/env/step.rs has the
    /// stages): act, simulate a second, decide whether the episode ended, observe, reward, and
    /// record.
    fn step_inner(&mut self, ep: &mut EpisodeState, action: Action) -> Result<StepOutcome> {
        let before = (ep.ego.road.clone(), ep.ego.lane, ep.ego.speed);
        let mut acted = match self.driver {
            Driver::Agent => self.apply_action(ep, action)?,
            Driver::Sumo => step::Acted {
                action: Action::Idle,
                lc_executed: false,
            },
        };
        let ended = self.simulate(ep)?;
        if self.driver == Driver::Sumo {
            acted = self.what_sumo_did(ep, &before);
        }
        ep.steps += 1;
        let (done, collision_kind) = match ended {
            Some(e) => (Some(e.why), e.collision_kind),
            None => (self.time_limit(ep), None),
        };
        ep.done = done;
        let target = self.cfg.actions.target_speeds[ep.target_idx];
        let (obs, exact) = self.observe(&ep.ego, &ep.neighbours, ep.lanes, target);
        let (reward, train_reward) = self.reward(ep, acted.action);
        let record = self.record(ep, &acted, collision_kind, (&obs, exact), reward);
        Ok(StepOutcome {
            observation: obs,
            reward,
            train_reward,
            done,
            record,
        })
    }
}
