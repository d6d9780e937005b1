//! The Slurm path for real: a job array on the one-node cluster that
//! `scripts/slurm/one-node-cluster.sh` starts, running `examples/slurm/campaign.sbatch`,
//! merged and compared row for row with the unsharded campaign.
//!
//! Runs when `SLURM_CONF` names a cluster; `.ci/run` starts one and sets
//! `EHA_MC_REQUIRE_SLURM=1`, which turns a missing cluster into a failure.

mod common;

use std::process::Command;

use common::{arg, assert_same_results, eha_mc, ok, run_campaign, small_campaign};

const SCRIPT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/slurm/campaign.sbatch"
);

#[test]
fn a_slurm_array_gives_the_unsharded_results() {
    if std::env::var_os("SLURM_CONF").is_none() {
        assert!(
            std::env::var_os("EHA_MC_REQUIRE_SLURM").is_none(),
            "EHA_MC_REQUIRE_SLURM is set but SLURM_CONF is not: no cluster to submit to"
        );
        common::skipped(
            "a_slurm_array_gives_the_unsharded_results",
            "no Slurm cluster (SLURM_CONF unset; .ci/run starts one)",
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = small_campaign(dir.path());
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));

    let sharded = dir.path().join("sharded");
    let submitted = Command::new("sbatch")
        .args([
            "--wait",
            "--array=3-6",
            "--cpus-per-task=1",
            "--chdir",
            arg(dir.path()),
            &format!("--export=ALL,EHA_MC={}", env!("CARGO_BIN_EXE_eha-mc")),
            SCRIPT,
            arg(&file),
            arg(&sharded),
        ])
        .output()
        .expect("sbatch runs");
    let logs: String = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("eha-mc-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    assert!(
        submitted.status.success(),
        "sbatch: {}{}\njob logs:\n{logs}",
        String::from_utf8_lossy(&submitted.stdout),
        String::from_utf8_lossy(&submitted.stderr)
    );
    for i in 0..4 {
        assert!(
            logs.contains(&format!("shard {i}/4 (from the Slurm job array")),
            "task {i}: {logs}"
        );
        assert!(sharded.join(format!("shard={i}/summary.parquet")).exists());
    }
    ok(eha_mc(&["summary", arg(&sharded)], None));
    assert_same_results(&whole, &sharded);
}
