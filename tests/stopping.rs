//! Stopping rules (`[stop]`): a campaign that runs until its question is answered equals the
//! fixed-count campaign of the run count it stopped at, resumes to the uninterrupted result,
//! decides the same when sharded and merged, reaches each outcome, and refuses a bad table by
//! its key.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{arg, assert_same_results, eha_mc, ok, read_with_metadata, refused};
use eha_campaign::{Campaign, Decision, Outcome, SummaryRow};

/// The tests' campaign (short full-plant runs, every fault kind) with at most `runs` runs.
fn campaign_text(runs: u64) -> String {
    assert!(common::SMALL.contains("runs = 24\n"));
    common::SMALL.replace("runs = 24\n", &format!("runs = {runs}\n"))
}

/// The campaign with a `[stop]` table of `question` (e.g. `false_alarm_target = 0.01`) on
/// `pi` at (`gamma`, `n_c` = 1), first look at 100 runs.
fn with_stop(runs: u64, gamma: f64, question: &str) -> String {
    format!(
        "{}\n[stop]\ndetector = \"pi\"\ngamma = {gamma:?}\nn_c = 1\n{question}\nfirst_look = 100\n",
        campaign_text(runs)
    )
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn campaign(file: &Path, out: &Path, extra: &[&str], threads: usize) -> String {
    let args = [&["campaign", arg(file), "--out", arg(out)][..], extra].concat();
    ok(eha_mc(&args, Some(threads)))
}

fn decision(out: &Path) -> Decision {
    eha_results::read_decision(out)
        .unwrap()
        .expect("a stopped campaign's folder holds stop.toml")
}

fn summary_row(out: &Path, gamma: f64) -> SummaryRow {
    eha_results::read_summary(&out.join("summary.parquet"))
        .unwrap()
        .into_iter()
        .find(|r| r.detector == "pi" && r.gamma.to_bits() == gamma.to_bits() && r.n_c == 1)
        .expect("the rule's row")
}

/// What must hold of every decision, whatever its outcome: it is the first look that decides
/// (or the last one), its bound says what the outcome says, and its counts are the summary's.
fn check_decision(out: &Path, d: &Decision, max: u64) {
    let (last, earlier) = d.looks.split_last().unwrap();
    assert!(
        earlier.iter().all(|l| l.outcome == Outcome::Undecided),
        "{d:?}"
    );
    assert_eq!(
        d.looks.iter().map(|l| l.runs).collect::<Vec<_>>(),
        d.planned_looks[..d.looks.len()],
        "looks at the planned counts, in order"
    );
    assert_eq!((last.runs, last.outcome), (d.runs, d.outcome));
    let (lo, hi) = (d.lo.unwrap(), d.hi.unwrap());
    match (d.outcome, d.question.as_str()) {
        (Outcome::Shown, "false_alarm_target") => assert!(hi <= d.target),
        (Outcome::Refuted, "false_alarm_target") => assert!(lo > d.target),
        (Outcome::Undecided, "false_alarm_target") => {
            assert!(lo <= d.target && d.target < hi);
            assert_eq!(d.runs, max, "undecided only at the last look");
        }
        (Outcome::Met, "relative_width") => {
            assert!(hi - lo <= d.target * d.estimate.unwrap());
        }
        (Outcome::Undecided, "relative_width") => {
            let width = d.estimate.map(|p| (hi - lo) / p);
            assert!(width.is_none_or(|w| w > d.target), "{width:?}");
            assert_eq!(d.runs, max, "undecided only at the last look");
        }
        other => panic!("{other:?}"),
    }
    let confidence = 1.0 - 0.05 / d.planned_looks.len() as f64;
    assert!((d.confidence - confidence).abs() < 1e-15);
    assert!(d.method.contains("Clopper-Pearson") && d.method.contains("Bonferroni"));
    // The summary's row at the rule's threshold says what the decision counted.
    let row = summary_row(out, d.gamma);
    assert_eq!(
        (row.runs, row.fa_runs, row.diverged),
        (d.counted, d.false_alarms, d.diverged)
    );
    assert_eq!(row.runs + row.diverged, d.runs);
    let runs = read_with_metadata(&out.join("runs.parquet")).0.num_rows();
    assert_eq!(runs as u64, d.runs);
}

/// A stopped campaign's files against a fixed-count campaign's of its count: the same rows;
/// the footers differ only in the resolved campaign (`runs` is the maximum and `[stop]` is
/// there) and in the stopping rule's interval method.
fn assert_equal_to_fixed_count(fixed: &Path, stopped: &Path, max: u64) {
    for file in ["runs.parquet", "scores.parquet", "summary.parquet"] {
        let (a, meta_a) = read_with_metadata(&fixed.join(file));
        let (b, meta_b) = read_with_metadata(&stopped.join(file));
        assert!(a.num_rows() > 0, "{file}");
        assert_eq!(a, b, "{file}: rows");
        let method = meta_b
            .iter()
            .find(|(k, _)| k == "eha_mc.stop_interval_method")
            .map(|(_, v)| v.as_str());
        assert!(
            method.is_some_and(|m| m.contains("Clopper-Pearson")),
            "{file}"
        );
        let toml = |meta: &eha_store::Metadata| {
            let text = &meta
                .iter()
                .find(|(k, _)| k == "eha_mc.campaign_toml")
                .unwrap()
                .1;
            Campaign::parse(text, Path::new(file)).unwrap()
        };
        let (toml_a, toml_b) = (toml(&meta_a), toml(&meta_b));
        assert_eq!(toml_b.runs, max);
        let mut as_fixed = toml_b.spec.clone();
        as_fixed.stop = None;
        as_fixed.runs = toml_a.runs;
        let as_fixed = Campaign::resolve(as_fixed, Path::new(file)).unwrap();
        assert_eq!(as_fixed.resolved_toml(), toml_a.resolved_toml(), "{file}");
        let other = |meta: eha_store::Metadata| -> Vec<(String, String)> {
            meta.into_iter()
                .filter(|(k, _)| k != "eha_mc.campaign_toml" && k != "eha_mc.stop_interval_method")
                .collect()
        };
        assert_eq!(
            other(meta_a),
            other(meta_b),
            "{file}: the rest of the footer"
        );
    }
}

#[test]
fn a_stopped_campaign_equals_the_fixed_count_campaign_of_its_count() {
    let dir = tempfile::tempdir().unwrap();
    let max = 1600;
    let file = write(
        dir.path(),
        "stop.toml",
        &with_stop(max, 2.0, "false_alarm_target = 0.01"),
    );
    let stopped = dir.path().join("stopped");
    let said = campaign(&file, &stopped, &[], 2);
    let d = decision(&stopped);
    assert_eq!(d.outcome, Outcome::Shown, "{said}");
    assert!(d.runs < max, "it stopped before the maximum: {d:?}");
    check_decision(&stopped, &d, max);
    assert!(
        said.contains(&format!("shown at {} runs", d.runs)) && said.contains("Clopper-Pearson"),
        "{said}"
    );

    // The same file without `[stop]`, run for the count it stopped at.
    let fixed_file = write(dir.path(), "fixed.toml", &campaign_text(max));
    let fixed = dir.path().join("fixed");
    campaign(&fixed_file, &fixed, &["--runs", &d.runs.to_string()], 2);
    assert_equal_to_fixed_count(&fixed, &stopped, max);

    // `tune` takes the rule's intervals on the stopped folder and Wilson's on the fixed one:
    // the same runs, a wider bound where the run count was chosen by the looks.
    let tune = |out: &Path| {
        let args = [
            "tune",
            arg(out),
            "--max-false-alarm",
            "0.01",
            "--detector",
            "pi",
        ];
        ok(eha_mc(&args, Some(1)))
    };
    let (on_stopped, on_fixed) = (tune(&stopped), tune(&fixed));
    let note = format!("Clopper-Pearson at confidence {:.4}", d.confidence);
    assert!(on_stopped.contains(&note), "{on_stopped}");
    assert!(!on_fixed.contains("Clopper-Pearson"), "{on_fixed}");
    let row = summary_row(&stopped, 2.0);
    let corrected = eha_campaign::clopper_pearson(row.fa_runs, row.runs, d.confidence).unwrap();
    assert!(
        corrected.2 > row.fa.unwrap().2,
        "{corrected:?} against {:?}",
        row.fa
    );
    // The grid's answer (or, where none meets the target, its closest point) carries the
    // rule's bound of that point.
    let grid_line = on_stopped
        .lines()
        .find(|l| l.starts_with("pi: "))
        .expect("a grid line for pi");
    let (gamma, n_c, bound) = if let Some(rest) = grid_line.strip_prefix("pi: gamma = ") {
        let (gamma, rest) = rest.split_once(", n_c = ").unwrap();
        let (n_c, rest) = rest.split_once(" (P(false alarm) <= ").unwrap();
        (gamma, n_c, rest.split_once(';').unwrap().0)
    } else {
        let rest = grid_line
            .split_once("the lowest bound is ")
            .expect(grid_line)
            .1;
        let (bound, rest) = rest.split_once(" at gamma = ").unwrap();
        let (gamma, n_c) = rest.split_once(", n_c = ").unwrap();
        (gamma, n_c, bound)
    };
    let at = eha_results::read_summary(&stopped.join("summary.parquet"))
        .unwrap()
        .into_iter()
        .find(|r| r.detector == "pi" && r.gamma.to_string() == gamma && r.n_c.to_string() == n_c)
        .expect(grid_line);
    let rule = eha_campaign::clopper_pearson(at.fa_runs, at.runs, d.confidence).unwrap();
    assert_eq!(bound, format!("{:.4}", rule.2), "{grid_line}");
    // A report says so too, and tunes on the same intervals.
    let report = |out: &Path| {
        let args = ["report", arg(out), "--max-false-alarm", "0.01"];
        ok(eha_mc(&args, Some(1)));
        std::fs::read_to_string(out.join("report").join("report.md")).unwrap()
    };
    let (stopped_md, fixed_md) = (report(&stopped), report(&fixed));
    assert!(
        stopped_md.contains("stopping rule stopped it"),
        "{stopped_md}"
    );
    assert!(!fixed_md.contains("stopping rule stopped it"), "{fixed_md}");

    // Looks are at run counts, not at chunk ends: another chunk size and thread count give
    // the same decision and the same files.
    let other = dir.path().join("other");
    campaign(&file, &other, &["--chunk-runs", "7"], 1);
    assert_same_results(&stopped, &other);
    assert_eq!(decision(&other), d);
}

#[test]
fn each_outcome_is_reached() {
    let dir = tempfile::tempdir().unwrap();
    // pi at gamma = 1 false-alarms in about half the runs, at gamma = 2 in none of the
    // tests' campaign; a first run of 400 gives the estimate an undecided target sits on.
    let max = 400;
    let probe = dir.path().join("probe");
    campaign(
        &write(dir.path(), "probe.toml", &campaign_text(max)),
        &probe,
        &[],
        2,
    );
    let (p_half, p_zero) = (summary_row(&probe, 1.0), summary_row(&probe, 2.0));
    let p_half = p_half.fa.unwrap().0;
    assert!(p_half > 0.2 && p_half < 0.8, "{p_half}");
    assert_eq!(p_zero.fa_runs, 0);

    let cases = [
        (2.0, "false_alarm_target = 0.05".to_owned(), Outcome::Shown),
        (
            1.0,
            "false_alarm_target = 0.05".to_owned(),
            Outcome::Refuted,
        ),
        (
            1.0,
            format!("false_alarm_target = {p_half:?}"),
            Outcome::Undecided,
        ),
        (1.0, "relative_width = 0.5".to_owned(), Outcome::Met),
        // Zero false alarms never give a relative width.
        (2.0, "relative_width = 0.5".to_owned(), Outcome::Undecided),
    ];
    for (i, (gamma, question, outcome)) in cases.iter().enumerate() {
        let file = write(
            dir.path(),
            &format!("case{i}.toml"),
            &with_stop(max, *gamma, question),
        );
        let out = dir.path().join(format!("case{i}"));
        let said = campaign(&file, &out, &[], 2);
        let d = decision(&out);
        assert_eq!(d.outcome, *outcome, "{question} at gamma = {gamma}: {said}");
        check_decision(&out, &d, max);
        assert!(
            said.contains(&format!("{outcome} at {} runs", d.runs)),
            "{said}"
        );
        // A finished folder resumed prints the decision again and changes nothing.
        let again = campaign(&file, &out, &["--resume"], 2);
        assert!(
            again.contains(&format!("{outcome} at {} runs", d.runs)),
            "{again}"
        );
        assert_eq!(decision(&out), d);
    }
}

/// Chunks in `out/chunks`: whole `runs-*` files.
fn runs_chunks(out: &Path) -> usize {
    std::fs::read_dir(out.join("chunks")).map_or(0, |entries| {
        entries
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with("runs-"))
            .count()
    })
}

#[test]
fn a_killed_stopping_campaign_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let max = 1600;
    // 20 s runs, so that one thread takes seconds to reach the deciding look.
    let text = with_stop(max, 2.0, "false_alarm_target = 0.01")
        .replace("duration_s = 4.0\n", "duration_s = 20.0\n");
    let file = write(dir.path(), "stop.toml", &text);
    let whole = dir.path().join("whole");
    campaign(&file, &whole, &[], 2);
    let d = decision(&whole);
    assert!(
        d.looks.len() >= 3,
        "decided late enough to be killed on the way: {d:?}"
    );

    let out = dir.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_eha-mc"))
        .args([
            "campaign",
            arg(&file),
            "--out",
            arg(&out),
            "--chunk-runs",
            "5",
        ])
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Past the first look (100 runs, 20 chunks), before the deciding one.
    let deadline = Instant::now() + Duration::from_secs(120);
    while runs_chunks(&out) < 30 {
        assert!(Instant::now() < deadline, "no chunks appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !out.join("summary.parquet").exists(),
        "killed before the end"
    );
    assert!(
        !out.join("stop.toml").exists(),
        "killed before the decision"
    );
    let saved = 5 * runs_chunks(&out) as u64;
    assert!(saved < d.runs, "{saved} runs saved");

    // Resumed in chunks of the default size: chunks still end at the looks.
    let res = eha_mc(
        &["campaign", arg(&file), "--out", arg(&out), "--resume"],
        Some(2),
    );
    let stderr = String::from_utf8_lossy(&res.stderr).into_owned();
    ok(res);
    assert!(
        stderr.contains(&format!("resuming: {saved} of {max} runs")),
        "{stderr}"
    );
    assert_same_results(&whole, &out);
    assert_eq!(decision(&out), d);
    assert!(!out.join("chunks").exists());
}

#[test]
fn shards_run_their_whole_share_and_the_merge_decides() {
    let dir = tempfile::tempdir().unwrap();
    let max = 1600;
    let file = write(
        dir.path(),
        "stop.toml",
        &with_stop(max, 2.0, "false_alarm_target = 0.01"),
    );
    let whole = dir.path().join("whole");
    campaign(&file, &whole, &[], 2);
    let d = decision(&whole);
    assert!(d.runs < max, "{d:?}");

    let sharded = dir.path().join("sharded");
    for i in 0..3 {
        campaign(&file, &sharded, &["--shard", &format!("{i}/3")], 2);
        let shard = sharded.join(format!("shard={i}"));
        assert!(!shard.join("stop.toml").exists(), "a shard does not decide");
        let rows = read_with_metadata(&shard.join("runs.parquet")).0.num_rows() as u64;
        assert_eq!(
            rows,
            (i + 1) * max / 3 - i * max / 3,
            "shard {i} ran its whole share"
        );
    }
    let said = ok(eha_mc(&["summary", arg(&sharded)], None));
    assert!(
        said.contains(&format!("shown at {} runs", d.runs)),
        "{said}"
    );
    assert_same_results(&whole, &sharded);
    assert_eq!(decision(&sharded), d);
}

#[test]
fn bad_stop_tables_are_refused_by_key() {
    let dir = tempfile::tempdir().unwrap();
    let base = campaign_text(100);
    let stop = |body: &str| format!("{base}\n[stop]\n{body}\n");
    let rule = "detector = \"pi\"\ngamma = 2.0\nn_c = 1";
    let cases = [
        (
            stop("detector = \"eq10_full\"\ngamma = 2.0\nn_c = 1\nfalse_alarm_target = 0.01"),
            vec!["`stop.detector`", "eq10_full", "it scores pi, fo"],
        ),
        (
            stop("detector = \"pi\"\ngamma = 1.5\nn_c = 1\nfalse_alarm_target = 0.01"),
            vec![
                "`stop.gamma`",
                "1.5 is not on the campaign's grid",
                "decision.gammas",
            ],
        ),
        (
            stop("detector = \"pi\"\ngamma = 2.0\nn_c = 5\nfalse_alarm_target = 0.01"),
            vec!["`stop.n_c`", "decision.confirmations = [1, 10]"],
        ),
        (
            stop(&format!(
                "{rule}\nfalse_alarm_target = 0.01\nrelative_width = 0.5"
            )),
            vec!["`stop.false_alarm_target`", "both given"],
        ),
        (stop(rule), vec!["`stop`", "no question"]),
        (
            stop(&format!("{rule}\nfalse_alarm_target = 1.5")),
            vec!["`stop.false_alarm_target`", "strictly between 0 and 1"],
        ),
        (
            stop(&format!("{rule}\nfalse_alarm_target = 0.0")),
            vec!["`stop.false_alarm_target`", "strictly between 0 and 1"],
        ),
        (
            stop(&format!("{rule}\nrelative_width = -1.0")),
            vec!["`stop.relative_width`", "greater than 0"],
        ),
        (
            stop(&format!(
                "{rule}\nfalse_alarm_target = 0.01\nfirst_look = 0"
            )),
            vec!["`stop.first_look`", "at least 1"],
        ),
        (
            stop(&format!("{rule}\nfalse_alarm_target = 0.01\nmax_runs = 10")),
            vec!["unknown field `max_runs`"],
        ),
    ];
    for (i, (text, names)) in cases.iter().enumerate() {
        let file = write(dir.path(), &format!("bad{i}.toml"), text);
        let out = dir.path().join(format!("out{i}"));
        let stderr = refused(
            eha_mc(&["campaign", arg(&file), "--out", arg(&out)], None),
            names,
        );
        assert!(stderr.contains(&format!("bad{i}.toml")), "{stderr}");
        assert!(
            !out.exists(),
            "nothing written for a refused file: {stderr}"
        );
    }
}
