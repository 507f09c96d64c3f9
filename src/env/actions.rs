//! The five meta-actions and how they map onto a speed target and a lane-change request.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Action {
    LaneLeft = 0,
    Idle = 1,
    LaneRight = 2,
    Faster = 3,
    Slower = 4,
}

impl Action {
    pub const ALL: [Action; 5] = [
        Action::LaneLeft,
        Action::Idle,
        Action::LaneRight,
        Action::Faster,
        Action::Slower,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }

    pub fn name(self) -> &'static str {
        match self {
            Action::LaneLeft => "LANE_LEFT",
            Action::Idle => "IDLE",
            Action::LaneRight => "LANE_RIGHT",
            Action::Faster => "FASTER",
            Action::Slower => "SLOWER",
        }
    }

    pub fn is_lane_change(self) -> bool {
        matches!(self, Action::LaneLeft | Action::LaneRight)
    }
}

/// The target-speed index nearest `speed` (highway-env's `speed_to_index`).
pub fn nearest_index(speeds: &[f64], speed: f64) -> usize {
    let mut best = 0;
    for (i, s) in speeds.iter().enumerate() {
        if (s - speed).abs() < (speeds[best] - speed).abs() {
            best = i;
        }
    }
    best
}

/// The new target index after `action`: FASTER/SLOWER move one step from the index nearest
/// the current speed, clipped; other actions keep the current target.
pub fn next_speed_index(
    speeds: &[f64],
    current_target: usize,
    speed: f64,
    action: Action,
) -> usize {
    let top = speeds.len().saturating_sub(1);
    match action {
        Action::Faster => (nearest_index(speeds, speed) + 1).min(top),
        Action::Slower => nearest_index(speeds, speed).saturating_sub(1),
        _ => current_target.min(top),
    }
}

/// The SUMO lane index a lane change asks for, or `None` when it would leave the road.
pub fn target_lane(action: Action, lane: i32, lanes_on_edge: u32) -> Option<i32> {
    let t = match action {
        // Driver's left = SUMO index + 1.
        Action::LaneLeft => lane + 1,
        Action::LaneRight => lane - 1,
        _ => return None,
    };
    (0..lanes_on_edge as i32).contains(&t).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: [f64; 3] = [20.0, 25.0, 30.0];

    #[test]
    fn speed_targets_move_from_the_nearest_index() {
        assert_eq!(next_speed_index(&S, 1, 25.0, Action::Faster), 2);
        assert_eq!(next_speed_index(&S, 2, 30.0, Action::Faster), 2);
        assert_eq!(next_speed_index(&S, 1, 21.0, Action::Slower), 0);
        assert_eq!(next_speed_index(&S, 0, 20.0, Action::Slower), 0);
        // Nearest to the current speed, not to the old target.
        assert_eq!(next_speed_index(&S, 2, 21.0, Action::Faster), 1);
        assert_eq!(next_speed_index(&S, 2, 21.0, Action::Idle), 2);
        assert_eq!(next_speed_index(&S, 0, 29.0, Action::LaneLeft), 0);
    }

    #[test]
    fn lane_changes_flip_to_sumo_indices_and_clip() {
        assert_eq!(target_lane(Action::LaneLeft, 1, 3), Some(2));
        assert_eq!(target_lane(Action::LaneLeft, 2, 3), None);
        assert_eq!(target_lane(Action::LaneRight, 0, 3), None);
        assert_eq!(target_lane(Action::LaneRight, 1, 3), Some(0));
        assert_eq!(target_lane(Action::Idle, 1, 3), None);
    }

    #[test]
    fn indices_round_trip() {
        for a in Action::ALL {
            assert_eq!(Action::from_index(a.index()), Some(a));
        }
        assert_eq!(Action::from_index(5), None);
        assert_eq!(Action::LaneLeft.index(), 0);
        assert_eq!(Action::Slower.index(), 4);
    }
}
