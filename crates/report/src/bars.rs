//! Grouped bar charts and histograms.

use std::path::Path;

use plotters::prelude::*;

use crate::lines::{Plot, Series, line_plot};
use crate::{PALETTE, ReportError, SIZE, draw_error, padded};

/// One category of a grouped bar chart: one value per group (`None`: no bar).
#[derive(Clone, Debug)]
pub struct Bar {
    pub category: String,
    pub values: Vec<Option<f64>>,
}

/// Grouped vertical bars, one colour per group, categories along x.
pub fn bar_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[&str],
    bars: &[Bar],
) -> Result<(), ReportError> {
    grouped_bars(path, title, y_label, groups, bars, None)
}

/// Per category, per group: a bar's (low, high) interval, if it has one.
pub type Intervals = [Vec<Option<(f64, f64)>>];

/// [`bar_plot`] with an interval drawn as a whisker on each bar: `intervals[c][g]` is the
/// (low, high) of category `c`'s bar of group `g`.
pub fn interval_bar_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[&str],
    bars: &[Bar],
    intervals: &Intervals,
) -> Result<(), ReportError> {
    assert_eq!(
        intervals.len(),
        bars.len(),
        "one row of intervals per category"
    );
    grouped_bars(path, title, y_label, groups, bars, Some(intervals))
}

fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[&str],
    bars: &[Bar],
    intervals: Option<&Intervals>,
) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let ends = intervals
        .into_iter()
        .flatten()
        .flatten()
        .flatten()
        .flat_map(|(lo, hi)| [*lo, *hi])
        .filter(|v| v.is_finite());
    let values = bars
        .iter()
        .flat_map(|b| b.values.iter().flatten().copied())
        .chain(ends);
    let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if bars.is_empty() {
        return Err(ReportError::Empty {
            path: path.display().to_string(),
            what: "no bars".into(),
        });
    }
    let (y0, y1) = padded(lo, hi, false);
    let width = groups.len() + 1;
    let slots = (bars.len() * width) as i32;
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d((0..slots).into_segmented(), y0..y1)
        .map_err(|e| err(&e))?;
    let label_of = |v: &SegmentValue<i32>| match v {
        SegmentValue::CenterOf(slot) | SegmentValue::Exact(slot) => {
            let slot = *slot as usize;
            if slot % width == groups.len() / 2 {
                bars.get(slot / width)
                    .map_or(String::new(), |b| b.category.clone())
            } else {
                String::new()
            }
        }
        SegmentValue::Last => String::new(),
    };
    chart
        .configure_mesh()
        .x_labels(slots as usize)
        .x_label_formatter(&label_of)
        .disable_x_mesh()
        .y_desc(y_label)
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(|e| err(&e))?;
    for (g, name) in groups.iter().enumerate() {
        let color = PALETTE[g % PALETTE.len()];
        let rects = bars.iter().enumerate().filter_map(|(c, bar)| {
            let v = bar.values.get(g).copied().flatten()?;
            let slot = (c * width + g) as i32;
            Some(Rectangle::new(
                [
                    (SegmentValue::Exact(slot), 0.0),
                    (SegmentValue::Exact(slot + 1), v),
                ],
                color.filled(),
            ))
        });
        chart
            .draw_series(rects)
            .map_err(|e| err(&e))?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], color.filled()));
    }
    // Whiskers: a vertical line through the middle of each bar from its interval's low to
    // its high end.
    for (c, row) in intervals.into_iter().flatten().enumerate() {
        for (g, interval) in row.iter().enumerate() {
            let Some((lo, hi)) = interval.filter(|(lo, hi)| lo.is_finite() && hi.is_finite())
            else {
                continue;
            };
            let slot = (c * width + g) as i32;
            let x = SegmentValue::CenterOf(slot);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x.clone(), lo), (x, hi)],
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| err(&e))?;
        }
    }
    crate::finish(path, chart, SeriesLabelPosition::UpperRight)
}

/// Histograms of several samples as outlines on shared bins, logarithmic in x when `log`.
/// Returns the number of values that fell in the bins, per group.
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    groups: &[(String, Vec<f64>)],
    bins: usize,
    log: bool,
) -> Result<Vec<usize>, ReportError> {
    let all = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite() && (!log || *v > 0.0));
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return Err(ReportError::Empty {
            path: path.display().to_string(),
            what: "no values".into(),
        });
    }
    let (lo, hi) = padded(lo, hi, log);
    let to_axis = |v: f64| if log { v.ln() } else { v };
    let from_axis = |a: f64| if log { a.exp() } else { a };
    let (a0, a1) = (to_axis(lo), to_axis(hi));
    let edge = |i: usize| from_axis(a0 + (a1 - a0) * i as f64 / bins as f64);
    let mut counts_in = Vec::new();
    let series = groups
        .iter()
        .enumerate()
        .map(|(g, (label, values))| {
            let mut counts = vec![0usize; bins];
            for v in values
                .iter()
                .filter(|v| v.is_finite() && (!log || **v > 0.0))
            {
                let i = (((to_axis(*v) - a0) / (a1 - a0)) * bins as f64).floor() as usize;
                counts[i.min(bins - 1)] += 1;
            }
            counts_in.push(counts.iter().sum());
            let mut points: Vec<(f64, f64)> = vec![(edge(0), 0.0)];
            for (i, c) in counts.iter().enumerate() {
                points.push((edge(i), *c as f64));
            }
            points.push((edge(bins), 0.0));
            Series {
                step: true,
                ..Series::line(format!("{label} ({} runs)", values.len()), points, g)
            }
        })
        .collect();
    let plot = Plot {
        series,
        x_log: log,
        x_range: Some((lo, hi)),
        ..Plot::new(title, x_label, "runs per bin")
    };
    line_plot(path, &plot)?;
    Ok(counts_in)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_and_histograms_are_drawn_with_their_labels() {
        let dir = tempfile::tempdir().unwrap();
        let bars = [
            Bar {
                category: "K_aero".into(),
                values: vec![Some(0.5), Some(-0.2)],
            },
            Bar {
                category: "sigma_y".into(),
                values: vec![Some(0.1), None],
            },
        ];
        let path = dir.path().join("b.svg");
        bar_plot(&path, "drivers", "rank correlation", &["pi", "fo"], &bars).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        for text in ["K_aero", "sigma_y", "pi", "fo", "rank correlation"] {
            assert!(crate::has_text(&svg, text), "missing text {text}");
        }
        assert!(
            svg.matches("<rect").count() >= 1 + 3 + 2,
            "background, three bars, two keys"
        );

        // The same bars with whiskers: one more line per interval given, and the axis reaches
        // the interval's top.
        let lines = |svg: &str| {
            svg.lines()
                .filter(|l| l.contains("<polyline") && l.contains("stroke-width=\"2\""))
                .count()
        };
        let intervals = vec![vec![Some((0.4, 1.5)), None], vec![Some((0.05, 0.2)), None]];
        let whiskered = dir.path().join("w.svg");
        interval_bar_plot(
            &whiskered,
            "indices",
            "index",
            &["pi", "fo"],
            &bars,
            &intervals,
        )
        .unwrap();
        let with = std::fs::read_to_string(&whiskered).unwrap();
        assert_eq!(lines(&with), lines(&svg) + 2, "two whiskers");
        assert!(
            crate::has_text(&with, "1.4") || crate::has_text(&with, "1.5"),
            "axis to 1.5"
        );

        let path = dir.path().join("h.svg");
        let groups = vec![
            ("pi".to_string(), vec![0.001, 0.002, 0.01, 0.5]),
            ("fo".to_string(), vec![0.1]),
        ];
        let counts = histogram(&path, "latency", "latency (s)", &groups, 10, true).unwrap();
        assert_eq!(
            counts,
            vec![4, 1],
            "every value lands in a bin, the largest too"
        );
        assert!(crate::has_text(
            &std::fs::read_to_string(&path).unwrap(),
            "pi (4 runs)"
        ));
    }
}
