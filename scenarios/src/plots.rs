//! SVG plots of a run's main signals: what a person would otherwise plot by hand from the log.

use plotters::prelude::*;
use std::path::Path;

/// One named line.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend label.
    pub name: &'a str,
    /// (time [s], value) samples.
    pub points: &'a [(f64, f64)],
}

impl<'a> Series<'a> {
    /// A series.
    pub fn new(name: &'a str, points: &'a [(f64, f64)]) -> Self {
        Self { name, points }
    }
}

const COLORS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

fn range(series: &[Series<'_>], axis: impl Fn(&(f64, f64)) -> f64) -> (f64, f64) {
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.points.iter().map(&axis))
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    // At least 1 % of the values' size: a constant line (a gait period TAPS never moved)
    // otherwise gets an axis whose every tick prints the same number.
    let pad = ((hi - lo) * 0.05).max(0.01 * lo.abs().max(hi.abs())).max(1e-9);
    (lo - pad, hi + pad)
}

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct PlotError {
    /// The SVG file.
    pub path: std::path::PathBuf,
    /// What the plotting library said.
    pub message: String,
}

/// Panels stacked vertically over a shared time axis, one SVG file.
pub fn stacked(
    path: &Path,
    title: &str,
    panels: &[(&str, Vec<Series<'_>>)],
) -> Result<(), PlotError> {
    let fail =
        |e: &dyn std::fmt::Display| PlotError { path: path.to_owned(), message: e.to_string() };
    let height = 40 + 260 * panels.len() as u32;
    let root = SVGBackend::new(path, (900, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(|e| fail(&e))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (label, series)) in areas.iter().zip(panels) {
        let (t0, t1) = range(series, |p| p.0);
        let (y0, y1) = range(series, |p| p.1);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(|e| fail(&e))?;
        chart.configure_mesh().x_desc("time [s]").y_desc(*label).draw().map_err(|e| fail(&e))?;
        for (k, s) in series.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied().filter(|p| p.1.is_finite()),
                    color.stroke_width(2),
                ))
                .map_err(|e| fail(&e))?
                .label(s.name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))
}
