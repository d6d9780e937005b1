//! The report of one run: the paper's Figures 2-6 and its scores.

use std::path::Path;

use anyhow::{Context, Result};
use eha_campaign::Campaign;
use eha_report::{Plot, Series, Shade, decimate, line_plot};

use eha_results::ResultFile;
use eha_results::schema::ColumnSpec;
use eha_results::schema::{scores as s, trace as t};
use eha_results::tables::{ALARM_THRESHOLD_KEY, RUN_ID_KEY, VERSION_KEY};

use super::{Page, fmt};

/// Points per series in a trace figure (min and max of each bucket: spikes survive).
const BUCKETS: usize = 1500;
/// The paper clips its load plots at +-500 N.
const CLIP: f64 = 500.0;

/// The first-order generator, whose tracking-lag false alarms the paper comparison explains.
const FO: &str = "fo";
/// Colours of the detectors' lines, in order (the palette's black is the bound's).
const COLORS: [usize; 7] = [0, 1, 2, 3, 4, 5, 6];

pub fn write(dir: &Path, out: &Path, regenerate: &str) -> Result<String> {
    let trace = ResultFile::read(&dir.join("trace.parquet"))?;
    let scores = ResultFile::read(&dir.join("scores.parquet"))?;
    let campaign = Campaign::load(&dir.join("campaign.toml"))?;
    let run_id: u64 = trace
        .meta(RUN_ID_KEY)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let threshold = trace
        .meta(ALARM_THRESHOLD_KEY)
        .unwrap_or("the grid's first")
        .to_owned();
    let version = trace.meta(VERSION_KEY).unwrap_or("unknown").to_owned();
    let col = |column: &ColumnSpec| trace.f64s_full(column);
    let (t, x_c, x_r, x) = (col(&t::T)?, col(&t::X_C)?, col(&t::X_R)?, col(&t::X)?);
    let (y, f_aero, bound) = (col(&t::Y)?, col(&t::F_AERO)?, col(&t::BOUND)?);
    // The run's detectors, in the order its scores list them.
    let mut names: Vec<String> = Vec::new();
    for d in scores.strs(&s::DETECTOR)?.into_iter().flatten() {
        if !names.contains(&d) {
            names.push(d);
        }
    }
    let f_hat: Vec<Vec<f64>> = names
        .iter()
        .map(|n| col(&t::F_HAT.of(n)))
        .collect::<Result<_, _>>()?;
    let flags = |column: &ColumnSpec| -> Result<Vec<bool>> {
        Ok(trace
            .bools(column)?
            .into_iter()
            .map(|b| b.unwrap_or(false))
            .collect())
    };
    let alarms: Vec<Vec<bool>> = names
        .iter()
        .map(|n| flags(&t::ALARM.of(n)))
        .collect::<Result<_>>()?;
    let active = flags(&t::FAULT_ACTIVE)?;
    let windows = windows(&t, &active);
    let shades = |label: &str| {
        windows
            .iter()
            .map(|&(from, to)| Shade {
                label: label.into(),
                from,
                to,
            })
            .collect::<Vec<_>>()
    };
    let line = |label: &str, v: &[f64], color| Series::line(label, decimate(&t, v, BUCKETS), color);
    let clipped = |v: &[f64]| v.iter().map(|f| f.clamp(-CLIP, CLIP)).collect::<Vec<_>>();
    let neg_bound: Vec<f64> = bound.iter().map(|b| -b).collect();
    let as_level = |a: &[bool], level: f64| {
        a.iter()
            .map(|&on| if on { level } else { 0.0 })
            .collect::<Vec<_>>()
    };

    let labels: Vec<&str> = names.iter().map(|n| super::label(n)).collect();
    let color = |d: usize| COLORS[d % COLORS.len()];
    // Decisions drawn at heights from 1 down to 0.5, so that coinciding ones stay apart.
    let level = |d: usize| {
        if names.len() < 2 {
            1.0
        } else {
            1.0 - 0.5 * d as f64 / (names.len() - 1) as f64
        }
    };
    let mut estimates: Vec<Series> = (0..names.len())
        .map(|d| line(labels[d], &clipped(&f_hat[d]), color(d)))
        .collect();
    estimates.push(line("bound +-(K_MAX |y| + F_0MAX)", &bound, 7));
    estimates.push(line("", &neg_bound, 7));
    let decisions: Vec<Series> = (0..names.len())
        .map(|d| Series {
            step: true,
            ..line(labels[d], &as_level(&alarms[d], level(d)), color(d))
        })
        .collect();
    let heights: Vec<String> = (0..names.len())
        .map(|d| format!("{} at {}", labels[d], level(d)))
        .collect();

    let figures: [(&str, &str, Plot); 5] = [
        (
            "fig2_command.svg",
            "Figure 2: prescribed position, the command x_c and the prefiltered reference x_r",
            Plot {
                series: vec![line("x_c", &x_c, 6), line("x_r", &x_r, 0)],
                ..Plot::new("Prescribed position", "t (s)", "position (m)")
            },
        ),
        (
            "fig3_position.svg",
            "Figure 3: realised rod position x, and the measurement y; the fault window shaded",
            Plot {
                series: vec![line("y (measured)", &y, 5), line("x", &x, 0)],
                shades: shades("fault engaged"),
                ..Plot::new("Realised position", "t (s)", "position (m)")
            },
        ),
        (
            "fig4_aero.svg",
            "Figure 4: aerodynamic load F_aero on the rod",
            Plot {
                series: vec![line("F_aero", &f_aero, 2)],
                shades: shades("fault engaged"),
                ..Plot::new("Aerodynamic load", "t (s)", "force (N)")
            },
        ),
        (
            "fig5_estimates.svg",
            "Figure 5: estimated load of every detector against the bound +-(K_MAX |y| + F_0MAX); the \
             axis is clipped at +-500 N as in the paper (estimates beyond it are drawn at the edge)",
            Plot {
                series: estimates,
                shades: shades("fault engaged"),
                y_range: Some((-CLIP * 1.05, CLIP * 1.05)),
                ..Plot::new("Estimated load", "t (s)", "force (N)")
            },
        ),
        (
            "fig6_decisions.svg",
            &format!(
                "Figure 6: decisions of every detector at {threshold} (drawn at: {})",
                heights.join(", ")
            ),
            Plot {
                series: decisions,
                shades: shades("fault engaged"),
                y_range: Some((-0.1, 1.35)),
                ..Plot::new("Decision", "t (s)", "alarm (1 = on)")
            },
        ),
    ];

    let mut page = Page::default();
    page.line(format!("# Run {run_id} of campaign `{}`\n", campaign.name));
    page.line(format!(
        "Program {version}; {} plant; {:.0} s sampled every {} s. Regenerate with \
         `{regenerate}`.
",
        campaign.plant.name(),
        t.len() as f64 * campaign.spec.simulation.t_s,
        campaign.spec.simulation.t_s,
    ));
    let scenario = campaign.scenario(run_id);
    let fault = scenario
        .fault
        .map_or_else(|| "none".into(), |f| f.to_string());
    page.line(format!(
        "Scenario: load K_aero = {}, alpha = {}, F_0 = {} N; command A = {} m, P_c = {} s; \
         sensor noise sigma_y = {} m; fault: {fault}.\n",
        scenario.load.k_aero,
        scenario.load.alpha,
        scenario.load.f_0,
        scenario.command.amplitude,
        scenario.command.period,
        scenario.sigma_y
    ));
    if campaign.name == "paper" {
        paper_comparison(
            &mut page,
            &scenario,
            &t,
            &x_c,
            &x_r,
            &f_aero,
            &bound,
            &names
                .iter()
                .zip(&labels)
                .zip(&f_hat)
                .map(|((n, l), f)| (*l, n.as_str(), f))
                .collect::<Vec<_>>(),
            &scores,
        )?;
    }
    page.line("## Scores\n");
    scores_table(&mut page, &scores)?;
    page.line("## Figures\n");
    for (file, caption, plot) in &figures {
        line_plot(&out.join(file), plot).with_context(|| format!("drawing {file}"))?;
        page.figure(file, caption);
    }
    Ok(page.finish())
}

/// Engaged intervals `[from, to)` of a fault flag.
fn windows(t: &[f64], active: &[bool]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &on) in active.iter().enumerate() {
        match (on, start) {
            (true, None) => start = Some(t[i]),
            (false, Some(s)) => {
                out.push((s, t[i]));
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(s), Some(&end)) = (start, t.last()) {
        out.push((s, end));
    }
    out
}

fn scores_table(page: &mut Page, scores: &ResultFile) -> Result<()> {
    let det = scores.strs(&s::DETECTOR)?;
    let (gamma, n_c) = (scores.f64s_full(&s::GAMMA)?, scores.u64s(&s::N_C)?);
    let detected = scores.bools(&s::DETECTED)?;
    let (latency, fall, off) = (
        scores.f64s(&s::LATENCY_S)?,
        scores.f64s(&s::FALL_S)?,
        scores.f64s(&s::OFF_AFTER_RELEASE_S)?,
    );
    let (episodes, fa_time) = (
        scores.u64s(&s::FA_EPISODES)?,
        scores.f64s_full(&s::FA_TIME_S)?,
    );
    let rows: Vec<Vec<String>> = (0..gamma.len())
        .map(|i| {
            vec![
                det[i].clone().unwrap_or_default(),
                format!("{}", gamma[i]),
                n_c[i].to_string(),
                detected[i].map_or(
                    "-".into(),
                    |d| if d { "yes".into() } else { "**no**".into() },
                ),
                fmt(latency[i].map(|l| l * 1e3), 0),
                episodes[i].to_string(),
                format!("{:.3}", fa_time[i]),
                fmt(fall[i], 3),
                fmt(off[i].map(|l| l * 1e3), 0),
            ]
        })
        .collect();
    page.table(
        &[
            "detector",
            "gamma",
            "n_c",
            "detected",
            "latency (ms)",
            "false-alarm episodes",
            "false-alarm time (s)",
            "falls back for good at (s)",
            "off after release (ms)",
        ],
        &rows,
    );
    Ok(())
}

/// The paper's reported results beside this run's (spec section 10).
#[allow(clippy::too_many_arguments, reason = "the columns of one trace")]
fn paper_comparison(
    page: &mut Page,
    scenario: &eha_sim::Scenario,
    t: &[f64],
    x_c: &[f64],
    x_r: &[f64],
    f_aero: &[f64],
    bound: &[f64],
    estimates: &[(&str, &str, &Vec<f64>)],
    scores: &ResultFile,
) -> Result<()> {
    let det = scores.strs(&s::DETECTOR)?;
    let (latency, fall) = (scores.f64s(&s::LATENCY_S)?, scores.f64s(&s::FALL_S)?);
    // The grid's first point of each detector is the paper's threshold in campaigns/paper.toml.
    let first = |name: &str| det.iter().position(|d| d.as_deref() == Some(name));
    page.line("## Comparison with the paper\n");
    page.line(
        "The paper reports, at `gamma = 1`, `n_c = 1`: the decision rises within 150 ms of the jam; \
         it falls back to 0 at about 27.15 s; in the fault-free part the estimate follows F_aero. \
         The README (section *Comparison with the paper*) has more detail.\n",
    );
    let mut rows = Vec::new();
    let (mut held_on, mut fo_peak) = (false, 0.0f64);
    // Fault-free and settled: before the jam, with the reference within 1 mm of the command.
    let settled: Vec<usize> = (0..t.len())
        .filter(|&k| t[k] < 20.0 && (x_c[k] - x_r[k]).abs() < 1e-3)
        .collect();
    for &(label, name, f_hat) in estimates {
        let i = first(name).context("scores lack a detector")?;
        let lat = latency[i];
        let max_err = settled
            .iter()
            .map(|&k| (f_hat[k] - f_aero[k]).abs())
            .fold(0.0, f64::max);
        let peak = (0..t.len())
            .filter(|&k| t[k] < 20.0)
            .map(|k| f_hat[k].abs() / bound[k])
            .fold(0.0, f64::max);
        let verdict = |ok: bool| if ok { "matches" } else { "**differs**" };
        held_on |= fall[i].is_none();
        if name == FO {
            fo_peak = peak;
        }
        rows.push(vec![
            label.to_string(),
            format!(
                "{} ms ({})",
                fmt(lat.map(|l| l * 1e3), 0),
                verdict(lat.is_some_and(|l| l <= 0.150))
            ),
            match fall[i] {
                Some(f) => format!("{f:.2} s ({})", verdict((f - 27.15).abs() <= 0.5)),
                None => "still on at release (**differs**)".into(),
            },
            format!(
                "settled error up to {max_err:.1} N; peak {peak:.2} x bound before the jam ({})",
                verdict(peak < 1.0)
            ),
        ]);
    }
    page.table(
        &[
            "detector",
            "rise after the jam (paper: <= 150 ms)",
            "falls back (paper: ~27.15 s)",
            "fault-free estimate (paper: follows F_aero)",
        ],
        &rows,
    );
    page.line("Why they differ:\n");
    let vibration = match scenario.fault.map(|f| f.kind) {
        Some(eha_plant::FaultKind::Jam { vibration, .. }) => vibration,
        _ => 0.0,
    };
    if held_on && vibration > 0.0 {
        page.line(format!(
            "- The jam vibration ({vibration} m) is modelled as the spec says, uniform white noise on \
             every 1 ms sample: it puts tens to hundreds of newtons of noise on the estimates against \
             a 100 N bound, so a decision that is still on at the release could not fall back \
             while the rod was jammed. The paper's vibration was evidently gentler; \
             `campaigns/paper-novibration.toml` is this run without it (the README's *Comparison \
             with the paper* gives when each decision then falls back)."
        ));
    }
    if fo_peak > 1.0 {
        page.line(format!(
            "- The first-order generator low-pass filters `y - u`, exact only in steady state: during \
             each command step it reads the loop's tracking lag as load, up to {fo_peak:.0} times the \
             bound before the jam, hence its false alarms."
        ));
    }
    page.line(
        "- They rise inside the paper's 150 ms because the jam at 20 s coincides with the \
         command's step to 0.2 m: the load builds at once. A filter of higher order rises later \
         (the full-order generators' `M(s)` is of order `rho`, 4 on the full linearisation).\n",
    );
    Ok(())
}
