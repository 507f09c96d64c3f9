//! Inserting the ego near its configured start. SUMO delays an insertion at a fixed spot
//! while it is unsafe, often for seconds in dense traffic; instead we look for the nearest
//! position where the ego fits with safe gaps to its leader and follower, queue it there and
//! step until SUMO has inserted it, trying elsewhere when SUMO refuses.

use super::{Env, EnvError, Result};
use crate::sim::{Occupant, VehicleInsert, EGO_ID};

/// How far from the start of an edge with an upstream neighbour the ego may be inserted.
const UPSTREAM_CLEARANCE_M: f64 = 150.0;

/// After SUMO refuses to insert the ego at a spot, candidates this close to it are skipped.
const REFUSED_SPOT_RADIUS_M: f64 = 30.0;

/// The ego's length, metres, as its vehicle type in `sumo_nets/vtypes.add.xml` gives it.
const EGO_LENGTH_M: f64 = 5.0;

/// The gaps SUMO's insertion check demands, measured against SUMO 1.28's refusals:
/// - behind a leader at `v_l`, the ego (speed `v`) must be able to keep its safe speed:
///   `g >= minGap + tau v + (v² - v_l²) / 2b`, with the ego's tau and deceleration;
/// - a follower at `v_f` needs its secure gap to the ego:
///   `g >= minGap_f + tau_f v_f + v_f² / 2b_f - v² / 2b`, with the most demanding background
///   type's parameters (trucks: minGap 3, tau 1.2, decel 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapRule {
    pub ego_min_gap: f64,
    pub ego_tau: f64,
    pub ego_decel: f64,
    pub other_min_gap: f64,
    pub other_tau: f64,
    pub other_decel: f64,
    /// Safety factor on the speed-dependent part.
    pub margin: f64,
}

impl Default for GapRule {
    fn default() -> Self {
        GapRule {
            ego_min_gap: 2.5,
            ego_tau: 1.0,
            ego_decel: 6.0,
            other_min_gap: 3.0,
            other_tau: 1.2,
            other_decel: 4.0,
            margin: 1.05,
        }
    }
}

impl GapRule {
    /// Room the ego needs behind a leader driving at `v_leader`.
    pub fn ahead(&self, v_ego: f64, v_leader: f64) -> f64 {
        let g =
            self.ego_tau * v_ego + (v_ego * v_ego - v_leader * v_leader) / (2.0 * self.ego_decel);
        self.ego_min_gap + self.margin * g.max(0.0)
    }

    /// Room a follower at `v_follower` needs behind the ego.
    pub fn behind(&self, v_follower: f64, v_ego: f64) -> f64 {
        let g = self.other_tau * v_follower + v_follower * v_follower / (2.0 * self.other_decel)
            - v_ego * v_ego / (2.0 * self.ego_decel);
        self.other_min_gap + self.margin * g.max(0.0)
    }
}

/// Where on a lane the ego is wanted: near `desired` (its front, metres along the lane),
/// within `search` metres of it and inside `[min_pos, lane_len]` (`min_pos` keeps clear of the
/// lane's start, where followers on the edge before it are not among the lane's occupants),
/// for an ego `ego_len` long entering at `speed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wanted {
    pub desired: f64,
    pub search: f64,
    pub min_pos: f64,
    pub lane_len: f64,
    pub ego_len: f64,
    pub speed: f64,
}

/// Candidate front positions for the ego on a lane, nearest to `want.desired` first.
pub fn candidates(occupants: &[Occupant], want: &Wanted, rule: GapRule) -> Vec<f64> {
    let Wanted {
        desired,
        search,
        min_pos,
        lane_len,
        ego_len,
        speed,
    } = *want;
    let mut occ: Vec<&Occupant> = occupants.iter().collect();
    occ.sort_by(|a, b| a.pos.total_cmp(&b.pos));
    let window = (desired - search, desired + search);
    let mut out = Vec::new();
    // Intervals between consecutive vehicles, plus before the first and after the last.
    for i in 0..=occ.len() {
        let follower = i.checked_sub(1).map(|j| occ[j]);
        let leader = occ.get(i).copied();
        let lo = match follower {
            Some(f) => f.pos + ego_len + rule.behind(f.speed, speed),
            None => min_pos,
        };
        let hi = match leader {
            Some(l) => l.pos - l.length - rule.ahead(speed, l.speed),
            None => lane_len,
        };
        let lo = lo.max(window.0).max(min_pos).max(ego_len);
        let hi = hi.min(window.1).min(lane_len);
        if lo <= hi {
            out.push(desired.clamp(lo, hi));
        }
    }
    out.sort_by(|a, b| (a - desired).abs().total_cmp(&(b - desired).abs()));
    out
}

impl Env {
    /// Finds the nearest safe gap around the configured start, queues the ego there, and steps
    /// until SUMO has inserted it. Returns (lane id, position, attempts).
    pub(super) fn insert_ego(&mut self) -> Result<(String, f64, u32)> {
        let lane_id = format!("{}_{}", self.start.route[0], self.start.depart_lane);
        let want = self.wanted();
        let attempts = self.cfg.ego.insert_attempts;
        // Spots SUMO refused; a refusal usually has a reason our gap rule cannot see (a
        // neighbour half-way through a lane change into the lane), so look elsewhere next.
        let mut refused: Vec<f64> = Vec::new();
        for attempt in 1..=attempts {
            let occ = self.sim.lane_occupants(&lane_id)?;
            let cands = candidates(&occ, &want, GapRule::default());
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
            if self.try_insert_at(pos, attempt)? {
                return Ok((lane_id, pos, attempt));
            }
            refused.push(pos);
        }
        Err(EnvError::NoGap {
            lane: lane_id,
            pos: self.start.depart_pos,
            attempts,
            search: want.search,
        })
    }

    /// Where on its start lane the ego is wanted, from the configured start.
    fn wanted(&self) -> Wanted {
        let edge = &self.start.route[0];
        // Followers on the edge before this one are invisible to the gap search; stay clear.
        let has_upstream = self
            .scenario
            .net
            .connections
            .iter()
            .any(|(_, to)| to == edge);
        Wanted {
            desired: self.start.depart_pos,
            search: self.cfg.ego.insert_search_m,
            min_pos: if has_upstream {
                UPSTREAM_CLEARANCE_M.min(self.start.depart_pos)
            } else {
                0.0
            },
            lane_len: self.scenario.net.edges.get(edge).map_or(0.0, |e| e.length),
            ego_len: EGO_LENGTH_M,
            speed: self.start.depart_speed,
        }
    }

    /// Queues the ego at `pos` and steps once; whether SUMO inserted it. A refused ego is
    /// taken out of the queue again.
    fn try_insert_at(&mut self, pos: f64, attempt: u32) -> Result<bool> {
        self.sim.add_vehicle(&VehicleInsert {
            id: EGO_ID.into(),
            vtype: "ego".into(),
            route: self.start.route.clone(),
            lane: self.start.depart_lane,
            pos,
            speed: self.start.depart_speed,
        })?;
        let f = self.sim.step()?;
        let inserted = f.departed.iter().any(|v| v == EGO_ID);
        tracing::debug!(attempt, pos, inserted, "ego insertion");
        if !inserted {
            // SUMO judged it unsafe after all. Removing a queued vehicle takes effect in the
            // next step; adding it again before that step would lose the new one too.
            self.sim.remove_vehicle(EGO_ID)?;
            self.sim.step()?;
        }
        Ok(inserted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 km lane, a 5 m ego entering at 25 m/s.
    fn wanted(desired: f64, min_pos: f64, search: f64) -> Wanted {
        Wanted {
            desired,
            search,
            min_pos,
            lane_len: 2000.0,
            ego_len: 5.0,
            speed: 25.0,
        }
    }

    fn occ(pos: f64, speed: f64) -> Occupant {
        Occupant {
            id: format!("v{pos}"),
            pos,
            length: 5.0,
            speed,
        }
    }

    #[test]
    fn an_empty_lane_takes_the_configured_spot() {
        assert_eq!(
            candidates(&[], &wanted(400.0, 0.0, 300.0), GapRule::default()),
            [400.0]
        );
    }

    #[test]
    fn a_blocked_spot_moves_to_the_nearest_safe_gap() {
        let r = GapRule::default();
        // A car right at the desired spot; the nearest free spot is behind or ahead of it.
        let c = candidates(&[occ(402.0, 25.0)], &wanted(400.0, 0.0, 300.0), r);
        assert_eq!(c.len(), 2);
        // Behind it: its back (397) minus the room the ego needs.
        let behind_it = 397.0 - r.ahead(25.0, 25.0);
        // Ahead of it: its front + ego length + the room it needs behind the ego.
        let ahead_of_it = 402.0 + 5.0 + r.behind(25.0, 25.0);
        assert!((c[0] - behind_it).abs() < 1e-9, "{c:?}");
        assert!((c[1] - ahead_of_it).abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn a_full_window_gives_nothing() {
        let cars: Vec<_> = (0..100)
            .map(|i| occ(100.0 + 8.0 * f64::from(i), 25.0))
            .collect();
        assert!(candidates(&cars, &wanted(400.0, 0.0, 100.0), GapRule::default()).is_empty());
    }

    #[test]
    fn the_secure_gap_follows_krauss() {
        let r = GapRule {
            margin: 1.0,
            ..GapRule::default()
        };
        assert!(r.behind(35.0, 25.0) > r.behind(25.0, 25.0));
        // A truck at 26 m/s behind the ego at 25: 3 + 1.2*26 + 26²/8 - 25²/12
        let want = 3.0 + 1.2 * 26.0 + 676.0 / 8.0 - 625.0 / 12.0;
        assert!((r.behind(26.0, 25.0) - want).abs() < 1e-9);
        // Cases SUMO 1.28 refused: 23.5 m behind a car at 23.8 m/s; 31.5 m ahead of one at
        // 24.1 m/s.
        assert!(r.ahead(25.0, 23.8) > 23.5);
        assert!(r.behind(24.1, 25.0) > 31.5);
        // Behind a much faster leader only the minimum gap is needed.
        assert_eq!(r.ahead(10.0, 40.0), 2.5);
    }

    #[test]
    fn the_lane_start_is_avoided() {
        let c = candidates(&[], &wanted(50.0, 150.0, 300.0), GapRule::default());
        assert_eq!(c, [150.0]);
    }
}
