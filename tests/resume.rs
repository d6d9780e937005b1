//! Interruption: a campaign killed part-way (SIGKILL) or stopped with Ctrl-C (SIGINT) leaves
//! only whole chunk files, and `--resume` finishes it with the results of an uninterrupted
//! run.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{arg, assert_same_results, eha_mc, ok, read_with_metadata, refused, run_campaign};

/// 40 s full-plant runs, enough of them that a campaign on one thread takes seconds, in
/// chunks of 5 runs.
const LONG: &str = r#"
name = "long"
seed = 11
runs = 400
duration_s = 40.0
[load]
f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
[sensor]
sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
[fault]
onset_s = { dist = "uniform", min = 5.0, max = 30.0 }
duration_s = 5.0
[fault.mix]
none = 1.0
jam = 1.0
force = 1.0
[decision]
gammas = [1.0, 2.0]
confirmations = [1, 10]
"#;

fn long_campaign(dir: &Path) -> PathBuf {
    let path = dir.join("long.toml");
    std::fs::write(&path, LONG).unwrap();
    path
}

/// [`LONG`] with its quantities drawn from a scrambled Sobol sequence.
fn long_sobol_campaign(dir: &Path) -> PathBuf {
    let path = dir.join("long-sobol.toml");
    let text = LONG.replacen("runs = 400\n", "runs = 400\nsampling = \"sobol\"\n", 1);
    assert!(text.contains("sobol"));
    std::fs::write(&path, text).unwrap();
    path
}

fn start(file: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_eha-mc"))
        .args([
            "campaign",
            arg(file),
            "--out",
            arg(out),
            "--chunk-runs",
            "5",
        ])
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary starts")
}

/// Chunk files (`runs-*` and `scores-*`) in `out/chunks`, and the other names there.
fn chunk_files(out: &Path) -> (Vec<PathBuf>, Vec<String>) {
    let (mut chunks, mut others) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(out.join("chunks")).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".parquet") && !name.starts_with('.') {
            chunks.push(entry.path());
        } else {
            others.push(name);
        }
    }
    chunks.sort();
    (chunks, others)
}

/// Wait until at least `n` chunks are complete.
fn wait_for_chunks(out: &Path, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !out.join("chunks").exists() || chunk_files(out).0.len() < 2 * n {
        assert!(Instant::now() < deadline, "no chunks appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Every chunk file reads back whole; returns the runs they hold.
fn runs_in_chunks(out: &Path) -> u64 {
    let (chunks, _) = chunk_files(out);
    let mut runs = 0;
    for path in &chunks {
        let (table, meta) = read_with_metadata(path);
        assert!(table.num_rows() > 0, "{}", path.display());
        assert!(meta.iter().any(|(k, _)| k == "eha_mc.campaign_toml"));
        if path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("runs-")
        {
            runs += table.num_rows() as u64;
        }
    }
    runs
}

fn resume(file: &Path, out: &Path) -> String {
    let res = eha_mc(
        &["campaign", arg(file), "--out", arg(out), "--resume"],
        Some(2),
    );
    let stderr = String::from_utf8_lossy(&res.stderr).into_owned();
    ok(res);
    stderr
}

#[test]
fn a_killed_campaign_resumes_to_the_uninterrupted_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = long_campaign(dir.path());
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));

    let out = dir.path().join("killed");
    let mut child = start(&file, &out);
    wait_for_chunks(&out, 3);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !out.join("summary.parquet").exists(),
        "killed before the end"
    );
    let saved = runs_in_chunks(&out);
    assert!((15..400).contains(&saved), "{saved} runs saved");

    refused(
        eha_mc(&["campaign", arg(&file), "--out", arg(&out)], None),
        &["holds an interrupted campaign", "--resume", "--force"],
    );
    refused(
        eha_mc(
            &[
                "campaign",
                arg(&file),
                "--out",
                arg(&out),
                "--runs",
                "399",
                "--resume",
            ],
            None,
        ),
        &["holds another campaign", "runs = 400", "runs = 399"],
    );
    // A failure part-way (a folder where a chunk file must go) keeps the chunks written
    // before it, says so, and the next --resume goes on from there.
    let blocked = out.join(format!(
        "chunks/scores-{:012}-{:012}.parquet",
        saved + 10,
        saved + 15
    ));
    std::fs::create_dir(&blocked).unwrap();
    let failed = eha_mc(
        &[
            "campaign",
            arg(&file),
            "--out",
            arg(&out),
            "--resume",
            "--chunk-runs",
            "5",
        ],
        Some(2),
    );
    let stderr = refused(
        failed,
        &[
            &format!("{} of 400 runs are saved", saved + 10),
            "continue with `eha-mc campaign",
            &blocked.display().to_string(),
        ],
    );
    std::fs::remove_dir(&blocked).unwrap();
    assert_eq!(runs_in_chunks(&out), saved + 10, "{stderr}");

    let said = resume(&file, &out);
    assert!(
        said.contains(&format!(
            "resuming: {} of 400 runs are already done",
            saved + 10
        )),
        "{said}"
    );
    assert!(
        !out.join("chunks").exists(),
        "chunks are gone once assembled"
    );
    assert_same_results(&whole, &out);

    let said = resume(&file, &out);
    assert!(
        said.contains("already holds this campaign's finished results"),
        "{said}"
    );
}

/// A quasi-random campaign's run is a function of (seed, run id) as a random one's is, so a
/// killed one resumes to the uninterrupted results too.
#[test]
fn a_killed_sobol_campaign_resumes_to_the_uninterrupted_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = long_sobol_campaign(dir.path());
    let out = dir.path().join("killed");
    let mut child = start(&file, &out);
    wait_for_chunks(&out, 3);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let saved = runs_in_chunks(&out);
    assert!((15..400).contains(&saved), "{saved} runs saved");
    let said = resume(&file, &out);
    assert!(said.contains("runs are already done"), "{said}");
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));
    assert_same_results(&whole, &out);
}

/// Send `signal` once two chunks are written; the campaign must stop cleanly after its chunk in
/// progress, say how to resume, and resume to the uninterrupted results.
fn stops_cleanly_on(signal: &str) {
    let dir = tempfile::tempdir().unwrap();
    let file = long_campaign(dir.path());
    let out = dir.path().join("stopped");
    let child = start(&file, &out);
    wait_for_chunks(&out, 2);
    let sent = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let res = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(130), "{signal}: {stderr}");
    let saved = runs_in_chunks(&out);
    assert!(
        stderr.contains(&format!("interrupted: {saved} of 400 runs are saved")),
        "{stderr}"
    );
    assert!(stderr.contains("--resume`"), "{stderr}");
    let (_, others) = chunk_files(&out);
    assert!(others.is_empty(), "no temporaries left: {others:?}");
    assert!(saved < 400, "stopped early");

    resume(&file, &out);
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));
    assert_same_results(&whole, &out);
}

#[test]
fn ctrl_c_stops_after_the_chunk_in_progress_and_says_how_to_resume() {
    stops_cleanly_on("-INT");
}

/// What Slurm (at the time limit, or on scancel) and Kubernetes send before they kill.
#[test]
fn sigterm_stops_like_ctrl_c() {
    stops_cleanly_on("-TERM");
}

#[test]
fn resume_starts_a_fresh_folder_and_refuses_a_foreign_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = common::small_campaign(dir.path());
    let out = dir.path().join("fresh");
    resume(&file, &out);
    assert_eq!(
        read_with_metadata(&out.join("runs.parquet")).0.num_rows(),
        24
    );

    // A simulation's folder holds scores.parquet and the same campaign.toml, but is not a
    // campaign to resume.
    let sim = dir.path().join("sim");
    ok(eha_mc(&["simulate", arg(&file), "--out", arg(&sim)], None));
    let resume_into = |folder: &Path| {
        eha_mc(
            &["campaign", arg(&file), "--out", arg(folder), "--resume"],
            None,
        )
    };
    refused(resume_into(&sim), &["holds a simulation", "trace.parquet"]);
    std::fs::remove_file(sim.join("trace.parquet")).unwrap();
    std::fs::remove_file(sim.join("campaign.toml")).unwrap();
    refused(
        resume_into(&sim),
        &["no campaign.toml", "cannot be resumed"],
    );
}

/// A chunk cut short (as a filesystem that does not keep renames atomic can leave one), one
/// holding another chunk's scores, and one with a column missing are named on stderr, set
/// aside into `damaged/` and run again: the results equal the uninterrupted ones.
#[test]
fn resume_sets_damaged_chunks_aside_and_runs_them_again() {
    let dir = tempfile::tempdir().unwrap();
    let file = common::small_campaign(dir.path());
    let whole = dir.path().join("whole");
    run_campaign(&file, &whole, Some(2));

    // Save chunks 0..16 of 24, in chunks of 4 runs: a folder where the chunk 16..20 must go
    // stops the campaign there (resumed from a folder holding only that and campaign.toml).
    let out = dir.path().join("damaged");
    let chunk =
        |kind: &str, a: u64| out.join(format!("chunks/{kind}-{a:012}-{:012}.parquet", a + 4));
    std::fs::create_dir_all(chunk("scores", 16)).unwrap();
    std::fs::copy(whole.join("campaign.toml"), out.join("campaign.toml")).unwrap();
    let campaign = |extra: &[&str]| {
        let args = [
            &[
                "campaign",
                arg(&file),
                "--out",
                arg(&out),
                "--chunk-runs",
                "4",
            ],
            extra,
        ];
        eha_mc(&args.concat(), Some(2))
    };
    refused(campaign(&["--resume"]), &["16 of 24 runs are saved"]);
    std::fs::remove_dir(chunk("scores", 16)).unwrap();

    let truncated = chunk("runs", 0);
    let bytes = std::fs::read(&truncated).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let foreign = chunk("scores", 4);
    std::fs::copy(chunk("scores", 8), &foreign).unwrap();
    let narrowed = chunk("runs", 12);
    let (mut table, meta) = read_with_metadata(&narrowed);
    table.columns.retain(|c| c.name != "a_v");
    eha_store::write_parquet(&narrowed, &table, &meta).unwrap();

    let res = campaign(&["--resume"]);
    let stderr = String::from_utf8_lossy(&res.stderr).into_owned();
    ok(res);
    for (file, reason) in [
        (&truncated, "PAR1"),
        (&foreign, "scores of run 8 where run 4 belongs"),
        (&narrowed, "column `a_v` is missing"),
    ] {
        let said = format!("damaged chunk {}: ", file.display());
        let line = stderr.lines().find(|l| l.starts_with(&said));
        assert!(
            line.is_some_and(|l| l.contains(reason) && l.contains("set aside in")),
            "{said}... {reason}: {stderr}"
        );
    }
    assert!(
        stderr.contains("resuming: 4 of 24 runs are already done, in 1 chunks"),
        "{stderr}"
    );
    let kept = std::fs::read_dir(out.join("damaged")).unwrap().count();
    assert_eq!(kept, 6, "both files of the 3 damaged chunks are kept");
    assert!(!out.join("chunks").exists());
    assert_same_results(&whole, &out);
}

/// While a campaign writes a folder, a second one on it is refused; the lock goes with the
/// process, even when it is killed.
#[test]
fn a_second_campaign_on_a_folder_being_written_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = long_campaign(dir.path());
    let out = dir.path().join("busy");
    let mut child = start(&file, &out);
    wait_for_chunks(&out, 1);
    for extra in [&["--resume"][..], &["--force"], &[]] {
        let args = [&["campaign", arg(&file), "--out", arg(&out)], extra].concat();
        refused(
            eha_mc(&args, None),
            &[&out.display().to_string(), "another campaign is writing it"],
        );
    }
    assert!(!out.join("summary.parquet").exists());
    child.kill().unwrap(); // SIGKILL: no chance to unlock
    child.wait().unwrap();
    eha_results::FolderLock::exclusive(&out).expect("the killed campaign's lock is gone");
    assert!(
        runs_in_chunks(&out) >= 5,
        "the first campaign's chunks are kept"
    );
}
