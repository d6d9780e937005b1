//! Campaigns end to end: determinism across thread counts, replay, tuning, refusals, and an
//! external Parquet reader.

mod common;

use std::path::Path;
use std::process::Command;

use eha_store::ColumnData;

use common::{SMALL, eha_mc, ok, read, refused, rows_of, run_campaign, small_campaign};

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let (one, three) = (dir.path().join("one"), dir.path().join("three"));
    let text = run_campaign(&file, &one, Some(1));
    assert!(text.contains("on 1 threads"), "{text}");
    run_campaign(&file, &three, Some(3));
    for name in ["runs.parquet", "scores.parquet", "summary.parquet"] {
        let (a, meta_a) = eha_store::read_parquet(&one.join(name)).unwrap();
        let (b, meta_b) = eha_store::read_parquet(&three.join(name)).unwrap();
        assert_eq!(a, b, "{name} differs between 1 and 3 threads");
        assert_eq!(meta_a, meta_b);
    }
    let runs = read(one.join("runs.parquet"));
    assert_eq!(runs.num_rows(), 24);
    assert_eq!(read(one.join("scores.parquet")).num_rows(), 24 * 2 * 6);
    let kinds = match &runs.column("fault_kind").unwrap().data {
        ColumnData::Str(v) => v.clone(),
        _ => panic!(),
    };
    for kind in ["none", "jam", "friction", "force"] {
        assert!(
            kinds.iter().any(|k| k == kind),
            "no {kind} run in {kinds:?}"
        );
    }
    let copy = std::fs::read_to_string(one.join("campaign.toml")).unwrap();
    assert!(
        copy.contains("name = \"small\"") && copy.contains("runs = 24"),
        "{copy}"
    );
}

/// Full-plant runs with the paper's load form (`alpha = 1`): the runs that go through the SIMD
/// lanes (`eha_sim::run_batch`), more of them than one batch of lanes holds.
const LANES: &str = r#"
name = "lanes"
seed = 5
runs = 80
duration_s = 3.0
[simulation]
plant = "full"
integrator = "INTEGRATOR"
[load]
k_aero = { dist = "uniform", min = 2.0, max = 5.0 }
alpha = 1.0
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[command]
period = 2.0
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[truth]
b = { dist = "normal", mean = 1.0e9, sd = 1.5e8, min = 0.6e9, max = 1.4e9 }
m = { dist = "uniform", min = 90.0, max = 110.0 }
f_v = { dist = "uniform", min = 100.0, max = 200.0 }
[fault]
onset_s = { dist = "uniform", min = 0.5, max = 2.0 }
duration_s = { dist = "uniform", min = 0.5, max = 1.0 }
[fault.mix]
none = 1.0
jam = 1.0
friction = 1.0
force = 1.0
[fault.jam]
lock_at_onset = 0.5
position = { dist = "uniform", min = 0.02, max = 0.15 }
vibration = { dist = "uniform", min = 0.0, max = 0.015 }
[decision]
gammas = [1.0, 2.0]
confirmations = [1, 10]
"#;

/// The lanes give the same rows on 1 thread in batches of 32 as on 2 threads in chunks of
/// 24 runs (so each batch of lanes holds other runs), for both integrators of the lanes, and
/// the one-run reference path (`simulate --from`) gives the same scores as the lanes.
/// `EHA_MC_ISA` caps the lanes' instruction set: every set this machine runs gives the same
/// files, and a value that is not one, or one the machine lacks, is refused before any work.
#[test]
fn results_do_not_depend_on_the_instruction_set_and_a_bad_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let widest = dir.path().join("widest");
    run_campaign(&file, &widest, None);
    let with_isa = |isa: &str, out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_eha-mc"))
            .args(["campaign", file.to_str().unwrap(), "--out"])
            .arg(out)
            .env("EHA_MC_ISA", isa)
            .output()
            .unwrap()
    };
    for isa in eha_simd::Isa::all_here() {
        let name = format!("{isa:?}").to_ascii_lowercase();
        let out = dir.path().join(&name);
        let text = ok(with_isa(&name, &out));
        assert!(
            text.contains(&format!("with {isa} lanes")),
            "{name}: {text}"
        );
        // The same rows, metadata and bytes.
        common::assert_same_results(&widest, &out);
    }
    let mut bad = vec!["sse9".to_owned()];
    bad.extend(
        [eha_simd::Isa::Avx2, eha_simd::Isa::Avx512]
            .into_iter()
            .filter(|isa| !isa.runs_here())
            .map(|isa| format!("{isa:?}").to_ascii_lowercase()),
    );
    for isa in bad {
        let out = dir.path().join(format!("bad-{isa}"));
        refused(with_isa(&isa, &out), &["EHA_MC_ISA", &isa]);
        assert!(!out.exists(), "{isa}: output written");
    }
}

#[test]
fn lane_runs_do_not_depend_on_the_thread_count_or_the_batching() {
    for integrator in ["lawson", "rk4"] {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("lanes.toml");
        std::fs::write(&file, LANES.replace("INTEGRATOR", integrator)).unwrap();
        let (one, two) = (dir.path().join("one"), dir.path().join("two"));
        let campaign = |out: &Path, chunk: &str, threads| {
            ok(eha_mc(
                &[
                    "campaign",
                    file.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                    "--chunk-runs",
                    chunk,
                ],
                Some(threads),
            ))
        };
        assert!(campaign(&one, "80", 1).contains("on 1 threads"));
        assert!(campaign(&two, "24", 2).contains("on 2 threads"));
        common::assert_same_results(&one, &two);

        let runs = read(one.join("runs.parquet"));
        let text = |name: &str| match &runs.column(name).unwrap().data {
            ColumnData::Str(v) => v.clone(),
            _ => panic!("{name} is text"),
        };
        assert!(text("plant").iter().all(|p| p == "full"), "{integrator}");
        let ColumnData::F64(alpha) = &runs.column("alpha").unwrap().data else {
            panic!()
        };
        assert!(alpha.iter().all(|a| *a == 1.0), "the lanes' load form");
        let kinds = text("fault_kind");
        let scores = read(one.join("scores.parquet"));
        for kind in ["jam", "force"] {
            let run = kinds.iter().position(|k| k == kind).unwrap() as u64;
            let (_, again) = common::replay(&one, run, dir.path());
            assert_eq!(
                rows_of(&again, run),
                rows_of(&scores, run),
                "{integrator}: run {run} ({kind}) alone and in the lanes"
            );
        }
    }
}

#[test]
fn replay_reproduces_a_runs_scores_and_marks_its_fault_window() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("campaign");
    run_campaign(&file, &out, None);
    let runs = read(out.join("runs.parquet"));
    let scores = read(out.join("scores.parquet"));
    let kinds = match &runs.column("fault_kind").unwrap().data {
        ColumnData::Str(v) => v.clone(),
        _ => panic!(),
    };
    let (engaged, released) = match (
        &runs.column("engaged_s").unwrap().data,
        &runs.column("released_s").unwrap().data,
    ) {
        (ColumnData::OptF64(a), ColumnData::OptF64(b)) => (a.clone(), b.clone()),
        _ => panic!(),
    };
    // One replay per fault kind (and a fault-free run).
    for kind in ["none", "jam", "friction", "force"] {
        let run = kinds.iter().position(|k| k == kind).unwrap() as u64;
        let (replay, again) = common::replay(&out, run, dir.path());
        assert_eq!(
            rows_of(&again, run),
            rows_of(&scores, run),
            "run {run} ({kind})"
        );
        assert_eq!(rows_of(&again, run).len(), 12);

        let trace = read(replay.join("trace.parquet"));
        let ColumnData::Bool(active) = &trace.column("fault_active").unwrap().data else {
            panic!()
        };
        let active = active.iter().filter(|a| **a).count() as f64 * 1e-3;
        let i = run as usize;
        let window = match (engaged[i], released[i]) {
            (Some(on), Some(off)) => off - on,
            (Some(on), None) => 4.0 - on,
            _ => 0.0,
        };
        assert!(
            (active - window).abs() <= 1.5e-3,
            "{kind}: fault_active {active} s vs {window} s"
        );
    }
}

#[test]
fn tune_reports_a_threshold_or_says_none_meets_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("campaign");
    let printed = run_campaign(&file, &out, None);
    assert!(!printed.contains("Sobol"), "{printed}");
    let text = ok(eha_mc(
        &["tune", out.to_str().unwrap(), "--max-false-alarm", "0.5"],
        None,
    ));
    assert!(text.contains("pi: gamma = "), "{text}");
    let text = ok(eha_mc(
        &["tune", out.to_str().unwrap(), "--max-false-alarm", "0.01"],
        None,
    ));
    assert!(
        text.contains("pi: no threshold on the grid meets the target"),
        "{text}"
    );
    assert!(
        text.contains("runs could show"),
        "24 runs cannot show 1 %: {text}"
    );
    assert!(
        !text.contains("Sobol"),
        "independent runs get no note: {text}"
    );
    // A quasi-random campaign's bounds are said not to be its uncertainty.
    let sobol_file = dir.path().join("sobol.toml");
    let sobol_text = SMALL.replacen("runs = 24\n", "runs = 24\nsampling = \"sobol\"\n", 1);
    assert!(sobol_text.contains("sampling"));
    std::fs::write(&sobol_file, sobol_text).unwrap();
    let sobol_out = dir.path().join("sobol");
    let printed = run_campaign(&sobol_file, &sobol_out, None);
    assert!(printed.contains("scrambled Sobol sequence"), "{printed}");
    // And so do the files' footers, where the intervals are: a Sobol campaign's carry the
    // caveat beside the interval method, an independent one's do not.
    let caveat = |folder: &Path, file: &str| {
        let (_, meta) = common::read_with_metadata(&folder.join(file));
        meta.into_iter()
            .find(|(k, _)| k == eha_results::tables::INTERVAL_CAVEAT_KEY)
            .map(|(_, v)| v)
    };
    for file in ["summary.parquet", "scores.parquet", "runs.parquet"] {
        assert_eq!(caveat(&out, file), None, "{file}");
        let text = caveat(&sobol_out, file).unwrap_or_else(|| panic!("{file}: no caveat"));
        assert!(text.contains("not independent draws"), "{file}: {text}");
    }
    let text = ok(eha_mc(
        &[
            "tune",
            sobol_out.to_str().unwrap(),
            "--max-false-alarm",
            "0.5",
        ],
        None,
    ));
    assert!(text.contains("scrambled Sobol sequence"), "{text}");
    ok(eha_mc(&["report", sobol_out.to_str().unwrap()], None));
    let report = std::fs::read_to_string(sobol_out.join("report").join("report.md")).unwrap();
    assert!(report.contains("scrambled Sobol sequence"), "{report}");
    let res = eha_mc(
        &[
            "tune",
            dir.path().to_str().unwrap(),
            "--max-false-alarm",
            "0.1",
        ],
        None,
    );
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("summary.parquet"));
}

#[test]
fn tune_per_flight_hour_is_tune_per_run_at_the_converted_target() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("campaign");
    run_campaign(&file, &out, None);
    let out = out.to_str().unwrap();
    let hourly = ok(eha_mc(
        &["tune", out, "--max-false-alarm-per-hour", "200"],
        None,
    ));
    // The conversion is printed with its assumption, and P = 1 - exp(-R t) with t the
    // summary's fault-free hours per counted run.
    assert!(hourly.contains("Poisson process"), "{hourly}");
    let summary = eha_results::read_summary(&Path::new(out).join("summary.parquet")).unwrap();
    let t = summary[0].healthy_hours / summary[0].runs as f64;
    let p = -(-200.0 * t).exp_m1();
    assert!(
        hourly.contains(&format!("P(false alarm) per run <= {p:.4e}")),
        "{hourly}"
    );
    // Every line after the conversion is what the per-run target gives.
    let per_run = ok(eha_mc(
        &["tune", out, "--max-false-alarm", &p.to_string()],
        None,
    ));
    let tail = |text: &str| {
        text.lines()
            .filter(|l| !l.starts_with("target:") && !l.contains("per fault-free hour"))
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    assert_eq!(tail(&hourly), tail(&per_run));
    assert!(hourly.contains("pi: "), "{hourly}");
    // Both targets at once, or a rate that is not positive, are refused.
    for bad in [
        vec![
            "tune",
            out,
            "--max-false-alarm",
            "0.1",
            "--max-false-alarm-per-hour",
            "1",
        ],
        vec!["tune", out, "--max-false-alarm-per-hour=0"],
    ] {
        let res = eha_mc(&bad, None);
        assert!(!res.status.success(), "{bad:?}");
        assert!(
            String::from_utf8_lossy(&res.stderr).contains("max-false-alarm"),
            "{bad:?}"
        );
    }
}

#[test]
fn a_folder_with_results_is_refused_unless_forced_and_runs_can_be_overridden() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("campaign");
    let path = |s: &Path| s.to_str().unwrap().to_owned();
    ok(eha_mc(
        &[
            "campaign",
            &path(&file),
            "--out",
            &path(&out),
            "--runs",
            "5",
        ],
        None,
    ));
    assert_eq!(read(out.join("runs.parquet")).num_rows(), 5);
    let res = eha_mc(&["campaign", &path(&file), "--out", &path(&out)], None);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(
        !res.status.success() && stderr.contains("already holds results"),
        "{stderr}"
    );
    assert_eq!(
        read(out.join("runs.parquet")).num_rows(),
        5,
        "left as it was"
    );
    ok(eha_mc(
        &[
            "campaign",
            &path(&file),
            "--out",
            &path(&out),
            "--runs",
            "6",
            "--force",
        ],
        None,
    ));
    assert_eq!(read(out.join("runs.parquet")).num_rows(), 6);
    let res = eha_mc(
        &[
            "campaign",
            &path(&file),
            "--out",
            &path(&out),
            "--runs",
            "0",
            "--force",
        ],
        None,
    );
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("--runs"));
}

#[test]
fn a_bad_campaign_file_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(
        &file,
        SMALL.replace("duration_s = 4.0", "duration_s = -4.0"),
    )
    .unwrap();
    let out = dir.path().join("campaign");
    let res = eha_mc(
        &[
            "campaign",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success() && stderr.contains("bad.toml") && stderr.contains("duration_s"));
    assert!(!out.exists());
}

/// The files open in an independent reader (DuckDB, from Python). `.ci/run` installs it and
/// sets `EHA_MC_REQUIRE_DUCKDB=1`, so there a missing reader fails the test.
#[test]
fn results_open_in_duckdb() {
    let python = std::env::var("EHA_MC_PYTHON").unwrap_or_else(|_| "python3".into());
    let required = std::env::var("EHA_MC_REQUIRE_DUCKDB").is_ok_and(|v| v == "1");
    let probe = Command::new(&python).args(["-c", "import duckdb"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        assert!(
            !required,
            "{python} cannot import duckdb, and EHA_MC_REQUIRE_DUCKDB=1"
        );
        common::skipped(
            "results_open_in_duckdb",
            &format!("{python} has no duckdb (bash .ci/run installs it)"),
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("campaign");
    run_campaign(&file, &out, None);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/check_parquet.py");
    let res = Command::new(&python)
        .args([script, out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&res.stdout),
        String::from_utf8_lossy(&res.stderr)
    );
    assert!(res.status.success(), "{text}");
    assert!(text.contains("read and consistent"), "{text}");
}

#[test]
fn a_first_order_hold_campaign_runs_in_the_lanes_as_alone_and_lowers_the_pi_observers_peaks() {
    let dir = tempfile::tempdir().unwrap();
    let every = "[detectors]\nbuiltin = [\"pi\", \"fo\", \"eq10_reduced\", \"eq10_full\"]\n";
    let text = |hold: &str| SMALL.replacen("[decision]", &format!("{every}{hold}\n[decision]"), 1);
    let (zoh, foh) = (dir.path().join("zoh.toml"), dir.path().join("foh.toml"));
    std::fs::write(&zoh, text("")).unwrap();
    std::fs::write(&foh, text("hold = \"foh\"")).unwrap();
    let (zoh_out, foh_out) = (dir.path().join("zoh"), dir.path().join("foh"));
    run_campaign(&zoh, &zoh_out, None);
    run_campaign(&foh, &foh_out, None);
    let resolved = std::fs::read_to_string(foh_out.join("campaign.toml")).unwrap();
    assert!(resolved.contains("hold = \"foh\""), "{resolved}");

    // A run replayed alone (the one-run path) scores as it did in the lanes.
    let scores = read(foh_out.join("scores.parquet"));
    for run in [0u64, 5, 11] {
        let (_, again) = common::replay(&foh_out, run, dir.path());
        assert_eq!(
            rows_of(&again, run),
            rows_of(&scores, run),
            "run {run} alone and in the lanes"
        );
    }

    // The same runs: the PI observer's fault-free peaks fall with the first-order hold (the
    // zero-order hold's lag on the command's ramps is most of them), in most runs.
    let peaks = |out: &Path| match &read(out.join("runs.parquet"))
        .column("peak_ratio_pi")
        .unwrap()
        .data
    {
        ColumnData::OptF64(v) => v.iter().map(|p| p.unwrap()).collect::<Vec<f64>>(),
        other => panic!("peak_ratio_pi: {}", other.type_name()),
    };
    let (z, f) = (peaks(&zoh_out), peaks(&foh_out));
    let lower = z.iter().zip(&f).filter(|(z, f)| f < z).count();
    assert!(
        lower * 4 >= 3 * z.len(),
        "lower in {lower} of {} runs",
        z.len()
    );

    // The report says which hold, where it is not the spec's.
    for (out, said) in [(&foh_out, true), (&zoh_out, false)] {
        ok(eha_mc(&["report", out.to_str().unwrap()], None));
        let report = std::fs::read_to_string(out.join("report").join("report.md")).unwrap();
        assert_eq!(
            report.contains("first-order hold"),
            said,
            "{}",
            out.display()
        );
    }
}
