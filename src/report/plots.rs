//! The report's figures (safety-efficiency trade-off, shaping schemes, RL over training
//! steps), each drawn once per backend as SVG and PNG with the bundled DejaVu Sans font.

use std::collections::{BTreeMap, BTreeSet};
use std::error::Error;
use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::aggregate::{net_order, schemes_of, Configuration, NetSummary};
use super::read::Family;
use super::tables::{net_label, steps_label};
use super::ReportError;

pub(super) type DrawResult = Result<(), Box<dyn Error + Send + Sync>>;
pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The figures, by file stem.
#[derive(Debug, Clone, Copy)]
pub enum Figure {
    Tradeoff,
    Schemes,
    RlSteps,
}

impl Figure {
    pub const ALL: [Figure; 3] = [Figure::Tradeoff, Figure::Schemes, Figure::RlSteps];

    fn stem(self) -> &'static str {
        match self {
            Figure::Tradeoff => "fig_tradeoff",
            Figure::Schemes => "fig_schemes",
            Figure::RlSteps => "fig_rl_steps",
        }
    }

    fn size(self) -> (u32, u32) {
        match self {
            Figure::Tradeoff => (900, 650),
            Figure::Schemes => (1500, 520),
            Figure::RlSteps => (1200, 520),
        }
    }

    fn draw<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        c: &[Configuration],
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        match self {
            Figure::Tradeoff => tradeoff(root, c)?,
            Figure::Schemes => schemes(root, c)?,
            Figure::RlSteps => rl_steps(root, c)?,
        }
        root.present()?;
        Ok(())
    }
}

/// Something drawn the same way on every backend (the report's figures, a run's figures).
pub(super) trait Drawing {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

struct SweepFigure<'a>(Figure, &'a [Configuration]);

impl Drawing for SweepFigure<'_> {
    fn size(&self) -> (u32, u32) {
        self.0.size()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        self.0.draw(root, self.1)
    }
}

/// Writes every figure as `<stem>.svg` and `<stem>.png` in `out`; returns the paths.
pub fn write_figures(out: &Path, configs: &[Configuration]) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    for fig in Figure::ALL {
        written.extend(write_svg_png(out, fig.stem(), &SweepFigure(fig, configs))?);
    }
    Ok(written)
}

/// Writes `d` as `<stem>.svg` and `<stem>.png` in `out`, each atomically; returns the paths.
pub(super) fn write_svg_png(
    out: &Path,
    stem: &str,
    d: &impl Drawing,
) -> Result<Vec<PathBuf>, ReportError> {
    crate::fonts::register();
    let plot_err = |path: &Path, e: Box<dyn Error + Send + Sync>| ReportError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let svg_path = out.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, d.size()).into_drawing_area();
        d.draw(&root).map_err(|e| plot_err(&svg_path, e))?;
    }
    crate::fsutil::write_atomic(&svg_path, svg.as_bytes()).map_err(|source| ReportError::Io {
        path: svg_path.clone(),
        source,
    })?;

    // The bitmap backend picks the encoder from the extension, which the atomic writer's
    // temporary file keeps.
    let png_path = out.join(format!("{stem}.png"));
    let mut drawn = Ok(());
    let written_png = crate::fsutil::replace_with(&png_path, |tmp| {
        let root = BitMapBackend::new(tmp, d.size()).into_drawing_area();
        drawn = d.draw(&root);
        drop(root);
        // The backend writes the file when dropped; a failed drawing is reported below.
        if drawn.is_err() {
            return Err(std::io::Error::other("drawing failed"));
        }
        Ok(())
    });
    drawn.map_err(|e| plot_err(&png_path, e))?;
    written_png.map_err(|source| ReportError::Io {
        path: png_path.clone(),
        source,
    })?;
    Ok(vec![svg_path, png_path])
}

fn family_colour(f: Family) -> RGBColor {
    match f {
        Family::Rl => RGBColor(31, 119, 180),
        Family::Llm => RGBColor(255, 127, 14),
        Family::Hybrid => RGBColor(44, 160, 44),
        Family::Baseline => RGBColor(127, 127, 127),
    }
}

/// A qualitative palette for models and eval nets (tab10 without the family colours' reuse
/// mattering, since each figure uses one scheme of colouring).
pub(super) fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

pub(super) fn title_font() -> TextStyle<'static> {
    ("sans-serif", 24).into_font().style(FontStyle::Bold).into()
}

/// A tick label: a whole number without decimals (counts, episodes, percentages), else two
/// significant decimals.
pub(super) fn tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

/// Ticks of a count axis: whole numbers only (a fractional tick of an episode count is
/// left blank rather than printed as "2.5").
pub(super) fn count_tick(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

pub(super) fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, DB>, Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    let mut b = ChartBuilder::on(area);
    if !caption.is_empty() {
        b.caption(caption, ("sans-serif", 22));
    }
    Ok(b.margin(15)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?)
}

pub(super) fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pos: SeriesLabelPosition,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 17))
        .draw()?;
    Ok(())
}

/// Whole numbers on a percent axis, one decimal on the small ones.
fn axis_fmt(y_max: f64) -> impl Fn(&f64) -> String {
    move |y: &f64| {
        if y_max > 20.0 {
            format!("{y:.0}")
        } else {
            format!("{y:.1}")
        }
    }
}

/// A panel's y labels; the success-rate panel (`sr`) leaves its legend headroom above 100 %
/// unlabelled.
fn panel_axis_fmt(sr: bool, y_max: f64) -> impl Fn(&f64) -> String {
    let base = axis_fmt(y_max);
    move |v: &f64| {
        if sr && *v > 100.0 + 1e-9 {
            String::new()
        } else {
            base(v)
        }
    }
}

/// A message in the middle of an otherwise empty panel.
pub(super) fn no_data<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from(("sans-serif", 22).into_font()).pos(
        plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ),
    );
    area.draw_text(text, &style, (w as i32 / 2, h as i32 / 2))?;
    Ok(())
}

/// Safety against efficiency: success rate over speed score, a point per configuration and
/// eval net, coloured and shaped by family.
fn tradeoff<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    configs: &[Configuration],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let area = root.titled("Safety-efficiency trade-off", title_font())?;
    let mut ch = chart(&area, "", -0.02..1.02, 0.0..102.0)?;
    ch.configure_mesh()
        .x_desc("Speed score")
        .y_desc("Success rate (%)")
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 19))
        .draw()?;
    let families = [Family::Rl, Family::Llm, Family::Hybrid, Family::Baseline];
    let mut any = false;
    for f in families {
        let pts: Vec<(f64, f64)> = configs
            .iter()
            .filter(|c| c.key.family == f)
            .flat_map(|c| c.nets.iter().map(|n| (n.speed.mean, n.sr.mean)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        any = true;
        family_points(&mut ch, f, &pts)?;
    }
    if any {
        legend(&mut ch, SeriesLabelPosition::LowerLeft)?;
    } else {
        no_data(&area, "no results")?;
    }
    Ok(())
}

/// One family's points of the trade-off figure with its legend entry, in its colour and with
/// its own marker.
fn family_points<'a, DB: DrawingBackend + 'a>(
    ch: &mut Chart<'a, DB>,
    f: Family,
    pts: &[(f64, f64)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let col = family_colour(f);
    let label = match f {
        Family::Rl => "RL-only",
        Family::Llm => "LLM-only",
        Family::Hybrid => "Hybrid RL+LLM",
        Family::Baseline => "Baseline",
    };
    let style = col.filled();
    match f {
        Family::Rl => ch
            .draw_series(pts.iter().map(|p| Circle::new(*p, 7, style)))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x, y), 7, style)),
        Family::Llm => ch
            .draw_series(pts.iter().map(|p| TriangleMarker::new(*p, 9, style)))?
            .label(label)
            .legend(move |(x, y)| TriangleMarker::new((x, y), 9, style)),
        Family::Hybrid => ch
            .draw_series(
                pts.iter()
                    .map(|p| EmptyElement::at(*p) + Rectangle::new([(-6, -6), (6, 6)], style)),
            )?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x - 6, y - 6), (x + 6, y + 6)], style)),
        Family::Baseline => {
            let s = col.stroke_width(3);
            ch.draw_series(pts.iter().map(|p| Cross::new(*p, 7, s)))?
                .label(label)
                .legend(move |(x, y)| Cross::new((x, y), 7, s))
        }
    };
    Ok(())
}

/// A panel of the schemes figure: its title, the value it shows and the top of its y axis.
type SchemePanel = (&'static str, fn(&NetSummary) -> f64, f64);

/// The hybrid configurations as the schemes figure lays them out: a slot per scheme on the
/// x axis, a bar per model in each.
struct ByScheme<'a> {
    hy: Vec<&'a Configuration>,
    schemes: Vec<String>,
    models: Vec<String>,
}

/// Per shaping scheme and model: every (steps, eval net) value as a small ring and their mean
/// as a bar, one panel each for SR, LC and speed.
fn schemes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    configs: &[Configuration],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let area = root.titled("Hybrid RL+LLM by shaping scheme", title_font())?;
    let hy: Vec<&Configuration> = configs
        .iter()
        .filter(|c| c.key.family == Family::Hybrid)
        .collect();
    if hy.is_empty() {
        no_data(&area, "no hybrid results")?;
        return Ok(());
    }
    let by = ByScheme {
        schemes: schemes_of(&hy),
        models: hy
            .iter()
            .map(|c| c.llm_display())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
        hy,
    };
    let lc_max = by
        .hy
        .iter()
        .flat_map(|c| c.nets.iter().map(|n| n.lc.mean))
        .fold(1.0_f64, f64::max);
    let panels: [SchemePanel; 3] = [
        // Headroom above 100 % for the legend, so it never hides a point at the top.
        (
            "Success rate (%)",
            |n| n.sr.mean,
            108.0 + 6.0 * by.models.len() as f64,
        ),
        ("Lane changes per episode", |n| n.lc.mean, lc_max * 1.1),
        ("Speed score", |n| n.speed.mean, 1.02),
    ];
    for (pi, (area, panel)) in area.split_evenly((1, 3)).iter().zip(panels).enumerate() {
        by.panel(area, panel, pi == 0)?;
    }
    Ok(())
}

impl ByScheme<'_> {
    /// One metric's panel; the first (`sr`) carries the legend.
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        (name, metric, y_max): SchemePanel,
        sr: bool,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let n = self.schemes.len() as f64;
        let fmt = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                self.schemes.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let y_fmt = panel_axis_fmt(sr, y_max);
        let mut ch = chart(area, name, -0.5..n - 0.5, 0.0..y_max)?;
        ch.configure_mesh()
            .disable_x_mesh()
            .x_labels(self.schemes.len())
            .x_label_formatter(&fmt)
            .x_desc("Shaping scheme")
            .y_desc(name)
            .y_label_formatter(&y_fmt)
            .label_style(("sans-serif", 17))
            .axis_desc_style(("sans-serif", 18))
            .draw()?;
        for mi in 0..self.models.len() {
            self.model_bars(&mut ch, mi, metric)?;
        }
        if sr {
            legend(&mut ch, SeriesLabelPosition::UpperMiddle)?;
        }
        Ok(())
    }

    /// Model `mi`'s bars (with its legend entry) and rings, each scheme's slot offset by the
    /// model's place among the models.
    fn model_bars<'a, DB: DrawingBackend + 'a>(
        &self,
        ch: &mut Chart<'a, DB>,
        mi: usize,
        metric: fn(&NetSummary) -> f64,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let model = &self.models[mi];
        let slot = 0.8 / self.models.len() as f64;
        let col = palette(mi);
        let off = (mi as f64 - (self.models.len() as f64 - 1.0) / 2.0) * slot;
        let mut rings = Vec::new();
        let mut bars = Vec::new();
        for (si, scheme) in self.schemes.iter().enumerate() {
            let vals: Vec<f64> = self
                .hy
                .iter()
                .filter(|c| &c.llm_display() == model && &c.scheme_name() == scheme)
                .flat_map(|c| c.nets.iter().map(metric))
                .collect();
            if vals.is_empty() {
                continue;
            }
            let x = si as f64 + off;
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            bars.push(Rectangle::new(
                [(x - slot * 0.4, 0.0), (x + slot * 0.4, mean)],
                col.mix(0.45).filled(),
            ));
            rings.extend(
                vals.into_iter()
                    .map(|v| Circle::new((x, v), 5, col.stroke_width(2))),
            );
        }
        ch.draw_series(bars)?
            .label(model.as_str())
            .legend(move |(x, y)| Rectangle::new([(x - 7, y - 7), (x + 7, y + 7)], col.filled()));
        ch.draw_series(rings)?;
        Ok(())
    }
}

/// (eval net, training net): the key of one line in the RL-over-steps figure.
type RlKey = (String, Option<String>);

/// What the RL-over-steps figure shows of a summary: ours, the spread across seeds, the
/// paper's.
type RlMetric = fn(&NetSummary) -> (f64, Option<f64>, Option<f64>);

/// A panel of the RL-over-steps figure: its title, its metric and the top of its y axis.
type RlPanel = (&'static str, RlMetric, f64);

/// RL-only over training steps: success rate and speed score per eval net, with the spread
/// across seeds as a vertical bar where there are several and the paper's value as a ring.
fn rl_steps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    configs: &[Configuration],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let area = root.titled("RL-only over training steps", title_font())?;
    let series = rl_series(configs);
    if series.is_empty() {
        no_data(&area, "no RL-only results")?;
        return Ok(());
    }
    let (lo, hi) = series
        .values()
        .flatten()
        .fold((f64::MAX, f64::MIN), |(lo, hi), (s, _)| {
            (lo.min(*s), hi.max(*s))
        });
    // Pad so that points at the ends are not on the axes, and one step count still has a range.
    let pad = ((hi - lo) * 0.1).max(hi * 0.1).max(1.0);
    let x = (lo - pad).max(0.0)..hi + pad;
    let panels: [RlPanel; 2] = [
        (
            "Success rate (%)",
            |n| (n.sr.mean, n.sr.std, n.paper.sr),
            102.0,
        ),
        (
            "Speed score",
            |n| (n.speed.mean, n.speed.std, n.paper.speed),
            1.02,
        ),
    ];
    for (pi, (area, panel)) in area.split_evenly((1, 2)).iter().zip(panels).enumerate() {
        rl_panel(area, &series, x.clone(), panel, pi == 0)?;
    }
    Ok(())
}

/// The RL-only results: per (eval net, training net) the (training steps, summary) points.
fn rl_series(configs: &[Configuration]) -> BTreeMap<RlKey, Vec<(f64, &NetSummary)>> {
    let mut series: BTreeMap<RlKey, Vec<(f64, &NetSummary)>> = BTreeMap::new();
    for c in configs.iter().filter(|c| c.key.family == Family::Rl) {
        let Some(steps) = c.key.train_steps else {
            continue;
        };
        for n in &c.nets {
            series
                .entry((n.net.clone(), c.key.train_net.clone()))
                .or_default()
                .push((steps as f64, n));
        }
    }
    series
}

/// One metric's panel of the RL-over-steps figure: a line per eval net (and training net,
/// where there are several), then one legend entry for all the paper's markers; the first
/// panel (`sr`) carries the legend.
fn rl_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &BTreeMap<RlKey, Vec<(f64, &NetSummary)>>,
    x: std::ops::Range<f64>,
    (name, metric, y_max): RlPanel,
    sr: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let mut keys: Vec<&RlKey> = series.keys().collect();
    keys.sort_by(|a, b| net_order(&a.0, &b.0).then_with(|| a.1.cmp(&b.1)));
    let several_train = keys.iter().map(|k| &k.1).collect::<BTreeSet<_>>().len() > 1;
    let fmt = |x: &f64| steps_label(Some(x.round().max(0.0) as u64));
    let y_fmt = panel_axis_fmt(sr, y_max);
    let mut ch = chart(area, name, x, 0.0..y_max)?;
    ch.configure_mesh()
        .x_labels(6)
        .x_label_formatter(&fmt)
        .x_desc("Training steps")
        .y_desc(name)
        .y_label_formatter(&y_fmt)
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 18))
        .draw()?;
    let mut any_paper = false;
    for (i, key) in keys.iter().enumerate() {
        let label = match (&key.1, several_train) {
            (Some(t), true) => format!("{} (trained on {t})", net_label(&key.0)),
            _ => net_label(&key.0),
        };
        let mut points = series[*key].clone();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        any_paper |= rl_line(&mut ch, (label, palette(i)), &points, metric)?;
    }
    if any_paper {
        ch.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("paper")
            .legend(|(x, y)| Circle::new((x, y), 7, BLACK.stroke_width(2)));
    }
    if sr {
        legend(&mut ch, SeriesLabelPosition::LowerRight)?;
    }
    Ok(())
}

/// One net's line over training steps with its dots, its spread across seeds as vertical bars
/// and the paper's values as rings; whether there were any of the paper's.
fn rl_line<'a, DB: DrawingBackend + 'a>(
    ch: &mut Chart<'a, DB>,
    (label, col): (String, RGBColor),
    points: &[(f64, &NetSummary)],
    metric: RlMetric,
) -> Result<bool, Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    let xy: Vec<(f64, f64)> = points.iter().map(|(s, n)| (*s, metric(n).0)).collect();
    ch.draw_series(LineSeries::new(xy.clone(), col.stroke_width(3)))?
        .label(label)
        .legend(move |(x, y)| {
            PathElement::new(vec![(x - 12, y), (x + 12, y)], col.stroke_width(3))
        });
    ch.draw_series(xy.iter().map(|p| Circle::new(*p, 6, col.filled())))?;
    ch.draw_series(points.iter().filter_map(|(s, n)| {
        let (m, std, _) = metric(n);
        std.map(|sd| PathElement::new(vec![(*s, m - sd), (*s, m + sd)], col.stroke_width(2)))
    }))?;
    let paper: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|(s, n)| metric(n).2.map(|p| (*s, p)))
        .collect();
    ch.draw_series(
        paper
            .iter()
            .map(|p| Circle::new(*p, 8, col.stroke_width(2))),
    )?;
    Ok(!paper.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_percentages_tick_without_decimals() {
        assert_eq!(tick(10.0), "10");
        assert_eq!(tick(100.0), "100");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(count_tick(120.0), "120");
        assert_eq!(count_tick(2.5), "");
    }
}
