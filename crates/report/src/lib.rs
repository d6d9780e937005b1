//! SVG figures for the harness's reports: line plots with bands, shaded windows and marked
//! points, bar charts and histograms, written with plotters' SVG backend.
//!
//! No font file is read: the SVG names a generic font family and the viewer renders it, so
//! figures build the same on any machine. The figures know nothing of EHAs; the program
//! turns results into [`Plot`]s.
//!
//! ```
//! use eha_report::{Plot, Series, line_plot};
//!
//! let dir = tempfile::tempdir()?;
//! let plot = Plot {
//!     series: vec![Series::line("x", vec![(0.0, 0.0), (1.0, 0.2)], 0)],
//!     ..Plot::new("Rod position", "t (s)", "x (m)")
//! };
//! line_plot(&dir.path().join("x.svg"), &plot)?;
//! assert!(std::fs::read_to_string(dir.path().join("x.svg"))?.contains("<svg"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod bars;
mod lines;

pub use bars::{Bar, bar_plot, histogram, interval_bar_plot};
pub use lines::{Band, Marker, Plot, Series, Shade, decimate, line_plot};
pub use plotters::chart::SeriesLabelPosition as LegendPosition;

use plotters::style::RGBColor;

/// Figure size in pixels: readable at page width.
pub const SIZE: (u32, u32) = (960, 420);

/// Colour-blind-safe palette (Okabe-Ito), indexed by series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

/// A figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
    #[error("{path}: nothing to plot ({what})")]
    Empty { path: String, what: String },
}

pub(crate) fn draw_error(path: &std::path::Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Draw the legend in the house style and write the figure out.
pub(crate) fn finish<'a, CT>(
    path: &std::path::Path,
    mut chart: plotters::prelude::ChartContext<'a, plotters::prelude::SVGBackend<'a>, CT>,
    position: plotters::chart::SeriesLabelPosition,
) -> Result<(), ReportError>
where
    CT: plotters::coord::CoordTranslate,
{
    use plotters::prelude::*;
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 17))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    chart
        .plotting_area()
        .present()
        .map_err(|e| draw_error(path, e))
}

/// Whether an SVG written here shows `text` as one of its text elements.
pub fn has_text(svg: &str, text: &str) -> bool {
    svg.contains(&format!(">\n{text}\n</text>"))
}

/// A range that plotters can draw: finite, with room when all values are equal.
pub(crate) fn padded(lo: f64, hi: f64, log: bool) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        let (lo, hi) = (lo.max(1e-12), hi.max(1e-12));
        if hi / lo < 1.01 {
            (lo / 2.0, hi * 2.0)
        } else {
            (lo / 1.1, hi * 1.1)
        }
    } else if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        (lo - 0.5 - 0.1 * lo.abs(), hi + 0.5 + 0.1 * hi.abs())
    } else {
        let pad = 0.04 * (hi - lo);
        (lo - pad, hi + pad)
    }
}
