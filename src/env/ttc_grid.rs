//! highway-env's time-to-collision grid, as the authors observed it: `compute_ttc_grid`
//! (highway_env/envs/common/finite_mdp.py) for the ego's own speed index, the
//! `TimeToCollision` observation's window of three lanes around the ego, and the authors'
//! decoding (first occupied 1 s bin + 1, else the horizon). Pure functions.
//!
//! What highway-env does, and so what `--obs-mode paper` does:
//! - the ego speed in every TTC is the **target** speed of its current speed index, not its
//!   actual speed; a vehicle driving at exactly that speed is skipped;
//! - every vehicle closing on the ego counts, ahead or behind, in every lane including the
//!   ego's own; one moving away (negative TTC) does not;
//! - each vehicle gives three collision points: the centre distance, and the centre distance
//!   plus and minus half the sum of the two lengths; each point marks the floor and the ceiling
//!   of its TTC;
//! - a vehicle on a connected road whose lane count differs from the ego's road (merge: the
//!   ramp, the acceleration lane's road seen from the main road and back) marks all lanes;
//! - a lane that does not exist is all occupied (TTC 1 s after decoding).
//!
//! [`grid_vehicles`] turns a SUMO frame into highway-env's terms (centres instead of front
//! bumpers, distances along the ego's lane, lanes on the vehicle's own road); [`decode`] is
//! highway-env's arithmetic on them.

use super::observation::LaneTtc;
use crate::scenario::NetInfo;
use crate::sim::{EgoState, VehicleState};

/// Seconds per grid bin: highway-env's `1 / policy_frequency`, 1 Hz for the paper and here.
pub const BIN_S: f64 = 1.0;

/// How far down the road a vehicle's road may be and still count (highway-env's `depth=3`).
pub const CONNECTED_DEPTH: u32 = 3;

/// Which of the ego's three observed lanes (`[left, current, right]`) a vehicle marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridLanes {
    One(usize),
    All,
}

/// Another vehicle as highway-env's grid sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridVehicle {
    /// Centre-to-centre distance along the ego's lane, positive ahead.
    pub distance: f64,
    /// Its own speed (the equality test with the ego's target uses it).
    pub speed: f64,
    /// Its speed projected on the ego's heading.
    pub projected_speed: f64,
    /// Half the sum of the two vehicles' lengths.
    pub margin: f64,
    pub lanes: GridLanes,
}

/// highway-env's `utils.not_zero`: keeps divisions finite with the sign of `x`.
fn not_zero(x: f64) -> f64 {
    const EPS: f64 = 1e-2;
    if x.abs() > EPS {
        x
    } else if x >= 0.0 {
        EPS
    } else {
        -EPS
    }
}

/// The grid row of the ego's speed index over its three observed lanes, then the authors'
/// decoding. `exists` says whether the left and right lanes exist; `missing` is what a lane
/// that does not exist reads (highway-env pads with occupied bins: 1 s).
pub fn decode(
    ego_target_speed: f64,
    vehicles: &[GridVehicle],
    exists: (bool, bool),
    horizon_s: f64,
    missing: f64,
) -> LaneTtc {
    let bins = (horizon_s / BIN_S) as usize;
    // The decoding reads only each lane's first occupied bin, so that is all that is kept.
    let mut first: [Option<usize>; 3] = [None; 3];
    let mut mark = |lane: usize, bin: usize| {
        let f = &mut first[lane];
        *f = Some(f.map_or(bin, |b| b.min(bin)));
    };
    for v in vehicles {
        if v.speed == ego_target_speed {
            continue;
        }
        let closing = not_zero(ego_target_speed - v.projected_speed);
        for offset in [0.0, -v.margin, v.margin] {
            let ttc = (v.distance + offset) / closing;
            if ttc < 0.0 {
                continue;
            }
            // Python's int() truncates; TTC >= 0 here, so that is the floor.
            for bin in [(ttc / BIN_S).trunc(), (ttc / BIN_S).ceil()] {
                if bin < 0.0 || bin >= bins as f64 {
                    continue;
                }
                let b = bin as usize;
                match v.lanes {
                    GridLanes::One(l) if l < 3 => mark(l, b),
                    GridLanes::One(_) => {}
                    GridLanes::All => (0..3).for_each(|l| mark(l, b)),
                }
            }
        }
    }
    let mut ttc = [horizon_s; 3];
    for (f, t) in first.iter().zip(&mut ttc) {
        if let Some(b) = f {
            *t = (*b as f64 + 1.0) * BIN_S;
        }
    }
    if !exists.0 {
        ttc[0] = missing;
    }
    if !exists.1 {
        ttc[2] = missing;
    }
    ttc
}

/// A vehicle's centre from SUMO's front-bumper position and heading.
fn centre(x: f64, y: f64, angle_deg: f64, length: f64) -> (f64, f64) {
    let a = angle_deg.to_radians();
    (x - 0.5 * length * a.sin(), y - 0.5 * length * a.cos())
}

/// Where the ego is in highway-env's terms: its road (junction-internal lanes mapped to the
/// lane they lead into), its lane there, and the lane count of that road.
#[derive(Debug, Clone, PartialEq)]
pub struct EgoRoad {
    pub edge: String,
    pub lane: i32,
    pub lanes: u32,
}

impl EgoRoad {
    pub fn of(net: &NetInfo, ego: &EgoState) -> EgoRoad {
        let (edge, lane) = net.resolve_lane(&ego.road, ego.lane);
        let lanes = net.edges.get(edge).map_or(1, |e| e.lanes);
        EgoRoad {
            edge: edge.to_owned(),
            lane,
            lanes,
        }
    }

    /// Whether the lanes to the driver's left and right exist on the ego's road and admit
    /// its class `vclass`.
    pub fn exists(&self, net: &NetInfo, vclass: &str) -> (bool, bool) {
        net.neighbours_usable(&self.edge, self.lane, self.lanes, vclass)
    }
}

/// The vehicles of a SUMO frame in highway-env's terms. `lane_heading_deg` is the direction of
/// the ego's lane at the ego (SUMO degrees); distances are measured along it, as highway-env's
/// `lane_distance_to` does. Vehicles on roads not connected to the ego's are left out, and so
/// is oncoming traffic (highway-env has none: on a SUMO two-way road the opposite edge
/// `-E1` leads into `E1` and would read as the ego's own lanes).
pub fn grid_vehicles(
    net: &NetInfo,
    ego: &EgoState,
    road: &EgoRoad,
    lane_heading_deg: f64,
    others: &[VehicleState],
) -> Vec<GridVehicle> {
    let h = lane_heading_deg.to_radians();
    let (hx, hy) = (h.sin(), h.cos());
    let (ex, ey) = centre(ego.x, ego.y, ego.angle, ego.length);
    let mut out = Vec::with_capacity(others.len());
    for o in others {
        if !super::observation::same_direction(ego.angle, o.angle) {
            continue;
        }
        let (edge, lane) = net.resolve_lane(&o.road, o.lane);
        if !net.connected(&road.edge, edge, CONNECTED_DEPTH) {
            continue;
        }
        let lanes_here = net.edges.get(edge).map_or(1, |e| e.lanes);
        let lanes = if lanes_here == road.lanes {
            // SUMO counts lanes from the right, highway-env from the left: one lane to the
            // driver's left is SUMO index + 1 and the window's first slot.
            match lane - road.lane {
                1 => GridLanes::One(0),
                0 => GridLanes::One(1),
                -1 => GridLanes::One(2),
                _ => continue,
            }
        } else {
            GridLanes::All
        };
        let (ox, oy) = centre(o.x, o.y, o.angle, o.length);
        out.push(GridVehicle {
            distance: (ox - ex) * hx + (oy - ey) * hy,
            speed: o.speed,
            projected_speed: o.speed * (o.angle - ego.angle).to_radians().cos(),
            margin: 0.5 * (o.length + ego.length),
            lanes,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(distance: f64, speed: f64, lanes: GridLanes) -> GridVehicle {
        GridVehicle {
            distance,
            speed,
            projected_speed: speed,
            margin: 5.0,
            lanes,
        }
    }

    #[test]
    fn a_leader_marks_its_lane_from_its_nearest_point() {
        // 55 m ahead, closing at 10 m/s: points at 50, 55, 60 m -> 5, 5.5, 6 s -> bin 5.
        let t = decode(
            30.0,
            &[v(55.0, 20.0, GridLanes::One(1))],
            (true, true),
            10.0,
            1.0,
        );
        assert_eq!(t, [10.0, 6.0, 10.0]);
    }

    #[test]
    fn a_follower_closing_from_behind_counts_in_the_current_lane() {
        // 40 m behind at 35 m/s against the target 25: (-40 + 5) / -10 = 3.5 s -> bin 3.
        let t = decode(
            25.0,
            &[v(-40.0, 35.0, GridLanes::One(1))],
            (true, true),
            10.0,
            1.0,
        );
        assert_eq!(t, [10.0, 4.0, 10.0]);
        // Moving away: negative TTCs do not count.
        let t = decode(
            25.0,
            &[v(-40.0, 20.0, GridLanes::One(1))],
            (true, true),
            10.0,
            1.0,
        );
        assert_eq!(t, [10.0; 3]);
    }

    #[test]
    fn equal_speed_is_skipped_and_all_lanes_mark_every_lane() {
        let t = decode(
            25.0,
            &[v(10.0, 25.0, GridLanes::One(1))],
            (true, true),
            10.0,
            1.0,
        );
        assert_eq!(t, [10.0; 3]);
        let t = decode(
            25.0,
            &[v(30.0, 20.0, GridLanes::All)],
            (true, false),
            10.0,
            1.0,
        );
        assert_eq!(t, [6.0, 6.0, 1.0]);
    }

    #[test]
    fn overlap_is_timed_from_the_centres_not_zero() {
        // Centres 2 m apart, closing at 1 m/s: the centre point is 2 s away (bin 2); the
        // near point (-3 m) is behind and does not count.
        let t = decode(
            25.0,
            &[v(2.0, 24.0, GridLanes::One(0))],
            (true, true),
            10.0,
            1.0,
        );
        assert_eq!(t[0], 3.0);
    }
}
