//! The stages of one policy step, in the order `Env::step` runs them: apply the action, run
//! the simulation steps of one second, decide the termination, compute the reward and fill
//! the step's record.

use super::observation::{self, LaneTtc};
use super::Termination;
use super::{actions, reward, Action, Env, EpisodeState, Observation, Result, StepRecord};
use crate::sim::{EgoState, Frame, EGO_ID};

/// A change of speed within one policy step that SUMO's driver's record calls FASTER or
/// SLOWER, m/s (below it: IDLE).
pub const SUMO_SPEED_CHANGE: f64 = 1.0;

/// What the agent asked for and what of it reached SUMO.
pub(super) struct Acted {
    pub action: Action,
    /// A lane change was requested from SUMO (not on a junction, not off the road, not
    /// into a lane closed to the ego's class).
    pub lc_executed: bool,
}

/// Why a policy step's simulation ended before its second was up.
pub(super) struct Ended {
    pub why: Termination,
    /// SUMO's collision type when the ego collided.
    pub collision_kind: Option<String>,
}

impl Ended {
    fn plain(why: Termination) -> Ended {
        Ended {
            why,
            collision_kind: None,
        }
    }
}

impl Env {
    /// Sends `action` to SUMO: the new target speed when it changes, and the lane change
    /// when there is a lane to change to.
    pub(super) fn apply_action(&mut self, ep: &mut EpisodeState, action: Action) -> Result<Acted> {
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
            // A lane closed to the ego's class is no lane: the change is not requested.
            let net = &self.scenario.net;
            actions::target_lane(action, ep.ego.lane, ep.lanes)
                .filter(|&t| net.usable(&ep.ego.road, t, &self.scenario.ego_class))
        };
        if let Some(t) = target_lane {
            self.sim
                .change_ego_lane(t as u8, self.cfg.actions.lane_change_hold_s)?;
        }
        Ok(Acted {
            action,
            lc_executed: target_lane.is_some(),
        })
    }

    /// The meta-action that describes what SUMO's driver did in the step from `before` (road,
    /// lane, speed): a lane change on the same road, else a speed change of more than
    /// [`SUMO_SPEED_CHANGE`] m/s, else IDLE. The target speed follows the speed, so the paper's
    /// observation and the reward's speed terms read as for an agent at that speed.
    pub(super) fn what_sumo_did(
        &self,
        ep: &mut EpisodeState,
        before: &(String, i32, f64),
    ) -> Acted {
        let (road, lane, speed) = before;
        let ego = &ep.ego;
        let action = if ego.road == *road && ego.lane > *lane {
            Action::LaneLeft
        } else if ego.road == *road && ego.lane < *lane {
            Action::LaneRight
        } else if ego.speed > speed + SUMO_SPEED_CHANGE {
            Action::Faster
        } else if ego.speed < speed - SUMO_SPEED_CHANGE {
            Action::Slower
        } else {
            Action::Idle
        };
        ep.target_idx = actions::nearest_index(&self.cfg.actions.target_speeds, ego.speed);
        Acted {
            action,
            lc_executed: action.is_lane_change(),
        }
    }

    /// Runs the simulation steps of one policy step, ending early when the ego collides,
    /// leaves, passes the goal or stands on the acceleration lane too long. `ep` gets the ego
    /// and the neighbours of the last frame without a collision of the ego or its departure.
    pub(super) fn simulate(&mut self, ep: &mut EpisodeState) -> Result<Option<Ended>> {
        let dt = self.sim.info().step_length;
        let mut ended = None;
        let mut last: Option<Frame> = None;
        let mut left = self.scenario.substeps_per_second();
        while left > 0 && ended.is_none() {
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
            let ego = match ego_in(&f) {
                Ok(ego) => ego,
                Err(end) => {
                    ended = Some(end);
                    break;
                }
            };
            ended = self
                .goal_or_stuck(ego, &mut ep.stuck_s, dt)
                .map(Ended::plain);
            last = Some(f);
        }
        if let Some(f) = last {
            if let Some(e) = f.ego {
                ep.lanes = self.lanes_of(&e.road, &ep.ego.road);
                ep.ego = e;
            }
            ep.neighbours = f.neighbours;
        }
        Ok(ended)
    }

    /// The end of an episode whose policy step ran its full second: its time is up after
    /// `max_steps` steps, a failed merge if the ego is still on the ramp or the acceleration
    /// lane then.
    pub(super) fn time_limit(&self, ep: &EpisodeState) -> Option<Termination> {
        (ep.steps >= self.max_steps()).then(|| {
            if self.not_merged(&ep.ego) {
                Termination::MergeFailed
            } else {
                Termination::TimeLimit
            }
        })
    }

    /// highway-env's reward (its merge variant in merge scenarios) for the state after the
    /// step, as evaluation reports it and as training optimises it (`[training]`; the same
    /// number where that is unset).
    pub(super) fn reward(&self, ep: &EpisodeState, action: Action) -> (f64, f64) {
        let speeds = &self.cfg.actions.target_speeds;
        let n = speeds.len();
        let input = reward::RewardInput {
            crashed: ep.done == Some(Termination::Collision),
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
        let t = &self.cfg.training;
        // A goal ends the episode sooner the faster the ego drives: per metre, the return
        // stops ranking slow agents above fast ones.
        let per_metre =
            t.per_metre == Some(true) && self.scenario.ego.episode.goal.is_some() && !input.crashed;
        let metres = if per_metre {
            ep.ego.speed / super::config::PER_METRE_REFERENCE_M
        } else {
            1.0
        };
        if self.scenario.ego.merge.is_some() {
            let w = &self.cfg.merge_reward;
            let train = reward::merge(&t.merge(w), &input) * metres;
            (reward::merge(w, &input), train)
        } else {
            let w = &self.cfg.reward;
            (
                reward::highway(w, &input),
                reward::highway(&t.highway(w), &input) * metres,
            )
        }
    }

    /// The step as evaluation and the CSV logs keep it.
    pub(super) fn record(
        &self,
        ep: &EpisodeState,
        acted: &Acted,
        collision_kind: Option<String>,
        (obs, exact): (&Observation, LaneTtc),
        reward: f64,
    ) -> StepRecord {
        let ego = &ep.ego;
        StepRecord {
            episode: ep.number,
            seed: ep.seed,
            step: ep.steps,
            time: self.sim.time(),
            speed: ego.speed,
            lane: ego.lane,
            road: ego.road.clone(),
            x: ego.x,
            y: ego.y,
            obs_speed: obs.speed,
            obs_ttc_left: obs.ttc[0],
            obs_ttc_current: obs.ttc[1],
            obs_ttc_right: obs.ttc[2],
            ttc_left: exact[0],
            ttc_current: exact[1],
            ttc_right: exact[2],
            action: acted.action.index() as u8,
            target_speed: self.cfg.actions.target_speeds[ep.target_idx],
            lc_commanded: acted.action.is_lane_change(),
            lc_executed: acted.lc_executed,
            reward,
            collision: ep.done == Some(Termination::Collision),
            collision_kind,
            nearby: observation::nearby(ego, &ep.neighbours, self.cfg.observation.nearby_radius_m),
            done: ep.done,
        }
    }
}

/// The ego in frame `f`, or why the policy step ends without it: a collision (SUMO's type
/// kept), a teleport, the end of its route or another removal.
fn ego_in(f: &Frame) -> std::result::Result<&EgoState, Ended> {
    if let Some(c) = f.collisions.iter().find(|c| c.involves(EGO_ID)) {
        return Err(Ended {
            why: Termination::Collision,
            collision_kind: Some(c.kind.clone()),
        });
    }
    f.ego.as_ref().ok_or_else(|| {
        Ended::plain(if f.teleported.iter().any(|v| v == EGO_ID) {
            Termination::Teleported
        } else if f.arrived.iter().any(|v| v == EGO_ID) {
            Termination::RouteEnd
        } else {
            Termination::Removed
        })
    })
}
