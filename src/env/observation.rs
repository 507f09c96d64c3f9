//! The paper's observation: `[ego speed, TTC left, TTC current, TTC right]`, "left" being the
//! driver's left (SUMO lane index + 1). Pure functions over one simulation frame.
//!
//! Lanes are assigned geometrically in the ego's frame (longitudinal and lateral offsets from
//! its lane centre, lane width from the network), so vehicles on other edges (the next edge, an
//! on-ramp running alongside) count like those on the ego's edge, as in highway-env.

use serde::{Deserialize, Serialize};

use super::config::{ObsMode, ObservationConfig};
use crate::sim::{EgoState, VehicleState};

/// Per-lane times to collision, seconds, capped at the horizon: `[left, current, right]`.
pub type LaneTtc = [f64; 3];

/// Per lane `[left, current, right]`: `[gap ahead, closing speed ahead, gap behind, closing
/// speed behind]`, gaps in seconds at the ego's speed (bumper to bumper, capped at the
/// horizon; the horizon with nobody there, 0 for a lane that does not exist), closing speeds
/// in m/s (positive: the gap shrinks; 0 with nobody there), clamped to
/// +-[`MAX_CLOSING_SPEED`].
pub type LaneKinematics = [[f64; 4]; 3];

/// The paper's observation: speed and three TTCs.
pub const PAPER_FEATURES: usize = 4;
/// The widest observation an agent takes: the paper's and [`LaneKinematics`].
pub const MAX_FEATURES: usize = PAPER_FEATURES + 12;
/// The closing speeds' bound, m/s.
pub const MAX_CLOSING_SPEED: f64 = 15.0;

/// What the ego sees, in both presentations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub speed: f64,
    pub ttc: LaneTtc,
    /// Ours (`[observation] kinematics`): what four TTCs cannot say, each lane's gaps and
    /// closing speeds; `None` in the paper's observation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lanes: Option<LaneKinematics>,
}

impl Observation {
    /// The paper's four values (what the prompt and the Python package's spaces show).
    pub fn to_array(&self) -> [f32; PAPER_FEATURES] {
        [
            self.speed as f32,
            self.ttc[0] as f32,
            self.ttc[1] as f32,
            self.ttc[2] as f32,
        ]
    }

    /// What an agent's network takes: [`Self::to_array`], then the lanes' kinematics where
    /// observed, zero-padded to [`MAX_FEATURES`]; the first [`Self::width`] count.
    pub fn features(&self) -> [f32; MAX_FEATURES] {
        let mut f = [0.0; MAX_FEATURES];
        f[..PAPER_FEATURES].copy_from_slice(&self.to_array());
        if let Some(lanes) = &self.lanes {
            for (slot, v) in f[PAPER_FEATURES..].iter_mut().zip(lanes.iter().flatten()) {
                *slot = *v as f32;
            }
        }
        f
    }

    /// How many of [`Self::features`] are observed.
    pub fn width(&self) -> usize {
        if self.lanes.is_some() {
            MAX_FEATURES
        } else {
            PAPER_FEATURES
        }
    }
}

/// Whether another vehicle drives the ego's way (headings less than 90° apart): oncoming
/// traffic on a two-way road never counts in any TTC, whatever lane it is in.
pub fn same_direction(ego_angle_deg: f64, other_angle_deg: f64) -> bool {
    (other_angle_deg - ego_angle_deg).to_radians().cos() > 0.0
}

/// Exact TTCs (continuous, capped at `horizon`), with `missing` for the lanes `exists` says
/// are none (`(left, right)`: off the road, or closed to the ego's class).
///
/// For each lane, the smallest TTC with a vehicle ahead the ego is closing on and, on the side
/// lanes, with a vehicle behind closing on the ego; gaps are bumper to bumper. A vehicle
/// overlapping the ego longitudinally on a lane gives 0.
pub fn exact_ttc(
    ego: &EgoState,
    others: &[VehicleState],
    exists: (bool, bool),
    lane_width: f64,
    horizon: f64,
    missing: f64,
) -> LaneTtc {
    let mut ttc = [horizon; 3];
    for (o, long, rel) in in_ego_frame(ego, others, lane_width) {
        let Some(slot) = slot_of(rel) else {
            continue;
        };
        let v_other = o.speed * (o.angle - ego.angle).to_radians().cos();
        let t = if long > 0.0 {
            let gap = long - o.length;
            if gap <= 0.0 {
                0.0
            } else if ego.speed > v_other {
                gap / (ego.speed - v_other)
            } else {
                continue;
            }
        } else {
            let gap = -long - ego.length;
            if gap <= 0.0 {
                0.0
            } else if slot != 1 && v_other > ego.speed {
                gap / (v_other - ego.speed)
            } else {
                continue;
            }
        };
        ttc[slot] = ttc[slot].min(t);
    }
    let (left, right) = exists;
    for t in &mut ttc {
        *t = t.min(horizon).max(0.0);
    }
    if !left {
        ttc[0] = missing;
    }
    if !right {
        ttc[2] = missing;
    }
    ttc
}

/// Per lane `[left, current, right]`, the time gap to the nearest vehicle, seconds: the bumper
/// gap over the ego's speed, to the leader in the current lane and to the nearer of leader and
/// follower in a side lane (0 for one alongside). `None` for a lane with nobody in it, and
/// everywhere while the ego stands.
pub fn lane_headways(ego: &EgoState, others: &[VehicleState], lane_width: f64) -> [Option<f64>; 3] {
    let mut gaps: [Option<f64>; 3] = [None; 3];
    if ego.speed <= 0.1 {
        return gaps;
    }
    for (o, long, rel) in in_ego_frame(ego, others, lane_width) {
        let Some(slot) = slot_of(rel) else {
            continue;
        };
        let gap = if long > 0.0 {
            long - o.length
        } else if slot != 1 {
            -long - ego.length
        } else {
            continue;
        };
        let gap = gap.max(0.0);
        gaps[slot] = Some(gaps[slot].map_or(gap, |g: f64| g.min(gap)));
    }
    gaps.map(|g| g.map(|g| g / ego.speed))
}

/// Each lane's gaps and closing speeds ([`LaneKinematics`]) to the nearest vehicle ahead and
/// behind; `exists` as for [`exact_ttc`].
pub fn lane_kinematics(
    ego: &EgoState,
    others: &[VehicleState],
    exists: (bool, bool),
    lane_width: f64,
    horizon: f64,
) -> LaneKinematics {
    // Per slot: (gap ahead m, its speed), (gap behind m, its speed).
    let mut near: [[Option<(f64, f64)>; 2]; 3] = [[None; 2]; 3];
    for (o, long, rel) in in_ego_frame(ego, others, lane_width) {
        let Some(slot) = slot_of(rel) else {
            continue;
        };
        let v = o.speed * (o.angle - ego.angle).to_radians().cos();
        let (side, gap) = if long > 0.0 {
            (0, long - o.length)
        } else {
            (1, -long - ego.length)
        };
        let gap = gap.max(0.0);
        let cell = &mut near[slot][side];
        if cell.is_none_or(|(g, _)| gap < g) {
            *cell = Some((gap, v));
        }
    }
    let seconds = |gap: f64| (gap / ego.speed.max(1.0)).min(horizon);
    let closing = |c: f64| c.clamp(-MAX_CLOSING_SPEED, MAX_CLOSING_SPEED);
    let mut out = [[horizon, 0.0, horizon, 0.0]; 3];
    for (k, lane) in near.iter().enumerate() {
        if let Some((g, v)) = lane[0] {
            out[k][0] = seconds(g);
            out[k][1] = closing(ego.speed - v);
        }
        if let Some((g, v)) = lane[1] {
            out[k][2] = seconds(g);
            out[k][3] = closing(v - ego.speed);
        }
    }
    if !exists.0 {
        out[0] = [0.0; 4];
    }
    if !exists.1 {
        out[2] = [0.0; 4];
    }
    out
}

/// The `[left, current, right]` index of a lane `rel` lanes left of the ego's; `None` for
/// lanes further out.
fn slot_of(rel: i64) -> Option<usize> {
    match rel {
        1 => Some(0),
        0 => Some(1),
        -1 => Some(2),
        _ => None,
    }
}

/// The vehicles driving the ego's way, each with its front's distance along the ego's heading
/// (positive ahead, from the ego's front) and its lane relative to the ego's lane centre
/// (+1 the driver's left, -1 the right), lanes `lane_width` wide.
fn in_ego_frame<'a>(
    ego: &'a EgoState,
    others: &'a [VehicleState],
    lane_width: f64,
) -> impl Iterator<Item = (&'a VehicleState, f64, i64)> + 'a {
    let th = ego.angle.to_radians();
    let (hx, hy) = (th.sin(), th.cos());
    // Left normal of the heading (SUMO angles are clockwise from north).
    let (lx, ly) = (-hy, hx);
    others
        .iter()
        .filter(move |o| same_direction(ego.angle, o.angle))
        .map(move |o| {
            let (dx, dy) = (o.x - ego.x, o.y - ego.y);
            let lat = dx * lx + dy * ly + ego.lane_pos_lat;
            (o, dx * hx + dy * hy, (lat / lane_width).round() as i64)
        })
}

/// Each lane's reading capped by its factor times its time gap (`[observation]
/// headway_factor` for the current lane, `side_headway_factor` for the side lanes that
/// exist), quantised as the mode quantises TTCs.
fn cap_by_headway(
    obs: &mut Observation,
    headways: [Option<f64>; 3],
    lanes_exist: (bool, bool),
    cfg: &ObservationConfig,
) {
    let factors = [
        cfg.side_headway_factor.filter(|_| lanes_exist.0),
        cfg.headway_factor,
        cfg.side_headway_factor.filter(|_| lanes_exist.1),
    ];
    for ((reading, k), h) in obs.ttc.iter_mut().zip(factors).zip(headways) {
        let (Some(k), Some(h)) = (k, h) else {
            continue;
        };
        let v = (k * h).min(cfg.horizon_s);
        let v = match cfg.mode {
            ObsMode::Exact => v,
            ObsMode::Paper | ObsMode::Geometric => quantize_ttc(v, cfg.horizon_s),
        };
        *reading = reading.min(v);
    }
}

/// The authors' decoding of highway-env's TTC grid: a TTC below the horizon falls in 1 s bin
/// `floor(t)`, reported as bin + 1; no occupied bin reads as the horizon.
pub fn quantize_ttc(t: f64, horizon: f64) -> f64 {
    if t < horizon {
        (t.floor() + 1.0).min(horizon)
    } else {
        horizon
    }
}

/// Builds the observation agents see from the exact geometric values; in paper mode from
/// highway-env's grid (`paper_ttc`, already decoded) instead.
pub fn observe(
    speed: f64,
    exact: LaneTtc,
    paper_ttc: Option<LaneTtc>,
    lanes_exist: (bool, bool),
    headways: [Option<f64>; 3],
    cfg: &ObservationConfig,
) -> Observation {
    let mut obs = observe_ttc(speed, exact, paper_ttc, lanes_exist, cfg);
    cap_by_headway(&mut obs, headways, lanes_exist, cfg);
    obs
}

fn observe_ttc(
    speed: f64,
    exact: LaneTtc,
    paper_ttc: Option<LaneTtc>,
    lanes_exist: (bool, bool),
    cfg: &ObservationConfig,
) -> Observation {
    match cfg.mode {
        ObsMode::Exact => Observation {
            speed,
            ttc: exact,
            lanes: None,
        },
        ObsMode::Paper => Observation {
            speed: speed.round_ties_even(),
            ttc: paper_ttc.unwrap_or(exact),
            lanes: None,
        },
        ObsMode::Geometric => {
            let mut ttc = exact.map(|t| quantize_ttc(t, cfg.horizon_s));
            // A missing lane keeps its configured value (1 s), not a quantised one.
            if !lanes_exist.0 {
                ttc[0] = cfg.missing_lane_ttc;
            }
            if !lanes_exist.1 {
                ttc[2] = cfg.missing_lane_ttc;
            }
            // Python's round(): halves to even, as the authors' decoder did.
            Observation {
                speed: speed.round_ties_even(),
                ttc,
                lanes: None,
            }
        }
    }
}

/// Vehicles within `radius` metres of the ego (straight-line distance).
pub fn nearby(ego: &EgoState, others: &[VehicleState], radius: f64) -> usize {
    others
        .iter()
        .filter(|o| (o.x - ego.x).hypot(o.y - ego.y) <= radius)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ego(speed: f64, lane: i32) -> EgoState {
        EgoState {
            speed,
            x: 100.0,
            y: 0.0,
            angle: 90.0,
            length: 5.0,
            lane,
            road: "e".into(),
            lane_pos: 100.0,
            lane_pos_lat: 0.0,
        }
    }

    fn car(x: f64, rel_lane: f64, speed: f64) -> VehicleState {
        VehicleState {
            id: format!("v{x}"),
            speed,
            x,
            y: rel_lane * 3.2,
            angle: 90.0,
            length: 5.0,
            lane: 0,
            road: "e".into(),
            allowed_speed: 30.0,
        }
    }

    #[test]
    fn leader_side_leader_side_follower() {
        let e = ego(30.0, 1);
        // Leader 55 m ahead (front to front) -> gap 50 m, closing 10 m/s -> 5 s.
        let others = [
            car(155.0, 0.0, 20.0),
            car(125.0, 1.0, 25.0),
            car(70.0, -1.0, 35.0),
        ];
        let t = exact_ttc(&e, &others, (true, true), 3.2, 10.0, 1.0);
        assert!((t[1] - 5.0).abs() < 1e-12, "{t:?}");
        // Left leader: gap 20 m, closing 5 m/s -> 4 s.
        assert!((t[0] - 4.0).abs() < 1e-12, "{t:?}");
        // Right follower: ego back at 95, follower front at 70: gap 25, closing 5 -> 5 s.
        assert!((t[2] - 5.0).abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn followers_do_not_count_in_the_current_lane_and_openers_never() {
        let e = ego(25.0, 1);
        let others = [car(50.0, 0.0, 35.0), car(200.0, 0.0, 30.0)];
        assert_eq!(
            exact_ttc(&e, &others, (true, true), 3.2, 10.0, 1.0),
            [10.0, 10.0, 10.0]
        );
    }

    #[test]
    fn oncoming_traffic_never_counts() {
        let e = ego(30.0, 1);
        // Two cars 60 m ahead coming the other way at 20 m/s (headings 180 degrees from the
        // ego's): 1 s apart in the ego's lane, they would read 1.1 s.
        let mut others = [car(165.0, 0.0, 20.0), car(165.0, 1.0, 20.0)];
        for o in &mut others {
            o.angle = 270.0;
        }
        let t = exact_ttc(&e, &others, (true, true), 3.2, 10.0, 1.0);
        assert_eq!(t, [10.0; 3]);
        // The same cars driving the ego's way do count.
        others[0].angle = 95.0;
        let t = exact_ttc(&e, &others, (true, true), 3.2, 10.0, 1.0);
        assert!(t[1] < 10.0 && t[0] == 10.0, "{t:?}");
    }

    #[test]
    fn missing_lanes_and_the_horizon_cap() {
        let e = ego(30.0, 0);
        // A standing car 395 m ahead: 13 s away at 30 m/s, beyond the horizon.
        let t = exact_ttc(&e, &[car(500.0, 0.0, 0.0)], (false, false), 3.2, 10.0, 1.0);
        assert_eq!(t, [1.0, 10.0, 1.0]);
    }

    #[test]
    fn overlap_is_zero() {
        let e = ego(25.0, 1);
        let t = exact_ttc(&e, &[car(102.0, 1.0, 25.0)], (true, true), 3.2, 10.0, 1.0);
        assert_eq!(t[0], 0.0);
    }

    #[test]
    fn paper_quantisation_matches_the_authors_decoder() {
        assert_eq!(quantize_ttc(0.0, 10.0), 1.0);
        assert_eq!(quantize_ttc(0.99, 10.0), 1.0);
        assert_eq!(quantize_ttc(1.0, 10.0), 2.0);
        assert_eq!(quantize_ttc(4.5, 10.0), 5.0);
        assert_eq!(quantize_ttc(9.99, 10.0), 10.0);
        assert_eq!(quantize_ttc(10.0, 10.0), 10.0);
        let cfg = ObservationConfig {
            mode: ObsMode::Geometric,
            ..ObservationConfig::default()
        };
        let o = observe(24.5, [1.0, 4.5, 10.0], None, (false, true), [None; 3], &cfg);
        assert_eq!(o.speed, 24.0, "ties to even like Python's round");
        assert_eq!(o.ttc, [1.0, 5.0, 10.0]);
        assert_eq!(
            observe(25.5, [3.0; 3], None, (true, true), [None; 3], &cfg).speed,
            26.0
        );
        let exact = ObservationConfig {
            mode: ObsMode::Exact,
            ..cfg.clone()
        };
        assert_eq!(
            observe(
                24.5,
                [1.5, 4.5, 10.0],
                None,
                (true, true),
                [None; 3],
                &exact
            )
            .ttc,
            [1.5, 4.5, 10.0]
        );
        let paper = ObservationConfig {
            mode: ObsMode::Paper,
            ..cfg
        };
        let o = observe(
            24.5,
            [1.5; 3],
            Some([1.0, 7.0, 10.0]),
            (false, true),
            [None; 3],
            &paper,
        );
        assert_eq!(
            (o.speed, o.ttc),
            (24.0, [1.0, 7.0, 10.0]),
            "the grid's values"
        );
    }

    #[test]
    fn a_close_leader_at_the_egos_own_speed_reads_as_danger_with_a_headway_factor() {
        // 10 m ahead (front to front): a 5 m gap, 0.2 s at 25 m/s; no closing, so TTC 10.
        let e = ego(25.0, 1);
        let others = [car(110.0, 0.0, 25.0), car(160.0, 1.0, 20.0)];
        let h = lane_headways(&e, &others, 3.2);
        assert!((h[1].unwrap() - 0.2).abs() < 1e-12, "{h:?}");
        let exact = exact_ttc(&e, &others, (true, true), 3.2, 10.0, 0.0);
        let mut cfg = ObservationConfig {
            mode: ObsMode::Geometric,
            ..ObservationConfig::default()
        };
        assert_eq!(
            observe(25.0, exact, None, (true, true), h, &cfg).ttc[1],
            10.0
        );
        cfg.headway_factor = Some(2.0);
        let o = observe(25.0, exact, None, (true, true), h, &cfg);
        assert_eq!(
            o.ttc,
            [10.0, 1.0, 10.0],
            "0.4 s falls in the first bin; the sides stay"
        );
        // A leader 2 s ahead reads 2 x 2 s: above any TTC it would cap below the horizon.
        let far = lane_headways(&e, &[car(155.0, 0.0, 25.0)], 3.2);
        assert!((far[1].unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(
            observe(25.0, [10.0; 3], None, (true, true), far, &cfg).ttc[1],
            5.0
        );
        assert_eq!(
            lane_headways(&e, &[car(50.0, 0.0, 25.0)], 3.2),
            [None; 3],
            "a follower in the ego's own lane has no say"
        );
    }

    #[test]
    fn a_car_alongside_or_close_behind_at_the_egos_speed_reads_as_danger_on_its_side() {
        // Left: a car overlapping the ego (front 2 m behind the ego's front) at its speed, which
        // no TTC sees. Right: a follower whose front is 10 m behind the ego's rear, 0.4 s.
        let e = ego(25.0, 1);
        let others = [car(98.0, 1.0, 25.0), car(85.0, -1.0, 25.0)];
        let h = lane_headways(&e, &others, 3.2);
        assert_eq!(h[0], Some(0.0));
        assert!((h[2].unwrap() - 0.4).abs() < 1e-12, "{h:?}");
        assert_eq!(h[1], None);
        let mut cfg = ObservationConfig {
            mode: ObsMode::Geometric,
            ..ObservationConfig::default()
        };
        let uncapped = observe(25.0, [10.0; 3], None, (true, true), h, &cfg);
        assert_eq!(uncapped.ttc, [10.0; 3]);
        cfg.side_headway_factor = Some(2.0);
        let o = observe(25.0, [10.0; 3], None, (true, true), h, &cfg);
        assert_eq!(
            o.ttc,
            [1.0, 10.0, 1.0],
            "0 and 0.8 s both fall in the first bin"
        );
        // A lane that does not exist keeps its missing value whatever is measured there.
        cfg.missing_lane_ttc = 0.0;
        let o = observe(25.0, [10.0; 3], None, (false, true), h, &cfg);
        assert_eq!(o.ttc[0], 0.0);
        cfg.missing_lane_ttc = 5.0;
        let o = observe(25.0, [10.0; 3], None, (false, true), h, &cfg);
        assert_eq!(
            o.ttc[0], 5.0,
            "not capped to the gap measured on a lane that is none"
        );
    }

    #[test]
    fn lane_kinematics_tell_a_close_car_at_the_egos_speed_from_an_empty_lane() {
        // Current lane: a leader 10 m ahead front to front (5 m gap) at the ego's 25 m/s,
        // which every TTC reads as "clear". Left: a follower 20 m behind (15 m gap) at 30 m/s.
        // Right: nobody.
        let e = ego(25.0, 1);
        let others = [car(110.0, 0.0, 25.0), car(80.0, 1.0, 30.0)];
        let k = lane_kinematics(&e, &others, (true, true), 3.2, 10.0);
        assert_eq!(k[1][..2], [0.2, 0.0], "5 m at 25 m/s, not closing");
        assert_eq!(k[1][2..], [10.0, 0.0], "nobody behind in the ego's lane");
        assert_eq!(k[0][..2], [10.0, 0.0], "nobody ahead on the left");
        assert!(
            (k[0][2] - 0.6).abs() < 1e-12 && k[0][3] == 5.0,
            "{:?}",
            k[0]
        );
        assert_eq!(k[2], [10.0, 0.0, 10.0, 0.0], "an empty lane");
        // A lane that does not exist is all zeros, not an empty lane.
        let k = lane_kinematics(&e, &others, (true, false), 3.2, 10.0);
        assert_eq!(k[2], [0.0; 4]);
        // The features: the paper's four, then the twelve; without them, zero padding.
        let mut o = Observation {
            speed: 25.0,
            ttc: [10.0; 3],
            lanes: None,
        };
        assert_eq!(o.width(), PAPER_FEATURES);
        assert_eq!(o.features()[PAPER_FEATURES..], [0.0; 12]);
        o.lanes = Some(k);
        assert_eq!(o.width(), MAX_FEATURES);
        assert_eq!(o.features()[..4], [25.0, 10.0, 10.0, 10.0]);
        assert_eq!(o.features()[4..6], [10.0, 0.0]);
        assert_eq!(o.features()[12..], [0.0; 4]);
        // Closing speeds are bounded.
        let k = lane_kinematics(&e, &[car(200.0, 0.0, -50.0)], (true, true), 3.2, 10.0);
        assert_eq!(k[1][1], MAX_CLOSING_SPEED);
    }

    #[test]
    fn lateral_offset_of_a_changing_ego_uses_its_lane_centre() {
        // Ego half-way through a change to the left: its lane index already says 2 and it sits
        // 1.28 m right of that lane's centre. A car in lane 1 (one lane right of 2):
        let mut e = ego(30.0, 2);
        e.lane_pos_lat = -1.28;
        e.y = -1.28;
        let t = exact_ttc(&e, &[car(130.0, -1.0, 20.0)], (true, true), 3.2, 10.0, 1.0);
        assert!((t[2] - 2.5).abs() < 1e-12, "{t:?}");
    }
}
