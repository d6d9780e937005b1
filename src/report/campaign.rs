//! The report of a campaign: trade-off figures, headline numbers and what drives false alarms.

use std::path::Path;

use anyhow::{Context, Result};
use eha_campaign::{Campaign, INTERVAL_METHOD, PERCENTILE_METHOD, SummaryRow, choose_threshold};
use eha_report::{Band, Bar, Marker, Plot, Series, bar_plot, histogram, line_plot};
use eha_sim::DetectorId;

use super::{Page, fmt};
use crate::results::{Loaded, read_summary};
use crate::tune::costs;

/// Sampled quantities whose influence on false alarms the report ranks (runs.parquet names).
const PARAMETERS: [&str; 18] = [
    "K_aero", "alpha", "F_0", "sigma_y", "A", "P_c", "R", "K_i", "K_emf", "D", "M", "S", "F_V",
    "K_dP", "B", "V_0", "J", "K_L",
];

/// A 95 % interval `(estimate, low, high)`.
type Interval = (f64, f64, f64);
/// Per detector, each sampled quantity's rank correlation with the fault-free peak ratio.
type Drivers = Vec<(DetectorId, Vec<(String, f64)>)>;

fn label(det: DetectorId) -> &'static str {
    match det {
        DetectorId::Pi => "PI observer",
        DetectorId::Fo => "first-order",
    }
}

pub fn write(dir: &Path, out: &Path, max_false_alarm: f64, regenerate: &str) -> Result<String> {
    let rows = read_summary(&dir.join("summary.parquet"))?;
    let summary = Loaded::read(&dir.join("summary.parquet"))?;
    let campaign = Campaign::load(&dir.join("campaign.toml"))?;
    let version = summary
        .meta("eha_mc.version")
        .unwrap_or("unknown")
        .to_owned();
    let confirmations = &campaign.grid.confirmations;
    let detectors: Vec<DetectorId> = DetectorId::ALL
        .into_iter()
        .filter(|d| rows.iter().any(|r| r.detector == *d))
        .collect();
    let of = |det: DetectorId, n_c: u32| -> Vec<&SummaryRow> {
        rows.iter()
            .filter(|r| r.detector == det && r.n_c == n_c)
            .collect()
    };
    let curves = || {
        detectors.iter().enumerate().flat_map(move |(d, &det)| {
            confirmations
                .iter()
                .enumerate()
                .map(move |(c, &n_c)| (d * confirmations.len() + c, det, n_c))
        })
    };
    let first = &rows[0];
    let tuned: Vec<(DetectorId, Option<&SummaryRow>)> = detectors
        .iter()
        .map(|&d| (d, choose_threshold(&rows, d, max_false_alarm)))
        .collect();
    let paper: Vec<(DetectorId, Option<&SummaryRow>)> = detectors
        .iter()
        .map(|&d| {
            (
                d,
                rows.iter().find(|r| {
                    r.detector == d && (r.gamma - 1.0).abs() < 1e-12 && r.n_c == confirmations[0]
                }),
            )
        })
        .collect();

    let mut page = Page::default();
    page.line(format!("# Campaign `{}`\n", campaign.name));
    page.line(format!(
        "Program {version}; {} runs of {} s on the {} plant (seed {}): {} counted, {} with a fault \
         engaged, {} diverged (counted apart); {:.1} h of fault-free operation. Regenerate with \
         `{regenerate}`.
",
        campaign.runs,
        campaign.spec.duration_s,
        campaign.plant.name(),
        campaign.seed,
        first.runs,
        first.fault_runs,
        first.diverged,
        first.healthy_hours,
    ));
    page.line(format!(
        "Intervals: {INTERVAL_METHOD}. Latency percentiles: {PERCENTILE_METHOD}.\n"
    ));

    let drivers = drivers(dir, &detectors)?;
    page.line("## Findings\n");
    findings(&mut page, &tuned, &paper, &drivers, max_false_alarm);

    page.line("## Headline numbers\n");
    let mut table = Vec::new();
    for ((det, at_paper), (_, at_tuned)) in paper.iter().zip(&tuned) {
        for (which, row) in [
            ("paper's bound", at_paper),
            (&*format!("tuned for P(FA) <= {max_false_alarm}"), at_tuned),
        ] {
            let Some(r) = row else {
                table.push(vec![
                    label(*det).into(),
                    which.into(),
                    "not on the grid / none meets the target".into(),
                    "".into(),
                    "".into(),
                    "".into(),
                ]);
                continue;
            };
            let interval = |i: Option<(f64, f64, f64)>| {
                i.map_or("-".into(), |(p, lo, hi)| {
                    format!("{p:.4} [{lo:.4}, {hi:.4}]")
                })
            };
            table.push(vec![
                label(*det).into(),
                which.into(),
                format!("gamma = {}, n_c = {}", r.gamma, r.n_c),
                interval(r.fa),
                interval(r.md),
                r.latency.map_or("-".into(), |l| {
                    format!("{:.0} / {:.0} / {:.0}", l[0] * 1e3, l[1] * 1e3, l[2] * 1e3)
                }),
            ]);
        }
    }
    page.table(
        &[
            "detector",
            "threshold",
            "(gamma, n_c)",
            "P(false alarm) [95 %]",
            "P(missed) [95 %]",
            "latency p50 / p95 / p99 (ms)",
        ],
        &table,
    );

    let tuned_scores = scores_at(dir, &tuned)?;
    by_fault_kind(&mut page, dir, &tuned, &tuned_scores)?;

    page.line("## Figures\n");
    let gamma_curve = |get: &dyn Fn(&SummaryRow) -> Option<Interval>| {
        let mut series = Vec::new();
        let mut bands = Vec::new();
        for (color, det, n_c) in curves() {
            let pts: Vec<&SummaryRow> = of(det, n_c)
                .into_iter()
                .filter(|r| get(r).is_some())
                .collect();
            let at = |f: &dyn Fn((f64, f64, f64)) -> f64| -> Vec<(f64, f64)> {
                pts.iter()
                    .map(|r| (r.gamma, f(get(r).expect("filtered"))))
                    .collect()
            };
            series.push(Series {
                markers: pts.len() < 20,
                ..Series::line(format!("{}, n_c = {n_c}", label(det)), at(&|i| i.0), color)
            });
            bands.push(Band {
                lower: at(&|i| i.1),
                upper: at(&|i| i.2),
                color,
            });
        }
        (series, bands)
    };
    let (fa_series, fa_bands) = gamma_curve(&|r| r.fa);
    let (md_series, md_bands) = gamma_curve(&|r| r.md);
    // The paper's threshold on the trade-off curve, per detector.
    let paper_marks: Vec<Marker> = paper
        .iter()
        .filter_map(|(det, r)| {
            let r = (*r)?;
            let at = (r.latency?[1] * 1e3, r.fa?.0);
            Some(Marker {
                label: format!("paper's gamma = 1 ({})", label(*det)),
                at,
            })
        })
        .collect();
    let figures = [
        (
            "fa_vs_gamma.svg",
            "False-alarm probability per run against gamma, with its 95 % interval (shaded)",
            Plot {
                series: fa_series,
                bands: fa_bands,
                x_log: true,
                y_range: Some((-0.02, 1.02)),
                ..Plot::new(
                    "False alarms",
                    "gamma (multiple of the bound K_MAX |y| + F_0MAX)",
                    "P(false alarm) per run",
                )
            },
        ),
        (
            "md_vs_gamma.svg",
            "Missed-detection probability over fault runs against gamma, with its 95 % interval",
            Plot {
                series: md_series,
                bands: md_bands,
                x_log: true,
                y_range: Some((-0.02, 1.02)),
                legend: eha_report::LegendPosition::UpperLeft,
                ..Plot::new(
                    "Missed detections",
                    "gamma (multiple of the bound)",
                    "P(missed detection)",
                )
            },
        ),
        (
            "latency_vs_gamma.svg",
            &format!(
                "Detection latency percentiles against gamma (n_c = {})",
                confirmations[0]
            ),
            Plot {
                series: detectors
                    .iter()
                    .enumerate()
                    .flat_map(|(d, &det)| {
                        let pts = of(det, confirmations[0]);
                        // One colour family per detector: blues for PI, oranges for first-order.
                        let colors = if d == 0 { [0, 5, 6] } else { [1, 4, 3] };
                        [(0, "p50"), (1, "p95"), (2, "p99")].map(|(q, name)| Series {
                            markers: pts.len() < 20,
                            ..Series::line(
                                format!("{} {name}", label(det)),
                                pts.iter()
                                    .filter_map(|r| r.latency.map(|l| (r.gamma, l[q] * 1e3)))
                                    .collect(),
                                colors[q],
                            )
                        })
                    })
                    .collect(),
                x_log: true,
                y_log: true,
                legend: eha_report::LegendPosition::LowerRight,
                ..Plot::new(
                    "Detection latency",
                    "gamma (multiple of the bound)",
                    "latency (ms)",
                )
            },
        ),
        (
            "tradeoff.svg",
            "Trade-off: false-alarm probability against latency p95, one point per gamma; the cross marks the paper's threshold",
            Plot {
                series: curves()
                    .map(|(color, det, n_c)| Series {
                        markers: true,
                        ..Series::line(
                            format!("{}, n_c = {n_c}", label(det)),
                            of(det, n_c)
                                .iter()
                                .filter_map(|r| Some((r.latency?[1] * 1e3, r.fa?.0)))
                                .collect(),
                            color,
                        )
                    })
                    .collect(),
                markers: paper_marks,
                x_log: true,
                y_range: Some((-0.02, 1.02)),
                ..Plot::new(
                    "False alarms against latency",
                    "latency p95 (ms)",
                    "P(false alarm) per run",
                )
            },
        ),
    ];
    for (file, caption, plot) in &figures {
        line_plot(&out.join(file), plot).with_context(|| format!("drawing {file}"))?;
        page.figure(file, caption);
    }

    // Latency histogram at the tuned thresholds.
    let groups: Vec<(String, Vec<f64>)> = tuned
        .iter()
        .zip(&tuned_scores)
        .filter_map(|((det, row), rows)| row.map(|r| (det, r, rows)))
        .map(|(det, r, rows)| {
            let values = rows
                .iter()
                .filter_map(|row| row.latency.map(|l| (l * 1e3).max(0.5)))
                .collect();
            (
                format!("{} at gamma = {}, n_c = {}", label(*det), r.gamma, r.n_c),
                values,
            )
        })
        .filter(|(_, v): &(String, Vec<f64>)| !v.is_empty())
        .collect();
    if groups.is_empty() {
        page.line(
            "*No latency histogram: no detector meets the false-alarm target with a detection.*\n",
        );
    } else {
        histogram(
            &out.join("latency_hist.svg"),
            "Latency at the tuned thresholds",
            "latency (ms, log scale; 0 ms drawn at 0.5 ms)",
            &groups,
            40,
            true,
        )?;
        page.figure("latency_hist.svg", &format!("Distribution of detection latency at the thresholds tuned for P(false alarm) <= {max_false_alarm}"));
    }

    let bars: Vec<Bar> = PARAMETERS
        .iter()
        .filter_map(|p| {
            let values: Vec<Option<f64>> = drivers
                .iter()
                .map(|(_, d)| d.iter().find(|(n, _)| n == p).map(|(_, r)| *r))
                .collect();
            values.iter().any(Option::is_some).then(|| Bar {
                category: (*p).into(),
                values,
            })
        })
        .collect();
    if bars.is_empty() {
        page.line(
            "*No sensitivity figure: no sampled quantity varies over the fault-free runs.*\n",
        );
    } else {
        let names: Vec<&str> = detectors.iter().map(|d| label(*d)).collect();
        bar_plot(
            &out.join("drivers.svg"),
            "What drives false alarms",
            "rank correlation with the peak ratio",
            &names,
            &bars,
        )?;
        page.figure("drivers.svg", "Spearman rank correlation of each sampled quantity with the fault-free peak ratio |F_hat| / bound (the smallest gamma free of false alarms), over the runs without a fault; quantities that do not vary are left out");
    }

    page.line("## Settings\n");
    page.line(format!("```toml\n{}```\n", campaign.resolved_toml()));
    Ok(page.finish())
}

/// One score of a run at a tuned threshold.
struct TunedScore {
    run_id: u64,
    detected: Option<bool>,
    latency: Option<f64>,
}

/// The scores at each detector's tuned threshold (empty where none is tuned), read from
/// `scores.parquet` piece by piece: the report's memory does not grow with the 16 or more
/// score rows of every run, only with the one row per run and tuned threshold it keeps.
fn scores_at(
    dir: &Path,
    tuned: &[(DetectorId, Option<&SummaryRow>)],
) -> Result<Vec<Vec<TunedScore>>> {
    let path = dir.join("scores.parquet");
    let mut kept: Vec<Vec<TunedScore>> = tuned.iter().map(|_| Vec::new()).collect();
    for piece in eha_store::read_parquet_pieces(&path, 64 * 1024)? {
        let piece = Loaded::from_table(piece?, &path);
        let (run, det, gamma, n_c) = (
            piece.u64s("run_id")?,
            piece.strs("detector")?,
            piece.f64s_full("gamma")?,
            piece.u64s("n_c")?,
        );
        let (detected, latency) = (piece.bools("detected")?, piece.f64s("latency_s")?);
        for (t, (d, row)) in tuned.iter().enumerate() {
            let Some(r) = row else { continue };
            for i in 0..run.len() {
                if det[i].as_deref() == Some(d.name())
                    && gamma[i] == r.gamma
                    && n_c[i] == u64::from(r.n_c)
                {
                    kept[t].push(TunedScore {
                        run_id: run[i],
                        detected: detected[i],
                        latency: latency[i],
                    });
                }
            }
        }
    }
    Ok(kept)
}

/// Missed detections and median latency per fault kind at the tuned thresholds: which faults
/// a threshold catches late or not at all.
fn by_fault_kind(
    page: &mut Page,
    dir: &Path,
    tuned: &[(DetectorId, Option<&SummaryRow>)],
    at_tuned: &[Vec<TunedScore>],
) -> Result<()> {
    let runs = Loaded::read(&dir.join("runs.parquet"))?;
    let (ids, kind, lock) = (
        runs.u64s("run_id")?,
        runs.strs("fault_kind")?,
        runs.strs("jam_lock")?,
    );
    let kind_of: std::collections::HashMap<u64, String> = (0..ids.len())
        .map(|i| {
            let k = kind[i].clone().unwrap_or_default();
            (
                ids[i],
                lock[i]
                    .as_ref()
                    .map_or(k.clone(), |l| format!("{k} at {l}")),
            )
        })
        .collect();
    let mut table = Vec::new();
    for ((d, row), rows) in tuned.iter().zip(at_tuned) {
        let Some(r) = row else { continue };
        let mut per_kind: std::collections::BTreeMap<&str, (u64, u64, Vec<f64>)> =
            Default::default();
        for score in rows {
            let Some(hit) = score.detected else { continue };
            let entry = per_kind.entry(kind_of[&score.run_id].as_str()).or_default();
            entry.0 += 1;
            entry.1 += u64::from(!hit);
            entry.2.extend(score.latency);
        }
        for (k, (n, missed, mut lat)) in per_kind {
            lat.sort_by(f64::total_cmp);
            // Nearest rank, as the summary's percentiles.
            let median = (!lat.is_empty()).then(|| lat[(lat.len() - 1) / 2] * 1e3);
            table.push(vec![
                format!("{} at gamma = {}, n_c = {}", label(*d), r.gamma, r.n_c),
                k.to_string(),
                n.to_string(),
                format!("{:.1} %", 100.0 * missed as f64 / n as f64),
                fmt(median, 0),
            ]);
        }
    }
    if !table.is_empty() {
        page.line("### By fault kind, at the tuned thresholds\n");
        page.table(
            &[
                "detector",
                "fault",
                "fault runs",
                "missed",
                "median latency (ms)",
            ],
            &table,
        );
    }
    Ok(())
}

/// Per detector, the rank correlation of every varying sampled quantity with the fault-free
/// peak ratio, over the counted runs in which no fault engaged.
fn drivers(dir: &Path, detectors: &[DetectorId]) -> Result<Drivers> {
    let runs = Loaded::read(&dir.join("runs.parquet"))?;
    let engaged = runs.f64s("engaged_s")?;
    let diverged = runs.bools("diverged")?;
    let keep: Vec<usize> = (0..engaged.len())
        .filter(|&i| engaged[i].is_none() && diverged[i] == Some(false))
        .collect();
    detectors
        .iter()
        .map(|&det| {
            let peak = runs.f64s(&format!("peak_ratio_{}", det.name()))?;
            let mut out = Vec::new();
            for p in PARAMETERS {
                let values = runs.f64s_full(p)?;
                let rows: Vec<(f64, f64)> = keep
                    .iter()
                    .filter_map(|&i| Some((values[i], peak[i]?)))
                    .collect();
                if let Some(rho) = spearman(&rows) {
                    out.push((p.to_string(), rho));
                }
            }
            Ok((det, out))
        })
        .collect()
}

/// Spearman's rank correlation (ties get their mean rank); `None` when either side is constant
/// or there are fewer than 3 pairs.
fn spearman(pairs: &[(f64, f64)]) -> Option<f64> {
    if pairs.len() < 3 {
        return None;
    }
    let ranks = |v: Vec<f64>| -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            let mean = (i + j) as f64 / 2.0;
            for &k in &idx[i..=j] {
                r[k] = mean;
            }
            i = j + 1;
        }
        r
    };
    let (a, b) = (
        ranks(pairs.iter().map(|p| p.0).collect()),
        ranks(pairs.iter().map(|p| p.1).collect()),
    );
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let (va, vb) = (
        a.iter().map(|x| (x - ma).powi(2)).sum::<f64>(),
        b.iter().map(|y| (y - mb).powi(2)).sum::<f64>(),
    );
    (va > 0.0 && vb > 0.0).then(|| cov / (va * vb).sqrt())
}

/// A few sentences a control engineer can act on, from the numbers.
fn findings(
    page: &mut Page,
    tuned: &[(DetectorId, Option<&SummaryRow>)],
    paper: &[(DetectorId, Option<&SummaryRow>)],
    drivers: &Drivers,
    target: f64,
) {
    let md = |r: &SummaryRow| r.md.map_or(0.0, |m| m.0);
    let best = tuned
        .iter()
        .filter_map(|(d, r)| r.map(|r| (*d, r)))
        .min_by(|a, b| md(a.1).total_cmp(&md(b.1)));
    match best {
        Some((det, r)) => page.line(format!(
            "- **Use the {} at gamma = {}, n_c = {}.** It is the detector that meets P(false alarm) <= {target} \
             (upper 95 % bound) while missing fewest faults: {}.",
            label(det),
            r.gamma,
            r.n_c,
            costs(r)
        )),
        None => page.line(format!("- **No detector meets P(false alarm) <= {target}** on this grid: widen the grid or run more runs.")),
    }
    for (det, row) in paper {
        if let Some(r) = row {
            page.line(format!(
                "- At the paper's bound (gamma = 1, n_c = {}) the {} false-alarms in {:.1} % of runs \
                 ({} episodes per fault-free hour) and misses {:.1} % of faults.",
                r.n_c,
                label(*det),
                100.0 * r.fa.map_or(f64::NAN, |f| f.0),
                fmt(r.fa_per_hour(), 2),
                100.0 * md(r)
            ));
        }
    }
    for (det, row) in tuned {
        let at_paper = paper.iter().find(|(d, _)| d == det).and_then(|(_, r)| *r);
        if let (Some(t), Some(p)) = (row, at_paper)
            && let (Some(lt), Some(lp)) = (t.latency, p.latency)
        {
            page.line(format!(
                "- Tuning costs the {} {:+.0} ms of median latency and {:+.1} points of missed detections against the paper's bound.",
                label(*det),
                (lt[0] - lp[0]) * 1e3,
                100.0 * (md(t) - md(p))
            ));
        }
    }
    for (det, list) in drivers {
        let mut ranked = list.clone();
        ranked.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let top: Vec<String> = ranked
            .iter()
            .take(3)
            .map(|(n, r)| format!("{n} ({r:+.2})"))
            .collect();
        if !top.is_empty() {
            page.line(format!("- False alarms of the {} are driven most by {} (rank correlation with the fault-free peak ratio).", label(*det), top.join(", ")));
        }
    }
    page.line("");
}

#[cfg(test)]
mod tests {
    use super::spearman;

    #[test]
    fn spearman_is_one_for_monotone_data_and_handles_ties() {
        let up: Vec<(f64, f64)> = (0..10)
            .map(|i| (f64::from(i), f64::from(i).exp()))
            .collect();
        assert!((spearman(&up).unwrap() - 1.0).abs() < 1e-12);
        let down: Vec<(f64, f64)> = (0..10).map(|i| (f64::from(i), -f64::from(i))).collect();
        assert!((spearman(&down).unwrap() + 1.0).abs() < 1e-12);
        // Reference: scipy.stats.spearmanr([1, 2, 2, 3], [1, 3, 2, 4]) = 0.9486832980505138.
        let ties = [(1.0, 1.0), (2.0, 3.0), (2.0, 2.0), (3.0, 4.0)];
        assert!((spearman(&ties).unwrap() - 0.948_683_298_050_513_8).abs() < 1e-12);
        assert_eq!(
            spearman(&[(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]),
            None,
            "constant side"
        );
    }
}
