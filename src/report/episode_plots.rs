//! One evaluation episode looked at closely (`show`): its time series (speed, lane, TTCs,
//! action, reward, the collision marked), a space-time diagram of the ego and its neighbours
//! per lane, and an animated top-down view as a self-contained SVG (SMIL animation, one frame
//! per policy step, opens in any browser).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plots::{chart, palette, title_font, write_svg_png, DrawResult, Drawing};
use super::records::NeighbourRow;
use super::run_dir::{escape, line_panel, range_of, Panel, Series};
use super::ReportError;
use crate::env::{Action, StepRecord};

/// TTCs below this are dangerous (the line drawn on the TTC panel).
pub const DANGER_TTC_S: f64 = 2.0;

/// Writes `episode-<K>.{png,svg}` (time series), `spacetime-<K>.{png,svg}` (with neighbours)
/// and `episode-<K>.anim.svg` into `dir`; returns the files.
pub fn write_episode_figures(
    dir: &Path,
    steps: &[StepRecord],
    neighbours: &[NeighbourRow],
    speedup: f64,
) -> Result<Vec<PathBuf>, ReportError> {
    let Some(first) = steps.first() else {
        return Ok(Vec::new());
    };
    let k = first.episode;
    let mut out = write_svg_png(dir, &format!("episode-{k}"), &TimeSeries { steps })?;
    out.extend(write_svg_png(
        dir,
        &format!("spacetime-{k}"),
        &SpaceTime { steps, neighbours },
    )?);
    let path = dir.join(format!("episode-{k}.anim.svg"));
    let svg = animation(steps, neighbours, speedup);
    crate::fsutil::write_atomic(&path, svg.as_bytes()).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    out.push(path);
    Ok(out)
}

fn action_name(a: u8) -> &'static str {
    match Action::from_index(usize::from(a)) {
        Some(Action::LaneLeft) => "LANE_LEFT",
        Some(Action::Idle) => "IDLE",
        Some(Action::LaneRight) => "LANE_RIGHT",
        Some(Action::Faster) => "FASTER",
        Some(Action::Slower) => "SLOWER",
        None => "?",
    }
}

struct TimeSeries<'a> {
    steps: &'a [StepRecord],
}

impl TimeSeries<'_> {
    fn series(&self, f: fn(&StepRecord) -> f64) -> Vec<(f64, f64)> {
        self.steps
            .iter()
            .map(|s| (f64::from(s.step), f(s)))
            .collect()
    }

    /// Dashed-free vertical marks at the steps that collided, on a panel's own y range.
    fn mark_collisions<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        x: &std::ops::Range<f64>,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (w, _) = area.dim_in_pixel();
        // The panels' plotting area starts after the y label area (70 px) and a 15 px margin.
        let (left, right) = (85.0, f64::from(w) - 15.0);
        for s in self.steps.iter().filter(|s| s.collision) {
            let px = left + (f64::from(s.step) - x.start) / (x.end - x.start) * (right - left);
            let (_, h) = area.dim_in_pixel();
            area.draw(&PathElement::new(
                vec![(px as i32, 15), (px as i32, h as i32 - 55)],
                RED.stroke_width(2),
            ))?;
        }
        Ok(())
    }
}

impl TimeSeries<'_> {
    fn title(&self) -> String {
        let s0 = &self.steps[0];
        let end = self
            .steps
            .last()
            .and_then(|s| s.done)
            .map_or("cut short", |t| t.name());
        format!(
            "Episode {} (seed {}): {} steps, {end}",
            s0.episode,
            s0.seed.map_or("-".into(), |s| s.to_string()),
            self.steps.len()
        )
    }

    /// Speed, lane, the exact TTCs (with the danger line across `x`), action and reward.
    fn panels(&self, x: &std::ops::Range<f64>) -> Vec<Panel> {
        let ttc = vec![
            Series::dotted(
                "TTC left",
                palette(0),
                self.series(|s| s.ttc_left.min(10.0)),
            ),
            Series::dotted(
                "TTC current",
                palette(1),
                self.series(|s| s.ttc_current.min(10.0)),
            ),
            Series::dotted(
                "TTC right",
                palette(2),
                self.series(|s| s.ttc_right.min(10.0)),
            ),
            Series::new(
                "2 s",
                RGBColor(0, 0, 0),
                vec![(x.start, DANGER_TTC_S), (x.end, DANGER_TTC_S)],
            ),
        ];
        let action = Series::dotted("action", palette(3), self.series(|s| f64::from(s.action)));
        let lane = Series::dotted("lane", palette(4), self.series(|s| f64::from(s.lane)));
        let reward = Series::dotted("reward", palette(5), self.series(|s| s.reward));
        vec![
            (
                "Speed (m/s)",
                None,
                vec![
                    Series::new("speed", palette(0), self.series(|s| s.speed)),
                    Series::new("target speed", palette(1), self.series(|s| s.target_speed)),
                ],
            ),
            ("Lane (0 = right)", None, vec![lane]),
            ("TTC (s, exact, capped at 10)", Some(-0.3..10.5), ttc),
            (
                "Action 0 L, 1 I, 2 R, 3 F, 4 S",
                Some(-0.3..4.3),
                vec![action],
            ),
            ("Reward", None, vec![reward]),
        ]
    }
}

impl Drawing for TimeSeries<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 1250)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled(&self.title(), title_font())?;
        let x = 0.5..self.steps.len() as f64 + 0.5;
        let panels = self.panels(&x);
        for (a, (name, y, series)) in area.split_evenly((panels.len(), 1)).iter().zip(&panels) {
            line_panel(a, ("policy step", name), x.clone(), y.clone(), series)?;
            self.mark_collisions(a, &x)?;
        }
        root.present()?;
        Ok(())
    }
}

struct SpaceTime<'a> {
    steps: &'a [StepRecord],
    neighbours: &'a [NeighbourRow],
}

impl Drawing for SpaceTime<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled(
            "Space-time: x position over time, per lane (ego in black)",
            title_font(),
        )?;
        let mut lanes: Vec<i32> = self
            .steps
            .iter()
            .map(|s| s.lane)
            .chain(self.neighbours.iter().map(|n| n.lane))
            .collect();
        lanes.sort_unstable();
        lanes.dedup();
        // Left lanes on top, as seen from above when driving to the right.
        lanes.reverse();
        let t = range_of(self.steps.iter().map(|s| &s.time));
        let x = range_of(
            self.steps
                .iter()
                .map(|s| &s.x)
                .chain(self.neighbours.iter().map(|n| &n.x)),
        );
        for (a, lane) in area
            .split_evenly((lanes.len().max(1), 1))
            .iter()
            .zip(&lanes)
        {
            self.lane_panel(a, *lane, t.clone(), x.clone())?;
        }
        root.present()?;
        Ok(())
    }
}

impl SpaceTime<'_> {
    /// One lane's panel: each neighbour's x over time `t` as a line of its own colour, the
    /// ego's as black dots.
    fn lane_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        lane: i32,
        t: std::ops::Range<f64>,
        x: std::ops::Range<f64>,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let mut ch = chart(area, "", t, x)?;
        ch.configure_mesh()
            .x_desc("Time (s)")
            .y_desc(format!("lane {lane}: x (m)"))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()?;
        let on_lane = || self.neighbours.iter().filter(|n| n.lane == lane);
        let mut ids: Vec<&str> = on_lane().map(|n| n.id.as_str()).collect();
        ids.sort_unstable();
        ids.dedup();
        for (i, id) in ids.iter().enumerate() {
            let pts: Vec<(f64, f64)> = on_lane()
                .filter(|n| n.id == *id)
                .map(|n| (n.time, n.x))
                .collect();
            let col = palette(i + 1);
            ch.draw_series(LineSeries::new(pts.clone(), col.mix(0.5).stroke_width(1)))?;
            ch.draw_series(pts.iter().map(|p| Circle::new(*p, 2, col.filled())))?;
        }
        let ego: Vec<(f64, f64)> = self
            .steps
            .iter()
            .filter(|s| s.lane == lane)
            .map(|s| (s.time, s.x))
            .collect();
        ch.draw_series(ego.iter().map(|p| Circle::new(*p, 4, BLACK.filled())))?;
        Ok(())
    }
}

/// Pixels per metre of the animation, and the metres shown ahead of and behind the ego.
const PX_PER_M: f64 = 4.0;
const VIEW_M: f64 = 120.0;

/// The animated top-down view: one `<g class="frame">` per step, each shown for its share of
/// the loop by a discrete SMIL animation, `speedup` times real time (one step is 1 s).
pub fn animation(steps: &[StepRecord], neighbours: &[NeighbourRow], speedup: f64) -> String {
    let stage = Stage::of(steps, neighbours, speedup);
    let (w, h) = (stage.w, stage.h);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
         font-family=\"sans-serif\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"#f4f4f4\"/>\n"
    );
    for (i, step) in steps.iter().enumerate() {
        stage.frame(&mut svg, i, step, neighbours);
    }
    svg.push_str("</svg>\n");
    svg
}

/// What every frame of the animation shares: its size in pixels, the road's band, and the
/// loop (`frames` frames, `total_s` seconds).
struct Stage {
    w: f64,
    h: f64,
    /// The mean y of everything drawn, the middle of the picture.
    y_mid: f64,
    /// The extreme y of everything drawn (the road's edges, before padding).
    y_range: (f64, f64),
    frames: usize,
    total_s: f64,
}

impl Stage {
    fn of(steps: &[StepRecord], neighbours: &[NeighbourRow], speedup: f64) -> Stage {
        let frames = steps.len().max(1);
        let ys: Vec<f64> = steps
            .iter()
            .map(|s| s.y)
            .chain(neighbours.iter().map(|v| v.y))
            .collect();
        Stage {
            w: 2.0 * VIEW_M * PX_PER_M,
            h: 260.0,
            y_mid: ys.iter().sum::<f64>() / ys.len().max(1) as f64,
            y_range: (
                ys.iter().copied().fold(f64::MAX, f64::min),
                ys.iter().copied().fold(f64::MIN, f64::max),
            ),
            frames,
            total_s: 1.0 / speedup.max(0.01) * frames as f64,
        }
    }

    fn to_py(&self, y: f64) -> f64 {
        self.h / 2.0 + 20.0 - (y - self.y_mid) * PX_PER_M
    }

    /// Frame `i`: the road, the neighbours of `step` in view, the ego (red once it collided)
    /// and a line of text with the step's state, centred on the ego.
    fn frame(&self, svg: &mut String, i: usize, step: &StepRecord, neighbours: &[NeighbourRow]) {
        let w = self.w;
        let to_px = |x: f64| (x - step.x + VIEW_M) * PX_PER_M;
        let n = self.frames;
        let (a, b) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
        let _ = writeln!(
            svg,
            "<g class=\"frame\" data-step=\"{}\" visibility=\"hidden\"><animate attributeName=\"visibility\" \
             values=\"hidden;visible;hidden\" keyTimes=\"0;{a:.6};{b:.6}\" calcMode=\"discrete\" dur=\"{}s\" \
             repeatCount=\"indefinite\"/>",
            step.step, self.total_s
        );
        let road_top = self.to_py(self.y_range.1) - 8.0;
        let road_bottom = self.to_py(self.y_range.0) + 8.0;
        let _ = writeln!(
            svg,
            "<rect x=\"0\" y=\"{road_top:.1}\" width=\"{w}\" height=\"{:.1}\" fill=\"#777\"/>",
            road_bottom - road_top
        );
        for v in neighbours.iter().filter(|v| v.step == step.step) {
            let x0 = to_px(v.x - v.length);
            if x0 < -50.0 || x0 > w + 50.0 {
                continue;
            }
            let _ = writeln!(
                svg,
                "<rect x=\"{x0:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"#3b7dd8\"><title>{}</title></rect>",
                self.to_py(v.y) - 0.9 * PX_PER_M,
                v.length * PX_PER_M,
                1.8 * PX_PER_M,
                escape(&v.id)
            );
        }
        let ego_col = if step.collision { "#d62728" } else { "#ff00ff" };
        let _ = writeln!(
            svg,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{ego_col}\" stroke=\"#000\"/>",
            to_px(step.x - 5.0),
            self.to_py(step.y) - 0.9 * PX_PER_M,
            5.0 * PX_PER_M,
            1.8 * PX_PER_M
        );
        let _ = writeln!(
            svg,
            "<text x=\"10\" y=\"24\" font-size=\"18\">step {} t={:.1} s  {}  speed {:.1} m/s (target {:.0})  \
             TTC L {:.1} C {:.1} R {:.1}{}</text></g>",
            step.step,
            step.time,
            action_name(step.action),
            step.speed,
            step.target_speed,
            step.ttc_left,
            step.ttc_current,
            step.ttc_right,
            if step.collision { "  COLLISION" } else { "" }
        );
    }
}
