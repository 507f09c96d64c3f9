//! The traffic axis of a sweep (`[[traffic]]` levels): success, speed and collisions against
//! demand per family, as `traffic.md` and `fig_traffic.{svg,png}`. A family's value at a
//! level is the mean over its cells (each cell one model or seed, the same episodes), with
//! the range over cells beside it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::aggregate::net_order;
use super::plots::{chart, legend, palette, title_font, write_svg_png, DrawResult, Drawing};
use super::read::{Cell, Family, Metrics};
use super::tables::net_label;
use super::ReportError;

/// What a family scored at one (net, demand scale): one value per cell.
#[derive(Debug, Clone, Default)]
struct Point {
    sr: Vec<f64>,
    speed: Vec<f64>,
    collided: Vec<f64>,
}

/// series -> base net -> demand scale (as bits, for ordering) -> values.
type Series = BTreeMap<String, BTreeMap<String, BTreeMap<u64, Point>>>;

/// How a cell is shown: IDLE, random, SUMO's driver, or its family with whose model it is (the part in
/// parentheses of what it was trained on, e.g. "highway-fast (authors)"; "ours" otherwise).
fn series_of(c: &Cell) -> String {
    let s = &c.spec;
    match s.family {
        Family::Baseline => crate::eval::metrics::baseline_label(&s.agent).into(),
        f => {
            let whose = s
                .train_net
                .as_deref()
                .and_then(|t| t.split_once('(').map(|(_, w)| w.trim_end_matches(')')))
                .unwrap_or("ours");
            let fam = match f {
                Family::Rl => "RL",
                Family::Llm => "LLM",
                _ => "hybrid",
            };
            format!("{fam} ({whose})")
        }
    }
}

fn collect(cells: &[Cell]) -> Series {
    let mut out = Series::new();
    for c in cells.iter().filter(|c| !c.spec.traffic.is_empty()) {
        for m in &c.evals {
            let base = m.net.split_once('@').map_or(m.net.as_str(), |(b, _)| b);
            let scale = m.traffic.as_ref().map_or(1.0, |t| t.demand_scale);
            let p = out
                .entry(series_of(c))
                .or_default()
                .entry(base.to_owned())
                .or_default()
                .entry(scale.to_bits())
                .or_default();
            push(p, m);
        }
    }
    out
}

fn push(p: &mut Point, m: &Metrics) {
    p.sr.push(100.0 * m.success_rate);
    p.speed.push(m.speed_score);
    let no_collision = m.success_rate_paper.unwrap_or(m.success_rate);
    p.collided.push(100.0 * (1.0 - no_collision));
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn range(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(*x), hi.max(*x)))
}

fn nets(s: &Series) -> Vec<String> {
    let mut n: Vec<String> = s
        .values()
        .flat_map(|m| m.keys().cloned())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    n.sort_by(|a, b| net_order(a, b));
    n
}

fn scales(s: &Series) -> Vec<u64> {
    let mut v: Vec<u64> = s
        .values()
        .flat_map(|m| m.values().flat_map(|l| l.keys().copied()))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    v.sort_by(|a, b| f64::from_bits(*a).total_cmp(&f64::from_bits(*b)));
    v
}

/// `traffic.md`: per net a table of the families at each demand, then their order by
/// success rate at each demand and whether it changes.
fn markdown(s: &Series) -> String {
    let levels = scales(s);
    let mut md = String::from(
        "# Traffic that varies\n\nSuccess rate (SR, %), speed score and the share of episodes \
         with a collision (%) per family at each demand scale (SUMO's `--scale` on the net's \
         flows). A family's value is the mean over its cells (models or seeds), the range over \
         them in brackets where there are several; every cell drove the same episodes.\n",
    );
    for net in nets(s) {
        md.push_str(&format!("\n## {}\n\n| family | cells |", net_label(&net)));
        for l in &levels {
            let x = f64::from_bits(*l);
            md.push_str(&format!(" SR {x}x | speed {x}x | coll. {x}x |"));
        }
        md.push_str("\n|---|---:|");
        md.push_str(&"---:|---:|---:|".repeat(levels.len()));
        md.push('\n');
        for (name, by_net) in s {
            let Some(points) = by_net.get(&net) else {
                continue;
            };
            let cells = points.values().map(|p| p.sr.len()).max().unwrap_or(0);
            md.push_str(&format!("| {name} | {cells} |"));
            for l in &levels {
                match points.get(l) {
                    Some(p) => md.push_str(&format!(
                        " {} | {:.2} | {:.0} |",
                        with_range(&p.sr),
                        mean(&p.speed),
                        mean(&p.collided)
                    )),
                    None => md.push_str(" - | - | - |"),
                }
            }
            md.push('\n');
        }
        md.push_str(&order_lines(s, &net, &levels));
    }
    md
}

fn with_range(v: &[f64]) -> String {
    if v.len() < 2 {
        return format!("{:.0}", mean(v));
    }
    let (lo, hi) = range(v);
    format!("{:.0} [{lo:.0}, {hi:.0}]", mean(v))
}

/// The families by mean SR at each demand (best first), and whether the order holds.
fn order_lines(s: &Series, net: &str, levels: &[u64]) -> String {
    let mut orders = Vec::new();
    let mut out = String::from("\n");
    for l in levels {
        let mut here: Vec<(&String, f64)> = s
            .iter()
            .filter_map(|(name, by)| by.get(net)?.get(l).map(|p| (name, mean(&p.sr))))
            .collect();
        here.sort_by(|a, b| b.1.total_cmp(&a.1));
        let names: Vec<String> = here.iter().map(|(n, v)| format!("{n} {v:.0}")).collect();
        out.push_str(&format!(
            "- by SR at {}x: {}\n",
            f64::from_bits(*l),
            names.join(" > ")
        ));
        orders.push(here.into_iter().map(|(n, _)| n.clone()).collect::<Vec<_>>());
    }
    let holds = orders.windows(2).all(|w| w[0] == w[1]);
    out.push_str(if holds {
        "- the order holds at every demand.\n"
    } else {
        "- the order changes with demand.\n"
    });
    out
}

/// `fig_traffic`: a column per net, rows SR, speed score and collisions, x the demand scale.
struct TrafficFigure<'a>(&'a Series);

type Metric = (&'static str, fn(&Point) -> f64, f64);

const METRICS: [Metric; 3] = [
    ("Success rate (%)", |p| mean(&p.sr), 100.0),
    ("Speed score", |p| mean(&p.speed), 1.0),
    (
        "Episodes with a collision (%)",
        |p| mean(&p.collided),
        100.0,
    ),
];

impl Drawing for TrafficFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1500, 1150)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled("Success, speed and collisions against demand", title_font())?;
        let nets = nets(self.0);
        let levels = scales(self.0);
        let xs: Vec<f64> = levels.iter().map(|l| f64::from_bits(*l)).collect();
        let (lo, hi) = range(&xs);
        let pad = ((hi - lo) * 0.08).max(0.05);
        let panels = area.split_evenly((METRICS.len(), nets.len().max(1)));
        for (i, panel) in panels.iter().enumerate() {
            let (metric, net) = (METRICS[i / nets.len()], &nets[i % nets.len()]);
            let caption = if i < nets.len() {
                net_label(net)
            } else {
                String::new()
            };
            let mut ch = chart(panel, &caption, lo - pad..hi + pad, 0.0..metric.2 * 1.02)?;
            let percent = metric.2 > 1.0;
            let y_fmt = move |v: &f64| {
                if percent {
                    format!("{v:.0}")
                } else {
                    format!("{v:.1}")
                }
            };
            ch.configure_mesh()
                .x_desc("Demand scale")
                .y_desc(metric.0)
                .y_label_formatter(&y_fmt)
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 16))
                .draw()?;
            for (k, (name, by_net)) in self.0.iter().enumerate() {
                let Some(points) = by_net.get(net) else {
                    continue;
                };
                let xy: Vec<(f64, f64)> = points
                    .iter()
                    .map(|(l, p)| (f64::from_bits(*l), (metric.1)(p)))
                    .collect();
                let col = palette(k);
                ch.draw_series(LineSeries::new(xy.clone(), col.stroke_width(3)))?
                    .label(name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x - 12, y), (x + 12, y)], col.stroke_width(3))
                    });
                ch.draw_series(xy.iter().map(|p| Circle::new(*p, 5, col.filled())))?;
            }
            if i == 0 {
                legend(&mut ch, SeriesLabelPosition::LowerLeft)?;
            }
        }
        root.present()?;
        Ok(())
    }
}

/// Writes `traffic.md` and `fig_traffic.{svg,png}` when any cell has traffic levels.
pub fn write(out: &Path, cells: &[Cell]) -> Result<Vec<PathBuf>, ReportError> {
    let s = collect(cells);
    if s.is_empty() {
        return Ok(Vec::new());
    }
    let md_path = out.join("traffic.md");
    crate::fsutil::write_atomic(&md_path, markdown(&s).as_bytes()).map_err(|source| {
        ReportError::Io {
            path: md_path.clone(),
            source,
        }
    })?;
    let mut written = vec![md_path];
    written.extend(write_svg_png(out, "fig_traffic", &TrafficFigure(&s))?);
    Ok(written)
}
