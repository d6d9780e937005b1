//! A user detector given the first-order generator's matrices scores exactly like the
//! built-in one, run for run, on mixed campaigns: every fault kind, noise, plant uncertainty,
//! through both the per-run loop and the SIMD lanes.

use std::fmt::Write;
use std::path::Path;

use eha_campaign::{Campaign, RunRecord, execute};

/// `file`'s campaign, scoring the built-in `fo` and `mine`, a discrete user detector written
/// out from the built-in's own matrices (TOML floats round-trip exactly). The file's
/// `[detectors]` tables are replaced by one at the end, with the built-ins' default design
/// settings.
fn with_fo_as_user(file: &str, runs: u64) -> Campaign {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut kept = String::new();
    let mut in_detectors = false;
    for line in text.lines() {
        if line.starts_with('[') {
            in_detectors = line.starts_with("[detectors");
        }
        if !in_detectors {
            writeln!(kept, "{line}").unwrap();
        }
    }
    let only_fo = format!("{kept}\n[detectors]\nbuiltin = [\"fo\"]\n");
    let base = Campaign::parse(&only_fo, &path).unwrap();
    let fo = base.detectors().unwrap().list[0].1.state_space();
    let rows = |m: &eha_detect::DMatrix<f64>| {
        let rows: Vec<String> = (0..m.nrows())
            .map(|r| {
                let cells: Vec<String> =
                    (0..m.ncols()).map(|j| format!("{:?}", m[(r, j)])).collect();
                format!("[{}]", cells.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let mut mine = format!("{only_fo}\n[detectors.mine]\ntime = \"discrete\"\n");
    for (key, m) in [("a", &fo.a), ("b", &fo.b), ("c", &fo.c), ("d", &fo.d)] {
        writeln!(mine, "{key} = {}", rows(m)).unwrap();
    }
    Campaign::parse(&mine, &path)
        .unwrap()
        .with_runs(runs)
        .unwrap()
}

fn run(campaign: &Campaign) -> Vec<RunRecord> {
    let detectors = campaign.detectors().unwrap();
    assert_eq!(detectors.names(), ["fo", "mine"]);
    let mut records = Vec::new();
    execute(campaign, &detectors, 0..campaign.runs, 64, |chunk| {
        records.extend_from_slice(chunk);
        Ok::<_, ()>(())
    })
    .unwrap();
    records
}

fn assert_same_scores(file: &str, runs: u64) {
    let records = run(&with_fo_as_user(file, runs));
    let (mut faults, mut alarms) = (0, 0);
    for r in &records {
        let [fo, mine] = &r.outcome.detectors[..] else {
            panic!("two detectors")
        };
        assert_eq!(fo.peak_ratio, mine.peak_ratio, "{file} run {}", r.run_id);
        assert_eq!(fo.scores, mine.scores, "{file} run {}", r.run_id);
        assert_eq!(fo.fa_gammas, mine.fa_gammas, "{file} run {}", r.run_id);
        faults += usize::from(r.outcome.engaged.is_some());
        alarms += fo.fa_gammas.iter().filter(|g| g.is_some()).count();
    }
    // The comparison means something: faults engaged and false alarms were raised.
    assert!(
        faults > 0 && alarms > 0,
        "{file}: {faults} faults, {alarms} alarms"
    );
}

#[test]
fn a_user_detector_with_the_first_order_matrices_scores_like_the_builtin_per_run() {
    // Plant uncertainty, every fault kind, alpha = 1: the per-run loop and the lanes both.
    assert_same_scores("examples/user-detector/campaign.toml", 48);
}

#[test]
fn a_user_detector_with_the_first_order_matrices_scores_like_the_builtin_in_the_lanes() {
    assert_same_scores("campaigns/bench.toml", 96);
}
