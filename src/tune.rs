//! `tune`: the smallest threshold per detector that meets a false-alarm target: the grid's
//! best point, and per confirmation count the smallest gamma between grid points, exactly.
//!
//! Each run records per detector and `n_c` its false-alarm gamma (`fa_gamma_n<n_c>_<det>` in
//! `runs.parquet`): it has a false alarm at every gamma up to it and at none above. So the
//! number of runs with a false alarm at `gamma` is the number whose value is `gamma` or
//! more, a step function that drops just above each value; the bound of the false-alarm
//! probability grows with that number, so the smallest gamma that meets the target is the
//! float just above the `(k + 1)`-th largest value, `k` the most false-alarm runs whose
//! bound meets it. That answer is exact for the runs at hand (the next float below it fails),
//! within the grid's range, where the values are known.

use std::path::Path;

use anyhow::{Context, Result, bail};
use eha_campaign::{
    Decision, PER_HOUR_ASSUMPTION, SummaryRow, choose_threshold, per_hour_from_per_run,
    per_run_from_per_hour, runs_to_show_zero, wilson95,
};

use eha_results::schema::runs as r;
use eha_results::{ResultFile, read_summary};

/// Where the bounds come from. A fixed-count campaign's runs are one look: Wilson 95 %
/// intervals, as in `summary.parquet`. A campaign its stopping rule stopped (`stop.toml`)
/// chose its run count from what its looks saw: the rule's own intervals
/// ([`Decision::interval`]), for every threshold.
#[derive(Clone, Copy, Debug)]
enum Bounds<'a> {
    Wilson,
    Stopped(&'a Decision),
}

impl Bounds<'_> {
    /// The estimate and two-sided interval of `k` events in `n` runs.
    fn of(self, k: u64, n: u64) -> Option<(f64, f64, f64)> {
        match self {
            Bounds::Wilson => wilson95(k, n),
            Bounds::Stopped(decision) => decision.interval(k, n),
        }
    }

    /// The upper bound of `k` events in `n` runs (NaN for no runs).
    fn upper(self, k: u64, n: u64) -> f64 {
        self.of(k, n).map_or(f64::NAN, |b| b.2)
    }
}

/// A false-alarm target: a probability per run, or a rate per fault-free flight hour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    PerRun(f64),
    PerHour(f64),
}

pub fn tune(dir: &Path, target: Target, only: Option<&str>) -> Result<()> {
    match target {
        Target::PerRun(p) if !(0.0..=1.0).contains(&p) => {
            bail!("--max-false-alarm {p}: a probability, allowed 0 to 1")
        }
        Target::PerHour(r) if !(r.is_finite() && r > 0.0) => {
            bail!("--max-false-alarm-per-hour {r}: a rate per hour, allowed above 0")
        }
        _ => {}
    }
    let folder = crate::results_folder(dir)?;
    let path = folder.join("summary.parquet");
    let mut rows = read_summary(&path)
        .with_context(|| format!("{} is not a campaign output folder", dir.display()))?;
    // A quasi-random campaign's runs are not independent: its bounds are not its uncertainty.
    // (A folder without campaign.toml, or with one this program cannot read, gets no note.)
    let sobol = eha_campaign::Campaign::load(&folder.join("campaign.toml"))
        .is_ok_and(|c| !c.spec.sampling.is_random());
    if sobol {
        println!("note: {}", eha_campaign::SOBOL_INTERVALS);
    }
    let decision = eha_results::read_decision(&folder)?;
    let bounds = match &decision {
        None => Bounds::Wilson,
        Some(decision) => {
            println!(
                "this campaign's {}: every bound below is one of them (a single look's 95 % \
                 interval would not hold there)",
                decision.claims_basis()
            );
            decision.claim(&mut rows);
            Bounds::Stopped(decision)
        }
    };
    let (max_false_alarm, hours) = match target {
        Target::PerRun(p) => (p, None),
        Target::PerHour(r) => {
            let hours = hours_per_run(&rows)?;
            let p = per_run_from_per_hour(r, hours);
            println!(
                "target: {r} false alarms per fault-free flight hour; at {hours:.4} fault-free \
                 hours per counted run that is P(false alarm) per run <= {p:.4e} \
                 (1 - exp(-R t); assumes {PER_HOUR_ASSUMPTION})"
            );
            (p, Some(hours))
        }
    };
    let runs = ResultFile::read(&folder.join("runs.parquet"))
        .with_context(|| format!("{} is not a campaign output folder", dir.display()))?;
    // The detectors in the summary's order (the campaign's), whatever their names.
    let mut detectors: Vec<&str> = Vec::new();
    for r in &rows {
        if !detectors.contains(&r.detector.as_str()) {
            detectors.push(r.detector.as_str());
        }
    }
    if let Some(name) = only {
        if !detectors.contains(&name) {
            bail!(
                "--detector {name}: not in these results (detectors: {})",
                detectors.join(", ")
            );
        }
        detectors.retain(|d| *d == name);
    }
    match bounds {
        Bounds::Wilson => {
            println!("target: upper 95 % bound of P(false alarm) <= {max_false_alarm}")
        }
        Bounds::Stopped(decision) => println!(
            "target: upper bound of P(false alarm) at confidence {:.4} <= {max_false_alarm}",
            decision.confidence
        ),
    }
    for det in detectors {
        let of_det: Vec<&SummaryRow> = rows.iter().filter(|r| r.detector == det).collect();
        match choose_threshold(&rows, det, max_false_alarm) {
            Some(best) => {
                println!("{det}: {} on the grid", describe(best));
                if let (Some(hours), Some((_, _, hi))) = (hours, best.fa) {
                    println!(
                        "{det}: that bound is {:.3e} false alarms per fault-free hour",
                        per_hour_from_per_run(hi, hours)
                    );
                }
            }
            None => no_threshold(det, &of_det, max_false_alarm, bounds),
        }
        let mut counts: Vec<u32> = of_det.iter().map(|r| r.n_c).collect();
        counts.sort_unstable();
        counts.dedup();
        for n_c in counts {
            let on_grid: Vec<&SummaryRow> =
                of_det.iter().copied().filter(|r| r.n_c == n_c).collect();
            let line = between_points(&runs, det, n_c, &on_grid, max_false_alarm, bounds)?;
            println!("{det}, n_c = {n_c}: {line}");
        }
    }
    Ok(())
}

/// Mean fault-free hours per counted run, the `t` of the per-hour conversion.
fn hours_per_run(rows: &[SummaryRow]) -> Result<f64> {
    let first = rows.first().context("summary.parquet has no rows")?;
    if first.runs == 0 || first.healthy_hours <= 0.0 {
        bail!("no fault-free time in these results: a rate per hour cannot be judged");
    }
    Ok(first.healthy_hours / first.runs as f64)
}

/// The smallest gamma at `n_c` that meets the target, from the runs' false-alarm gammas,
/// checked against the grid's counts (`on_grid`, that detector's rows at `n_c`).
fn between_points(
    runs: &ResultFile,
    det: &str,
    n_c: u32,
    on_grid: &[&SummaryRow],
    max_false_alarm: f64,
    bounds: Bounds,
) -> Result<String> {
    let column = r::FA_GAMMA.of(det, n_c);
    let Ok(values) = runs.f64s(&column) else {
        return Ok(format!(
            "no `{}` column (results written before it existed): the grid's points only",
            column.name()
        ));
    };
    let diverged = runs.bools(&r::DIVERGED)?;
    // Counted runs (not diverged) with a false alarm at the grid's lowest gamma or above.
    let mut fa: Vec<f64> = values
        .iter()
        .zip(&diverged)
        .filter(|(_, d)| **d == Some(false))
        .filter_map(|(v, _)| *v)
        .collect();
    fa.sort_by(|a, b| b.total_cmp(a));
    let n = diverged.iter().filter(|d| **d == Some(false)).count() as u64;
    let runs_with = |gamma: f64| fa.iter().take_while(|&&v| v >= gamma).count() as u64;
    for row in on_grid {
        if runs_with(row.gamma) != row.fa_runs {
            bail!(
                "`{}` says {} runs alarm falsely at gamma = {}, n_c = {n_c}; summary.parquet \
                 says {}: the folder's files disagree",
                column.name(),
                runs_with(row.gamma),
                row.gamma,
                row.fa_runs
            );
        }
    }
    let (lowest, highest) = on_grid
        .iter()
        .map(|r| r.gamma)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), g| {
            (lo.min(g), hi.max(g))
        });
    let meets = |k: u64| bounds.of(k, n).is_some_and(|w| w.2 <= max_false_alarm);
    if !meets(0) {
        return Ok("no gamma meets the target with these runs (see above)".into());
    }
    // The most runs with a false alarm whose bound meets the target.
    let allowed = (0..n).take_while(|&k| meets(k + 1)).count();
    let Some(&next) = fa.get(allowed) else {
        return Ok(format!(
            "every gamma from the grid's lowest, {lowest}, up meets it ({} of {n} runs alarm \
             falsely there, {allowed} allowed); below it the runs were not resolved",
            fa.len()
        ));
    };
    if next >= highest {
        return Ok(format!(
            "no gamma up to the grid's highest, {highest}, meets it ({} runs alarm falsely \
             there, {allowed} allowed)",
            runs_with(highest)
        ));
    }
    let gamma = f64::from_bits(next.to_bits() + 1);
    let bound = |g: f64| bounds.upper(runs_with(g), n);
    Ok(format!(
        "smallest gamma {gamma}, exact for these {n} runs ({} of them alarm falsely at it, \
         P(false alarm) <= {:.4}; at the float below it {} do, <= {:.4}); {} rounded up to 4 \
         digits (at most 0.1 % above)",
        runs_with(gamma),
        bound(gamma),
        runs_with(next),
        bound(next),
        round_up(gamma)
    ))
}

/// `x > 0` rounded up to 4 significant digits, as text: at least `x`, less than 0.1 % above.
fn round_up(x: f64) -> String {
    let digits = 3 - x.log10().floor() as i32;
    let scale = 10f64.powi(digits);
    let mut up = (x * scale).ceil();
    while up / scale < x {
        up += 1.0;
    }
    format!("{:.*}", digits.max(0) as usize, up / scale)
}

/// One line about a threshold: where it is, what it costs.
pub fn describe(row: &SummaryRow) -> String {
    format!("gamma = {}, n_c = {} ({})", row.gamma, row.n_c, costs(row))
}

/// What a threshold costs: its false-alarm bound, missed detections and latency.
pub fn costs(row: &SummaryRow) -> String {
    let ms = |v: f64| format!("{:.0} ms", v * 1e3);
    let md = row.md.map_or_else(
        || "- (no fault runs)".into(),
        |(p, lo, hi)| format!("{p:.4} [{lo:.4}, {hi:.4}]"),
    );
    let latency = row.latency.map_or_else(
        || "no detection".into(),
        |l| {
            format!(
                "latency p50 {}, p95 {}, p99 {}",
                ms(l[0]),
                ms(l[1]),
                ms(l[2])
            )
        },
    );
    let fa_hi = row.fa.map_or(f64::NAN, |f| f.2);
    format!("P(false alarm) <= {fa_hi:.4}; P(missed) = {md}; {latency}")
}

fn no_threshold(det: &str, rows: &[&SummaryRow], max_false_alarm: f64, bounds: Bounds) {
    let closest = rows
        .iter()
        .filter_map(|r| r.fa.map(|f| (f.2, r)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let hint = closest.map_or_else(String::new, |(h, r)| {
        format!(
            "; the lowest bound is {h:.4} at gamma = {}, n_c = {}",
            r.gamma, r.n_c
        )
    });
    println!("{}: no threshold on the grid meets the target{hint}", det);
    let runs = rows[0].runs;
    let floor = bounds.of(0, runs).map_or(1.0, |w| w.2);
    if floor > max_false_alarm {
        // The count one look needs; a stopping rule's correction asks for more.
        let more = match bounds {
            Bounds::Wilson => format!(
                "; about {} runs could show P <= {max_false_alarm}",
                runs_to_show_zero(max_false_alarm)
            ),
            Bounds::Stopped(_) => String::new(),
        };
        println!("{det}: with {runs} runs even zero false alarms only show P <= {floor:.4}{more}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eha_store::Table;

    /// Ten counted runs (and a diverged one) with their false-alarm gammas at `n_c = 1`, and
    /// the grid's rows at gammas 1, 1.5 and 2 with the counts those values give.
    fn fixture(fa_runs_at_1_5: u64) -> (ResultFile, Vec<SummaryRow>) {
        let values = [
            None,
            None,
            None,
            None,
            None,
            Some(1.2),
            Some(1.3),
            Some(1.5),
            Some(2.0),
            Some(1.25),
            Some(1.9),
        ];
        let table = Table {
            columns: vec![
                r::DIVERGED.column((0..11).map(|i| i == 10).collect::<Vec<_>>()),
                r::FA_GAMMA.of("pi", 1).column(values.to_vec()),
            ],
        };
        let runs = ResultFile::from_table(table, Path::new("runs.parquet"));
        let row = |gamma: f64, fa_runs: u64| SummaryRow {
            detector: eha_sim::DetectorName::new("pi").unwrap(),
            gamma,
            n_c: 1,
            runs: 10,
            fault_runs: 0,
            diverged: 1,
            fa_runs,
            fa: wilson95(fa_runs, 10),
            missed: 0,
            md: None,
            latency: None,
            fa_episodes: fa_runs,
            healthy_hours: 1.0,
        };
        (
            runs,
            vec![row(1.0, 5), row(1.5, fa_runs_at_1_5), row(2.0, 1)],
        )
    }

    #[test]
    fn the_smallest_gamma_is_just_above_the_first_value_too_many() {
        let (runs, rows) = fixture(2);
        let rows: Vec<&SummaryRow> = rows.iter().collect();
        // Wilson's upper bound for 10 runs: 0.28 at none, 0.40 at one, 0.51 at two.
        let line = between_points(&runs, "pi", 1, &rows, 0.45, Bounds::Wilson).unwrap();
        assert!(
            line.starts_with(
                "smallest gamma 1.5000000000000002, exact for these 10 runs (1 of them alarm"
            ),
            "{line}"
        );
        assert!(line.contains("1.501 rounded up"), "{line}");
        // No false alarm allowed: the run at the grid's highest gamma (or above) fails it.
        let line = between_points(&runs, "pi", 1, &rows, 0.3, Bounds::Wilson).unwrap();
        assert!(
            line.starts_with("no gamma up to the grid's highest, 2,"),
            "{line}"
        );
        let line = between_points(&runs, "pi", 1, &rows, 0.9, Bounds::Wilson).unwrap();
        assert!(
            line.starts_with("every gamma from the grid's lowest"),
            "{line}"
        );
        assert!(
            between_points(&runs, "pi", 5, &rows, 0.45, Bounds::Wilson)
                .unwrap()
                .starts_with("no `fa_gamma_n5_pi` column")
        );
    }

    /// A stopped campaign's bounds are the stopping rule's Clopper-Pearson ones: wider than
    /// Wilson's 95 %, so fewer false alarms are allowed and the answer moves up.
    #[test]
    fn a_stopped_campaigns_answer_takes_the_rules_intervals() {
        let (runs, rows) = fixture(2);
        let rows: Vec<&SummaryRow> = rows.iter().collect();
        // A rule with three planned looks (4, 8, 10 runs) that stopped at its last.
        let rule = eha_campaign::StopRule {
            detector: eha_sim::DetectorName::new("pi").unwrap(),
            gamma: 1.5,
            n_c: 1,
            question: eha_campaign::Question::RelativeWidth(0.01),
            first_look: 4,
        };
        let tally = |runs| eha_campaign::Tally {
            runs,
            counted: runs,
            false_alarms: runs / 5,
        };
        let decision = rule.decision(10, rule.looks_made(10, 10, tally)).unwrap();
        let confidence = 1.0 - 0.05 / 3.0;
        assert_eq!(decision.confidence, confidence);
        let stopped = Bounds::Stopped(&decision);
        let cp = |k: u64| eha_campaign::clopper_pearson(k, 10, confidence).unwrap().2;
        // The false-alarm gammas of the counted runs (not the diverged one), largest first.
        let values: [f64; 5] = [2.0, 1.5, 1.3, 1.25, 1.2];
        for target in [0.45, 0.6, 0.75] {
            let allowed = (0..10).take_while(|&k| cp(k + 1) <= target).count();
            let wilson = (0..10)
                .take_while(|&k| wilson95(k + 1, 10).unwrap().2 <= target)
                .count();
            assert!(allowed < wilson, "at {target}: the correction allows fewer");
            let line = between_points(&runs, "pi", 1, &rows, target, stopped).unwrap();
            if values[allowed] >= 2.0 {
                assert!(
                    line.starts_with("no gamma up to the grid's highest"),
                    "{line}"
                );
                continue;
            }
            let gamma = f64::from_bits(values[allowed].to_bits() + 1);
            let expected = format!(
                "smallest gamma {gamma}, exact for these 10 runs ({allowed} of them alarm \
                 falsely at it, P(false alarm) <= {:.4};",
                cp(allowed as u64)
            );
            assert!(line.starts_with(&expected), "{line}\nnot\n{expected}");
        }
    }

    #[test]
    fn files_that_disagree_are_refused() {
        let (runs, rows) = fixture(3);
        let rows: Vec<&SummaryRow> = rows.iter().collect();
        let err = between_points(&runs, "pi", 1, &rows, 0.45, Bounds::Wilson).unwrap_err();
        assert!(err.to_string().contains("disagree"), "{err}");
    }

    #[test]
    fn rounding_up_stays_within_a_thousandth() {
        for x in [1.5000000000000002, 97.42141921793912, 0.5004, 123456.7, 1.0] {
            let up: f64 = round_up(x).parse().unwrap();
            assert!(up >= x && up <= x * 1.001, "{x} {up}");
        }
        assert_eq!(round_up(1.0), "1.000");
        assert_eq!(round_up(1.5000000000000002), "1.501");
    }
}
