//! The merge scenario's checks on the ego: the goal passed, standing on the acceleration lane,
//! not merged when the time runs out, highway-env's merging-speed penalty, and when the
//! ego is close enough to the goal or the merge area for every simulation step to be looked at.

use super::{Env, Termination};
use crate::sim::{EgoState, VehicleState};

/// Below this speed (m/s) an ego on the acceleration lane counts as standing.
const STANDING_MPS: f64 = 0.5;

impl Env {
    pub(super) fn goal_reached(&self, ego: &EgoState) -> bool {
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

    /// What ends a policy step after any one simulation step besides a collision or the ego
    /// leaving: the goal passed, or the ego standing on the acceleration lane for
    /// `merge_stuck_s` seconds (counted in `stuck_s`, reset once it moves or leaves the lane).
    pub(super) fn goal_or_stuck(
        &self,
        ego: &EgoState,
        stuck_s: &mut f64,
        dt: f64,
    ) -> Option<Termination> {
        if self.goal_reached(ego) {
            return Some(Termination::RouteEnd);
        }
        if self.on_acceleration_lane(ego) && ego.speed < STANDING_MPS {
            *stuck_s += dt;
            if *stuck_s >= self.cfg.ego.merge_stuck_s {
                return Some(Termination::MergeFailed);
            }
        } else {
            *stuck_s = 0.0;
        }
        None
    }

    /// Whether the goal or the merge area may be reached within `horizon_s`: then every step
    /// is looked at (goal, stuck-on-the-ramp checks); otherwise a policy step's simulation
    /// steps run in one call. Conservative: the ego's speed is bounded by its current speed
    /// and the fastest target (it keeps SUMO's acceleration limits, speed mode 6), and
    /// junction-internal lengths are left out of distances.
    pub(super) fn watch_every_step(&self, ego: &EgoState, horizon_s: f64) -> bool {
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
        let distance_to = |ti: usize, pos: f64| self.route_distance(ego, ei, ti, pos);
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

    /// Distance along the route from the ego (on route edge `ei`) to `pos` on route edge `ti`;
    /// infinite for an edge already behind it.
    fn route_distance(&self, ego: &EgoState, ei: usize, ti: usize, pos: f64) -> f64 {
        if ti < ei {
            return f64::INFINITY;
        }
        if ti == ei {
            return pos - ego.lane_pos;
        }
        let route = &self.start.route;
        let edges = &self.scenario.net.edges;
        let len = |e: &str| edges.get(e).map_or(0.0, |i| i.length);
        let mut d = len(&route[ei]) - ego.lane_pos;
        for e in &route[ei + 1..ti] {
            d += len(e);
        }
        d + pos
    }

    pub(super) fn on_acceleration_lane(&self, ego: &EgoState) -> bool {
        self.scenario.ego.merge.as_ref().is_some_and(|m| {
            let id = format!("{}_{}", ego.road, ego.lane);
            m.acceleration_lanes.contains(&id)
        })
    }

    pub(super) fn not_merged(&self, ego: &EgoState) -> bool {
        self.on_acceleration_lane(ego)
            || self
                .scenario
                .ego
                .merge
                .as_ref()
                .is_some_and(|m| m.ramp_edges.contains(&ego.road))
    }

    /// highway-env's merging-speed term: how far below their allowed speed (the ego: below its
    /// target) the vehicles on the acceleration lane drive, summed; 0 off the merge.
    pub(super) fn merging_speed(
        &self,
        ego: &EgoState,
        neighbours: &[VehicleState],
        target: f64,
    ) -> f64 {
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
}
