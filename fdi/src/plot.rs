//! Figures (PNG via plotters). Text uses DejaVu Sans embedded by the `dejavu` crate, so no system
//! fonts are needed.

use std::path::Path;
use std::sync::Once;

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

/// One line of a panel.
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

/// One panel: lines, reference segments, an optional vertical marker (the fault time).
#[derive(Clone, Debug, Default)]
pub struct Panel<'a> {
    /// Title.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Lines.
    pub lines: Vec<Line<'a>>,
    /// Reference segments.
    pub rules: Vec<HRule>,
    /// Vertical marker (x, label).
    pub marker: Option<(f64, String)>,
    /// Logarithmic y axis.
    pub log_y: bool,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(90, 90, 90),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn range(panel: &Panel<'_>) -> (f64, f64, f64, f64) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    let ok = |v: f64| v.is_finite() && (!panel.log_y || v > 0.0);
    for l in &panel.lines {
        for (&a, &b) in l.x.iter().zip(l.y) {
            if a.is_finite() && ok(b) {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
    }
    for r in &panel.rules {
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
        x.1 = x.0 + 1.0;
    }
    // Axis ranges stay finite and inside [1e-300, 1e300] in magnitude: plotters' tick search
    // does not return for an infinite or zero log bound (a threshold h = 1e308 or 5e-324).
    const BIG: f64 = 1e300;
    if panel.log_y {
        if y.1 <= y.0 {
            y = (y.0 / 2.0, y.1 * 2.0);
        }
        let lo = (y.0 / 1.5).clamp(1.0 / BIG, BIG / 10.0);
        let hi = (y.1 * 1.5).clamp(lo * 10.0, BIG);
        (x.0, x.1, lo, hi)
    } else {
        let (y0, y1) = (y.0.clamp(-BIG, BIG), y.1.clamp(-BIG, BIG));
        let pad = if y1 > y0 {
            0.06 * (y1 - y0)
        } else {
            0.5 * y0.abs().max(1e-12)
        };
        (
            x.0,
            x.1,
            (y0 - pad).max(-BIG),
            (y1 + pad).min(BIG).max((y0 - pad).max(-BIG) + 1e-12),
        )
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel<'_>,
) -> Result<(), String> {
    let (x0, x1, y0, y1) = range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style(("sans-serif", 13))
                .y_label_formatter(&|v| format!("{:.3e}", v))
                .draw()
                .map_err(|e| e.to_string())?;
            for l in &panel.lines {
                let c = color(l.color);
                let pts: Vec<(f64, f64)> = l
                    .x
                    .iter()
                    .zip(l.y)
                    .filter(|(a, b)| a.is_finite() && b.is_finite() && (!panel.log_y || **b > 0.0))
                    .map(|(a, b)| (*a, *b))
                    .collect();
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                    .map_err(|e| e.to_string())?
                    .label(l.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
            }
            for r in &panel.rules {
                let c = color(r.color);
                if r.y.is_finite() && (!panel.log_y || r.y > 0.0) {
                    chart
                        .draw_series(DashedLineSeries::new(
                            vec![(r.x0, r.y), (r.x1, r.y)],
                            6,
                            4,
                            c.stroke_width(2),
                        ))
                        .map_err(|e| e.to_string())?
                        .label(r.label.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
                }
            }
            if let Some((xm, label)) = &panel.marker {
                let c = BLACK.mix(0.6);
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(*xm, y0), (*xm, y1)],
                        3,
                        3,
                        c.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| e.to_string())?;
        }};
    }
    if panel.log_y {
        body!(
            builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(|e| e.to_string())?
        );
    } else {
        body!(
            builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?
        );
    }
    Ok(())
}

/// Draws `panels` stacked vertically into a PNG of `width × (height per panel)` pixels.
pub fn save(
    path: &Path,
    panels: &[Panel<'_>],
    width: u32,
    panel_height: u32,
) -> Result<(), AppError> {
    ensure_font();
    let err = |m: String| AppError::Plot {
        path: path.display().to_string(),
        message: m,
    };
    let n = panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (width, panel_height * n)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((n as usize, 1));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
