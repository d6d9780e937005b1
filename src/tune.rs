//! `tune`: the smallest threshold per detector that meets a false-alarm target.

use std::path::Path;

use anyhow::{Context, Result, bail};
use eha_store::{ColumnData, Table};

/// One summary row as `tune` needs it.
#[derive(Clone, Debug)]
struct Point {
    detector: String,
    gamma: f64,
    n_c: u32,
    runs: u64,
    fa_hi: Option<f64>,
    md: Option<(f64, f64, f64)>,
    latency: [Option<f64>; 3],
}

pub fn tune(dir: &Path, max_false_alarm: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&max_false_alarm) {
        bail!("--max-false-alarm {max_false_alarm}: a probability, allowed 0 to 1");
    }
    let path = dir.join("summary.parquet");
    let (table, _) = eha_store::read_parquet(&path)
        .with_context(|| format!("{} is not a campaign output folder", dir.display()))?;
    let points = read_points(&table).with_context(|| format!("reading {}", path.display()))?;
    let mut detectors: Vec<&str> = points.iter().map(|p| p.detector.as_str()).collect();
    detectors.dedup();

    println!("target: upper 95 % bound of P(false alarm) <= {max_false_alarm}");
    for det in detectors {
        let of_det: Vec<&Point> = points.iter().filter(|p| p.detector == det).collect();
        match choose(&of_det, max_false_alarm) {
            Some(best) => {
                let ms =
                    |v: Option<f64>| v.map_or_else(|| "-".into(), |v| format!("{:.0} ms", v * 1e3));
                let md = best.md.map_or_else(
                    || "- (no fault runs)".into(),
                    |(p, lo, hi)| format!("{p:.4} [{lo:.4}, {hi:.4}]"),
                );
                println!(
                    "{det}: gamma = {}, n_c = {} (P(false alarm) <= {:.4}); P(missed) = {md}; \
                     latency p50 {}, p95 {}, p99 {}",
                    best.gamma,
                    best.n_c,
                    best.fa_hi.unwrap_or(f64::NAN),
                    ms(best.latency[0]),
                    ms(best.latency[1]),
                    ms(best.latency[2]),
                );
            }
            None => {
                let closest = of_det
                    .iter()
                    .filter_map(|p| p.fa_hi.map(|h| (h, p)))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                let hint = closest.map_or_else(String::new, |(h, p)| {
                    format!(
                        "; the lowest bound is {h:.4} at gamma = {}, n_c = {}",
                        p.gamma, p.n_c
                    )
                });
                println!("{det}: no threshold on the grid meets the target{hint}");
                if let Some(runs) = of_det.first().map(|p| p.runs) {
                    let (_, _, floor) = eha_campaign::wilson95(0, runs).unwrap_or((0.0, 0.0, 1.0));
                    if floor > max_false_alarm {
                        // Zero false alarms in n runs bound the probability by z^2 / (n + z^2).
                        let z2 = 1.959_963_984_540_054_f64.powi(2);
                        let needed = (z2 * (1.0 - max_false_alarm) / max_false_alarm).ceil();
                        println!(
                            "{det}: with {runs} runs even zero false alarms only show P <= {floor:.4}; \
                             about {needed} runs could show P <= {max_false_alarm}"
                        );
                    }
                }
            }
        }
    }
    Ok(())
}

/// For each confirmation count the smallest gamma that meets the target; of those, the one
/// missing fewest faults, then the fastest (p95), then the smallest gamma.
fn choose<'a>(points: &[&'a Point], target: f64) -> Option<&'a Point> {
    let mut counts: Vec<u32> = points.iter().map(|p| p.n_c).collect();
    counts.sort_unstable();
    counts.dedup();
    let key = |p: &Point| {
        (
            p.md.map_or(0.0, |m| m.0),
            p.latency[1].unwrap_or(f64::INFINITY),
            p.gamma,
        )
    };
    counts
        .into_iter()
        .filter_map(|n_c| {
            points
                .iter()
                .filter(|p| p.n_c == n_c && p.fa_hi.is_some_and(|h| h <= target))
                .min_by(|a, b| a.gamma.total_cmp(&b.gamma))
                .copied()
        })
        .min_by(|a, b| {
            let (ka, kb) = (key(a), key(b));
            ka.0.total_cmp(&kb.0)
                .then(ka.1.total_cmp(&kb.1))
                .then(ka.2.total_cmp(&kb.2))
        })
}

fn read_points(table: &Table) -> Result<Vec<Point>> {
    let col = |name: &str| {
        table
            .column(name)
            .map(|c| &c.data)
            .with_context(|| format!("no column `{name}`"))
    };
    let f64s = |name: &str| -> Result<Vec<Option<f64>>> {
        match col(name)? {
            ColumnData::F64(v) => Ok(v.iter().copied().map(Some).collect()),
            ColumnData::OptF64(v) => Ok(v.clone()),
            other => bail!("column `{name}` holds {}, not f64", other.type_name()),
        }
    };
    let ColumnData::Str(detector) = col("detector")? else {
        bail!("column `detector` is not text")
    };
    let ColumnData::U32(n_c) = col("n_c")? else {
        bail!("column `n_c` is not u32")
    };
    let ColumnData::U64(runs) = col("runs")? else {
        bail!("column `runs` is not u64")
    };
    let (gamma, fa_hi) = (f64s("gamma")?, f64s("fa_hi")?);
    let (md, md_lo, md_hi) = (f64s("md_prob")?, f64s("md_lo")?, f64s("md_hi")?);
    let (p50, p95, p99) = (f64s("lat_p50")?, f64s("lat_p95")?, f64s("lat_p99")?);
    Ok((0..detector.len())
        .map(|i| Point {
            detector: detector[i].clone(),
            gamma: gamma[i].unwrap_or(f64::NAN),
            n_c: n_c[i],
            runs: runs[i],
            fa_hi: fa_hi[i],
            md: md[i]
                .zip(md_lo[i])
                .zip(md_hi[i])
                .map(|((p, lo), hi)| (p, lo, hi)),
            latency: [p50[i], p95[i], p99[i]],
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(gamma: f64, n_c: u32, fa_hi: f64, md: f64, p95: f64) -> Point {
        Point {
            detector: "pi".into(),
            gamma,
            n_c,
            runs: 100,
            fa_hi: Some(fa_hi),
            md: Some((md, md, md)),
            latency: [None, Some(p95), None],
        }
    }

    #[test]
    fn picks_the_smallest_gamma_per_n_c_then_the_fewest_misses() {
        let pts = [
            point(1.0, 1, 0.20, 0.00, 0.01),
            point(2.0, 1, 0.04, 0.10, 0.02),
            point(3.0, 1, 0.01, 0.30, 0.03),
            point(1.0, 10, 0.08, 0.02, 0.03),
            point(1.5, 10, 0.03, 0.05, 0.04),
        ];
        let refs: Vec<&Point> = pts.iter().collect();
        let best = choose(&refs, 0.05).unwrap();
        assert_eq!(
            (best.gamma, best.n_c),
            (1.5, 10),
            "md 0.05 beats md 0.10 at n_c = 1"
        );
        let best = choose(&refs, 0.035).unwrap();
        assert_eq!((best.gamma, best.n_c), (1.5, 10));
        assert!(choose(&refs, 0.001).is_none());
    }
}
