//! `eha-mc rare`: its files, their consistency, thread independence, and bad input refused
//! without leaving anything behind.

mod common;

use std::path::Path;

use common::{eha_mc, ok, refused};
use eha_store::{ColumnData, read_parquet};

/// Short fault-free-capable runs where the PI observer's peak ratio spreads around 1.
const CAMPAIGN: &str = r#"
name = "rare-small"
seed = 5
runs = 10
duration_s = 3.0
[load]
k_aero = { dist = "uniform", min = 2.0, max = 5.0 }
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[command]
amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
period = 2.0
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[truth]
m = { dist = "uniform", min = 90.0, max = 110.0 }
[fault.mix]
none = 1.0
jam = 1.0
"#;

fn write_campaign(dir: &Path, text: &str) -> String {
    let path = dir.join("rare.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

fn rare(campaign: &str, out: &Path, extra: &[&str], threads: usize) -> std::process::Output {
    let mut args = vec![
        "rare",
        campaign,
        "--out",
        out.to_str().unwrap(),
        "--runs-per-level",
        "64",
    ];
    args.extend_from_slice(extra);
    eha_mc(&args, Some(threads))
}

fn f64s(data: &ColumnData) -> Vec<f64> {
    match data {
        ColumnData::F64(v) => v.clone(),
        other => panic!("not f64: {}", other.type_name()),
    }
}

#[test]
fn an_estimate_writes_consistent_files_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path(), CAMPAIGN);
    let args = ["--detector", "pi", "--gamma", "1.0", "--seed", "3"];
    let one = dir.path().join("one");
    let stdout = ok(rare(&campaign, &one, &args, 1));
    assert!(stdout.contains("P(false alarm) = "), "{stdout}");
    let two = dir.path().join("two");
    ok(rare(&campaign, &two, &args, 2));
    for name in [
        "rare_runs.parquet",
        "rare_levels.parquet",
        "rare_summary.parquet",
    ] {
        let (a, _) = read_parquet(&one.join(name)).unwrap();
        let (b, _) = read_parquet(&two.join(name)).unwrap();
        assert_eq!(a, b, "{name} depends on the thread count");
    }
    // The summary's estimate is the weighted mean of the final stage's false alarms.
    let (runs, meta) = read_parquet(&one.join("rare_runs.parquet")).unwrap();
    assert!(
        meta.iter()
            .any(|(k, v)| k == "eha_mc.method" && v.contains("cross-entropy"))
    );
    let col = |name: &str| &runs.column(name).unwrap().data;
    let weight = f64s(col("weight"));
    let (ColumnData::Bool(fin), ColumnData::Bool(fa)) = (col("final"), col("false_alarm")) else {
        panic!("bool columns");
    };
    let n = fin.iter().filter(|f| **f).count() as f64;
    let p: f64 = (0..weight.len())
        .filter(|&i| fin[i] && fa[i])
        .map(|i| weight[i])
        .sum::<f64>()
        / n;
    let (summary, _) = read_parquet(&one.join("rare_summary.parquet")).unwrap();
    let estimate = f64s(&summary.column("p_false_alarm").unwrap().data)[0];
    assert!(
        p > 0.0 && (estimate / p - 1.0).abs() < 1e-12,
        "{estimate} vs {p}"
    );
    // Every run is fault-free and carries its coordinates and values.
    assert!(runs.column("z_truth_m").is_some() && runs.column("x_load_f_0").is_some());
    assert!(f64s(col("healthy_time_s")).iter().all(|&t| t > 2.9));
    // A second estimate into the same folder needs --force.
    let again = rare(&campaign, &one, &args, 1);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let mut forced = args.to_vec();
    forced.push("--force");
    ok(rare(&campaign, &one, &forced, 1));
}

/// A second chain started at a worst-case search's worst scenario: the final stage is a
/// mixture of both chains' proposals and the nominal (defensive share 0.1 by default), its
/// rows in `rare_levels.parquet` say so, and the estimate is still the weighted mean of the
/// final stage's false alarms. A folder that is not a search is refused.
#[test]
fn a_chain_starts_at_a_worst_case_and_the_final_stage_mixes_the_chains() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path(), CAMPAIGN);
    let worst = dir.path().join("worst");
    ok(eha_mc(
        &[
            "worst-case",
            &campaign,
            "--detector",
            "pi",
            "--evaluations",
            "40",
            "--particles",
            "20",
            "--out",
            worst.to_str().unwrap(),
        ],
        Some(2),
    ));
    let out = dir.path().join("mixed");
    let args = [
        "--detector",
        "pi",
        "--gamma",
        "1.0",
        "--seed",
        "3",
        "--final-runs",
        "200",
        "--start",
        worst.to_str().unwrap(),
    ];
    let stdout = ok(rare(&campaign, &out, &args, 2));
    assert!(stdout.contains("from a mixture of"), "{stdout}");
    assert!(
        stdout.contains("runs from the nominal distribution (defensive)"),
        "{stdout}"
    );
    let (summary, _) = read_parquet(&out.join("rare_summary.parquet")).unwrap();
    let (ColumnData::U32(chains), ColumnData::F64(defensive)) = (
        &summary.column("chains").unwrap().data,
        &summary.column("defensive").unwrap().data,
    ) else {
        panic!("chains and defensive columns");
    };
    assert_eq!((chains[0], defensive[0]), (2, 0.1));
    let (levels, _) = read_parquet(&out.join("rare_levels.parquet")).unwrap();
    let ColumnData::U32(chain) = &levels.column("chain").unwrap().data else {
        panic!("chain column");
    };
    assert!(chain.contains(&1), "a level of chain 1: {chain:?}");
    assert_eq!(
        &chain[chain.len() - 3..],
        &[0, 1, 2],
        "final rows: chains 0, 1, nominal"
    );
    let share = match &levels.column("share").unwrap().data {
        ColumnData::OptF64(v) => v.clone(),
        other => panic!("share: {}", other.type_name()),
    };
    let shares: f64 = share.iter().flatten().sum();
    assert!((shares - 1.0).abs() < 1e-12 && share[share.len() - 1] == Some(0.1));
    // The estimate is the weighted mean over the final stage.
    let (runs, _) = read_parquet(&out.join("rare_runs.parquet")).unwrap();
    let col = |name: &str| &runs.column(name).unwrap().data;
    let weight = f64s(col("weight"));
    let (ColumnData::Bool(fin), ColumnData::Bool(fa)) = (col("final"), col("false_alarm")) else {
        panic!("bool columns");
    };
    let p: f64 = (0..weight.len())
        .filter(|&i| fin[i] && fa[i])
        .map(|i| weight[i])
        .sum::<f64>()
        / 200.0;
    let estimate = f64s(&summary.column("p_false_alarm").unwrap().data)[0];
    assert!(
        p > 0.0 && (estimate / p - 1.0).abs() < 1e-12,
        "{estimate} vs {p}"
    );
    assert!(
        (0..weight.len())
            .filter(|&i| fin[i])
            .all(|i| weight[i] <= 10.0 + 1e-9),
        "the defensive share bounds every weight by 10"
    );
    // Not a search folder.
    let bad = dir.path().join("bad");
    let mut wrong = args.to_vec();
    let last = wrong.len() - 1;
    let campaign_dir = dir.path().to_str().unwrap().to_owned();
    wrong[last] = &campaign_dir;
    refused(
        rare(&campaign, &bad, &wrong, 1),
        &["--start", "worst_history.parquet"],
    );
    assert!(!bad.exists());
}

#[test]
fn bad_input_is_refused_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path(), CAMPAIGN);
    let no_healthy = {
        let path = dir.path().join("faulty.toml");
        std::fs::write(&path, CAMPAIGN.replace("none = 1.0", "none = 0.0")).unwrap();
        path.to_str().unwrap().to_owned()
    };
    let cases: [(&str, &[&str], &str); 5] = [
        (
            &campaign,
            &["--detector", "kalman", "--gamma", "2"],
            "unknown detector `kalman`",
        ),
        (
            &campaign,
            &["--detector", "pi", "--gamma", "0"],
            "--gamma 0",
        ),
        (&campaign, &["--detector", "pi", "--gamma=-1"], "--gamma -1"),
        (
            &campaign,
            &["--detector", "pi", "--gamma", "2", "--rho", "1.5"],
            "rho",
        ),
        (
            &no_healthy,
            &["--detector", "pi", "--gamma", "2"],
            "no fault-free runs",
        ),
    ];
    for (file, args, message) in cases {
        let out = dir.path().join("out");
        let res = rare(file, &out, args, 1);
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success(), "{args:?} accepted");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} left {}", out.display());
    }
}

#[test]
fn a_campaign_report_draws_a_rare_estimate_beside_the_plain_ones_and_refuses_what_it_cannot() {
    let dir = tempfile::tempdir().unwrap();
    // Every run fault-free, as the estimate is per fault-free run; the report then has no
    // missed-detection or latency figure and says so.
    let text = CAMPAIGN
        .replace("jam = 1.0", "jam = 0.0")
        .replace("runs = 10", "runs = 40");
    let campaign = write_campaign(dir.path(), &text);
    let plain = dir.path().join("plain");
    ok(eha_mc(
        &["campaign", &campaign, "--out", plain.to_str().unwrap()],
        None,
    ));
    let est = dir.path().join("est");
    let args = ["--detector", "pi", "--gamma", "1.0", "--seed", "3"];
    ok(rare(&campaign, &est, &args, 1));
    let (summary, _) = read_parquet(&est.join("rare_summary.parquet")).unwrap();
    let p = f64s(&summary.column("p_false_alarm").unwrap().data)[0];

    let report = dir.path().join("report");
    let arg = |p: &Path| p.to_str().unwrap().to_owned();
    ok(eha_mc(
        &[
            "report",
            &arg(&plain),
            "--out",
            &arg(&report),
            "--rare",
            &arg(&est),
        ],
        None,
    ));
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(report.join("fa_reach.svg").exists());
    assert!(
        page.contains("**per fault-free run**") && page.contains(&format!("P = {p:.3e}")),
        "{page}"
    );
    assert!(
        page.contains("*No `md_vs_gamma.svg`: nothing to draw"),
        "{page}"
    );
    assert!(
        page.contains(&format!("--rare {}", est.display())),
        "the regenerate line"
    );

    // Refused before anything is drawn: not an estimate's folder, a detector the campaign
    // does not score, and a simulation's report.
    let fo_only = dir.path().join("fo_only");
    let fo_text = text.replace("[sensor]", "[detectors]\nbuiltin = [\"fo\"]\n[sensor]");
    let fo_campaign = dir.path().join("fo.toml");
    std::fs::write(&fo_campaign, fo_text).unwrap();
    ok(eha_mc(
        &["campaign", &arg(&fo_campaign), "--out", &arg(&fo_only)],
        None,
    ));
    let trace = dir.path().join("trace");
    ok(eha_mc(
        &["simulate", &campaign, "--out", &arg(&trace)],
        None,
    ));
    for (folder, rare_dir, message) in [
        (&plain, &plain, "holds no rare_summary.parquet"),
        (
            &fo_only,
            &est,
            "its detector `pi` is not one of this campaign's (fo)",
        ),
        (&trace, &est, "is a simulation"),
    ] {
        let out = dir.path().join("refused");
        refused(
            eha_mc(
                &[
                    "report",
                    &arg(folder),
                    "--out",
                    &arg(&out),
                    "--rare",
                    &arg(rare_dir),
                ],
                None,
            ),
            &[message],
        );
        assert!(!out.exists(), "{message}: left {}", out.display());
    }
}
