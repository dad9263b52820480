//! Figures (PNG or SVG via plotters). Text uses DejaVu Sans embedded by the `dejavu` crate, so no
//! system fonts are needed for PNG; SVG names the font family and leaves the glyphs to the viewer.
//!
//! Conventions every figure follows:
//! * colours from the Okabe–Ito palette (distinguishable with the common colour-vision
//!   deficiencies), heat maps in viridis;
//! * rates and probabilities ([`AxisKind::Rate`]) on plain decimal ticks over a fixed range;
//!   other linear axes in engineering notation (exponents in steps of three; with a unit the SI
//!   prefix and the unit on the tick, e.g. `5 ms`); log axes label the decades only;
//! * a styled [`Series`] may be dashed, carry a confidence band and point markers; what tells two
//!   series apart (solid vs dashed, marker shape) is drawn in the legend too;
//! * the format ([`FigureFormat`]) is chosen by the command (`--format png|svg`) for everything
//!   written inside [`with_options`]; [`save`] gives the file the format's extension.

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::AppError;

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        // The bytes are a valid TTF shipped by the dejavu crate; registration cannot fail on them,
        // and if it did the figures would only lose their text.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Image format of the figures (`--format`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum FigureFormat {
    /// Raster (plotters' bitmap backend).
    #[default]
    Png,
    /// Vector (plotters' SVG backend), for papers.
    Svg,
}

impl FigureFormat {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            FigureFormat::Png => "png",
            FigureFormat::Svg => "svg",
        }
    }
}

/// How the figures of a command are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FigureOptions {
    /// Image format.
    pub format: FigureFormat,
    /// Studies: add a panel at the nominal thresholds to the power curve.
    pub nominal_panel: bool,
}

thread_local! {
    static OPTIONS: Cell<FigureOptions> = const {
        Cell::new(FigureOptions { format: FigureFormat::Png, nominal_panel: false })
    };
}

/// Runs `f` with `options` in force for the figures written on this thread (restored afterwards,
/// also on a panic). Commands wrap their work in it, so the libraries' figure code needs no extra
/// parameter.
pub fn with_options<R>(options: FigureOptions, f: impl FnOnce() -> R) -> R {
    struct Restore(FigureOptions);
    impl Drop for Restore {
        fn drop(&mut self) {
            OPTIONS.with(|o| o.set(self.0));
        }
    }
    let _restore = Restore(OPTIONS.with(|o| o.replace(options)));
    f()
}

/// The options in force on this thread.
pub fn options() -> FigureOptions {
    OPTIONS.with(|o| o.get())
}

/// `stem` with the extension of the format in force (`fig3_input_gap` → `fig3_input_gap.svg`).
pub fn file_name(stem: &str) -> String {
    format!("{stem}.{}", options().format.extension())
}

/// One plain line of a panel (solid, no band).
#[derive(Clone, Debug)]
pub struct Line<'a> {
    /// Legend label.
    pub label: String,
    /// x values.
    pub x: &'a [f64],
    /// y values (NaN breaks are skipped).
    pub y: &'a [f64],
    /// Colour index into the palette.
    pub color: usize,
}

/// Marker shape of a series' points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Marker {
    /// No markers.
    #[default]
    None,
    /// Filled circles.
    Circle,
    /// Filled triangles.
    Triangle,
    /// Open squares.
    Square,
}

/// A styled series: a line (solid or dashed, or none), an optional band and optional markers.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend label (empty: no legend entry).
    pub label: String,
    /// x values.
    pub x: Vec<f64>,
    /// y values.
    pub y: Vec<f64>,
    /// Colour index into the palette (`usize::MAX`: grey).
    pub color: usize,
    /// Dashed instead of solid.
    pub dashed: bool,
    /// Draw no line, only the markers.
    pub no_line: bool,
    /// Lower and upper edge of a shaded band (e.g. a confidence interval) at each x.
    pub band: Option<(Vec<f64>, Vec<f64>)>,
    /// Point markers.
    pub marker: Marker,
    /// Step function (holds each y until the next x), as an empirical CDF.
    pub steps: bool,
}

/// A horizontal reference segment (a true value or a threshold) over `[x0, x1]`.
#[derive(Clone, Debug)]
pub struct HRule {
    /// Legend label.
    pub label: String,
    /// y value.
    pub y: f64,
    /// Start x.
    pub x0: f64,
    /// End x.
    pub x1: f64,
    /// Colour index.
    pub color: usize,
}

/// How an axis is scaled and labelled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AxisKind {
    /// Linear, engineering notation.
    #[default]
    Linear,
    /// A rate or probability: linear, plain decimals.
    Rate,
}

/// Where the legend goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    /// Upper left.
    #[default]
    UpperLeft,
    /// Upper right.
    UpperRight,
    /// Lower left.
    LowerLeft,
    /// Lower right.
    LowerRight,
    /// Beside the plot, on the right (never over the data).
    Right,
}

/// One panel: lines, styled series, reference segments, an optional vertical marker.
#[derive(Clone, Debug, Default)]
pub struct Panel<'a> {
    /// Title.
    pub title: String,
    /// x-axis label (with the unit in parentheses when [`Panel::x_unit`] is empty).
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Plain solid lines.
    pub lines: Vec<Line<'a>>,
    /// Styled series.
    pub series: Vec<Series>,
    /// Reference segments (dashed).
    pub rules: Vec<HRule>,
    /// Reference segments drawn solid (to tell two sets of rules apart).
    pub solid_rules: Vec<HRule>,
    /// Vertical marker (x, label).
    pub marker: Option<(f64, String)>,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Kind of the x axis.
    pub x_kind: AxisKind,
    /// Kind of the y axis.
    pub y_kind: AxisKind,
    /// Unit printed on the x ticks with an SI prefix (empty: none).
    pub x_unit: String,
    /// Unit printed on the y ticks with an SI prefix (empty: none).
    pub y_unit: String,
    /// Fixed x range.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range.
    pub y_range: Option<(f64, f64)>,
    /// Legend position.
    pub legend: Legend,
}

/// The Okabe–Ito palette without its yellow (too light on white) and black (kept for markers and
/// references): blue, vermillion, bluish green, reddish purple, orange, sky blue, then black.
const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// The palette colour `i` (cyclic); `usize::MAX` is grey.
pub fn color(i: usize) -> RGBColor {
    if i == usize::MAX {
        RGBColor(120, 120, 120)
    } else {
        PALETTE[i % PALETTE.len()]
    }
}

const SI: [(i32, &str); 9] = [
    (-12, "p"),
    (-9, "n"),
    (-6, "µ"),
    (-3, "m"),
    (0, ""),
    (3, "k"),
    (6, "M"),
    (9, "G"),
    (12, "T"),
];

/// A tick formatter for one axis range: engineering notation (a common exponent that is a
/// multiple of three) or, with a unit, the SI prefix and the unit; plain decimals for rates. The
/// decimals follow the range so neighbouring ticks differ.
#[derive(Clone, Debug)]
pub struct TickFormat {
    exp3: i32,
    decimals: usize,
    unit: String,
    rate: bool,
}

impl TickFormat {
    /// The formatter for ticks over `[lo, hi]`.
    pub fn new(lo: f64, hi: f64, kind: AxisKind, unit: &str) -> TickFormat {
        let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
        if kind == AxisKind::Rate {
            // About seven ticks: the decimals the tick step needs.
            let step = span / 7.0;
            let decimals = (-step.log10()).ceil().clamp(1.0, 6.0) as usize;
            return TickFormat {
                exp3: 0,
                decimals,
                unit: String::new(),
                rate: true,
            };
        }
        let big = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
        let mut exp3 = (big.log10() / 3.0).floor() as i32 * 3;
        if !unit.is_empty() {
            exp3 = exp3.clamp(-12, 12);
        }
        let scaled = span / 10f64.powi(exp3) / 7.0;
        let decimals = (-scaled.log10()).ceil().clamp(0.0, 6.0) as usize;
        TickFormat {
            exp3,
            decimals,
            unit: unit.to_string(),
            rate: false,
        }
    }

    /// The label of tick value `v`.
    pub fn label(&self, v: f64) -> String {
        if self.rate {
            return format!("{:.*}", self.decimals, v);
        }
        let m = v / 10f64.powi(self.exp3);
        if m.abs() < 0.5 * 10f64.powi(-(self.decimals as i32)) {
            // Zero (or −0) without exponent or decimals noise.
            return if self.unit.is_empty() {
                "0".into()
            } else {
                format!("0 {}", self.unit)
            };
        }
        let num = format!("{:.*}", self.decimals, m);
        if !self.unit.is_empty() {
            let prefix = SI
                .iter()
                .find(|(e, _)| *e == self.exp3)
                .map(|(_, p)| *p)
                .unwrap_or("");
            format!("{num} {prefix}{}", self.unit)
        } else if self.exp3 == 0 {
            num
        } else {
            format!("{num}e{}", self.exp3)
        }
    }
}

/// The label of a log-axis tick: the decades only (`1e-3`, `10`, or `10 ms` with a unit) when the
/// axis spans two decades or more, else the 1-2-5 ticks; empty elsewhere, so labels never crowd.
fn log_label(v: f64, unit: &str, decades_only: bool) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return String::new();
    }
    let e = v.log10().floor();
    let lead = v / 10f64.powf(e);
    let near = |d: f64| (lead - d).abs() < 1e-6 * d;
    let shown = if decades_only {
        near(1.0) || near(10.0)
    } else {
        [1.0, 2.0, 5.0, 10.0].into_iter().any(near)
    };
    if !shown {
        return String::new();
    }
    let e = v.log10().round() as i32;
    if unit.is_empty() && (1e-3..1e4).contains(&v) {
        // Plain decimals read best in this range.
        return format!("{}", (v * 1e9).round() / 1e9);
    }
    let exp3 = (v.log10() + 1e-9).floor() as i32;
    let exp3 = exp3.div_euclid(3) * 3;
    let m = v / 10f64.powi(exp3);
    let m = format!("{}", (m * 1e6).round() / 1e6);
    if let Some((_, p)) = SI.iter().find(|(e3, _)| !unit.is_empty() && *e3 == exp3) {
        return format!("{m} {p}{unit}");
    }
    if exp3 == 0 {
        m
    } else if decades_only {
        format!("1e{e}")
    } else {
        format!("{m}e{exp3}")
    }
}

fn range(panel: &Panel<'_>) -> (f64, f64, f64, f64) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    let ok = |v: f64| v.is_finite() && (!panel.log_y || v > 0.0);
    let mut take = |a: f64, b: f64| {
        if a.is_finite() && ok(b) {
            x = (x.0.min(a), x.1.max(a));
            y = (y.0.min(b), y.1.max(b));
        }
    };
    for l in &panel.lines {
        for (&a, &b) in l.x.iter().zip(l.y) {
            take(a, b);
        }
    }
    for s in &panel.series {
        for (&a, &b) in s.x.iter().zip(&s.y) {
            take(a, b);
        }
        if let Some((lo, hi)) = &s.band {
            for ((&a, &l), &h) in s.x.iter().zip(lo).zip(hi) {
                take(a, l);
                take(a, h);
            }
        }
    }
    for r in panel.rules.iter().chain(&panel.solid_rules) {
        if ok(r.y) {
            y = (y.0.min(r.y), y.1.max(r.y));
        }
    }
    if !x.0.is_finite() {
        x = (0.0, 1.0);
    }
    if !y.0.is_finite() {
        y = if panel.log_y {
            (1e-3, 1.0)
        } else {
            (-1.0, 1.0)
        };
    }
    if x.1 <= x.0 {
        let w = 0.5 * x.0.abs().max(1e-12);
        x = (x.0 - w, x.1 + w);
    }
    // A little room at both ends so end points and markers are not cut by the frame.
    let pad = 0.02 * (x.1 - x.0);
    // Axis ranges stay finite and inside [1e-300, 1e300] in magnitude: plotters' tick search
    // does not return for an infinite or zero log bound (a threshold h = 1e308 or 5e-324).
    const BIG: f64 = 1e300;
    let (x0, x1) = panel.x_range.unwrap_or((x.0 - pad, x.1 + pad));
    let (x0, x1) = (
        x0.clamp(-BIG, BIG),
        x1.clamp(-BIG, BIG).max(x0.clamp(-BIG, BIG) + 1e-12),
    );
    if let Some((a, b)) = panel.y_range {
        return (x0, x1, a, b);
    }
    if panel.log_y {
        if y.1 <= y.0 {
            y = (y.0 / 2.0, y.1 * 2.0);
        }
        let lo = (y.0 / 1.5).clamp(1.0 / BIG, BIG / 10.0);
        let hi = (y.1 * 1.5).clamp(lo * 10.0, BIG);
        (x0, x1, lo, hi)
    } else {
        let (y0, y1) = (y.0.clamp(-BIG, BIG), y.1.clamp(-BIG, BIG));
        let pad = if y1 > y0 {
            0.06 * (y1 - y0)
        } else {
            0.5 * y0.abs().max(1e-12)
        };
        (
            x0,
            x1,
            (y0 - pad).max(-BIG),
            (y1 + pad).min(BIG).max((y0 - pad).max(-BIG) + 1e-12),
        )
    }
}

fn legend_position(l: Legend) -> SeriesLabelPosition {
    match l {
        Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
        Legend::LowerRight | Legend::Right => SeriesLabelPosition::LowerRight,
    }
}

/// The points of a step function through (x, y): each y held until the next x.
fn step_points(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * pts.len());
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i > 0 {
            out.push((x, pts[i - 1].1));
        }
        out.push((x, y));
    }
    out
}

/// A legend glyph at backend point (x, y): a short solid or dashed line (or none) and the marker
/// (or none). One element type for every style (absent parts are drawn fully transparent), so it
/// fits plotters' legend closure.
macro_rules! glyph {
    ($x:expr, $y:expr, $c:expr, $dashed:expr, $line:expr, $marker:expr) => {{
        let c: RGBColor = $c;
        let line_style = if $line {
            c.stroke_width(2)
        } else {
            c.mix(0.0).stroke_width(0)
        };
        let (s1, s2) = if $dashed {
            (vec![(0, 0), (8, 0)], vec![(14, 0), (22, 0)])
        } else {
            (vec![(0, 0), (22, 0)], vec![(22, 0), (22, 0)])
        };
        let shown = |m: Marker| {
            if $marker == m {
                c.filled()
            } else {
                c.mix(0.0).filled()
            }
        };
        let square = if $marker == Marker::Square {
            c.stroke_width(2)
        } else {
            c.mix(0.0).stroke_width(0)
        };
        EmptyElement::at(($x, $y))
            + PathElement::new(s1, line_style)
            + PathElement::new(s2, line_style)
            + Circle::new((11, 0), 4, shown(Marker::Circle))
            + TriangleMarker::new((11, 0), 6, shown(Marker::Triangle))
            + Rectangle::new([(7, -4), (15, 4)], square)
    }};
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel<'_>,
) -> Result<(), String> {
    if panel.legend == Legend::Right {
        let w = area.dim_in_pixel().0 as i32;
        let (plot_area, legend_area) = area.split_horizontally(w * 66 / 100);
        draw_legend(&legend_area, &legend_entries(panel))?;
        let inner = Panel {
            legend: Legend::LowerRight,
            ..panel.clone()
        };
        return draw_chart(&plot_area, &inner, false);
    }
    draw_chart(area, panel, true)
}

/// One legend entry: label, colour, dashed, with a line, marker.
type Entry = (String, RGBColor, bool, bool, Marker);

fn legend_entries(panel: &Panel<'_>) -> Vec<Entry> {
    let mut out: Vec<Entry> = Vec::new();
    for s in &panel.series {
        if !s.label.is_empty() {
            out.push((
                s.label.clone(),
                color(s.color),
                s.dashed,
                !s.no_line,
                s.marker,
            ));
        }
    }
    for l in &panel.lines {
        out.push((l.label.clone(), color(l.color), false, true, Marker::None));
    }
    for r in &panel.solid_rules {
        out.push((r.label.clone(), color(r.color), false, true, Marker::None));
    }
    for r in &panel.rules {
        out.push((r.label.clone(), color(r.color), true, true, Marker::None));
    }
    if let Some((_, label)) = &panel.marker {
        out.push((
            label.clone(),
            RGBColor(90, 90, 90),
            true,
            true,
            Marker::None,
        ));
    }
    out
}

/// A legend drawn in its own area (beside the plot), entries from the top.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> Result<(), String> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let font = ("sans-serif", 13)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, (label, c, dashed, line, marker)) in entries.iter().enumerate() {
        let y = 52 + 20 * i as i32;
        let (c, dashed, line, marker) = (*c, *dashed, *line, *marker);
        area.draw(&glyph!(6, y, c, dashed, line, marker))
            .map_err(|e| e.to_string())?;
        area.draw(&Text::new(label.clone(), (34, y), font.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel<'_>,
    with_legend: bool,
) -> Result<(), String> {
    let (x0, x1, y0, y1) = range(panel);
    let xf = TickFormat::new(x0, x1, panel.x_kind, &panel.x_unit);
    let yf = TickFormat::new(y0, y1, panel.y_kind, &panel.y_unit);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(
            &panel.title,
            ("sans-serif", if with_legend { 19 } else { 16 }),
        )
        .margin(14)
        .x_label_area_size(46)
        .y_label_area_size(84);
    macro_rules! body {
        ($chart:expr, $ylab:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .x_labels(7)
                .y_labels(if panel.log_y { 12 } else { 7 })
                .light_line_style(BLACK.mix(0.05))
                .bold_line_style(BLACK.mix(0.12))
                .x_label_formatter(&|v: &f64| xf.label(*v))
                .y_label_formatter(&$ylab)
                .draw()
                .map_err(|e| e.to_string())?;
            let visible = |b: f64| b.is_finite() && (!panel.log_y || b > 0.0);
            for s in &panel.series {
                let c = color(s.color);
                if let Some((lo, hi)) = &s.band {
                    let mut poly: Vec<(f64, f64)> = Vec::new();
                    let mut back: Vec<(f64, f64)> = Vec::new();
                    for ((&a, &l), &h) in s.x.iter().zip(lo).zip(hi) {
                        if a.is_finite() && visible(l) && visible(h) {
                            poly.push((a, l));
                            back.push((a, h));
                        }
                    }
                    if s.steps {
                        poly = step_points(&poly);
                        back = step_points(&back);
                    }
                    back.reverse();
                    poly.extend(back);
                    if poly.len() >= 3 {
                        chart
                            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
            for s in &panel.series {
                let c = color(s.color);
                let mut pts: Vec<(f64, f64)> =
                    s.x.iter()
                        .zip(&s.y)
                        .filter(|(a, b)| a.is_finite() && visible(**b))
                        .map(|(a, b)| (*a, *b))
                        .collect();
                let raw = pts.clone();
                if s.steps {
                    pts = step_points(&pts);
                }
                let dashed = s.dashed;
                let with_line = !s.no_line;
                let marker = s.marker;
                if with_line {
                    let ann = if dashed {
                        chart
                            .draw_series(DashedLineSeries::new(pts, 7, 5, c.stroke_width(2)))
                            .map_err(|e| e.to_string())?
                    } else {
                        chart
                            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                            .map_err(|e| e.to_string())?
                    };
                    if !s.label.is_empty() {
                        ann.label(s.label.as_str())
                            .legend(move |(x, y)| glyph!(x, y, c, dashed, true, marker));
                    }
                }
                macro_rules! markers {
                    ($make:expr) => {{
                        let ann = chart
                            .draw_series(raw.iter().map($make))
                            .map_err(|e| e.to_string())?;
                        if !with_line && !s.label.is_empty() {
                            ann.label(s.label.as_str())
                                .legend(move |(x, y)| glyph!(x, y, c, dashed, false, marker));
                        }
                    }};
                }
                match marker {
                    Marker::None => {}
                    Marker::Circle => markers!(|&p: &(f64, f64)| Circle::new(p, 4, c.filled())),
                    Marker::Triangle => {
                        markers!(|&p: &(f64, f64)| TriangleMarker::new(p, 6, c.filled()))
                    }
                    Marker::Square => markers!(|&p: &(f64, f64)| EmptyElement::at(p)
                        + Rectangle::new([(-4, -4), (4, 4)], c.stroke_width(2))),
                }
            }
            for l in &panel.lines {
                let c = color(l.color);
                let pts: Vec<(f64, f64)> =
                    l.x.iter()
                        .zip(l.y)
                        .filter(|(a, b)| a.is_finite() && visible(**b))
                        .map(|(a, b)| (*a, *b))
                        .collect();
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                    .map_err(|e| e.to_string())?
                    .label(l.label.as_str())
                    .legend(move |(x, y)| glyph!(x, y, c, false, true, Marker::None));
            }
            for (rules, dashed) in [(&panel.solid_rules, false), (&panel.rules, true)] {
                for r in rules {
                    let c = color(r.color);
                    if !visible(r.y) {
                        continue;
                    }
                    let pts = vec![(r.x0, r.y), (r.x1, r.y)];
                    let ann = if dashed {
                        chart
                            .draw_series(DashedLineSeries::new(pts, 9, 6, c.stroke_width(2)))
                            .map_err(|e| e.to_string())?
                    } else {
                        chart
                            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                            .map_err(|e| e.to_string())?
                    };
                    ann.label(r.label.as_str())
                        .legend(move |(x, y)| glyph!(x, y, c, dashed, true, Marker::None));
                }
            }
            if let Some((xm, label)) = &panel.marker {
                let c = RGBColor(90, 90, 90);
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(*xm, y0), (*xm, y1)],
                        3,
                        3,
                        c.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c));
            }
            if with_legend {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.9))
                    .border_style(BLACK.mix(0.3))
                    .label_font(("sans-serif", 13))
                    .legend_area_size(30)
                    .position(legend_position(panel.legend))
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
        }};
    }
    if panel.log_y {
        let unit = panel.y_unit.clone();
        // Under two decades the decades alone are too few labels: the 1-2-5 ticks then.
        let decades_only = y1 / y0 >= 100.0;
        let _ = &yf;
        body!(
            builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(|e| e.to_string())?,
            |v: &f64| log_label(*v, &unit, decades_only)
        );
    } else {
        body!(
            builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?,
            |v: &f64| yf.label(*v)
        );
    }
    Ok(())
}

/// A heat map: a value in [0, 1] per cell of a grid of swept values (non-uniform spacing is fine:
/// cells are categories), annotated with the value.
#[derive(Clone, Debug, Default)]
pub struct HeatMap {
    /// Title.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Tick labels of the x cells.
    pub x_ticks: Vec<String>,
    /// Tick labels of the y cells.
    pub y_ticks: Vec<String>,
    /// Values, `values[iy][ix]` (NaN: no value).
    pub values: Vec<Vec<f64>>,
}

fn draw_heatmap<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    h: &HeatMap,
) -> Result<(), String> {
    use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
    // Cell i spans [i − ½, i + ½]; its tick (label) sits at the integer i.
    let nx = h.x_ticks.len().max(1);
    let ny = h.y_ticks.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(&h.title, ("sans-serif", 19))
        .margin(14)
        .x_label_area_size(46)
        .y_label_area_size(84)
        .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
        .map_err(|e| e.to_string())?;
    let tick = |ticks: &[String], v: f64| -> String {
        let i = v.round();
        if (v - i).abs() < 1e-9 && i >= 0.0 {
            ticks.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(h.x_label.as_str())
        .y_desc(h.y_label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .x_labels(nx.min(12))
        .y_labels(ny.min(12))
        .x_label_formatter(&|v| tick(&h.x_ticks, *v))
        .y_label_formatter(&|v| tick(&h.y_ticks, *v))
        .draw()
        .map_err(|e| e.to_string())?;
    for (iy, row) in h.values.iter().enumerate() {
        for (ix, &v) in row.iter().enumerate() {
            let (x, y) = (ix as f64, iy as f64);
            let fill = if v.is_finite() {
                ViridisRGB.get_color(v.clamp(0.0, 1.0) as f32)
            } else {
                RGBColor(220, 220, 220)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    fill.filled(),
                )))
                .map_err(|e| e.to_string())?;
            let text = if v.is_finite() {
                format!("{v:.2}")
            } else {
                "–".into()
            };
            // Dark text on the light end of viridis, white on the dark end.
            let ink = if v.is_finite() && v > 0.6 {
                BLACK
            } else {
                WHITE
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (x, y),
                    ("sans-serif", 14).into_font().color(&ink).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        ),
                    ),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// What a figure file holds.
enum Content<'p, 'a> {
    Panels(&'p [Panel<'a>]),
    HeatMaps(&'p [HeatMap]),
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    content: &Content<'_, '_>,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    match content {
        Content::Panels(panels) => {
            let areas = root.split_evenly((panels.len().max(1), 1));
            for (a, p) in areas.iter().zip(panels.iter()) {
                draw_panel(a, p)?;
            }
        }
        Content::HeatMaps(maps) => {
            let areas = root.split_evenly((maps.len().max(1), 1));
            for (a, h) in areas.iter().zip(maps.iter()) {
                draw_heatmap(a, h)?;
            }
        }
    }
    root.present().map_err(|e| e.to_string())
}

fn write_file(
    path: &Path,
    content: Content<'_, '_>,
    n: usize,
    width: u32,
    panel_height: u32,
) -> Result<PathBuf, AppError> {
    ensure_font();
    let fmt = options().format;
    let path = path.with_extension(fmt.extension());
    let err = |m: String| AppError::Plot {
        path: path.display().to_string(),
        message: m,
    };
    let size = (width, panel_height * n.max(1) as u32);
    match fmt {
        FigureFormat::Png => draw_all(
            BitMapBackend::new(&path, size).into_drawing_area(),
            &content,
        )
        .map_err(err)?,
        FigureFormat::Svg => {
            draw_all(SVGBackend::new(&path, size).into_drawing_area(), &content).map_err(err)?
        }
    }
    Ok(path)
}

/// Draws `panels` stacked vertically into a figure of `width × (height per panel)` pixels, in the
/// format in force ([`with_options`]); the extension of `path` is replaced by the format's.
pub fn save(
    path: &Path,
    panels: &[Panel<'_>],
    width: u32,
    panel_height: u32,
) -> Result<(), AppError> {
    write_file(
        path,
        Content::Panels(panels),
        panels.len(),
        width,
        panel_height,
    )
    .map(|_| ())
}

/// Draws heat maps stacked vertically, like [`save`].
pub fn save_heatmaps(
    path: &Path,
    maps: &[HeatMap],
    width: u32,
    panel_height: u32,
) -> Result<(), AppError> {
    write_file(
        path,
        Content::HeatMaps(maps),
        maps.len(),
        width,
        panel_height,
    )
    .map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_ticks_are_plain_decimals() {
        let f = TickFormat::new(0.0, 1.0, AxisKind::Rate, "");
        assert_eq!(f.label(1.0), "1.0");
        assert_eq!(f.label(0.9), "0.9");
        let f = TickFormat::new(0.0, 0.02, AxisKind::Rate, "");
        assert_eq!(f.label(0.005), "0.005");
    }

    #[test]
    fn other_ticks_use_engineering_notation() {
        let f = TickFormat::new(0.0, 0.02, AxisKind::Linear, "s");
        assert_eq!(f.label(0.005), "5 ms");
        assert_eq!(f.label(0.015), "15 ms");
        let f = TickFormat::new(-20000.0, -18000.0, AxisKind::Linear, "");
        assert_eq!(f.label(-19500.0), "-19.5e3");
        let f = TickFormat::new(1.0, 1.5, AxisKind::Linear, "");
        assert_eq!(f.label(1.05), "1.05");
        assert_eq!(f.label(1.1), "1.10");
        assert_eq!(f.label(0.0), "0");
        assert_eq!(log_label(1e-3, "", true), "0.001");
        assert_eq!(log_label(1e-4, "", true), "1e-4");
        assert_eq!(log_label(2e-3, "", true), "");
        assert_eq!(log_label(10.0, "", true), "10");
        assert_eq!(log_label(1e-2, "s", true), "10 ms");
        // Under two decades: the 1-2-5 ticks.
        assert_eq!(log_label(200.0, "", false), "200");
        assert_eq!(log_label(300.0, "", false), "");
        assert_eq!(log_label(2000.0, "", false), "2000");
        assert_eq!(log_label(0.5, "", false), "0.5");
        assert_eq!(log_label(2e4, "", false), "20e3");
        assert_eq!(log_label(1e-6, "", true), "1e-6");
    }

    #[test]
    fn options_are_scoped() {
        assert_eq!(file_name("a"), "a.png");
        let svg = FigureOptions {
            format: FigureFormat::Svg,
            nominal_panel: true,
        };
        with_options(svg, || {
            assert_eq!(file_name("a"), "a.svg");
            assert!(options().nominal_panel);
        });
        assert_eq!(file_name("a"), "a.png");
    }
}
