//! Sharded campaigns: shards given by flag, by a Slurm array's environment and by a
//! Kubernetes indexed job's, merged by `summary`, `tune` and `report`, equal row for row to
//! the unsharded campaign.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{arg, assert_same_results, eha_mc, ok, read, refused, run_campaign, small_campaign};

/// `campaign FILE --out OUT ARGS...` with `env` set, on one thread.
fn shard(file: &Path, out: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_eha-mc"));
    cmd.args(["campaign", arg(file), "--out", arg(out)])
        .args(args);
    cmd.env("RAYON_NUM_THREADS", "1");
    for var in ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"] {
        cmd.env_remove(var);
    }
    cmd.envs(env.iter().copied());
    cmd.output().expect("binary runs")
}

#[test]
fn shards_merge_into_the_unsharded_results_row_for_row() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));

    // Three shards: two by flag, the last as task 7 of a Slurm array --array=5-7.
    let sharded = dir.path().join("sharded");
    ok(shard(&file, &sharded, &["--shard", "0/3"], &[]));
    refused(
        eha_mc(&["summary", arg(&sharded)], None),
        &["shards 1, 2 of 3 are missing"],
    );
    ok(shard(
        &file,
        &sharded,
        &["--shard", "1/3", "--chunk-runs", "3"],
        &[],
    ));
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "7"),
        ("SLURM_ARRAY_TASK_MIN", "5"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    let out = shard(&file, &sharded, &[], &slurm);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("shard 2/3 (from the Slurm job array"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    ok(out);
    // Each shard holds its own share: 24 runs in 8 + 8 + 8.
    for i in 0..3 {
        let runs = read(sharded.join(format!("shard={i}/runs.parquet")));
        assert_eq!(runs.num_rows(), 8, "shard {i}");
    }
    let printed = ok(eha_mc(&["summary", arg(&sharded)], None));
    assert!(printed.contains("24 runs counted"), "{printed}");
    assert_same_results(&whole, &sharded);
    let copy = |d: &Path| std::fs::read_to_string(d.join("campaign.toml")).unwrap();
    assert_eq!(copy(&whole), copy(&sharded), "merged campaign.toml");
    assert_eq!(
        ok(eha_mc(
            &["tune", arg(&sharded), "--max-false-alarm", "0.5"],
            None
        )),
        ok(eha_mc(
            &["tune", arg(&whole), "--max-false-alarm", "0.5"],
            None
        ))
    );

    // A shard run again after the merge is merged again; one being run again is not merged.
    ok(shard(&file, &sharded, &["--shard", "1/3", "--force"], &[]));
    let out = eha_mc(&["summary", arg(&sharded)], None);
    assert!(String::from_utf8_lossy(&out.stderr).contains("again: a shard changed"));
    ok(out);
    assert_same_results(&whole, &sharded);
    std::fs::remove_file(sharded.join("shard=2/summary.parquet")).unwrap();
    refused(
        eha_mc(&["summary", arg(&sharded)], None),
        &["shard=2", "is not complete"],
    );

    // Two pods of a Kubernetes indexed job, merged by `tune` on first use.
    let k8s = dir.path().join("k8s");
    for index in ["1", "0"] {
        ok(shard(
            &file,
            &k8s,
            &["--shards", "2"],
            &[("JOB_COMPLETION_INDEX", index)],
        ));
    }
    ok(eha_mc(
        &["tune", arg(&k8s), "--max-false-alarm", "0.5"],
        None,
    ));
    assert_same_results(&whole, &k8s);
}

/// A quasi-random campaign: three shards, one in chunks of 3 runs, merge into the unsharded
/// results row for row (each run is its Sobol point whichever shard runs it).
#[test]
fn sobol_shards_merge_into_the_unsharded_results_row_for_row() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("small-sobol.toml");
    let text = common::SMALL.replacen("runs = 24\n", "runs = 24\nsampling = \"sobol\"\n", 1);
    assert!(text.contains("sobol"));
    std::fs::write(&file, text).unwrap();
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));
    let sharded = dir.path().join("sharded");
    for (i, extra) in [(0, None), (1, Some("3")), (2, None)] {
        let spec = format!("{i}/3");
        let mut args = vec!["--shard", spec.as_str()];
        if let Some(n) = extra {
            args.extend(["--chunk-runs", n]);
        }
        ok(shard(&file, &sharded, &args, &[]));
    }
    ok(eha_mc(&["summary", arg(&sharded)], None));
    assert_same_results(&whole, &sharded);
    let written = std::fs::read_to_string(whole.join("campaign.toml")).unwrap();
    assert!(written.contains("sampling = \"sobol\""), "{written}");
}

#[test]
fn shards_that_do_not_belong_together_are_not_merged() {
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let out = dir.path().join("mixed");
    ok(shard(&file, &out, &["--shard", "0/2", "--runs", "10"], &[]));
    ok(shard(&file, &out, &["--shard", "1/2", "--runs", "12"], &[]));
    refused(
        eha_mc(&["summary", arg(&out)], None),
        &["shard=1", "of another campaign"],
    );
    assert!(!out.join("summary.parquet").exists(), "nothing merged");

    let out = dir.path().join("incomplete");
    ok(shard(&file, &out, &["--shard", "0/2"], &[]));
    std::fs::create_dir_all(out.join("shard=1/chunks")).unwrap();
    refused(
        eha_mc(&["report", arg(&out)], None),
        &["shard=1", "is not complete", "--resume"],
    );

    refused(
        shard(&file, &out, &["--shards", "2"], &[]),
        &["JOB_COMPLETION_INDEX is not set", "--shard I/N"],
    );
    refused(
        shard(&file, &out, &["--shard", "2/2"], &[]),
        &["--shard 2/2", "allowed 0 to 1"],
    );
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_COUNT", "2"),
    ];
    refused(shard(&file, &out, &[], &slurm), &["SLURM_ARRAY_TASK_MIN"]);
}
