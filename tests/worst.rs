//! `eha-mc worst-case`: its files, the replay of the worst case by `simulate`, thread
//! independence, and bad input refused without leaving anything behind.

mod common;

use std::path::Path;

use common::{eha_mc, ok, refused};
use eha_results::schema::{mismatch, worst};
use eha_store::{ColumnData, read_parquet};

/// Short full-plant runs over a box of uniform, normal, log-uniform and choice axes.
const CAMPAIGN: &str = r#"
name = "worst-small"
seed = 5
runs = 10
duration_s = 3.0
[load]
k_aero = { dist = "uniform", min = 2.0, max = 5.0 }
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[command]
amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
period = { dist = "choice", values = [1.0, 2.0] }
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[truth]
b = { dist = "normal", mean = 1.0e9, sd = 1.5e8, min = 0.6e9, max = 1.4e9 }
[fault.mix]
none = 1.0
jam = 1.0
"#;

const NAMES: [&str; 6] = [
    "truth.b",
    "load.k_aero",
    "load.f_0",
    "command.amplitude",
    "command.period",
    "sensor.sigma_y",
];

fn write_campaign(dir: &Path) -> String {
    let path = dir.join("worst-small.toml");
    std::fs::write(&path, CAMPAIGN).unwrap();
    path.to_str().unwrap().to_owned()
}

fn worst_case(campaign: &str, out: &Path, extra: &[&str], threads: usize) -> std::process::Output {
    let mut args = vec!["worst-case", campaign, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    // Defaults of these tests, where `extra` does not give the option.
    for (option, value) in [
        ("--evaluations", "60"),
        ("--particles", "20"),
        ("--detector", "pi"),
    ] {
        if !extra.contains(&option) {
            args.extend([option, value]);
        }
    }
    eha_mc(&args, Some(threads))
}

/// The number after `prefix` on the line that starts with it.
fn number_after(text: &str, prefix: &str) -> f64 {
    let line = text
        .lines()
        .find_map(|l| l.trim_start().strip_prefix(prefix))
        .unwrap_or_else(|| panic!("no line `{prefix}` in\n{text}"));
    line.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn the_worst_case_replays_through_simulate_and_its_history_is_whole() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path());
    let out = dir.path().join("worst");
    let printed = ok(worst_case(&campaign, &out, &[], 2));
    let value = number_after(&printed, "worst value");

    let replayed = ok(eha_mc(
        &[
            "simulate",
            out.join("worst.toml").to_str().unwrap(),
            "--out",
            dir.path().join("replay").to_str().unwrap(),
        ],
        None,
    ));
    let peak = number_after(&replayed, "pi   fault-free peak ratio");
    assert_eq!(format!("{peak:.3}"), format!("{value:.3}"), "{replayed}");
    assert!(replayed.contains("no fault engaged"), "{replayed}");
    // Bit for bit: the replay's trace gives the peak ratio, the largest |F_hat| / bound over
    // its samples (every sample of a fault-free run counts), and the printed worst value is
    // the search's to the last bit (Rust prints the shortest decimal that reads back).
    let (trace, _) = read_parquet(&dir.path().join("replay").join("trace.parquet")).unwrap();
    let column = |name: &str| match &trace.column(name).unwrap().data {
        ColumnData::F64(v) => v.clone(),
        other => panic!("{name}: {}", other.type_name()),
    };
    let replay_peak = column("f_hat_pi")
        .iter()
        .zip(column("bound"))
        .map(|(f, b)| f.abs() / b)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(
        replay_peak.to_bits(),
        value.to_bits(),
        "{replay_peak} vs {value}"
    );

    let (table, meta) = read_parquet(&out.join("worst_history.parquet")).unwrap();
    assert_eq!(mismatch(&worst::history_columns(&NAMES), &table), None);
    let values = match &table.column("value").unwrap().data {
        ColumnData::F64(v) => v.clone(),
        other => panic!("{}", other.type_name()),
    };
    assert_eq!(values.len(), 60);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(
        max.to_bits(),
        value.to_bits(),
        "the printed value is the history's largest"
    );
    let ColumnData::Bool(flags) = &table.column("worst").unwrap().data else {
        panic!("worst is bool")
    };
    assert_eq!(flags.iter().filter(|f| **f).count(), 1);
    for name in NAMES {
        let column = format!("u_{}", name.replace('.', "_"));
        let ColumnData::F64(u) = &table.column(&column).unwrap().data else {
            panic!("{column} is f64")
        };
        assert!(
            u.iter().all(|u| (0.0..=1.0).contains(u)),
            "{column} leaves the box"
        );
    }
    assert!(
        meta.iter()
            .any(|(k, v)| k == "eha_mc.noise" && v.contains("common random"))
    );

    // One thread gives the same history, bit for bit.
    let again = dir.path().join("again");
    ok(worst_case(&campaign, &again, &[], 1));
    let (other, _) = read_parquet(&again.join("worst_history.parquet")).unwrap();
    assert_eq!(table, other);
}

#[test]
fn bad_input_is_refused_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path());
    let out = dir.path().join("never");
    for (extra, says) in [
        (&["--detector", "kalman"][..], "--detector kalman"),
        (&["--objective", "latency"][..], "needs --fault"),
        (&["--gamma", "1.0"][..], "belong to `--objective latency`"),
        (&["--particles", "80"][..], "fewer than one generation"),
        (
            &["--objective", "latency", "--fault", "force", "--gamma", "1"][..],
            "fault.mix.force = 0",
        ),
    ] {
        let run = worst_case(&campaign, &out, extra, 1);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{extra:?} was accepted");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
        assert!(!out.exists(), "{extra:?} left {}", out.display());
    }
    // A folder of something else is not written into; an earlier search needs --force.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let run = worst_case(&campaign, &other, &[], 1);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("notes.txt"));
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 1);
    let done = dir.path().join("done");
    ok(worst_case(&campaign, &done, &[], 1));
    let run = worst_case(&campaign, &done, &[], 1);
    assert!(String::from_utf8_lossy(&run.stderr).contains("--force"));
    ok(worst_case(&campaign, &done, &["--force"], 1));
}

#[test]
fn a_campaign_report_shows_worst_cases_against_the_campaigns_own_runs() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path());
    let arg = |p: &Path| p.to_str().unwrap().to_owned();
    let plain = dir.path().join("plain");
    ok(eha_mc(
        &["campaign", &campaign, "--out", &arg(&plain)],
        None,
    ));
    let search = dir.path().join("search");
    ok(worst_case(&campaign, &search, &[], 1));
    let (history, _) = read_parquet(&search.join("worst_history.parquet")).unwrap();
    let ColumnData::F64(values) = &history.column("value").unwrap().data else {
        panic!("value is f64");
    };
    let best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // The largest fault-free peak ratio among the campaign's own runs, from runs.parquet.
    let (runs, _) = read_parquet(&plain.join("runs.parquet")).unwrap();
    let col = |name: &str| &runs.column(name).unwrap().data;
    let (ColumnData::OptF64(peak), ColumnData::OptF64(engaged)) =
        (col("peak_ratio_pi"), col("engaged_s"))
    else {
        panic!("optional f64 columns");
    };
    let sampled = (0..peak.len())
        .filter(|&i| engaged[i].is_none())
        .filter_map(|i| peak[i])
        .fold(f64::NEG_INFINITY, f64::max);

    let report = dir.path().join("report");
    ok(eha_mc(
        &[
            "report",
            &arg(&plain),
            "--out",
            &arg(&report),
            "--worst",
            &arg(&search),
        ],
        None,
    ));
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    let row = page
        .lines()
        .find(|l| l.starts_with("| `pi` | peak-ratio |"))
        .unwrap_or_else(|| panic!("no worst-case row in:\n{page}"));
    assert!(row.contains(&format!("**{best:.4}**")), "{row}");
    assert!(row.contains(&format!("| {sampled:.4} (run ")), "{row}");
    assert!(page.contains("`truth.b` = "), "the worst scenario's values");
    assert!(page.contains(&format!("--worst {}", search.display())));

    // Refused before anything is drawn: not a search's folder; a detector the campaign does
    // not score; a simulation's report.
    let fo_campaign = dir.path().join("fo.toml");
    std::fs::write(
        &fo_campaign,
        CAMPAIGN.replace("[sensor]", "[detectors]\nbuiltin = [\"fo\"]\n[sensor]"),
    )
    .unwrap();
    let fo_only = dir.path().join("fo_only");
    ok(eha_mc(
        &["campaign", &arg(&fo_campaign), "--out", &arg(&fo_only)],
        None,
    ));
    let trace = dir.path().join("trace");
    ok(eha_mc(
        &["simulate", &campaign, "--out", &arg(&trace)],
        None,
    ));
    for (folder, worst_dir, message) in [
        (&plain, &plain, "no worst_history.parquet"),
        (
            &fo_only,
            &search,
            "its detector `pi` is not one of this campaign's (fo)",
        ),
        (&trace, &search, "is a simulation"),
    ] {
        let out = dir.path().join("refused");
        refused(
            eha_mc(
                &[
                    "report",
                    &arg(folder),
                    "--out",
                    &arg(&out),
                    "--worst",
                    &arg(worst_dir),
                ],
                None,
            ),
            &[message],
        );
        assert!(!out.exists(), "{message}: left {}", out.display());
    }
}
