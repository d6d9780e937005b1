//! Helpers the integration tests share: the binary, a small campaign, result files.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use eha_store::{ColumnData, Metadata, Table};

/// A small campaign of short full-plant runs with every fault kind, noise and uncertainty.
pub const SMALL: &str = r#"
name = "small"
seed = 7
runs = 24
duration_s = 4.0
[load]
k_aero = { dist = "uniform", min = 2.0, max = 5.0 }
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[command]
period = 2.0
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[truth]
b = { dist = "normal", mean = 1.0e9, sd = 1.5e8, min = 0.6e9, max = 1.4e9 }
m = { dist = "uniform", min = 90.0, max = 110.0 }
[fault]
onset_s = { dist = "uniform", min = 0.5, max = 2.5 }
duration_s = { dist = "uniform", min = 0.5, max = 1.0 }
[fault.mix]
none = 2.0
jam = 1.0
friction = 1.0
force = 1.0
[fault.jam]
lock_at_onset = 0.5
position = { dist = "uniform", min = 0.02, max = 0.15 }
vibration = { dist = "uniform", min = 0.0, max = 0.015 }
[decision]
gammas = [1.0, 2.0, 100.0]
confirmations = [1, 10]
"#;

pub fn eha_mc(args: &[&str], threads: Option<usize>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_eha-mc"));
    cmd.args(args);
    if let Some(n) = threads {
        cmd.env("RAYON_NUM_THREADS", n.to_string());
    }
    cmd.output().expect("binary runs")
}

pub fn ok(out: Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

pub fn small_campaign(dir: &Path) -> PathBuf {
    let path = dir.join("small.toml");
    std::fs::write(&path, SMALL).unwrap();
    path
}

pub fn run_campaign(file: &Path, out: &Path, threads: Option<usize>) -> String {
    ok(eha_mc(
        &[
            "campaign",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        threads,
    ))
}

/// `eha-mc simulate --from FOLDER --run RUN --out DIR/replay-RUN`: the run alone, by the
/// one-run path; its scores.
pub fn replay(folder: &Path, run: u64, dir: &Path) -> (PathBuf, Table) {
    let out = dir.join(format!("replay-{run}"));
    ok(eha_mc(
        &[
            "simulate",
            "--from",
            folder.to_str().unwrap(),
            "--run",
            &run.to_string(),
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    ));
    let scores = read(out.join("scores.parquet"));
    (out, scores)
}

pub fn read(path: PathBuf) -> Table {
    eha_store::read_parquet(&path)
        .unwrap_or_else(|e| panic!("{e}"))
        .0
}

/// Each row of `table` whose `run_id` is `run`, as text (Debug of f64 round-trips exactly).
pub fn rows_of(table: &Table, run: u64) -> Vec<Vec<String>> {
    let ids = match &table.column("run_id").unwrap().data {
        ColumnData::U64(v) => v.clone(),
        _ => panic!("run_id is u64"),
    };
    let cell = |data: &ColumnData, i: usize| match data {
        ColumnData::F64(v) => format!("{:?}", v[i]),
        ColumnData::OptF64(v) => format!("{:?}", v[i]),
        ColumnData::Bool(v) => format!("{:?}", v[i]),
        ColumnData::OptBool(v) => format!("{:?}", v[i]),
        ColumnData::U32(v) => format!("{:?}", v[i]),
        ColumnData::U64(v) => format!("{:?}", v[i]),
        ColumnData::I64(v) => format!("{:?}", v[i]),
        ColumnData::Str(v) => format!("{:?}", v[i]),
        ColumnData::OptStr(v) => format!("{:?}", v[i]),
        ColumnData::Labels(v) => format!("{:?}", v.get(i).unwrap()),
    };
    (0..ids.len())
        .filter(|&i| ids[i] == run)
        .map(|i| table.columns.iter().map(|c| cell(&c.data, i)).collect())
        .collect()
}

/// `path` as a `&str` argument.
pub fn arg(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

/// A result file's table and footer metadata.
pub fn read_with_metadata(path: &Path) -> (Table, Metadata) {
    eha_store::read_parquet(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The three result files of two campaign folders hold the same rows, in the same order, with
/// the same metadata, and are the same bytes.
pub fn assert_same_results(expected: &Path, got: &Path) {
    for file in ["runs.parquet", "scores.parquet", "summary.parquet"] {
        let (a, b) = (
            read_with_metadata(&expected.join(file)),
            read_with_metadata(&got.join(file)),
        );
        assert!(a.0.num_rows() > 0, "{file} has rows");
        assert_eq!(
            a.0,
            b.0,
            "{file}: rows of {} and {}",
            expected.display(),
            got.display()
        );
        assert_eq!(a.1, b.1, "{file}: metadata");
        // Row groups are full but the last whatever the batches (`eha_store::ParquetStream`):
        // the same rows make the same file.
        assert!(
            std::fs::read(expected.join(file)).unwrap() == std::fs::read(got.join(file)).unwrap(),
            "{file}: the same rows and metadata, but other bytes in {} and {}",
            expected.display(),
            got.display()
        );
    }
}

/// Say that a test did not run, where a plain `cargo test` shows it: the test harness
/// captures `eprintln!`, but not a write to the process's stderr itself.
pub fn skipped(test: &str, why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {why}");
}

/// The stderr of a failed command, checked to name every one of `must_name`.
pub fn refused(out: Output, must_name: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "should fail; stderr: {stderr}");
    for name in must_name {
        assert!(stderr.contains(name), "`{name}` not in: {stderr}");
    }
    stderr
}
