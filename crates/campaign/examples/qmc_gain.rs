//! What quasi-random sampling (`sampling = "sobol"`) gains over random sampling on a
//! campaign's own estimates, for the same run count: each sampling runs the campaign under
//! `R` seeds (independent replicates: independent draws, or independent scrambles of the Sobol
//! sequence), and the spread of each estimate over the replicates is its standard error.
//!
//! ```sh
//! cargo run --release -p eha-campaign --example qmc_gain -- CAMPAIGN.toml \
//!     [--runs N] [--seeds R] [--detector NAME] [--gamma G] [--fault KIND]
//! ```
//!
//! Defaults: 1024 runs (a power of two, where a Sobol net is complete), 10 seeds, the
//! campaign's first detector, `gamma = 1`, jams. The estimates: the mean fault-free peak
//! ratio (smooth in the parameters), the false-alarm probability at (`gamma`, `n_c = 1`) and
//! the missed-detection probability of the fault kind at the same threshold (indicators:
//! a discontinuous function of the parameters, where QMC gains least). Printed per estimate:
//! the mean over seeds, the standard error of one campaign under each sampling, their ratio,
//! and the run count random sampling would need for the Sobol campaign's standard error
//! (`N (se_random / se_sobol)^2`). The sensor noise is random under both samplings, so an
//! estimate the noise drives gains little.

use std::path::Path;

use eha_campaign::{Campaign, RunRecord, Sampling, execute};
use eha_plant::FaultKind;

struct Args {
    file: String,
    runs: u64,
    seeds: u64,
    detector: Option<String>,
    gamma: f64,
    fault: String,
}

fn args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut a = Args {
        file: String::new(),
        runs: 1024,
        seeds: 10,
        detector: None,
        gamma: 1.0,
        fault: "jam".into(),
    };
    while let Some(x) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match x.as_str() {
            "--runs" => {
                a.runs = value("--runs")?
                    .parse()
                    .map_err(|e| format!("--runs: {e}"))?
            }
            "--seeds" => {
                a.seeds = value("--seeds")?
                    .parse()
                    .map_err(|e| format!("--seeds: {e}"))?
            }
            "--detector" => a.detector = Some(value("--detector")?),
            "--gamma" => {
                a.gamma = value("--gamma")?
                    .parse()
                    .map_err(|e| format!("--gamma: {e}"))?
            }
            "--fault" => a.fault = value("--fault")?,
            f if f.starts_with("--") => return Err(format!("unknown option {f}")),
            f => a.file = f.to_owned(),
        }
    }
    if a.file.is_empty() {
        return Err("give a campaign file".into());
    }
    if a.seeds < 2 || a.runs == 0 {
        return Err("--seeds must be at least 2 and --runs at least 1".into());
    }
    Ok(a)
}

/// One campaign's estimates: (mean fault-free peak ratio, P(FA), P(MD)).
fn estimates(records: &[RunRecord], detector: usize, score: usize, fault: &str) -> [f64; 3] {
    let (mut peaks, mut fa, mut healthy, mut missed, mut engaged) = (0.0, 0u64, 0u64, 0u64, 0u64);
    for r in records {
        let d = &r.outcome.detectors[detector];
        match &r.scenario.fault {
            None => {
                healthy += 1;
                peaks += d.peak_ratio.unwrap_or(0.0);
                fa += u64::from(d.scores[score].false_alarm);
            }
            Some(f) => {
                let kind = match f.kind {
                    FaultKind::Jam { .. } => "jam",
                    FaultKind::Friction { .. } => "friction",
                    FaultKind::Force { .. } => "force",
                };
                if kind == fault && r.outcome.engaged.is_some() {
                    engaged += 1;
                    missed += u64::from(d.scores[score].detected == Some(false));
                }
            }
        }
    }
    let share = |k: u64, n: u64| {
        if n == 0 {
            f64::NAN
        } else {
            k as f64 / n as f64
        }
    };
    [
        peaks / healthy.max(1) as f64,
        share(fa, healthy),
        share(missed, engaged),
    ]
}

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("qmc_gain: {e}");
            std::process::exit(2);
        }
    };
    let base = match Campaign::load(Path::new(&a.file)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("qmc_gain: {e}");
            std::process::exit(2);
        }
    };
    let detectors = base.detectors().expect("the campaign resolved");
    let names = detectors.names();
    let detector = match &a.detector {
        None => 0,
        Some(d) => names
            .iter()
            .position(|n| n.as_str() == d)
            .unwrap_or_else(|| {
                eprintln!("qmc_gain: no detector {d}");
                std::process::exit(2)
            }),
    };
    let mut spec = base.spec.clone();
    spec.decision.gammas = vec![a.gamma];
    spec.decision.confirmations = vec![1];
    spec.stop = None;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    for sampling in [Sampling::Random, Sampling::Sobol] {
        let mut per_seed = Vec::new();
        for s in 0..a.seeds {
            let mut spec = spec.clone();
            spec.sampling = sampling;
            spec.seed = base.seed.wrapping_add(s);
            spec.runs = a.runs;
            let c = Campaign::resolve(spec, &base.source).expect("a changed seed still resolves");
            let mut records = Vec::new();
            execute(&c, &detectors, 0..a.runs, 1024, |chunk: &[RunRecord]| {
                records.extend_from_slice(chunk);
                Ok::<(), ()>(())
            })
            .expect("the sink never fails");
            per_seed.push(estimates(&records, detector, 0, &a.fault));
        }
        rows.push(per_seed);
    }
    println!(
        "{}: {} runs per campaign, {} seeds per sampling, detector {}, gamma {}, n_c 1, fault {} \
         ({:.0} s)",
        a.file,
        a.runs,
        a.seeds,
        names[detector].as_str(),
        a.gamma,
        a.fault,
        started.elapsed().as_secs_f64()
    );
    println!(
        "{:<28} {:>12} {:>12} {:>12} {:>12} {:>8} {:>14}",
        "estimate", "mean random", "mean sobol", "se random", "se sobol", "ratio", "random runs"
    );
    let labels = [
        "mean fault-free peak ratio",
        "P(false alarm)",
        "P(missed detection)",
    ];
    for (k, label) in labels.iter().enumerate() {
        let col = |i: usize| rows[i].iter().map(|e| e[k]).collect::<Vec<_>>();
        let ((mr, sr), (ms, ss)) = (mean_sd(&col(0)), mean_sd(&col(1)));
        let ratio = sr / ss;
        println!(
            "{label:<28} {mr:>12.5} {ms:>12.5} {sr:>12.3e} {ss:>12.3e} {ratio:>8.2} {:>14.0}",
            a.runs as f64 * ratio * ratio
        );
    }
}
