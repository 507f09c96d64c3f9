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
pub mod observation;
pub mod reward;
pub mod ttc_grid;
pub mod vector;

use serde::Serialize;

pub use actions::Action;
pub use config::{EnvConfig, ObsMode};
pub use episode::{StepRecord, Termination};
pub use observation::Observation;

use crate::scenario::{EgoStart, Scenario};
use crate::sim::{
    EgoState, Frame, SimError, SimInfo, Simulator, VehicleInsert, VehicleState, EGO_ID,
};

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(
        "could not insert the ego on {lane} near {pos} m after {attempts} attempts \
         (no safe gap within {search} m)"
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

/// How far from the start of an edge with an upstream neighbour the ego may be inserted.
const UPSTREAM_CLEARANCE_M: f64 = 150.0;

/// After SUMO refuses to insert the ego at a spot, candidates this close to it are skipped.
const REFUSED_SPOT_RADIUS_M: f64 = 30.0;

/// Which start of the scenario's ego file an environment uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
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

/// Where the ego went in at the start of an episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    pub reward: f64,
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
}

impl Env {
    pub fn new(
        sim: Box<dyn Simulator>,
        scenario: Scenario,
        cfg: EnvConfig,
        start: StartKind,
    ) -> Result<Env> {
        let start = match start {
            StartKind::Main => scenario.ego.ego.main_start(),
            StartKind::Ramp => scenario.ego.ego.ramp.clone().ok_or_else(|| {
                EnvError::Usage(format!(
                    "{} has no [ego.ramp] section for --ego-start ramp",
                    scenario.ego_file.display()
                ))
            })?,
        };
        Ok(Env {
            sim,
            scenario,
            cfg,
            start,
            traffic: false,
            ep: None,
            episodes_begun: 0,
        })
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

    /// Policy steps in one episode (one per simulated second).
    /// The ego and the vehicles around it after the last step (`None` before an episode).
    pub fn surroundings(&self) -> Option<(&EgoState, &[VehicleState])> {
        self.ep.as_ref().map(|e| (&e.ego, e.neighbours.as_slice()))
    }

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
        self.sim
            .set_ego_modes(self.cfg.ego.speed_mode, self.cfg.ego.lane_change_mode)?;
        self.sim.set_ego_speed(target)?;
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

    /// Finds the nearest safe gap around the configured start, queues the ego there, and steps
    /// until SUMO has inserted it. Returns (lane id, position, attempts).
    fn insert_ego(&mut self) -> Result<(String, f64, u32)> {
        let edge = self.start.route[0].clone();
        let lane_id = format!("{edge}_{}", self.start.depart_lane);
        let lane_len = self.scenario.net.edges.get(&edge).map_or(0.0, |e| e.length);
        // Followers on the edge before this one are invisible to the gap search; stay clear.
        let has_upstream = self
            .scenario
            .net
            .connections
            .iter()
            .any(|(_, to)| *to == edge);
        let min_pos = if has_upstream {
            UPSTREAM_CLEARANCE_M.min(self.start.depart_pos)
        } else {
            0.0
        };
        let c = &self.cfg.ego;
        // Spots SUMO refused; a refusal usually has a reason our gap rule cannot see (a
        // neighbour half-way through a lane change into the lane), so look elsewhere next.
        let mut refused: Vec<f64> = Vec::new();
        for attempt in 1..=c.insert_attempts {
            let occ = self.sim.lane_occupants(&lane_id)?;
            let cands = insert::candidates(
                &occ,
                self.start.depart_pos,
                min_pos,
                lane_len,
                5.0,
                self.start.depart_speed,
                c.insert_search_m,
                insert::GapRule::default(),
            );
            let pick = cands.iter().copied().find(|p| {
                refused
                    .iter()
                    .all(|r| (p - r).abs() > REFUSED_SPOT_RADIUS_M)
            });
            let Some(pos) = pick else {
                // Nowhere safe right now; let the traffic move on.
                self.sim.step()?;
                continue;
            };
            self.sim.add_vehicle(&VehicleInsert {
                id: EGO_ID.into(),
                vtype: "ego".into(),
                route: self.start.route.clone(),
                lane: self.start.depart_lane,
                pos,
                speed: self.start.depart_speed,
            })?;
            let f = self.sim.step()?;
            tracing::debug!(
                attempt,
                pos,
                inserted = f.departed.iter().any(|v| v == EGO_ID),
                "ego insertion"
            );
            if f.departed.iter().any(|v| v == EGO_ID) {
                return Ok((lane_id, pos, attempt));
            }
            // SUMO judged it unsafe after all. Removing a queued vehicle takes effect in the
            // next step; adding it again before that step would lose the new one too.
            self.sim.remove_vehicle(EGO_ID)?;
            self.sim.step()?;
            refused.push(pos);
        }
        Err(EnvError::NoGap {
            lane: lane_id,
            pos: self.start.depart_pos,
            attempts: c.insert_attempts,
            search: c.insert_search_m,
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
        let exact = observation::exact_ttc(
            ego,
            neighbours,
            lanes,
            self.lane_width(&ego.road),
            o.horizon_s,
            o.missing_lane_ttc,
        );
        let exist = observation::lanes_exist(ego.lane, lanes);
        let paper = (o.mode == ObsMode::Paper).then(|| self.paper_ttc(ego, neighbours, target));
        (
            observation::observe(ego.speed, exact, paper, exist, o),
            exact,
        )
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
            road.exists(),
            o.horizon_s,
            o.missing_lane_ttc,
        )
    }

    fn goal_reached(&self, ego: &EgoState) -> bool {
        let Some(g) = &self.scenario.ego.episode.goal else {
            return false;
        };
        let route = &self.start.route;
        let (Some(gi), Some(ei)) = (
            route.iter().position(|e| *e == g.edge),
            route.iter().position(|e| *e == ego.road),
        ) else {
            return false;
        };
        ei > gi || (ei == gi && ego.lane_pos >= g.pos)
    }

    /// Whether the goal or the merge area may be reached within `horizon_s`: then every step
    /// is looked at (goal, stuck-on-the-ramp checks); otherwise a policy step's simulation
    /// steps run in one call. Conservative: the ego's speed is bounded by its current speed
    /// and the fastest target (it keeps SUMO's acceleration limits, speed mode 6), and
    /// junction-internal lengths are left out of distances.
    fn watch_every_step(&self, ego: &EgoState, horizon_s: f64) -> bool {
        let goal = self.scenario.ego.episode.goal.as_ref();
        let merge = self.scenario.ego.merge.as_ref();
        if goal.is_none() && merge.is_none() {
            return false;
        }
        let route = &self.start.route;
        let Some(ei) = route.iter().position(|e| *e == ego.road) else {
            // A junction's internal edge: no distances from here.
            return true;
        };
        let vmax = self
            .cfg
            .actions
            .target_speeds
            .iter()
            .fold(ego.speed, |a, b| a.max(*b));
        let reach = (vmax + 1.0) * horizon_s + 1.0;
        let edges = &self.scenario.net.edges;
        let len = |e: &str| edges.get(e).map_or(0.0, |i| i.length);
        // Distance along the route from the ego to `pos` on route edge `ti`.
        let distance_to = |ti: usize, pos: f64| -> f64 {
            if ti < ei {
                return f64::INFINITY;
            }
            if ti == ei {
                return pos - ego.lane_pos;
            }
            let mut d = len(&route[ei]) - ego.lane_pos;
            for e in &route[ei + 1..ti] {
                d += len(e);
            }
            d + pos
        };
        if let Some(g) = goal {
            if let Some(gi) = route.iter().position(|e| *e == g.edge) {
                if distance_to(gi, g.pos) <= reach {
                    return true;
                }
            }
        }
        if let Some(m) = merge {
            let watched = |e: &str| {
                m.ramp_edges.iter().any(|r| r == e)
                    || m.acceleration_lanes
                        .iter()
                        .any(|l| l.rsplit_once('_').is_some_and(|(edge, _)| edge == e))
            };
            for (ti, e) in route.iter().enumerate().skip(ei) {
                if watched(e) {
                    return ti == ei || distance_to(ti, 0.0) <= reach;
                }
            }
        }
        false
    }

    fn on_acceleration_lane(&self, ego: &EgoState) -> bool {
        self.scenario.ego.merge.as_ref().is_some_and(|m| {
            let id = format!("{}_{}", ego.road, ego.lane);
            m.acceleration_lanes.contains(&id)
        })
    }

    fn not_merged(&self, ego: &EgoState) -> bool {
        self.on_acceleration_lane(ego)
            || self
                .scenario
                .ego
                .merge
                .as_ref()
                .is_some_and(|m| m.ramp_edges.contains(&ego.road))
    }

    fn merging_speed(&self, ego: &EgoState, neighbours: &[VehicleState], target: f64) -> f64 {
        let Some(m) = &self.scenario.ego.merge else {
            return 0.0;
        };
        let on = |road: &str, lane: i32| m.acceleration_lanes.contains(&format!("{road}_{lane}"));
        let mut sum: f64 = neighbours
            .iter()
            .filter(|v| on(&v.road, v.lane) && v.allowed_speed > 0.0)
            .map(|v| (v.allowed_speed - v.speed) / v.allowed_speed)
            .sum();
        if on(&ego.road, ego.lane) && target > 0.0 {
            sum += (target - ego.speed) / target;
        }
        sum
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

    fn step_inner(&mut self, ep: &mut EpisodeState, action: Action) -> Result<StepOutcome> {
        let speeds = &self.cfg.actions.target_speeds;
        let new_idx = actions::next_speed_index(speeds, ep.target_idx, ep.ego.speed, action);
        if new_idx != ep.target_idx {
            let target = speeds[new_idx];
            self.sim.set_ego_speed(target)?;
            ep.target_idx = new_idx;
        }
        let target_lane = if ep.ego.road.starts_with(':') {
            // On a junction's internal edge a lane change cannot be requested.
            None
        } else {
            actions::target_lane(action, ep.ego.lane, ep.lanes)
        };
        if let Some(t) = target_lane {
            self.sim
                .change_ego_lane(t as u8, self.cfg.actions.lane_change_hold_s)?;
        }

        let substeps = self.scenario.substeps_per_second();
        let dt = self.sim.info().step_length;
        let mut collision_kind = None;
        let mut done = None;
        let mut last: Option<Frame> = None;
        let mut left = substeps;
        while left > 0 && done.is_none() {
            // Goal and merge checks look at every step. Elsewhere only a collision or the ego
            // leaving ends a policy step early, and the backend watches for those itself, so
            // the remaining steps go in one call (the same trajectory, fewer reads).
            let ego = last
                .as_ref()
                .and_then(|f| f.ego.as_ref())
                .unwrap_or(&ep.ego);
            let n = if self.watch_every_step(ego, f64::from(left) * dt) {
                1
            } else {
                left
            };
            let (ran, f) = self.sim.advance(n)?;
            left = left.saturating_sub(ran.max(1));
            if let Some(c) = f.collisions.iter().find(|c| c.involves(EGO_ID)) {
                collision_kind = Some(c.kind.clone());
                done = Some(Termination::Collision);
                break;
            }
            let Some(ego) = &f.ego else {
                done = Some(if f.teleported.iter().any(|v| v == EGO_ID) {
                    Termination::Teleported
                } else if f.arrived.iter().any(|v| v == EGO_ID) {
                    Termination::RouteEnd
                } else {
                    Termination::Removed
                });
                break;
            };
            if self.goal_reached(ego) {
                done = Some(Termination::RouteEnd);
            } else if self.on_acceleration_lane(ego) && ego.speed < 0.5 {
                ep.stuck_s += dt;
                if ep.stuck_s >= self.cfg.ego.merge_stuck_s {
                    done = Some(Termination::MergeFailed);
                }
            } else {
                ep.stuck_s = 0.0;
            }
            last = Some(f);
        }
        if let Some(f) = last {
            if let Some(e) = f.ego {
                ep.lanes = self.lanes_of(&e.road, &ep.ego.road);
                ep.ego = e;
            }
            ep.neighbours = f.neighbours;
        }
        ep.steps += 1;
        if done.is_none() && ep.steps >= self.max_steps() {
            done = Some(if self.not_merged(&ep.ego) {
                Termination::MergeFailed
            } else {
                Termination::TimeLimit
            });
        }
        ep.done = done;

        let (obs, exact) = self.observe(&ep.ego, &ep.neighbours, ep.lanes, speeds[ep.target_idx]);
        let crashed = done == Some(Termination::Collision);
        let n = speeds.len();
        let input = reward::RewardInput {
            crashed,
            right_lane: reward::right_lane_fraction(
                ep.ego.lane,
                ep.lanes,
                self.scenario.aux_lanes_on(&ep.ego.road),
            ),
            forward_speed: ep.ego.speed,
            speed_index_fraction: if n > 1 {
                ep.target_idx as f64 / (n - 1) as f64
            } else {
                1.0
            },
            lane_change: action.is_lane_change(),
            merging_speed: self.merging_speed(&ep.ego, &ep.neighbours, speeds[ep.target_idx]),
        };
        let r = if self.scenario.ego.merge.is_some() {
            reward::merge(&self.cfg.merge_reward, &input)
        } else {
            reward::highway(&self.cfg.reward, &input)
        };
        let record = StepRecord {
            episode: ep.number,
            seed: ep.seed,
            step: ep.steps,
            time: self.sim.time(),
            speed: ep.ego.speed,
            lane: ep.ego.lane,
            road: ep.ego.road.clone(),
            x: ep.ego.x,
            y: ep.ego.y,
            obs_speed: obs.speed,
            obs_ttc_left: obs.ttc[0],
            obs_ttc_current: obs.ttc[1],
            obs_ttc_right: obs.ttc[2],
            ttc_left: exact[0],
            ttc_current: exact[1],
            ttc_right: exact[2],
            action: action.index() as u8,
            target_speed: speeds[ep.target_idx],
            lc_commanded: action.is_lane_change(),
            lc_executed: target_lane.is_some(),
            reward: r,
            collision: crashed,
            collision_kind,
            nearby: observation::nearby(
                &ep.ego,
                &ep.neighbours,
                self.cfg.observation.nearby_radius_m,
            ),
            done,
        };
        Ok(StepOutcome {
            observation: obs,
            reward: r,
            done,
            record,
        })
    }
}
