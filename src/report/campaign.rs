//! The report of a campaign: trade-off figures, headline numbers and what drives false alarms,
//! drawn from eha-results' [`Analysis`] of its folder.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use eha_campaign::{INTERVAL_METHOD, PERCENTILE_METHOD, SOBOL_INTERVALS, SummaryRow};
use eha_report::{
    Band, Bar, Marker, Plot, Series, bar_plot, histogram, interval_bar_plot, line_plot,
};
use eha_results::Analysis;
use eha_results::rare::RareSummary;
use eha_results::schema::runs::SAMPLED;
use eha_results::sobol::SobolSummary;
use eha_results::worst::WorstSummary;
use eha_sim::DetectorName;

use super::{Page, fmt};
use crate::tune::costs;

/// A 95 % interval `(estimate, low, high)`.
type Interval = (f64, f64, f64);

fn label(det: &DetectorName) -> &str {
    det.label()
}

/// The colours of a detector's three latency percentiles: a colour family for each of the
/// first two (blues, oranges), one colour for each further detector.
fn latency_colors(d: usize) -> [usize; 3] {
    match d {
        0 => [0, 5, 6],
        1 => [1, 4, 3],
        _ => [d; 3],
    }
}

/// The colour of a detector's rare-event estimates: a lighter shade of its curve's for the
/// first two detectors, black for the others (whose palette has no second shade).
fn rare_color(d: usize) -> usize {
    match d {
        0 | 1 => latency_colors(d)[1],
        _ => 7,
    }
}

/// Each detector with its threshold of one kind (tuned, or the paper's), if it has one.
type Picked<'a> = [(DetectorName, Option<&'a SummaryRow>)];

pub fn write(
    dir: &Path,
    out: &Path,
    max_false_alarm: f64,
    rare: &[(PathBuf, RareSummary)],
    worst: &[(PathBuf, WorstSummary)],
    sensitivity: &[(PathBuf, SobolSummary)],
    regenerate: &str,
) -> Result<String> {
    let analysis = Analysis::of(dir, max_false_alarm)?;
    let rare = rare_estimates(&analysis, rare)?;
    for (wdir, w) in worst {
        scored(&analysis, &w.detector, "--worst", wdir)?;
    }
    for (sdir, study) in sensitivity {
        for (detector, _) in &study.detectors {
            scored(&analysis, detector, "--sensitivity", sdir)?;
        }
    }
    let (tuned, paper) = (
        pick(&analysis.detectors, &analysis.tuned),
        pick(&analysis.detectors, &analysis.paper),
    );

    let mut page = Page::default();
    header(&mut page, &analysis, regenerate);
    page.line("## Findings\n");
    findings(&mut page, &analysis, &tuned, &paper);
    headline(&mut page, &tuned, &paper, max_false_alarm);
    detectors_table(&mut page, &analysis)?;
    by_fault_kind(&mut page, &analysis);
    curve_figures(&mut page, out, &analysis, &paper)?;
    false_alarm_reach_figure(&mut page, out, &analysis, &rare)?;
    latency_histogram(&mut page, out, &analysis, &tuned)?;
    drivers_figure(&mut page, out, &analysis)?;
    sobol_indices(&mut page, out, sensitivity)?;
    worst_cases(&mut page, &analysis, worst);
    page.line("## Settings\n");
    page.line(format!(
        "```toml\n{}```\n",
        analysis.campaign.resolved_toml()
    ));
    Ok(page.finish())
}

/// Each detector with its row of `rows`.
fn pick<'a>(
    detectors: &[DetectorName],
    rows: &'a [Option<SummaryRow>],
) -> Vec<(DetectorName, Option<&'a SummaryRow>)> {
    detectors
        .iter()
        .cloned()
        .zip(rows.iter().map(Option::as_ref))
        .collect()
}

/// Title, what was run, and how the numbers are computed.
fn header(page: &mut Page, analysis: &Analysis, regenerate: &str) {
    let Analysis {
        campaign,
        version,
        rows,
        ..
    } = analysis;
    let first = &rows[0];
    page.line(format!("# Campaign `{}`\n", campaign.name));
    page.line(format!(
        "Program {version}; {} runs of {} s on the {} plant (seed {}): {} counted, {} with a fault \
         engaged, {} diverged (counted apart); {:.1} h of fault-free operation. Regenerate with \
         `{regenerate}`.
",
        // The runs the results hold: a campaign its stopping rule stopped holds fewer than
        // its `runs`, the most it would have run.
        first.runs + first.diverged,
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
    if !campaign.spec.sampling.is_random() {
        page.line(format!("Note: {SOBOL_INTERVALS}.\n"));
    }
    if let Some(d) = &analysis.stopped {
        page.line(format!(
            "The campaign's {}: the headline's intervals, and the thresholds tuned on them, are \
             those; the curves below keep one look's 95 % intervals.\n",
            d.claims_basis()
        ));
    }
}

/// The paper's and the tuned threshold of each detector, with what they cost.
fn headline(page: &mut Page, tuned: &Picked, paper: &Picked, max_false_alarm: f64) {
    page.line("## Headline numbers\n");
    let mut table = Vec::new();
    for ((det, at_paper), (_, at_tuned)) in paper.iter().zip(tuned) {
        for (which, row) in [
            ("paper's bound", at_paper),
            (&*format!("tuned for P(FA) <= {max_false_alarm}"), at_tuned),
        ] {
            let Some(r) = row else {
                table.push(vec![
                    label(det).into(),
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
                label(det).into(),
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
}

/// A rare-event estimate of P(false alarm) at one threshold, drawn beside the plain ones.
pub struct RareEstimate {
    pub detector: DetectorName,
    /// The folder it was read from, for the caption.
    pub dir: PathBuf,
    pub summary: RareSummary,
}

/// The campaign's detector `name`, which the folder `dir` given to `option` is of; refused,
/// naming both and the campaign's detectors, when the campaign does not score it.
fn scored<'a>(
    analysis: &'a Analysis,
    name: &str,
    option: &str,
    dir: &Path,
) -> Result<&'a DetectorName> {
    analysis
        .detectors
        .iter()
        .find(|d| d.as_str() == name)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{option} {}: its detector `{name}` is not one of this campaign's ({})",
                dir.display(),
                analysis
                    .detectors
                    .iter()
                    .map(|d| d.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
}

/// The factor on gamma at which a rare-event estimate is drawn, so that it stands beside a
/// plain estimate at the same gamma instead of on it.
const RARE_OFFSET: f64 = 1.015;

/// The estimates of `rare` the figure can draw: each of a detector the campaign scores, at
/// the `n_c` the figure shows; any other is refused, naming its folder.
fn rare_estimates(
    analysis: &Analysis,
    rare: &[(PathBuf, RareSummary)],
) -> Result<Vec<RareEstimate>> {
    let n_c = analysis.campaign.grid.confirmations[0];
    rare.iter()
        .map(|(dir, summary)| {
            let det = scored(analysis, &summary.detector, "--rare", dir)?;
            if summary.n_c != n_c {
                anyhow::bail!(
                    "--rare {}: an estimate at n_c = {}, but the report draws P(false alarm) \
                     at n_c = {n_c} (the campaign's first confirmation count)",
                    dir.display(),
                    summary.n_c
                );
            }
            Ok(RareEstimate {
                detector: det.clone(),
                dir: dir.clone(),
                summary: summary.clone(),
            })
        })
        .collect()
}

/// P(false alarm) against gamma on a log axis, down to what the runs can show: each plain
/// estimate with its 95 % interval (zero estimates have no point on a log axis, their
/// interval runs from the axis up to the upper bound), the plain estimator's reach (zero
/// false alarms in every counted run), and rare-event estimates where there are any.
fn false_alarm_reach_figure(
    page: &mut Page,
    out: &Path,
    analysis: &Analysis,
    rare: &[RareEstimate],
) -> Result<()> {
    let n_c = analysis.campaign.grid.confirmations[0];
    let runs = analysis.rows[0].runs;
    let Some((_, _, reach)) = eha_campaign::wilson95(0, runs) else {
        return Ok(());
    };
    let lowest_rare = rare
        .iter()
        .filter(|r| r.summary.reached)
        .filter_map(|r| r.summary.interval)
        .map(|(lo, hi)| if lo > 0.0 { lo } else { hi })
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let floor = (reach / 10.0).min(lowest_rare / 3.0);
    let (mut series, mut bands) = (Vec::new(), Vec::new());
    let gammas: Vec<f64> = analysis.campaign.grid.gammas.clone();
    for (d, det) in analysis.detectors.iter().enumerate() {
        let rows = analysis.curve(det.as_str(), n_c);
        let rows: Vec<&SummaryRow> = rows.into_iter().filter(|r| r.fa.is_some()).collect();
        let fa = |r: &SummaryRow| r.fa.expect("filtered");
        series.push(Series {
            markers: true,
            ..Series::line(
                format!("{}, n_c = {n_c}", label(det)),
                rows.iter()
                    .filter(|r| fa(r).0 > 0.0)
                    .map(|r| (r.gamma, fa(r).0))
                    .collect(),
                d,
            )
        });
        bands.push(Band {
            lower: rows.iter().map(|r| (r.gamma, fa(r).1.max(floor))).collect(),
            upper: rows.iter().map(|r| (r.gamma, fa(r).2)).collect(),
            color: d,
        });
        for (i, r) in rare
            .iter()
            .filter(|r| r.detector == *det && r.summary.reached)
            .filter_map(|r| Some((r.summary.gamma, r.summary.p, r.summary.interval?)))
            .enumerate()
        {
            let (gamma, p, (lo, hi)) = r;
            series.push(Series {
                markers: true,
                ..Series::line(
                    if i == 0 {
                        format!("{}, rare-event estimate (per fault-free run)", label(det))
                    } else {
                        String::new()
                    },
                    // Drawn 1.5 % right of its gamma, beside a plain estimate at the same one.
                    {
                        let at = gamma * RARE_OFFSET;
                        vec![(at, lo.max(floor)), (at, p.max(floor)), (at, hi)]
                    },
                    rare_color(d),
                )
            });
        }
    }
    let (g0, g1) = (
        gammas.iter().copied().fold(f64::INFINITY, f64::min),
        gammas.iter().copied().fold(0.0, f64::max),
    );
    series.push(Series::line(
        format!("plain Monte Carlo reach: 0 of {runs} runs"),
        vec![(g0, reach), (g1, reach)],
        6,
    ));
    let plot = Plot {
        series,
        bands,
        x_log: true,
        y_log: true,
        y_range: Some((floor, 1.0)),
        legend: eha_report::LegendPosition::UpperRight,
        ..Plot::new(
            "False alarms, down to the estimators' reach",
            "gamma (multiple of the bound K_MAX |y| + F_0MAX)",
            "P(false alarm) per run",
        )
    };
    let file = "fa_reach.svg";
    line_plot(&out.join(file), &plot).with_context(|| format!("drawing {file}"))?;
    let rare_note = if rare.is_empty() {
        " No rare-event estimate was given (`report --rare DIR`, from `eha-mc rare`).".to_owned()
    } else {
        let mut note = " Rare-event estimates (`eha-mc rare`, cross-entropy importance \
            sampling, normal 95 % interval as a vertical bar, drawn just right of its gamma) are **per \
            fault-free run**, where \
            the plain ones are per run of the fault mix:"
            .to_owned();
        for r in rare {
            note.push_str(&rare_caption(r, &analysis.campaign.spec.name));
        }
        note
    };
    page.figure(
        file,
        &format!(
            "P(false alarm) per run against gamma at n_c = {n_c}, log scale, with 95 % intervals \
             (Wilson); a zero estimate shows only its interval, from the axis up to its upper \
             bound. Below the grey line plain Monte Carlo cannot go: zero false alarms in all \
             {runs} runs show only P <= {reach:.2e}.{rare_note}"
        ),
    );
    Ok(())
}

/// The worst cases of `eha-mc worst-case` searches, each against the largest value the
/// campaign's own runs reached.
fn worst_cases(page: &mut Page, analysis: &Analysis, worst: &[(PathBuf, WorstSummary)]) {
    if worst.is_empty() {
        return;
    }
    page.line("## Worst cases\n");
    page.line(
        "Searched with `eha-mc worst-case` over the box of this campaign's randomised \
         quantities (each folder's method and noise treatment below), against the largest \
         value among this campaign's own runs. A peak ratio is the smallest `gamma` free of \
         false alarms at `n_c = 1` in a fault-free run.\n",
    );
    let mut table = Vec::new();
    for (dir, w) in worst {
        let sampled = match w.objective_kind.as_str() {
            "peak-ratio" => analysis
                .detectors
                .iter()
                .position(|d| d.as_str() == w.detector)
                .and_then(|i| analysis.peak_max[i])
                .map_or("-".to_owned(), |m| {
                    format!(
                        "{} (run {}; {} fault-free runs)",
                        fmt(Some(m.value), 4),
                        m.run_id,
                        m.of_runs
                    )
                }),
            _ => "-".to_owned(),
        };
        table.push(vec![
            format!("`{}`", w.detector),
            w.objective_kind.clone(),
            format!(
                "{}, {} evaluations",
                w.method.split(" (").next().unwrap_or(&w.method),
                w.evaluations
            ),
            format!("**{}** (evaluation {})", fmt(Some(w.value), 4), w.at),
            sampled,
            format!("`{}`", dir.display()),
        ]);
    }
    page.table(
        &[
            "detector",
            "objective",
            "search",
            "worst found",
            "largest in the campaign",
            "folder",
        ],
        &table,
    );
    for (dir, w) in worst {
        let values: Vec<String> = w
            .scenario
            .iter()
            .map(|(k, v)| format!("`{k}` = {}", sig(*v)))
            .collect();
        page.line(format!(
            "- `{}`, {}: {}. Worst scenario: {}. Search: {}; noise: {}. Replay: `eha-mc \
             simulate {}/worst.toml --out REPLAY`.",
            w.detector,
            w.objective,
            fmt(Some(w.value), 6),
            values.join(", "),
            w.method,
            w.noise,
            dir.display()
        ));
    }
    page.line("");
}

/// A quantity's value to 4 significant digits, in exponent form outside 0.01 to 1e4.
fn sig(v: f64) -> String {
    if v != 0.0 && !(1e-2..1e4).contains(&v.abs()) {
        format!("{v:.3e}")
    } else {
        format!("{}", (v * 1e4).round() / 1e4)
    }
}

/// One rare-event estimate as the figure's caption states it, with what it warns of.
fn rare_caption(r: &RareEstimate, campaign: &str) -> String {
    let s = &r.summary;
    let estimate = match s.interval {
        Some((lo, hi)) => format!("P = {:.3e} [{lo:.3e}, {hi:.3e}]", s.p),
        None => "no final-stage run false-alarmed: no interval, not drawn".to_owned(),
    };
    let mut warnings = Vec::new();
    if !s.reached {
        warnings.push("its levels stalled below gamma, so it is not drawn".to_owned());
    }
    if s.interval.is_some() && s.hit_ess < eha_rare::ce::HIT_ESS_WARNING {
        warnings.push(format!(
            "hit_ess {:.1}, below {}: the interval is not to be trusted",
            s.hit_ess,
            eha_rare::ce::HIT_ESS_WARNING
        ));
    }
    let of_box = if s.campaign == campaign {
        String::new()
    } else {
        format!(" of campaign `{}`'s box", s.campaign)
    };
    format!(
        " `{}` at gamma = {}: {estimate}, {} runs{of_box} (`{}`){}.",
        s.detector,
        s.gamma,
        s.total_runs,
        r.dir.display(),
        if warnings.is_empty() {
            String::new()
        } else {
            format!("; **warned**: {}", warnings.join(", "))
        }
    )
}

/// What each detector is: its order, memory, noise gain and how far it is from the eq. 10
/// generator on the full linearisation, over the band of `M`.
fn detectors_table(page: &mut Page, analysis: &Analysis) -> Result<()> {
    let campaign = &analysis.campaign;
    let settings = &campaign.detector_settings;
    let t_s = campaign.spec.simulation.t_s;
    let facts = campaign
        .detectors()
        .and_then(|d| d.facts(&campaign.nominal, settings, t_s))
        .context("describing the detectors")?;
    page.line("## Detectors\n");
    let w_f = settings.full_order.w_f;
    page.line(format!(
        "Each detector is a discrete linear filter from `(y, u)` to `F_hat` at `T_s` = {t_s} s. \
         Noise gain: standard deviation of `F_hat` per metre of white measurement noise \
         (`sigma_y` times it is the estimate's noise). The two norms (paper section 4) read \
         each filter as a generator `r = -F_hat / k` and compare it, on the discrete \
         responses at `z = e^(j w T_s)` over `w <= w_f` = {w_f} rad/s, with the eq. 10 \
         generator on the full linearisation: `|M - M_full|` is how differently it answers the \
         command, `|M G^dagger - M_full G_full^dagger|` how differently it answers the \
         measured position (an error of `e` there turns a motion of amplitude `Y` into a \
         load of up to `k Y e`).\n"
    ));
    if settings.hold != eha_detect::Hold::Zero {
        page.line(
            "The continuous designs (the built-ins, a continuous filter of your own) are \
             discretised by the first-order hold (`detectors.hold = \"foh\"`), not the spec's \
             zero-order hold: `(y, u)` are taken as straight lines from sample to sample.\n",
        );
    }
    let rows: Vec<Vec<String>> = facts
        .iter()
        .map(|f| {
            vec![
                label(&f.name).into(),
                f.order.to_string(),
                format!("{:.6}", f.spectral_radius),
                format!("{:.3e}", f.noise_gain),
                format!("{:.4}", f.norms.m),
                format!("{:.4}", f.norms.m_g_dagger),
            ]
        })
        .collect();
    page.table(
        &[
            "detector",
            "states",
            "spectral radius",
            "noise gain (N/m)",
            "sup \\|M - M_full\\|",
            "sup \\|M G^dagger - M_full G_full^dagger\\|",
        ],
        &rows,
    );
    Ok(())
}

/// The false-alarm, missed-detection and latency curves against gamma, and the trade-off.
fn curve_figures(page: &mut Page, out: &Path, analysis: &Analysis, paper: &Picked) -> Result<()> {
    let Analysis {
        campaign,
        detectors,
        ..
    } = analysis;
    let confirmations = &campaign.grid.confirmations;
    let of = |det: &DetectorName, n_c: u32| analysis.curve(det.as_str(), n_c);
    let curves = || {
        detectors.iter().enumerate().flat_map(move |(d, det)| {
            confirmations
                .iter()
                .enumerate()
                .map(move |(c, &n_c)| (d * confirmations.len() + c, det, n_c))
        })
    };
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
                label: format!("paper's gamma = 1 ({})", label(det)),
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
                    .flat_map(|(d, det)| {
                        let pts = of(det, confirmations[0]);
                        let colors = latency_colors(d);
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
        // A campaign without fault runs (rare-validation.toml) has no missed detections or
        // latencies: the page says so instead of drawing an empty figure.
        if plot.series.iter().all(|s| s.points.is_empty()) {
            page.line(format!(
                "*No `{file}`: nothing to draw (no fault engaged in any run, or none was \
                 detected).*\n"
            ));
            continue;
        }
        line_plot(&out.join(file), plot).with_context(|| format!("drawing {file}"))?;
        page.figure(file, caption);
    }

    Ok(())
}

/// Latency histogram at the tuned thresholds.
fn latency_histogram(
    page: &mut Page,
    out: &Path,
    analysis: &Analysis,
    tuned: &Picked,
) -> Result<()> {
    let max_false_alarm = analysis.target;
    // Latency histogram at the tuned thresholds.
    let groups: Vec<(String, Vec<f64>)> = tuned
        .iter()
        .zip(&analysis.tuned_scores)
        .filter_map(|((det, row), rows)| row.map(|r| (det, r, rows)))
        .map(|(det, r, rows)| {
            let values = rows
                .iter()
                .filter_map(|row| row.latency.map(|l| (l * 1e3).max(0.5)))
                .collect();
            (
                format!("{} at gamma = {}, n_c = {}", label(det), r.gamma, r.n_c),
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

    Ok(())
}

/// Each sampled quantity's rank correlation with the fault-free peak ratio, per detector.
fn drivers_figure(page: &mut Page, out: &Path, analysis: &Analysis) -> Result<()> {
    let bars: Vec<Bar> = SAMPLED
        .iter()
        .filter_map(|p| {
            let values: Vec<Option<f64>> = analysis
                .drivers
                .iter()
                .map(|d| d.iter().find(|(n, _)| n == p.name()).map(|(_, r)| *r))
                .collect();
            values.iter().any(Option::is_some).then(|| Bar {
                category: p.name().into(),
                values,
            })
        })
        .collect();
    if bars.is_empty() {
        page.line(
            "*No sensitivity figure: no sampled quantity varies over the fault-free runs.*\n",
        );
    } else {
        let names: Vec<&str> = analysis.detectors.iter().map(label).collect();
        bar_plot(
            &out.join("drivers.svg"),
            "What drives false alarms",
            "rank correlation with the peak ratio",
            &names,
            &bars,
        )?;
        page.figure("drivers.svg", "Spearman rank correlation of each sampled quantity with the fault-free peak ratio |F_hat| / bound (the smallest gamma free of false alarms), over the runs without a fault; quantities that do not vary are left out");
    }

    Ok(())
}

/// The smallest total index a factor needs for some detector to have a bar in a Sobol figure.
const FIGURE_MIN_TOTAL: f64 = 0.01;

/// The Sobol indices of `eha-mc sensitivity` studies: per study a figure of the total
/// indices with their intervals, and a table of both indices.
fn sobol_indices(page: &mut Page, out: &Path, studies: &[(PathBuf, SobolSummary)]) -> Result<()> {
    if studies.is_empty() {
        return Ok(());
    }
    page.line("## Variance-based sensitivity (Sobol indices)\n");
    page.line(
        "From `eha-mc sensitivity`: the share of an objective's variance over this campaign's \
         box that each randomised quantity explains alone (first order, `S`) and with all its \
         interactions (total, `ST`); `ST - S` is the interactions' share. Unlike the Spearman \
         ranking above, the indices see effects that are not monotone and effects through \
         interactions. Intervals: 95 % bootstrap over the design's base rows.\n",
    );
    for (k, (dir, study)) in studies.iter().enumerate() {
        let factors: Vec<String> = study.detectors[0]
            .1
            .iter()
            .map(|f| f.factor.clone())
            .collect();
        let names: Vec<&str> = study.detectors.iter().map(|(n, _)| n.as_str()).collect();
        let find = |rows: &[eha_results::sobol::FactorRow], factor: &str| {
            rows.iter().find(|r| r.factor == factor).cloned()
        };
        // The figure keeps the factors of some weight; the table lists them all.
        let weighty: Vec<&String> = factors
            .iter()
            .filter(|f| {
                study
                    .detectors
                    .iter()
                    .any(|(_, rows)| find(rows, f).is_some_and(|r| r.total.0 >= FIGURE_MIN_TOTAL))
            })
            .collect();
        let short = |f: &str| f.rsplit('.').next().unwrap_or(f).to_owned();
        let bars: Vec<Bar> = weighty
            .iter()
            .map(|f| Bar {
                category: short(f),
                values: study
                    .detectors
                    .iter()
                    .map(|(_, rows)| find(rows, f).map(|r| r.total.0))
                    .collect(),
            })
            .collect();
        let intervals: Vec<Vec<Option<(f64, f64)>>> = weighty
            .iter()
            .map(|f| {
                study
                    .detectors
                    .iter()
                    .map(|(_, rows)| find(rows, f).map(|r| (r.total.1, r.total.2)))
                    .collect()
            })
            .collect();
        let file = format!("sobol-{}.svg", k + 1);
        interval_bar_plot(
            &out.join(&file),
            &format!("Total Sobol indices: {}", study.objective_kind),
            "total index ST",
            &names,
            &bars,
            &intervals,
        )?;
        page.figure(
            &file,
            &format!(
                "Total Sobol index of each factor for {} (`{}`; {} base rows; sensor noise: {}), \
                 with its 95 % bootstrap interval; factors whose total index is below {} for \
                 every detector are left out of the figure (all are in the table)",
                study.objective,
                dir.display(),
                study.base_rows,
                study.noise.split(':').next().unwrap_or(&study.noise),
                FIGURE_MIN_TOTAL
            ),
        );
        let header: Vec<String> = std::iter::once("factor".to_owned())
            .chain(names.iter().map(|n| format!("`{n}` S [95 %]")))
            .chain(names.iter().map(|n| format!("`{n}` ST [95 %]")))
            .collect();
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        let cell = |(v, lo, hi): (f64, f64, f64)| format!("{v:.3} [{lo:.3}, {hi:.3}]");
        let rows: Vec<Vec<String>> = factors
            .iter()
            .map(|f| {
                let per = |get: &dyn Fn(&eha_results::sobol::FactorRow) -> (f64, f64, f64)| {
                    study
                        .detectors
                        .iter()
                        .map(|(_, rows)| find(rows, f).map_or("-".to_owned(), |r| cell(get(&r))))
                        .collect::<Vec<_>>()
                };
                std::iter::once(format!("`{f}`"))
                    .chain(per(&|r| r.first))
                    .chain(per(&|r| r.total))
                    .collect()
            })
            .collect();
        page.table(&header, &rows);
    }
    Ok(())
}

/// Missed detections and median latency per fault kind at the tuned thresholds: which faults
/// a threshold catches late or not at all.
fn by_fault_kind(page: &mut Page, analysis: &Analysis) {
    let table: Vec<Vec<String>> = analysis
        .by_fault_kind
        .iter()
        .map(|k| {
            vec![
                format!(
                    "{} at gamma = {}, n_c = {}",
                    label(&k.detector),
                    k.threshold.gamma,
                    k.threshold.n_c
                ),
                k.kind.clone(),
                k.fault_runs.to_string(),
                format!("{:.1} %", 100.0 * k.missed as f64 / k.fault_runs as f64),
                fmt(k.median_latency.map(|l| l * 1e3), 0),
            ]
        })
        .collect();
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
}

/// A few sentences a control engineer can act on, from the numbers.
fn findings(page: &mut Page, analysis: &Analysis, tuned: &Picked, paper: &Picked) {
    let target = analysis.target;
    let md = |r: &SummaryRow| r.md.map_or(0.0, |m| m.0);
    let bound = analysis.stopped.as_ref().map_or_else(
        || "upper 95 % bound".to_owned(),
        |d| {
            format!(
                "upper bound at confidence {:.4}, the stopping rule's",
                d.confidence
            )
        },
    );
    match analysis.best() {
        Some((det, r)) => page.line(format!(
            "- **Use the {} at gamma = {}, n_c = {}.** It is the detector that meets P(false alarm) <= {target} \
             ({bound}) while missing fewest faults: {}.",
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
                label(det),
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
            let (latency, missed) = ((lt[0] - lp[0]) * 1e3, 100.0 * (md(t) - md(p)));
            let line = if t.gamma == p.gamma && t.n_c == p.n_c {
                format!(
                    "- The {}'s tuned threshold is the paper's bound (gamma = {}, n_c = {}).",
                    label(det),
                    p.gamma,
                    p.n_c
                )
            } else {
                format!(
                    "- The {}'s tuned threshold (gamma = {}, n_c = {}) changes median latency by \
                     {latency:+.0} ms and missed detections by {missed:+.1} points against the \
                     paper's bound.",
                    label(det),
                    t.gamma,
                    t.n_c
                )
            };
            page.line(line);
        }
    }
    for (det, list) in analysis.detectors.iter().zip(&analysis.drivers) {
        let mut ranked = list.clone();
        ranked.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let top: Vec<String> = ranked
            .iter()
            .take(3)
            .map(|(n, r)| format!("{n} ({r:+.2})"))
            .collect();
        if !top.is_empty() {
            page.line(format!("- False alarms of the {} are driven most by {} (rank correlation with the fault-free peak ratio).", label(det), top.join(", ")));
        }
    }
    page.line("");
}
