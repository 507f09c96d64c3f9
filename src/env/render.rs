//! What the environment looks like: an RGB frame of the ego's surroundings (Gymnasium's
//! `render_mode="rgb_array"`), drawn in memory with plotters, so no display and no sumo-gui
//! are needed. The view is the ego's frame, as highway-env's: the road runs left to right
//! through the ego, its lanes drawn straight; every vehicle of the last step's context
//! subscription is a rectangle of its length, turned by its heading against the ego's. Drawing
//! reads the last step's state only, so a rendered episode is the episode unrendered.

use plotters::prelude::*;

use super::actions::Action;
use super::Env;
use crate::sim::EgoState;

/// The frame's size in pixels; the scale is fixed (5 px per metre, highway-env's), so a wider
/// frame shows more road.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct View {
    pub width: u32,
    pub height: u32,
}

impl Default for View {
    fn default() -> Self {
        View {
            width: 600,
            height: 150,
        }
    }
}

const PX_PER_M: f64 = 5.0;
/// Widths the records do not carry: SUMO's default car and truck widths.
const CAR_WIDTH: f64 = 1.8;
const TRUCK_WIDTH: f64 = 2.5;
const TRUCK_LENGTH: f64 = 8.0;

const ROAD: RGBColor = RGBColor(100, 100, 100);
const GRASS: RGBColor = RGBColor(60, 120, 60);
const MARKING: RGBColor = RGBColor(235, 235, 235);
const EGO: RGBColor = RGBColor(220, 40, 40);
const CAR: RGBColor = RGBColor(230, 200, 60);
const TRUCK: RGBColor = RGBColor(160, 160, 180);

/// The frame after the last step (`view.height` rows of `view.width` RGB pixels), with the
/// ego's speed and `last_action` written on it; a blank road before the first reset.
pub fn frame(env: &Env, last_action: Option<Action>, view: View) -> Result<Vec<u8>, String> {
    if view.width < 16 || view.height < 16 || view.width > 8192 || view.height > 8192 {
        return Err(format!(
            "a frame of {}x{} pixels; expected 16 ..= 8192 each",
            view.width, view.height
        ));
    }
    crate::fonts::register();
    let mut buf = vec![0u8; view.width as usize * view.height as usize * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut buf, (view.width, view.height)).into_drawing_area();
        draw(&root, env, last_action, view).map_err(|e| format!("drawing a frame: {e}"))?;
        root.present()
            .map_err(|e| format!("drawing a frame: {e}"))?;
    }
    Ok(buf)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(root: &Area, env: &Env, last: Option<Action>, view: View) -> DrawResult {
    root.fill(&GRASS)?;
    let Some((ego, near)) = env.surroundings() else {
        return Ok(());
    };
    let to_px = |along: f64, lateral: f64| -> (i32, i32) {
        (
            (f64::from(view.width) / 2.0 + along * PX_PER_M).round() as i32,
            (f64::from(view.height) / 2.0 - lateral * PX_PER_M).round() as i32,
        )
    };
    draw_lanes(root, env, ego, &to_px)?;
    for v in near {
        let (along, lateral) = in_ego_frame(ego, v.x, v.y);
        let body = body(along, lateral, v.angle - ego.angle, v.length);
        let colour = if v.length >= TRUCK_LENGTH { TRUCK } else { CAR };
        root.draw(&Polygon::new(
            body.map(|(a, l)| to_px(a, l)).to_vec(),
            colour.filled(),
        ))?;
    }
    let ego_body = body(0.0, 0.0, 0.0, ego.length);
    root.draw(&Polygon::new(
        ego_body.map(|(a, l)| to_px(a, l)).to_vec(),
        EGO.filled(),
    ))?;
    let text = format!("{:.1} m/s  {}", ego.speed, last.map_or("-", Action::name));
    let size = (f64::from(view.height) / 9.0).clamp(10.0, 40.0);
    root.draw(&Text::new(
        text,
        (6, 4),
        ("sans-serif", size).into_font().color(&WHITE),
    ))?;
    Ok(())
}

/// The ego's road as straight lanes around it, lane 0 (SUMO's rightmost) at the bottom.
fn draw_lanes(
    root: &Area,
    env: &Env,
    ego: &EgoState,
    to_px: &dyn Fn(f64, f64) -> (i32, i32),
) -> DrawResult {
    let edge = env.scenario().net.edges.get(&ego.road);
    let (lanes, width) = edge.map_or((ego.lane.max(0) as u32 + 1, 3.2), |e| (e.lanes, e.width));
    let half_w = f64::from(root.dim_in_pixel().0) / PX_PER_M;
    // Lateral position of lane k's centre, the ego's lane centre `lane_pos_lat` below it.
    let centre = |k: f64| (k - f64::from(ego.lane)) * width - ego.lane_pos_lat;
    let (bottom, top) = (centre(-0.5), centre(f64::from(lanes) - 0.5));
    root.draw(&Rectangle::new(
        [to_px(-half_w, top), to_px(half_w, bottom)],
        ROAD.filled(),
    ))?;
    for k in 0..=lanes {
        let y = centre(f64::from(k) - 0.5);
        let style = MARKING.stroke_width(2);
        if k == 0 || k == lanes {
            root.draw(&PathElement::new(
                vec![to_px(-half_w, y), to_px(half_w, y)],
                style,
            ))?;
            continue;
        }
        // Dashes of 3 m every 12 m, fixed to the road so that they move past the ego.
        let phase = ego.lane_pos.rem_euclid(12.0);
        let mut a = -half_w - phase;
        while a < half_w {
            root.draw(&PathElement::new(
                vec![to_px(a, y), to_px(a + 3.0, y)],
                style,
            ))?;
            a += 12.0;
        }
    }
    Ok(())
}

/// (along, lateral) of network point (x, y) in the ego's frame: along its heading from its
/// front bumper, lateral positive to its left.
fn in_ego_frame(ego: &EgoState, x: f64, y: f64) -> (f64, f64) {
    let th = ego.angle.to_radians();
    let (fx, fy) = (th.sin(), th.cos());
    let (dx, dy) = (x - ego.x, y - ego.y);
    (dx * fx + dy * fy, dx * -fy + dy * fx)
}

/// The four corners of a vehicle whose front bumper is at (along, lateral), turned by
/// `heading` degrees (SUMO's, clockwise) against the ego's.
fn body(along: f64, lateral: f64, heading: f64, length: f64) -> [(f64, f64); 4] {
    let w = if length >= TRUCK_LENGTH {
        TRUCK_WIDTH
    } else {
        CAR_WIDTH
    } / 2.0;
    let h = heading.to_radians();
    // Forward and left in the ego's frame; clockwise headings turn to the right.
    let (f, l) = ((h.cos(), -h.sin()), (h.sin(), h.cos()));
    let at = |back: f64, side: f64| {
        (
            along - back * f.0 + side * l.0,
            lateral - back * f.1 + side * l.1,
        )
    };
    [at(0.0, w), at(0.0, -w), at(length, -w), at(length, w)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_is_the_egos() {
        let ego = EgoState {
            speed: 25.0,
            x: 100.0,
            y: 50.0,
            angle: 90.0, // east
            length: 5.0,
            lane: 1,
            road: "e".into(),
            lane_pos: 0.0,
            lane_pos_lat: 0.0,
        };
        // 10 m east is 10 m ahead; 3 m north is 3 m to the left.
        let (a, l) = in_ego_frame(&ego, 110.0, 53.0);
        assert!((a - 10.0).abs() < 1e-9 && (l - 3.0).abs() < 1e-9, "{a} {l}");
        // A vehicle heading as the ego lies behind its front bumper.
        let b = body(0.0, 0.0, 0.0, 4.0);
        assert!(b.iter().all(|(a, _)| *a <= 0.0 && *a >= -4.0), "{b:?}");
        // Turned 90 degrees clockwise (to the ego's right), its back is to the ego's left.
        let b = body(0.0, 0.0, 90.0, 4.0);
        assert!(b.iter().all(|(_, l)| *l >= -1e-9), "{b:?}");
    }
}
