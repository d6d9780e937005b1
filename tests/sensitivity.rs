//! `eha-mc sensitivity`: its files against the schema, the same indices on 1 and 2 threads,
//! the report's Sobol section, and bad input refused without leaving anything behind.

mod common;

use std::path::Path;

use common::{eha_mc, ok, refused};
use eha_results::schema::{mismatch, sobol};
use eha_store::read_parquet;

/// Short full-plant runs over a box of four quantities, with jams for a latency study.
const CAMPAIGN: &str = r#"
name = "sens-small"
seed = 5
runs = 10
duration_s = 3.0
[load]
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[command]
amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
period = 1.0
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[truth]
b = { dist = "normal", mean = 1.0e9, sd = 1.5e8, min = 0.6e9, max = 1.4e9 }
[fault]
onset_s = { dist = "uniform", min = 0.5, max = 2.0 }
duration_s = 0.8
[fault.mix]
none = 1.0
jam = 1.0
"#;

const QUANTITIES: [&str; 4] = ["truth.b", "load.f_0", "command.amplitude", "sensor.sigma_y"];

fn write_campaign(dir: &Path) -> String {
    let path = dir.join("sens-small.toml");
    std::fs::write(&path, CAMPAIGN).unwrap();
    path.to_str().unwrap().to_owned()
}

fn sensitivity(campaign: &str, out: &Path, extra: &[&str], threads: usize) -> std::process::Output {
    let mut args = vec!["sensitivity", campaign, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    for (option, value) in [("--base", "32"), ("--bootstrap", "200")] {
        if !extra.contains(&option) {
            args.extend([option, value]);
        }
    }
    eha_mc(&args, Some(threads))
}

#[test]
fn a_study_writes_its_indices_and_runs_and_a_report_shows_them() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path());
    let out = dir.path().join("sens");
    let printed = ok(sensitivity(&campaign, &out, &[], 2));
    assert!(
        printed.contains("Saltelli") && printed.contains("Jansen"),
        "{printed}"
    );
    assert!(printed.contains("32 base rows, 5 factors"), "{printed}");

    let (runs, meta) = read_parquet(&out.join("sobol_runs.parquet")).unwrap();
    assert_eq!(runs.num_rows(), 32 * (5 + 2));
    let expected = sobol::runs_columns(&QUANTITIES, &["pi", "fo"]);
    assert_eq!(mismatch(&expected, &runs), None);
    assert!(
        meta.iter()
            .any(|(k, v)| k == "eha_mc.noise" && v.starts_with("a factor"))
    );
    let (indices, _) = read_parquet(&out.join("sobol_indices.parquet")).unwrap();
    assert_eq!(mismatch(&sobol::indices_columns(), &indices), None);
    assert_eq!(indices.num_rows(), 2 * 5, "two detectors, five factors");

    // The same study on one thread: the same files.
    let again = dir.path().join("again");
    ok(sensitivity(&campaign, &again, &[], 1));
    for file in ["sobol_runs.parquet", "sobol_indices.parquet"] {
        assert_eq!(
            read_parquet(&out.join(file)).unwrap(),
            read_parquet(&again.join(file)).unwrap(),
            "{file}"
        );
    }

    // A latency study of jams, and a report of a campaign with both.
    let jam = dir.path().join("jam");
    let printed = ok(sensitivity(
        &campaign,
        &jam,
        &[
            "--objective",
            "latency",
            "--fault",
            "jam",
            "--gamma",
            "2",
            "--detector",
            "pi",
        ],
        2,
    ));
    assert!(printed.contains("fault.onset_s"), "{printed}");
    let results = dir.path().join("campaign");
    ok(eha_mc(
        &["campaign", &campaign, "--out", results.to_str().unwrap()],
        Some(2),
    ));
    let report = dir.path().join("report");
    ok(eha_mc(
        &[
            "report",
            results.to_str().unwrap(),
            "--out",
            report.to_str().unwrap(),
            "--sensitivity",
            out.to_str().unwrap(),
            "--sensitivity",
            jam.to_str().unwrap(),
        ],
        None,
    ));
    let page = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(
        page.contains("## Variance-based sensitivity (Sobol indices)"),
        "{page}"
    );
    assert!(
        page.contains("sobol-1.svg") && page.contains("sobol-2.svg"),
        "{page}"
    );
    assert!(page.contains("`load.f_0`"), "{page}");
    // A folder that is not a study is refused by name.
    refused(
        eha_mc(
            &[
                "report",
                results.to_str().unwrap(),
                "--out",
                report.to_str().unwrap(),
                "--sensitivity",
                results.to_str().unwrap(),
            ],
            None,
        ),
        &["no sobol_indices.parquet", "eha-mc sensitivity"],
    );
}

#[test]
fn bad_input_is_refused_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let campaign = write_campaign(dir.path());
    let out = dir.path().join("sens");
    for (extra, names) in [
        (vec!["--base", "100"], vec!["--base 100", "power of two"]),
        (
            vec!["--detector", "nope"],
            vec!["--detector nope", "pi, fo"],
        ),
        (vec!["--gamma", "2"], vec!["--objective latency"]),
        (
            vec!["--objective", "latency", "--fault", "jam"],
            vec!["--gamma"],
        ),
        (vec!["--bootstrap", "10"], vec!["--bootstrap 10", "100"]),
        (
            vec!["--objective", "latency", "--fault", "force", "--gamma", "2"],
            vec!["--fault force", "fault.mix.force = 0"],
        ),
    ] {
        refused(sensitivity(&campaign, &out, &extra, 1), &names);
        assert!(!out.exists(), "{extra:?} left {}", out.display());
    }
    // A folder of other files is not overwritten; an earlier study needs --force.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    refused(
        sensitivity(&campaign, &out, &[], 1),
        &["holds other files", "notes.txt"],
    );
    std::fs::remove_file(out.join("notes.txt")).unwrap();
    ok(sensitivity(&campaign, &out, &[], 1));
    refused(
        sensitivity(&campaign, &out, &[], 1),
        &["earlier study", "--force"],
    );
    ok(sensitivity(&campaign, &out, &["--force"], 1));
}
