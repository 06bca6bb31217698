//! Shared plotting helpers (plotters, PNG): a figure is a grid of panels, each panel a set
//! of series on linear or logarithmic axes. Every figure granshear draws goes through
//! [`write_figure`], so all PNGs share fonts, colours and the atomic-write rule (the PNG
//! is drawn under a temporary name and renamed, like every other output).
//!
//! Text is drawn with DejaVu Sans compiled into the binary (assets/fonts/, Bitstream Vera
//! licence beside it) through plotters' `ab_glyph` backend, so a figure draws the same on a
//! machine without fontconfig or any system font. A figure that fails is an error of its
//! own, and the temporary file is removed: callers treat it as a warning, after the data
//! files are written (data first, pictures second).

use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::io::atomic::partial_path;

/// DejaVu Sans 2.37 (assets/fonts/DejaVu-LICENSE.txt).
static FONT_DATA: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font under the family name the panels ask for.
fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_DATA)
            .map_err(|_| "the embedded font (DejaVu Sans) does not parse".to_string())
    })
    .clone()
}

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plotting {path}: {msg}")]
    Draw { path: String, msg: String },
    #[error("renaming finished plot into {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    Line,
    Points,
    LinePoints,
    /// Dashed-looking thin line (drawn thinner and lighter), for guides such as power laws.
    Guide,
    /// Open circles: points that carry less weight than the filled ones of the same colour
    /// (a difference below its own standard error, say).
    Hollow,
    /// A large black ring around each point, to single out a choice (the paper's Δt).
    Ring,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// Optional symmetric error bars (same length as `points`), drawn for `Points`.
    pub y_err: Option<Vec<f64>>,
    /// Palette index; `None` picks by position in the panel.
    pub color: Option<usize>,
    /// Optional text beside each point (same length as `points`; empty strings draw nothing).
    pub point_labels: Option<Vec<String>>,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Self {
            label: label.into(),
            points,
            style,
            y_err: None,
            color: None,
            point_labels: None,
        }
    }
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self::new(label, points, Style::Line)
    }
    pub fn points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self::new(label, points, Style::Points)
    }
    pub fn guide(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self::new(label, points, Style::Guide)
    }
    pub fn with_errors(mut self, y_err: Vec<f64>) -> Self {
        self.y_err = Some(y_err);
        self
    }
    pub fn with_point_labels(mut self, labels: Vec<String>) -> Self {
        self.point_labels = Some(labels);
        self
    }
    pub fn with_color(mut self, c: usize) -> Self {
        self.color = Some(c);
        self
    }
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    /// Fixed axis ranges; `None` fits the data (with a small margin).
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Draw the legend in a strip right of the axes instead of inside them, where it
    /// cannot cover data (panels with many series, or data in every corner).
    pub legend_outside: bool,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Default::default()
        }
    }
    pub fn log_x(mut self) -> Self {
        self.x_log = true;
        self
    }
    pub fn log_y(mut self) -> Self {
        self.y_log = true;
        self
    }
    pub fn legend_outside(mut self) -> Self {
        self.legend_outside = true;
        self
    }
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    pub fn push(&mut self, s: Series) {
        self.series.push(s);
    }
}

/// Font family of every text in a figure: the embedded DejaVu Sans, registered under this
/// name. (plotters' fontconfig/TrueType backend rasterised each glyph on a canvas starting
/// at the glyph's origin and cut off ink left of it, so "phi_J" printed as "phi_"; the
/// `ab_glyph` backend used now draws `J` and `j` whole.)
pub const FONT: &str = "sans-serif";

const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(110, 110, 110),
];

/// Palette index of the neutral grey, for legend entries that explain a marker rather than
/// name a series.
pub const GREY: usize = 8;

pub fn palette(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn data_range(panel: &Panel, axis_x: bool) -> (f64, f64) {
    let log = if axis_x { panel.x_log } else { panel.y_log };
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in &panel.series {
        for (i, &(x, y)) in s.points.iter().enumerate() {
            let vals: [f64; 2] = if axis_x {
                [x, x]
            } else {
                let e = s
                    .y_err
                    .as_ref()
                    .and_then(|e| e.get(i))
                    .copied()
                    .unwrap_or(0.0);
                [y - e, y + e]
            };
            for v in vals {
                if !v.is_finite() || (log && v <= 0.0) {
                    continue;
                }
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        // Whole decades: plotters puts log ticks at powers of ten and their multiples
        // upward from the first power inside the range, so a range that starts past a
        // power of ten loses the ticks below it (or all of them, within one decade).
        // (Widened by 1e-9 so that both end decades survive plotters' rounding.)
        let lo = 10f64.powf((lo.log10() + 1e-9).floor());
        let hi = 10f64.powf((hi.log10() - 1e-9).ceil()).max(10.0 * lo);
        (lo * (1.0 - 1e-9), hi * (1.0 + 1e-9))
    } else {
        if hi <= lo {
            let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            return (lo - d, hi + d);
        }
        let m = 0.04 * (hi - lo);
        (lo - m, hi + m)
    }
}

/// A tick that is zero up to the round-off of the tick arithmetic prints as 0.
fn snap(v: f64, span: f64) -> f64 {
    if v.abs() < 1e-9 * span {
        0.0
    } else {
        v
    }
}

fn draw_panel<DB, XR, YR>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    xr: XR,
    yr: YR,
    (xspan, yspan): (f64, f64),
    y_floor: f64,
) -> Result<(), String>
where
    DB: DrawingBackend,
    XR: AsRangedCoord<Value = f64>,
    YR: AsRangedCoord<Value = f64>,
    XR::CoordDescType: ValueFormatter<f64>,
    YR::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(xr, yr)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 14))
        .x_label_formatter(&|v| log_tick(panel.x_log, fmt_tick(snap(*v, xspan)), *v))
        .y_label_formatter(&|v| log_tick(panel.y_log, fmt_tick(snap(*v, yspan)), *v))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| e.to_string())?;
    let mut any_label = false;
    let font = (FONT, 11).into_font().color(&BLACK.mix(0.8));
    for (k, s) in panel.series.iter().enumerate() {
        let color = palette(s.color.unwrap_or(k));
        let shown = |x: f64, y: f64| {
            x.is_finite() && y.is_finite() && (!panel.x_log || x > 0.0) && (!panel.y_log || y > 0.0)
        };
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| shown(x, y))
            .collect();
        let label = s.label.clone();
        let legend_color = color;
        if let Some(err) = &s.y_err {
            if matches!(s.style, Style::Points | Style::Hollow) {
                for (i, &(x, y)) in s.points.iter().enumerate() {
                    let e = err.get(i).copied().unwrap_or(0.0);
                    // A bar reaching below zero on a log axis ends at the axis.
                    let lo = if panel.y_log {
                        (y - e).max(y_floor).max(y * 1e-6)
                    } else {
                        y - e
                    };
                    if shown(x, y) && e.is_finite() {
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                vec![(x, lo), (x, y + e)],
                                ShapeStyle::from(&color).stroke_width(1),
                            )))
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
        }
        match s.style {
            Style::Guide if s.color.is_some() => {
                // A guide that belongs to a coloured series (a bound beside its measurement):
                // dashed, in that colour.
                let style = ShapeStyle::from(&color).stroke_width(1);
                let ann = chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))
                    .map_err(|e| e.to_string())?;
                if !label.is_empty() {
                    any_label = true;
                    ann.label(label.clone()).legend(move |(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (7, 0)], style)
                            + PathElement::new(vec![(11, 0), (18, 0)], style)
                    });
                }
            }
            Style::Line | Style::LinePoints | Style::Guide => {
                let style = if s.style == Style::Guide {
                    ShapeStyle::from(&BLACK.mix(0.6)).stroke_width(1)
                } else {
                    ShapeStyle::from(&color).stroke_width(2)
                };
                let ann = chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(|e| e.to_string())?;
                if !label.is_empty() {
                    any_label = true;
                    let lc = if s.style == Style::Guide {
                        BLACK.mix(0.6).to_rgba()
                    } else {
                        legend_color.to_rgba()
                    };
                    ann.label(label.clone()).legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 18, y)],
                            ShapeStyle::from(&lc).stroke_width(2),
                        )
                    });
                }
                if s.style == Style::LinePoints {
                    chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                        .map_err(|e| e.to_string())?;
                }
            }
            Style::Points | Style::Hollow | Style::Ring => {
                let shape = |p: (f64, f64)| match s.style {
                    Style::Points => Circle::new(p, 3, color.filled()),
                    Style::Hollow => Circle::new(p, 4, ShapeStyle::from(&color).stroke_width(2)),
                    _ => Circle::new(p, 8, ShapeStyle::from(&BLACK).stroke_width(2)),
                };
                let ann = chart
                    .draw_series(pts.iter().map(|&p| shape(p)))
                    .map_err(|e| e.to_string())?;
                if !label.is_empty() {
                    any_label = true;
                    let style = s.style;
                    ann.label(label).legend(move |(x, y)| match style {
                        Style::Points => Circle::new((x + 9, y), 3, legend_color.filled()),
                        Style::Hollow => Circle::new(
                            (x + 9, y),
                            4,
                            ShapeStyle::from(&legend_color).stroke_width(2),
                        ),
                        _ => Circle::new((x + 9, y), 6, ShapeStyle::from(&BLACK).stroke_width(2)),
                    });
                }
            }
        }
        if let Some(texts) = &s.point_labels {
            for (&(x, y), t) in s.points.iter().zip(texts) {
                if !t.is_empty() && shown(x, y) {
                    chart
                        .draw_series(std::iter::once(
                            EmptyElement::at((x, y)) + Text::new(t.clone(), (6, -14), font.clone()),
                        ))
                        .map_err(|e| e.to_string())?;
                }
            }
        }
    }
    if any_label && !panel.legend_outside {
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Width in pixels of the legend strip of a panel with `legend_outside`.
fn legend_width(panel: &Panel) -> u32 {
    let longest = panel
        .series
        .iter()
        .map(|s| s.label.chars().count())
        .max()
        .unwrap_or(0) as u32;
    (36 + 7 * longest).clamp(80, 400)
}

/// The legend of `panel` as a column of entries (marker or line, then the label) in `area`.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let font = (FONT, 13).into_font().color(&BLACK);
    let mut y = 50;
    for (k, s) in panel.series.iter().enumerate() {
        if s.label.is_empty() {
            continue;
        }
        let color = palette(s.color.unwrap_or(k));
        match s.style {
            Style::Points => area
                .draw(&Circle::new((14, y), 3, color.filled()))
                .map_err(|e| e.to_string())?,
            Style::Hollow => area
                .draw(&Circle::new(
                    (14, y),
                    4,
                    ShapeStyle::from(&color).stroke_width(2),
                ))
                .map_err(|e| e.to_string())?,
            Style::Ring => area
                .draw(&Circle::new(
                    (14, y),
                    6,
                    ShapeStyle::from(&BLACK).stroke_width(2),
                ))
                .map_err(|e| e.to_string())?,
            Style::Guide if s.color.is_some() => {
                let style = ShapeStyle::from(&color).stroke_width(1);
                for x in [4, 13, 22] {
                    area.draw(&PathElement::new(vec![(x, y), (x + 5, y)], style))
                        .map_err(|e| e.to_string())?;
                }
            }
            Style::Guide => area
                .draw(&PathElement::new(
                    vec![(4, y), (24, y)],
                    ShapeStyle::from(&BLACK.mix(0.6)).stroke_width(2),
                ))
                .map_err(|e| e.to_string())?,
            Style::Line | Style::LinePoints => area
                .draw(&PathElement::new(
                    vec![(4, y), (24, y)],
                    ShapeStyle::from(&color).stroke_width(2),
                ))
                .map_err(|e| e.to_string())?,
        }
        area.draw(&Text::new(s.label.clone(), (32, y - 7), font.clone()))
            .map_err(|e| e.to_string())?;
        y += 20;
    }
    Ok(())
}

/// On a log axis that spans less than a few decades plotters labels 1, 2, … 9 × 10^k, and
/// the labels of 6 … 9 run into each other; keep those with mantissa 1 … 5.
fn log_tick(log: bool, label: String, v: f64) -> String {
    if !log || v.is_nan() || v <= 0.0 {
        return label;
    }
    let m = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 3.0, 4.0, 5.0, 10.0]
        .iter()
        .any(|k| (m / k - 1.0).abs() < 1e-6)
    {
        label
    } else {
        String::new()
    }
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e4).contains(&a) {
        let s = format!("{v:.3e}");
        // 1.200e-4 -> 1.2e-4
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        return format!("{m}e{e}");
    }
    // Four significant digits, trailing zeros trimmed.
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Draw `panels` on a grid of `cols` columns into a PNG at `path` (written atomically).
pub fn write_figure(
    path: &Path,
    panels: &[Panel],
    cols: usize,
    panel_size: (u32, u32),
) -> Result<(), PlotError> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let tmp = partial_path(path);
    let err = |msg: String| PlotError::Draw {
        path: path.display().to_string(),
        msg,
    };
    register_font().map_err(err)?;
    // plotters can panic on degenerate input (ranges from a blown-up run): that too is a
    // failed figure, not a failed run.
    let drawn = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        draw_into(&tmp, panels, cols, rows, panel_size)
    }))
    .unwrap_or_else(|_| Err("the plotting library panicked".into()))
    .map_err(err);
    if let Err(e) = drawn {
        // No partial picture left behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        PlotError::Io {
            path: path.display().to_string(),
            source,
        }
    })
}

fn draw_into(
    tmp: &Path,
    panels: &[Panel],
    cols: usize,
    rows: usize,
    panel_size: (u32, u32),
) -> Result<(), String> {
    {
        let root = BitMapBackend::new(
            tmp,
            (panel_size.0 * cols as u32, panel_size.1 * rows as u32),
        )
        .into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let (area, legend) = if panel.legend_outside {
                let w = area.dim_in_pixel().0;
                let (a, l) = area.split_horizontally(w.saturating_sub(legend_width(panel)));
                (a, Some(l))
            } else {
                (area.clone(), None)
            };
            let area = &area;
            if let Some(l) = &legend {
                draw_legend(l, panel)?;
            }
            let (x0, x1) = panel.x_range.unwrap_or_else(|| data_range(panel, true));
            let (y0, y1) = panel.y_range.unwrap_or_else(|| data_range(panel, false));
            let spans = (
                if panel.x_log { 0.0 } else { x1 - x0 },
                if panel.y_log { 0.0 } else { y1 - y0 },
            );
            let r = match (panel.x_log, panel.y_log) {
                (false, false) => draw_panel(area, panel, x0..x1, y0..y1, spans, y0),
                (true, false) => draw_panel(area, panel, (x0..x1).log_scale(), y0..y1, spans, y0),
                (false, true) => draw_panel(area, panel, x0..x1, (y0..y1).log_scale(), spans, y0),
                (true, true) => draw_panel(
                    area,
                    panel,
                    (x0..x1).log_scale(),
                    (y0..y1).log_scale(),
                    spans,
                    y0,
                ),
            };
            r?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ranges_are_whole_decades() {
        let p = Panel::new("", "", "")
            .log_x()
            .log_y()
            .with(Series::line("", vec![(0.012, 3e-5), (0.25, 4e-5)]));
        let (x0, x1) = data_range(&p, true);
        let (y0, y1) = data_range(&p, false);
        assert!(
            (x0 - 0.01).abs() < 1e-10 && (x1 - 1.0).abs() < 1e-8,
            "{x0} {x1}"
        );
        assert!(
            (y0 - 1e-5).abs() < 1e-13 && (y1 - 1e-4).abs() < 1e-12,
            "{y0} {y1}"
        );
    }

    #[test]
    fn draws_linear_and_log_panels() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        let pts: Vec<(f64, f64)> = (1..50).map(|i| (i as f64, (i as f64).powf(-1.5))).collect();
        let panels = vec![
            Panel::new("lin", "x", "y").with(Series::line("a", pts.clone())),
            Panel::new("log", "x", "y")
                .log_x()
                .log_y()
                .with(Series::points("b", pts.clone()).with_errors(vec![1e-3; pts.len()]))
                .with(Series::guide("x^-3/2", pts.clone())),
            // Every marker style, point labels, a coloured (dashed) guide and an outside
            // legend with entries that draw nothing on the axes.
            Panel::new("styles", "x", "y")
                .log_x()
                .log_y()
                .legend_outside()
                .with(
                    Series::new("hollow", pts[..5].to_vec(), Style::Hollow)
                        .with_point_labels(vec!["a".into(); 5])
                        .with_errors(vec![10.0; 5]),
                )
                .with(Series::new("ring", pts[..1].to_vec(), Style::Ring))
                .with(Series::guide("bound", pts[5..].to_vec()).with_color(1))
                .with(Series::guide("legend only", vec![]).with_color(GREY)),
        ];
        write_figure(&p, &panels, 3, (400, 300)).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(!partial_path(&p).exists());
    }
}
