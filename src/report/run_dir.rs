//! The pictures of one run directory, written at the end of every run without being asked:
//! `train.{png,svg}` (the learning curves from `train.csv`), `eval/<net>/episodes.{png,svg}`
//! (how the evaluation episodes ended, their speeds and lane changes) and `report.html`, a
//! static page with these figures, the metrics table and links to the result files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plots::{
    chart, count_tick, no_data, palette, tick, title_font, write_svg_png, DrawResult, Drawing,
};
use super::records::{self, EpisodeSummary, TrainRow};
use super::ReportError;
use crate::agent::dqn::DqnConfig;
use crate::eval::Metrics;

/// Episodes in the rolling success rate and the rolling mean return.
pub const ROLLING: usize = 20;

/// Writes the figures and `report.html` of the run in `dir`; returns the files written.
pub fn write_run_report(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    let train = records::read_train(dir)?;
    if let Some(rows) = &train {
        let fig = TrainFigure {
            rows,
            schedule: crate::agent::train::read_meta(dir)
                .ok()
                .map(|(_, m)| (m.config, m.total_steps)),
            shaped: dir.join("train-llm.json").is_file(),
            references: references(dir),
        };
        written.extend(write_svg_png(dir, "train", &fig)?);
    }
    let mut nets = Vec::new();
    for (name, path) in records::eval_dirs(dir)? {
        let steps = records::read_steps(&path.join("episodes.csv"))?;
        let episodes = records::summarise(&steps);
        let fig = EpisodesFigure {
            net: &name,
            episodes: &episodes,
        };
        written.extend(write_svg_png(&path, "episodes", &fig)?);
        nets.push((name, path));
    }
    let html = report_html(dir, train.as_deref(), &nets)?;
    let path = dir.join("report.html");
    crate::fsutil::write_atomic(&path, html.as_bytes()).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    written.push(path);
    Ok(written)
}

struct TrainFigure<'a> {
    rows: &'a [TrainRow],
    /// The DQN's settings and total steps (`model.json`), for the epsilon schedule.
    schedule: Option<(DqnConfig, u64)>,
    /// LLM-shaped training: the shaping's share of the return gets a panel.
    shaped: bool,
    /// The reference agents' success rates on the training net (name, SR in 0..1).
    references: Vec<(String, f64)>,
}

/// IDLE's, random's and SUMO's driver's success rates on the net the run trained on (its
/// `eval/<net>/baselines.json`, else the first evaluation's), for reference lines: a
/// training that plateaus at IDLE's level shows at a glance.
fn references(dir: &Path) -> Vec<(String, f64)> {
    let train_net = std::fs::read_to_string(dir.join("config.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("train_net")?.as_str().map(str::to_owned));
    let read = |p: PathBuf| -> Option<crate::eval::metrics::BaselinesFile> {
        serde_json::from_slice(&std::fs::read(p).ok()?).ok()
    };
    let eval = dir.join("eval");
    let file = train_net
        .and_then(|n| read(eval.join(n).join("baselines.json")))
        .or_else(|| {
            let dirs = records::eval_dirs(dir).ok()?;
            dirs.into_iter()
                .find_map(|(_, p)| read(p.join("baselines.json")))
        });
    let Some(file) = file else {
        return Vec::new();
    };
    crate::eval::metrics::BASELINE_AGENTS
        .iter()
        .filter_map(|a| {
            let m = file.agents.get(*a)?;
            let label = crate::eval::metrics::baseline_label(a);
            Some((format!("{label} (evaluation)"), m.success_rate))
        })
        .collect()
}

/// A panel: its y label, its y range (`None`: the data's) and its lines.
pub(super) type Panel = (&'static str, Option<std::ops::Range<f64>>, Vec<Series>);

/// A line (with dots when `dots`) for a panel.
pub(super) struct Series {
    pub label: String,
    pub colour: RGBColor,
    pub points: Vec<(f64, f64)>,
    pub dots: bool,
}

impl Series {
    pub fn new(label: &str, colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            colour,
            points,
            dots: false,
        }
    }

    /// A line with a dot at every point.
    pub fn dotted(label: &str, colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series {
            dots: true,
            ..Series::new(label, colour, points)
        }
    }
}

/// The smallest range holding every value of `series`, padded, and never empty.
pub(super) fn range_of<'a>(values: impl Iterator<Item = &'a f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
    if lo > hi {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.08).max(1e-3 * hi.abs().max(1.0));
    (lo - pad)..(hi + pad)
}

/// One panel of lines over a shared x range, with a legend when there are several.
pub(super) fn line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x_desc, y_desc): (&str, &str),
    x: std::ops::Range<f64>,
    y: Option<std::ops::Range<f64>>,
    series: &[Series],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    if series.iter().all(|s| s.points.is_empty()) {
        return no_data(area, &format!("{y_desc}: no data"));
    }
    let y =
        y.unwrap_or_else(|| range_of(series.iter().flat_map(|s| s.points.iter().map(|p| &p.1))));
    let mut ch = chart(area, "", x, y)?;
    ch.configure_mesh()
        .x_label_formatter(&|v| format!("{v:.0}"))
        .x_desc(x_desc)
        .y_label_formatter(&|v| tick(*v))
        .y_desc(y_desc)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    for s in series {
        let col = s.colour;
        ch.draw_series(LineSeries::new(s.points.clone(), col.stroke_width(2)))?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 12, y), (x + 12, y)], col.stroke_width(3))
            });
        if s.dots {
            ch.draw_series(s.points.iter().map(|p| Circle::new(*p, 2, col.filled())))?;
        }
    }
    if series.len() > 1 {
        super::plots::legend(&mut ch, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}

/// The mean of the last `n` values at every index.
fn rolling(values: &[f64], n: usize) -> Vec<f64> {
    (0..values.len())
        .map(|i| {
            let w = &values[i.saturating_sub(n - 1)..=i];
            w.iter().sum::<f64>() / w.len() as f64
        })
        .collect()
}

impl TrainFigure<'_> {
    fn panels(&self) -> Vec<Panel> {
        let x: Vec<f64> = self.rows.iter().map(|r| r.end_step as f64).collect();
        let mut panels = self.episode_panels(&x);
        let eps = self
            .schedule
            .as_ref()
            .map_or_else(Vec::new, |(cfg, total)| {
                x.iter()
                    .map(|s| (*s, crate::agent::dqn::epsilon(cfg, *s as u64, *total)))
                    .collect()
            });
        panels.push((
            "Epsilon",
            Some(-0.02..1.02),
            vec![Series::new("epsilon", palette(4), eps)],
        ));
        let loss = self.dots("mean TD loss of the episode", palette(5), |r| {
            r.loss.map(f64::from)
        });
        panels.push(("TD loss", None, vec![loss]));
        if self.shaped {
            let shaping = self
                .rows
                .iter()
                .map(|r| r.episode_return - r.env_return)
                .collect();
            panels.push((
                "Shaping (return - env.)",
                None,
                vec![Series::new(
                    "LLM shaping's part of the return",
                    palette(6),
                    along(&x, shaping),
                )],
            ));
            let scores = self.dots("mean LLM score of the episode", palette(7), |r| r.llm_score);
            panels.push(("LLM score (0-10)", None, vec![scores]));
        }
        panels
    }

    /// What every episode has, against its last training step `x`: the return (with its
    /// rolling mean), the rolling success rate and the length.
    fn episode_panels(&self, x: &[f64]) -> Vec<Panel> {
        let returns: Vec<f64> = self.rows.iter().map(|r| r.episode_return).collect();
        let success: Vec<f64> = self
            .rows
            .iter()
            .map(|r| {
                f64::from(u8::from(
                    r.termination
                        .is_some_and(super::super::env::episode::Termination::is_success),
                ))
            })
            .collect();
        let ret = Series::dotted(
            "episode return",
            RGBColor(150, 190, 225),
            along(x, returns.clone()),
        );
        let mean = Series::new(
            &format!("mean of the last {ROLLING}"),
            palette(1),
            along(x, rolling(&returns, ROLLING)),
        );
        let success = rolling(&success, ROLLING)
            .iter()
            .map(|v| 100.0 * v)
            .collect();
        let lengths = self.rows.iter().map(|r| f64::from(r.length)).collect();
        let last = x.last().copied().unwrap_or(1.0);
        let mut success = vec![Series::new(
            &format!("success over the last {ROLLING} episodes"),
            palette(2),
            along(x, success),
        )];
        for (k, (name, sr)) in self.references.iter().enumerate() {
            let y = 100.0 * sr;
            success.push(Series::new(
                name,
                reference_colour(k),
                vec![(0.0, y), (last, y)],
            ));
        }
        vec![
            ("Return", None, vec![ret, mean]),
            ("Success (%)", Some(-2.0..102.0), success),
            (
                "Length (steps)",
                None,
                vec![Series::new("length", palette(3), along(x, lengths))],
            ),
        ]
    }

    /// A per-episode value that not every episode has (the loss before learning starts, the
    /// LLM score of an unshaped run), as dots against training steps.
    fn dots(
        &self,
        label: &str,
        color: RGBColor,
        value: impl Fn(&TrainRow) -> Option<f64>,
    ) -> Series {
        let points = self
            .rows
            .iter()
            .filter_map(|r| value(r).map(|v| (r.end_step as f64, v)))
            .collect();
        Series::dotted(label, color, points)
    }
}

/// The colours of the reference lines: IDLE grey, random brown, SUMO's driver black.
pub(super) fn reference_colour(k: usize) -> RGBColor {
    [
        RGBColor(127, 127, 127),
        RGBColor(140, 86, 75),
        RGBColor(0, 0, 0),
    ][k % 3]
}

/// `values` paired with `x`, point by point.
fn along(x: &[f64], values: Vec<f64>) -> Vec<(f64, f64)> {
    x.iter().copied().zip(values).collect()
}

impl Drawing for TrainFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, if self.shaped { 1720 } else { 1280 })
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled(
            &format!(
                "Training: {} episodes against training steps",
                self.rows.len()
            ),
            title_font(),
        )?;
        let last = self.rows.last().map_or(1.0, |r| r.end_step as f64).max(1.0);
        let x = 0.0..last * 1.02;
        let panels = self.panels();
        for (a, (name, y, series)) in area.split_evenly((panels.len(), 1)).iter().zip(&panels) {
            line_panel(a, ("training step", name), x.clone(), y.clone(), series)?;
        }
        root.present()?;
        Ok(())
    }
}

struct EpisodesFigure<'a> {
    net: &'a str,
    episodes: &'a [EpisodeSummary],
}

/// Termination reasons in a fixed order and colour, so figures of different runs compare.
const REASONS: [(&str, RGBColor); 7] = [
    ("time_limit", RGBColor(44, 160, 44)),
    ("route_end", RGBColor(23, 190, 207)),
    ("collision", RGBColor(214, 39, 40)),
    ("merge_failed", RGBColor(255, 127, 14)),
    ("teleported", RGBColor(148, 103, 189)),
    ("removed", RGBColor(140, 86, 75)),
    ("unfinished", RGBColor(127, 127, 127)),
];

impl EpisodesFigure<'_> {
    fn reason_counts(&self) -> Vec<(&'static str, RGBColor, usize)> {
        REASONS
            .iter()
            .map(|(name, col)| {
                let n = self
                    .episodes
                    .iter()
                    .filter(|e| e.termination.map_or("unfinished", |t| t.name()) == *name)
                    .count();
                (*name, *col, n)
            })
            .filter(|r| r.2 > 0)
            .collect()
    }

    fn terminations<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let n = self.episodes.len().max(1) as f64;
        let mut ch = chart(area, "How episodes ended", -0.6..0.6, 0.0..n * 1.35)?;
        ch.configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_label_formatter(&|v| count_tick(*v))
            .y_desc("Episodes")
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        let mut base = 0.0;
        for (name, col, count) in self.reason_counts() {
            let top = base + count as f64;
            ch.draw_series(std::iter::once(Rectangle::new(
                [(-0.35, base), (0.35, top)],
                col.filled(),
            )))?
            .label(format!("{name}: {count}"))
            .legend(move |(x, y)| Rectangle::new([(x - 7, y - 7), (x + 7, y + 7)], col.filled()));
            base = top;
        }
        super::plots::legend(&mut ch, SeriesLabelPosition::UpperMiddle)?;
        Ok(())
    }

    fn speeds<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        // A damaged file's NaN or huge speeds must not size the histogram.
        let speeds: Vec<f64> = self
            .episodes
            .iter()
            .map(|e| e.mean_speed)
            .filter(|v| v.is_finite() && (-100.0..=200.0).contains(v))
            .collect();
        let lo = speeds
            .iter()
            .copied()
            .fold(f64::MAX, f64::min)
            .floor()
            .min(20.0);
        let hi = speeds
            .iter()
            .copied()
            .fold(f64::MIN, f64::max)
            .ceil()
            .max(30.0);
        let bins = (hi - lo).max(1.0) as usize;
        let mut counts = vec![0usize; bins];
        for v in &speeds {
            counts[((v - lo) as usize).min(bins - 1)] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
        let mut ch = chart(area, "Episode mean speed", lo..hi, 0.0..top * 1.1)?;
        ch.configure_mesh()
            .x_desc("Mean speed (m/s)")
            .y_desc("Episodes")
            .y_label_formatter(&|v| count_tick(*v))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        ch.draw_series(
            counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(i, c)| {
                    let x0 = lo + i as f64;
                    Rectangle::new(
                        [(x0 + 0.05, 0.0), (x0 + 0.95, *c as f64)],
                        palette(0).filled(),
                    )
                }),
        )?;
        Ok(())
    }

    fn lane_changes<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let top = self
            .episodes
            .iter()
            .map(|e| e.lc_commanded.max(e.lc_executed))
            .max()
            .unwrap_or(0)
            .max(1);
        let n = self.episodes.len() as f64;
        let mut ch = chart(
            area,
            "Lane changes per episode",
            -0.5..n - 0.5,
            0.0..f64::from(top) * 1.3,
        )?;
        ch.configure_mesh()
            .x_desc("Episode")
            .x_label_formatter(&|v| count_tick(*v))
            .y_desc("Lane changes")
            .y_label_formatter(&|v| count_tick(*v))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        type Count = fn(&EpisodeSummary) -> u32;
        let sets: [(&str, Count, RGBColor, f64); 2] = [
            (
                "commanded",
                |e| e.lc_commanded,
                RGBColor(150, 190, 225),
                0.4,
            ),
            ("executed", |e| e.lc_executed, palette(1), 0.2),
        ];
        for (label, count, col, half) in sets {
            ch.draw_series(self.episodes.iter().enumerate().map(|(i, e)| {
                let x = i as f64;
                Rectangle::new(
                    [(x - half, 0.0), (x + half, f64::from(count(e)))],
                    col.filled(),
                )
            }))?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x - 7, y - 7), (x + 7, y + 7)], col.filled()));
        }
        super::plots::legend(&mut ch, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}

impl Drawing for EpisodesFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1500, 520)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = root.titled(
            &format!(
                "Evaluation on {}: {} episodes",
                self.net,
                self.episodes.len()
            ),
            title_font(),
        )?;
        if self.episodes.is_empty() {
            no_data(&area, "no episodes")?;
        } else {
            let panels = area.split_evenly((1, 3));
            self.terminations(&panels[0])?;
            self.speeds(&panels[1])?;
            self.lane_changes(&panels[2])?;
        }
        root.present()?;
        Ok(())
    }
}

/// `s` made safe inside HTML text and attribute values.
pub(super) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A net's metrics (`metrics.json`), an error naming the file and the field that is wrong.
fn read_metrics(path: &Path) -> Result<Metrics, ReportError> {
    let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let de = &mut serde_json::Deserializer::from_slice(&bytes);
    serde_path_to_error::deserialize(de).map_err(|e| ReportError::Malformed {
        path: path.to_path_buf(),
        field: e.path().to_string(),
        message: e.inner().to_string(),
    })
}

/// The metrics table's rows (the run's agent, then its baselines) and the verdict line of
/// every net that has IDLE beside it.
fn metrics_rows(nets: &[(String, PathBuf)]) -> Result<(String, Vec<String>), ReportError> {
    let mut rows = String::new();
    let mut verdicts = Vec::new();
    for (name, path) in nets {
        let file = path.join("metrics.json");
        if !file.is_file() {
            continue;
        }
        let m = read_metrics(&file)?;
        metrics_row(&mut rows, name, "this run", &m);
        // IDLE and random on the same episodes, where the run computed them.
        let b = path.join("baselines.json");
        let baselines: Option<crate::eval::metrics::BaselinesFile> = std::fs::read(&b)
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok());
        for (agent, m) in baselines.iter().flat_map(|b| &b.agents) {
            metrics_row(&mut rows, name, &format!("{agent} (baseline)"), m);
        }
        let agent = agent_of(&file).unwrap_or_else(|| "this run".into());
        verdicts.extend(
            baselines
                .as_ref()
                .and_then(|b| crate::eval::metrics::verdict(name, &agent, &m, b)),
        );
    }
    Ok((rows, verdicts))
}

/// The `agent` a `metrics.json` names.
fn agent_of(file: &Path) -> Option<String> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(file).ok()?).ok()?;
    v.get("agent")?.as_str().map(str::to_owned)
}

fn metrics_row(rows: &mut String, name: &str, agent: &str, m: &crate::eval::metrics::Metrics) {
    let c = &m.collisions_by_kind;
    let _ = writeln!(
        rows,
        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.2} [{:.2}, {:.2}]</td><td>{:.2}</td>\
         <td>{:.2}</td><td>{:.2}</td><td>{:.2}</td><td>{:.2}</td><td>{:.2}</td>\
         <td>{} / {} / {}</td></tr>",
        escape(name),
        escape(agent),
        m.episodes,
        m.success_rate,
        m.success_ci95[0],
        m.success_ci95[1],
        m.success_rate_paper,
        m.lane_changes_commanded,
        m.lane_changes_executed,
        m.speed_score,
        m.mean_speed,
        m.mean_return,
        c.rear_end,
        c.lane_change,
        c.other
    );
}

/// Links to the files of the run that exist, relative to the run directory.
fn links(dir: &Path, nets: &[(String, PathBuf)]) -> String {
    let mut files: Vec<String> = [
        "config.toml",
        "summary.md",
        "train.csv",
        "model.json",
        "train-llm.json",
        "sumo.log",
    ]
    .iter()
    .map(std::string::ToString::to_string)
    .collect();
    for (name, _) in nets {
        for f in ["episodes.csv", "metrics.json"] {
            files.push(format!("eval/{name}/{f}"));
        }
    }
    files
        .iter()
        .filter(|f| dir.join(f).is_file())
        .map(|f| format!("<li><a href=\"{0}\">{0}</a></li>\n", escape(f)))
        .collect()
}

/// The LLM's part in a shaped training (`train-llm.json`), as a sentence; empty without one.
fn llm_line(path: &Path) -> Result<String, ReportError> {
    if !path.is_file() {
        return Ok(String::new());
    }
    let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let j: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| ReportError::Malformed {
            path: path.to_path_buf(),
            field: ".".into(),
            message: e.to_string(),
        })?;
    let num = |v: &serde_json::Value| match (v.as_u64(), v.as_f64()) {
        (Some(n), _) => n.to_string(),
        (None, Some(x)) => format!("{x:.3}"),
        _ => "-".into(),
    };
    Ok(format!(
        " LLM scoring: {} requests, {} server calls, cache hit rate {}, {} calls per training \
         step, training waited {} s for the LLM (a share of {} of its time).",
        num(&j["llm"]["requests"]),
        num(&j["llm"]["calls"]),
        num(&j["llm"]["cache_hit_rate"]),
        num(&j["llm_calls_per_step"]),
        num(&j["llm_wait_s"]),
        num(&j["llm_wait_share"]),
    ))
}

fn figure(src: &str, alt: &str) -> String {
    format!(
        "<figure><a href=\"{0}.svg\"><img src=\"{0}.png\" alt=\"{1}\"></a><figcaption>{1} \
         (<a href=\"{0}.svg\">SVG</a>)</figcaption></figure>\n",
        escape(src),
        escape(alt)
    )
}

fn report_html(
    dir: &Path,
    train: Option<&[TrainRow]>,
    nets: &[(String, PathBuf)],
) -> Result<String, ReportError> {
    let title = dir
        .file_name()
        .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    let mut h = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{0}</title>\n\
         <style>body{{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:3px 8px;\
         text-align:right}}img{{max-width:100%}}figure{{margin:1em 0}}</style></head><body>\n\
         <h1>Run {0}</h1>\n",
        escape(&title)
    );
    let (rows, verdicts) = metrics_rows(nets)?;
    for v in &verdicts {
        let _ = writeln!(h, "<p class=\"verdict\"><strong>{}</strong></p>", escape(v));
    }
    if !rows.is_empty() {
        h.push_str(
            "<h2>Metrics</h2>\n<table><tr><th>eval net</th><th>agent</th><th>episodes</th><th>SR [95% CI]</th>\
             <th>SR no coll.</th><th>LC commanded</th><th>LC executed</th><th>speed score</th>\
             <th>mean speed (m/s)</th><th>mean return</th><th>collisions rear-end / lane change / \
             other</th></tr>\n",
        );
        h.push_str(&rows);
        h.push_str("</table>\n");
    }
    if let Some(rows) = train {
        let _ = writeln!(
            h,
            "<h2>Training</h2>\n<p>{} episodes.{}</p>",
            rows.len(),
            llm_line(&dir.join("train-llm.json"))?
        );
        h.push_str(&figure("train", "Learning curves"));
    }
    for (name, _) in nets {
        let _ = writeln!(h, "<h2>Evaluation on {}</h2>", escape(name));
        h.push_str(&figure(
            &format!("eval/{name}/episodes"),
            &format!("Episodes on {name}"),
        ));
    }
    let _ = write!(
        h,
        "<h2>Files</h2>\n<ul>\n{}</ul>\n</body></html>\n",
        links(dir, nets)
    );
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_means_use_what_there_is_at_the_start() {
        assert_eq!(rolling(&[1.0, 3.0, 5.0], 2), vec![1.0, 2.0, 4.0]);
    }

    #[test]
    fn html_is_escaped() {
        assert_eq!(
            escape("<a href=\"x\">&"),
            "&lt;a href=&quot;x&quot;&gt;&amp;"
        );
    }
}
