//! The sweep report's looks inside the cells: the learning curves of every training
//! configuration of a family on one figure (mean and band over seeds, `fig_learning`), and per
//! cell the three evaluation episodes with the lowest return as replay commands
//! (`worst_episodes.md`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plots::{
    chart, legend, no_data, palette, title_font, write_svg_png, DrawResult, Drawing,
};
use super::read::{Cell, Family};
use super::records::{self, TrainRow};
use super::run_dir::ROLLING;
use super::ReportError;

/// Points of a learning curve along the training steps.
const GRID: usize = 60;

/// Writes `fig_learning.{svg,png}` and `worst_episodes.md` into `out`.
pub fn write_cell_views(out: &Path, cells: &[Cell]) -> Result<Vec<PathBuf>, ReportError> {
    let mut curves: BTreeMap<(Family, String), Vec<Vec<TrainRow>>> = BTreeMap::new();
    for c in cells
        .iter()
        .filter(|c| matches!(c.spec.family, Family::Rl | Family::Hybrid))
    {
        if let Some(rows) = records::read_train(&c.dir.join("train"))? {
            curves
                .entry((c.spec.family, configuration(c)))
                .or_default()
                .push(rows);
        }
    }
    let references = [Family::Rl, Family::Hybrid]
        .into_iter()
        .map(|f| (f, references(cells, f)))
        .collect();
    let mut written = write_svg_png(out, "fig_learning", &Learning { curves, references })?;
    let path = out.join("worst_episodes.md");
    let md = worst_episodes(cells)?;
    crate::fsutil::write_atomic(&path, md.as_bytes()).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    written.push(path);
    Ok(written)
}

/// The mean returns of IDLE, random and SUMO's driver on the net every trained cell of
/// `family` trained on (from the cells' baselines), as reference lines; none where the cells
/// trained on several nets, whose returns do not compare.
fn references(cells: &[Cell], family: Family) -> Vec<(String, f64)> {
    let trained: Vec<&Cell> = cells.iter().filter(|c| c.spec.family == family).collect();
    let nets: std::collections::BTreeSet<&str> = trained
        .iter()
        .filter_map(|c| c.spec.train_net.as_deref())
        .collect();
    let [net] = nets.into_iter().collect::<Vec<_>>()[..] else {
        return Vec::new();
    };
    let dir = crate::eval::net_dir_name(net);
    crate::eval::metrics::BASELINE_AGENTS
        .iter()
        .filter_map(|a| {
            let m = trained
                .iter()
                .find_map(|c| c.baselines.get(&dir).and_then(|b| b.get(*a)))?;
            let label = crate::eval::metrics::baseline_label(a);
            Some((format!("{label} (evaluation on {net})"), m.mean_return?))
        })
        .collect()
}

/// A cell's configuration: its name without the seed.
fn configuration(c: &Cell) -> String {
    let name = &c.spec.name;
    name.strip_suffix(&format!("-s{}", c.spec.seed))
        .unwrap_or(name)
        .to_string()
}

/// The rolling mean environment return at `step`: that of the last episode ended by then.
fn value_at(rows: &[TrainRow], rolling: &[f64], step: f64) -> Option<f64> {
    let i = rows.partition_point(|r| r.end_step as f64 <= step);
    (i > 0).then(|| rolling[i - 1])
}

/// Mean and band (mean ± sample std with several seeds) of one configuration's curves.
fn mean_band(seeds: &[Vec<TrainRow>]) -> Vec<(f64, f64, f64, f64)> {
    let end = seeds
        .iter()
        .filter_map(|r| r.last())
        .map(|r| r.end_step)
        .max()
        .unwrap_or(0) as f64;
    let rolled: Vec<Vec<f64>> = seeds
        .iter()
        .map(|rows| {
            let v: Vec<f64> = rows.iter().map(|r| r.env_return).collect();
            (0..v.len())
                .map(|i| {
                    let w = &v[i.saturating_sub(ROLLING - 1)..=i];
                    w.iter().sum::<f64>() / w.len() as f64
                })
                .collect()
        })
        .collect();
    (1..=GRID)
        .filter_map(|g| {
            let step = end * g as f64 / GRID as f64;
            let vals: Vec<f64> = seeds
                .iter()
                .zip(&rolled)
                .filter_map(|(rows, r)| value_at(rows, r, step))
                .collect();
            if vals.is_empty() {
                return None;
            }
            let n = vals.len() as f64;
            let mean = vals.iter().sum::<f64>() / n;
            let sd = if vals.len() > 1 {
                (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            Some((step, mean, mean - sd, mean + sd))
        })
        .collect()
}

/// A configuration's name, its seeds, and its (step, mean, low, high) points.
type Curve<'a> = (&'a String, usize, Vec<(f64, f64, f64, f64)>);

struct Learning {
    curves: BTreeMap<(Family, String), Vec<Vec<TrainRow>>>,
    /// Per family, the reference agents' mean returns (see [`references`]).
    references: BTreeMap<Family, Vec<(String, f64)>>,
}

impl Learning {
    /// The families with a curve to draw, each with its panel's title.
    fn panels(&self) -> Vec<(Family, &'static str)> {
        [(Family::Rl, "RL-only"), (Family::Hybrid, "Hybrid RL+LLM")]
            .into_iter()
            .filter(|(f, _)| self.curves.keys().any(|(g, _)| g == f))
            .collect()
    }
}

impl Learning {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        family: Family,
        title: &str,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let lines: Vec<Curve> = self
            .curves
            .iter()
            .filter(|((f, _), _)| *f == family)
            .map(|((_, name), seeds)| (name, seeds.len(), mean_band(seeds)))
            .filter(|l| !l.2.is_empty())
            .collect();
        if lines.is_empty() {
            return no_data(area, &format!("{title}: no training logs"));
        }
        let x_max = lines
            .iter()
            .flat_map(|l| l.2.iter().map(|p| p.0))
            .fold(1.0, f64::max);
        let refs = self.references.get(&family).map_or(&[][..], Vec::as_slice);
        let y = super::run_dir::range_of(
            lines
                .iter()
                .flat_map(|l| l.2.iter().flat_map(|p| [&p.2, &p.3]))
                .chain(refs.iter().map(|r| &r.1)),
        );
        let mut ch = chart(area, title, 0.0..x_max * 1.02, y)?;
        ch.configure_mesh()
            .x_desc("Training steps")
            .y_desc(format!("Env. return, mean of {ROLLING} episodes"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for (i, (name, seeds, pts)) in lines.iter().enumerate() {
            let col = palette(i);
            let mut band: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.3)).collect();
            band.extend(pts.iter().rev().map(|p| (p.0, p.2)));
            ch.draw_series(std::iter::once(Polygon::new(band, col.mix(0.2).filled())))?;
            ch.draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                col.stroke_width(3),
            ))?
            .label(format!(
                "{name} ({seeds} seed{})",
                if *seeds == 1 { "" } else { "s" }
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 12, y), (x + 12, y)], col.stroke_width(3))
            });
        }
        for (k, (name, v)) in refs.iter().enumerate() {
            let col = super::run_dir::reference_colour(k);
            ch.draw_series(LineSeries::new(
                [(0.0, *v), (x_max * 1.02, *v)],
                col.stroke_width(2),
            ))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 12, y), (x + 12, y)], col.stroke_width(2))
            });
        }
        legend(&mut ch, SeriesLabelPosition::LowerRight)?;
        Ok(())
    }
}

impl Drawing for Learning {
    fn size(&self) -> (u32, u32) {
        (1500, 600)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled("Learning curves (band: ± one std over seeds)", title_font())?;
        let families = self.panels();
        if families.is_empty() {
            no_data(&area, "no training logs")?;
        }
        let areas = area.split_evenly((1, families.len().max(1)));
        for (a, (family, title)) in areas.iter().zip(families) {
            self.panel(a, family, title)?;
        }
        root.present()?;
        Ok(())
    }
}

/// Per cell and eval net, the three lowest-return episodes and the commands replaying them.
fn worst_episodes(cells: &[Cell]) -> Result<String, ReportError> {
    let mut md = String::from(
        "# Lowest-return episodes\n\nPer cell and evaluation net, the three episodes with the \
         lowest return; each command replays one in sumo-gui (drop `--gui` to only check it).\n\n\
         | cell | net | episode | seed | return | steps | ended | replay |\n|---|---|---:|---:|---:|---:|---|---|\n",
    );
    for c in cells {
        for net in c
            .spec
            .eval_nets
            .iter()
            .map(|n| crate::eval::net_dir_name(n))
        {
            let csv = c.dir.join("eval").join(&net).join("episodes.csv");
            if !csv.is_file() {
                continue;
            }
            let mut eps = records::summarise(&records::read_steps(&csv)?);
            eps.sort_by(|a, b| a.ret.total_cmp(&b.ret).then(a.episode.cmp(&b.episode)));
            let run = c.dir.join("runs").join(&net);
            for e in eps.iter().take(3) {
                let _ = writeln!(
                    md,
                    "| {} | {net} | {} | {} | {:.2} | {} | {} | `sumo-llm-rl replay --run {} --net {net} --episode {} --gui` |",
                    c.spec.name,
                    e.episode,
                    e.seed.map_or("-".into(), |s| s.to_string()),
                    e.ret,
                    e.steps,
                    e.termination.map_or("cut short", |t| t.name()),
                    shell_word(&run.display().to_string()),
                    e.episode
                );
            }
        }
    }
    Ok(md)
}

/// `s` as one shell word: as is when plain, else single-quoted.
fn shell_word(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}
