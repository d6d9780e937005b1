//! The command line as a user meets it: the paper's run, and bad input refused cleanly.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::eha_mc;

const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/campaigns/paper.toml");

fn simulate(campaign: &Path, out: &Path) -> Output {
    eha_mc(
        &[
            "simulate",
            campaign.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    )
}

#[test]
fn paper_run_writes_the_trace_with_the_named_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let res = simulate(Path::new(PAPER), &out);
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert!(
        res.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    assert!(stdout.contains("pi ") && stdout.contains("fo "), "{stdout}");

    let (table, meta) = eha_store::read_parquet(&out.join("trace.parquet")).unwrap();
    let names: Vec<&str> = table.columns.iter().map(|c| c.name.as_str()).collect();
    let required = [
        "t",
        "x_c",
        "x_r",
        "x",
        "v",
        "p",
        "y",
        "f_aero",
        "f_hat_pi",
        "f_hat_fo",
        "bound",
        "alarm_pi",
        "alarm_fo",
        "jammed",
        "fault_active",
    ];
    for name in required {
        assert!(names.contains(&name), "missing column {name}: {names:?}");
    }
    assert_eq!(table.num_rows(), 40_000);
    let version = meta
        .iter()
        .find(|(k, _)| k == "eha_mc.version")
        .map(|(_, v)| v.as_str());
    assert_eq!(version, Some(concat!("eha-mc ", env!("CARGO_PKG_VERSION"))));
    assert!(
        meta.iter()
            .any(|(k, v)| k == "eha_mc.campaign_toml" && v.contains("seed = 1"))
    );
    let copy = std::fs::read_to_string(out.join("campaign.toml")).unwrap();
    assert!(copy.contains("name = \"paper\""), "{copy}");

    // The bound column is K_MAX |y| + F_0MAX, and fault_active spans the jam.
    let col = |name: &str| table.columns.iter().find(|c| c.name == name).unwrap();
    let (eha_store::ColumnData::F64(y), eha_store::ColumnData::F64(bound)) =
        (&col("y").data, &col("bound").data)
    else {
        panic!("y and bound are f64 columns")
    };
    for (y, b) in y.iter().zip(bound) {
        assert!((b - (5.0 * y.abs() + 100.0)).abs() < 1e-9);
    }
    let eha_store::ColumnData::Bool(active) = &col("fault_active").data else {
        panic!()
    };
    assert_eq!(
        active.iter().filter(|a| **a).count(),
        10_000,
        "jam from 20 s to 30 s"
    );
}

/// A copy of the paper file with one substitution, in a temporary folder.
fn bad_file(dir: &Path, old: &str, new: &str) -> PathBuf {
    let text = std::fs::read_to_string(PAPER).unwrap();
    assert!(text.contains(old), "{old}");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text.replacen(old, new, 1)).unwrap();
    path
}

fn assert_refused(campaign: &Path, out: &Path, must_name: &[&str]) {
    let res = simulate(campaign, out);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(
        !res.status.success(),
        "accepted {}: {stderr}",
        campaign.display()
    );
    for word in must_name {
        assert!(
            stderr.contains(word),
            "message does not name `{word}`: {stderr}"
        );
    }
    assert!(!out.exists(), "output left behind at {}", out.display());
}

#[test]
fn bad_input_is_refused_with_a_message_naming_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let missing = dir.path().join("nope.toml");
    assert_refused(&missing, &out, &["nope.toml"]);

    let malformed = bad_file(dir.path(), "seed = 1", "seed = 1x");
    assert_refused(&malformed, &out, &["bad.toml", "seed"]);

    let unknown = bad_file(dir.path(), "k_aero = 4.0", "kaero = 4.0");
    assert_refused(&unknown, &out, &["bad.toml", "kaero"]);

    let out_of_range = bad_file(dir.path(), "t_s = 1e-3", "t_s = -1e-3");
    assert_refused(&out_of_range, &out, &["bad.toml", "simulation.t_s"]);

    let empty_grid = bad_file(dir.path(), "gammas = [1.0, 1.5, 2.0, 3.0]", "gammas = []");
    assert_refused(&empty_grid, &out, &["bad.toml", "decision.gammas"]);
}

#[test]
fn unwritable_output_is_refused_and_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let out = file.join("out");
    let res = simulate(Path::new(PAPER), &out);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success());
    assert!(stderr.contains(out.to_str().unwrap()), "{stderr}");
}

#[test]
fn run_id_beyond_the_campaign_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let res = eha_mc(
        &[
            "simulate",
            PAPER,
            "--out",
            out.to_str().unwrap(),
            "--run",
            "1",
        ],
        None,
    );
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("--run 1"));
    assert!(!out.exists());
}

/// `eha-mc summary DIR | head`: a reader that has gone away ends the program quietly by
/// SIGPIPE, as it ends `cat`, and not by a panic in println!. The pipe's read end is closed
/// before the program starts, so its first line to stdout meets a closed pipe every time.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_program_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    common::run_campaign(&common::small_campaign(dir.path()), &out, None);
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let res = std::process::Command::new(env!("CARGO_BIN_EXE_eha-mc"))
        .args(["summary", out.to_str().unwrap()])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(res.status.signal(), Some(13), "{:?}: {stderr}", res.status);
}
