//! Line plots: series, confidence bands, shaded time windows and marked points.

use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::{PALETTE, ReportError, SIZE, draw_error, padded};

/// One line (or set of markers) of a plot.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Index into [`crate::PALETTE`].
    pub color: usize,
    /// Draw a marker at each point as well.
    pub markers: bool,
    /// Draw a step (sample-and-hold) line: for decision signals.
    pub step: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: usize) -> Self {
        Self {
            label: label.into(),
            points,
            color,
            markers: false,
            step: false,
        }
    }
}

/// A filled band between two curves sampled at the same x, e.g. a 95 % interval.
#[derive(Clone, Debug)]
pub struct Band {
    pub lower: Vec<(f64, f64)>,
    pub upper: Vec<(f64, f64)>,
    pub color: usize,
}

/// A shaded x-range, e.g. the jam window.
#[derive(Clone, Debug)]
pub struct Shade {
    pub label: String,
    pub from: f64,
    pub to: f64,
}

/// A labelled point, e.g. the paper's threshold on a trade-off curve.
#[derive(Clone, Debug)]
pub struct Marker {
    pub label: String,
    pub at: (f64, f64),
}

/// A line plot.
#[derive(Clone, Debug)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Axis ranges; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    pub bands: Vec<Band>,
    pub shades: Vec<Shade>,
    pub markers: Vec<Marker>,
    /// Where the legend goes (plotters' positions); upper right by default.
    pub legend: SeriesLabelPosition,
}

impl Plot {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: None,
            y_range: None,
            x_log: false,
            y_log: false,
            series: Vec::new(),
            bands: Vec::new(),
            shades: Vec::new(),
            markers: Vec::new(),
            legend: SeriesLabelPosition::UpperRight,
        }
    }

    fn all_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let bands = self
            .bands
            .iter()
            .flat_map(|b| b.lower.iter().chain(&b.upper));
        self.series
            .iter()
            .flat_map(|s| s.points.iter())
            .chain(bands)
            .copied()
            .chain(self.markers.iter().map(|m| m.at))
    }

    fn fit(&self, axis: impl Fn((f64, f64)) -> f64, log: bool) -> (f64, f64) {
        let (lo, hi) = self
            .all_points()
            .map(axis)
            .filter(|v| v.is_finite() && (!log || *v > 0.0))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        padded(lo, hi, log)
    }
}

/// Min and max of `y` in each of `buckets` equal slices, in x order: a trace decimated for
/// plotting without losing its spikes.
pub fn decimate(x: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    if n <= 2 * buckets {
        return x.iter().copied().zip(y.iter().copied()).take(n).collect();
    }
    let mut out = Vec::with_capacity(2 * buckets);
    for b in 0..buckets {
        let (start, end) = (
            b * n / buckets,
            ((b + 1) * n / buckets).max(b * n / buckets + 1),
        );
        let slice = &y[start..end];
        let (imin, imax) = slice.iter().enumerate().fold((0, 0), |(lo, hi), (i, v)| {
            (
                if *v < slice[lo] { i } else { lo },
                if *v > slice[hi] { i } else { hi },
            )
        });
        let (first, second) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push((x[start + first], y[start + first]));
        if second != first {
            out.push((x[start + second], y[start + second]));
        }
    }
    out
}

/// Write `plot` as an SVG at `path`.
pub fn line_plot(path: &Path, plot: &Plot) -> Result<(), ReportError> {
    if plot.series.iter().all(|s| s.points.is_empty()) {
        return Err(ReportError::Empty {
            path: path.display().to_string(),
            what: "no series has points".into(),
        });
    }
    let (x0, x1) = plot
        .x_range
        .unwrap_or_else(|| plot.fit(|p| p.0, plot.x_log));
    let (y0, y1) = plot
        .y_range
        .unwrap_or_else(|| plot.fit(|p| p.1, plot.y_log));
    // plotters labels a log axis at powers of ten only: one spanning less than a decade and a
    // half would carry no numbers, so it is drawn linear.
    let x_log = plot.x_log && x1 / x0 >= 30.0;
    let y_log = plot.y_log && y1 / y0 >= 30.0;
    match (x_log, y_log) {
        (false, false) => render(path, plot, x0..x1, y0..y1),
        (true, false) => render(path, plot, (x0..x1).log_scale(), y0..y1),
        (false, true) => render(path, plot, x0..x1, (y0..y1).log_scale()),
        (true, true) => render(path, plot, (x0..x1).log_scale(), (y0..y1).log_scale()),
    }
}

fn render<X, Y>(path: &Path, plot: &Plot, x: X, y: Y) -> Result<(), ReportError>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&plot.title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(&plot.x_label)
        .y_desc(&plot.y_label)
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;

    let (y_lo, y_hi) = {
        let r = chart.y_range();
        (r.start, r.end)
    };
    for shade in &plot.shades {
        let rect = Rectangle::new(
            [(shade.from, y_lo), (shade.to, y_hi)],
            RGBColor(230, 159, 0).mix(0.18).filled(),
        );
        chart
            .draw_series(std::iter::once(rect))
            .map_err(|e| err(&e))?
            .label(&shade.label)
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 6), (x + 18, y + 6)],
                    RGBColor(230, 159, 0).mix(0.3).filled(),
                )
            });
    }
    for band in &plot.bands {
        let color = PALETTE[band.color % PALETTE.len()];
        let outline: Vec<(f64, f64)> = band
            .upper
            .iter()
            .chain(band.lower.iter().rev())
            .copied()
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline,
                color.mix(0.15).filled(),
            )))
            .map_err(|e| err(&e))?;
    }
    for s in &plot.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let points: Vec<(f64, f64)> = if s.step {
            s.points
                .windows(2)
                .flat_map(|w| [w[0], (w[1].0, w[0].1)])
                .chain(s.points.last().copied())
                .collect()
        } else {
            s.points.clone()
        };
        let style = ShapeStyle::from(&color).stroke_width(2);
        let drawn = chart
            .draw_series(LineSeries::new(points, style))
            .map_err(|e| err(&e))?;
        // A series without a label (e.g. the lower half of a +- bound) stays out of the legend.
        if !s.label.is_empty() {
            drawn
                .label(&s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
        if s.markers {
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(|e| err(&e))?;
        }
    }
    for m in &plot.markers {
        let black = ShapeStyle::from(&BLACK).stroke_width(2);
        chart
            .draw_series(std::iter::once(Cross::new(m.at, 9, black)))
            .map_err(|e| err(&e))?
            .label(&m.label)
            .legend(move |(x, y)| Cross::new((x + 9, y), 6, black));
    }
    crate::finish(path, chart, plot.legend.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_spikes_and_order() {
        let x: Vec<f64> = (0..10_000).map(f64::from).collect();
        let mut y = vec![0.0; 10_000];
        y[4321] = 5.0;
        y[777] = -3.0;
        let d = decimate(&x, &y, 100);
        assert!(d.len() <= 200);
        assert!(d.contains(&(4321.0, 5.0)) && d.contains(&(777.0, -3.0)));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn writes_an_svg_with_every_series_and_refuses_an_empty_plot() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        let plot = Plot {
            series: vec![
                Series::line("a", vec![(1.0, 0.1), (10.0, 0.01)], 0),
                Series {
                    markers: true,
                    ..Series::line("b", vec![(1.0, 0.2), (10.0, 0.02)], 1)
                },
            ],
            bands: vec![Band {
                lower: vec![(1.0, 0.05), (10.0, 0.005)],
                upper: vec![(1.0, 0.15), (10.0, 0.015)],
                color: 0,
            }],
            shades: vec![Shade {
                label: "window".into(),
                from: 2.0,
                to: 3.0,
            }],
            markers: vec![Marker {
                label: "paper".into(),
                at: (1.0, 0.1),
            }],
            x_log: true,
            y_log: true,
            ..Plot::new("t", "x (s)", "y (-)")
        };
        line_plot(&path, &plot).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
        for text in ["x (s)", "y (-)", "a", "b", "window", "paper"] {
            assert!(crate::has_text(&svg, text), "missing text {text}");
        }
        let empty = Plot::new("e", "x", "y");
        assert!(matches!(
            line_plot(&dir.path().join("e.svg"), &empty),
            Err(ReportError::Empty { .. })
        ));
    }
}
