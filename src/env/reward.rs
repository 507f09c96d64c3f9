//! highway-env's rewards, normalised to [0, 1] as the paper used them. Pure functions of the
//! step's outcome.

use super::config::{HighwayReward, MergeReward};

fn lmap(v: f64, from: [f64; 2], to: [f64; 2]) -> f64 {
    to[0] + (v - from[0]) * (to[1] - to[0]) / (from[1] - from[0])
}

/// What the reward needs to know about one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardInput {
    pub crashed: bool,
    /// 1 on the rightmost main lane, 0 on the leftmost (highway-env's lane / (lanes - 1)).
    pub right_lane: f64,
    /// The ego's forward speed, m/s.
    pub forward_speed: f64,
    /// The target-speed index over (number of targets - 1): merge's "high speed" term.
    pub speed_index_fraction: f64,
    pub lane_change: bool,
    /// highway-env's merging-speed term: sum over vehicles on the acceleration lane of
    /// (desired - actual) / desired.
    pub merging_speed: f64,
}

/// `right_lane` for SUMO lane index `lane` on an edge with `lanes`, of which the rightmost
/// `aux` are auxiliary (acceleration) lanes that do not count as main lanes.
pub fn right_lane_fraction(lane: i32, lanes: u32, aux: u32) -> f64 {
    let main = lanes.saturating_sub(aux).max(1) as i32;
    let k = (lane - aux as i32).max(0).min(main - 1);
    if main <= 1 {
        1.0
    } else {
        f64::from(main - 1 - k) / f64::from(main - 1)
    }
}

pub fn highway(w: &HighwayReward, x: &RewardInput) -> f64 {
    let speed = lmap(x.forward_speed, w.speed_range, [0.0, 1.0]).clamp(0.0, 1.0);
    let mut r = w.collision * f64::from(u8::from(x.crashed))
        + w.right_lane * x.right_lane
        + w.high_speed * speed
        + w.lane_change * f64::from(u8::from(x.lane_change));
    if w.normalize {
        r = lmap(r, [w.collision, w.high_speed + w.right_lane], [0.0, 1.0]);
    }
    r
}

pub fn merge(w: &MergeReward, x: &RewardInput) -> f64 {
    let mut r = w.collision * f64::from(u8::from(x.crashed))
        + w.right_lane * x.right_lane
        + w.high_speed * x.speed_index_fraction
        + w.lane_change * f64::from(u8::from(x.lane_change))
        + w.merging_speed * x.merging_speed;
    if w.normalize {
        r = lmap(
            r,
            [w.collision + w.merging_speed, w.high_speed + w.right_lane],
            [0.0, 1.0],
        );
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input() -> RewardInput {
        RewardInput {
            crashed: false,
            right_lane: 1.0,
            forward_speed: 30.0,
            speed_index_fraction: 1.0,
            lane_change: false,
            merging_speed: 0.0,
        }
    }

    #[test]
    fn highway_reward_spans_zero_to_one() {
        let w = HighwayReward::default();
        assert!((highway(&w, &input()) - 1.0).abs() < 1e-12);
        let slow_left = RewardInput {
            right_lane: 0.0,
            forward_speed: 20.0,
            ..input()
        };
        // (0 + 1) / 1.5
        assert!((highway(&w, &slow_left) - 2.0 / 3.0).abs() < 1e-12);
        let crash = RewardInput {
            crashed: true,
            right_lane: 0.0,
            forward_speed: 15.0,
            ..input()
        };
        assert!(highway(&w, &crash).abs() < 1e-12);
        // 25 m/s in the middle of [20, 30] gives half the speed term: (0.1 + 0.2 + 1) / 1.5
        let mid = RewardInput {
            forward_speed: 25.0,
            ..input()
        };
        assert!((highway(&w, &mid) - 1.3 / 1.5).abs() < 1e-12);
    }

    #[test]
    fn merge_reward_has_its_terms() {
        let w = MergeReward::default();
        // max: (0.3 + 1.5) / 1.8 = 1
        assert!((merge(&w, &input()) - 1.0).abs() < 1e-12);
        let x = RewardInput {
            lane_change: true,
            merging_speed: 0.2,
            ..input()
        };
        let expect = (0.1 + 0.2 - 0.05 - 0.1 + 1.5) / 1.8;
        assert!((merge(&w, &x) - expect).abs() < 1e-12);
        let crash = RewardInput {
            crashed: true,
            right_lane: 0.0,
            speed_index_fraction: 0.0,
            ..input()
        };
        assert!((merge(&w, &crash) - 0.5 / 1.8).abs() < 1e-12);
    }

    #[test]
    fn right_lane_counts_main_lanes_only() {
        assert_eq!(right_lane_fraction(0, 4, 0), 1.0);
        assert_eq!(right_lane_fraction(3, 4, 0), 0.0);
        assert!((right_lane_fraction(1, 4, 0) - 2.0 / 3.0).abs() < 1e-12);
        // merge zone: 3 lanes, lane 0 is the acceleration lane
        assert_eq!(right_lane_fraction(1, 3, 1), 1.0);
        assert_eq!(right_lane_fraction(2, 3, 1), 0.0);
        assert_eq!(right_lane_fraction(0, 3, 1), 1.0);
        assert_eq!(right_lane_fraction(0, 1, 0), 1.0);
    }
}
