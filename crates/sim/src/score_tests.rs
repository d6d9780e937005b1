//! Scoring on hand-made sequences: estimate 1 (below the bound) or 3 (above, at gamma 2).
use super::*;

const T_S: f64 = 0.1;

/// Regions for a fault engaged at 1.0 s and released at 2.0 s with a grace of 0.5 s.
fn region(t: f64) -> Region {
    if t < 1.0 - 1e-9 {
        Region::Healthy
    } else if t < 2.0 - 1e-9 {
        Region::Fault { t_on: 1.0 }
    } else if t < 2.5 - 1e-9 {
        Region::Grace { t_off: 2.0 }
    } else {
        Region::Released { t_off: 2.0 }
    }
}

/// Feed `alarms` (true = estimate above gamma * bound) at 0, 0.1, 0.2, ... s.
fn score(alarms: &str, n_c: u32, region: impl Fn(f64) -> Region) -> (Score, Option<f64>) {
    let grid = Grid {
        gammas: vec![2.0],
        confirmations: vec![n_c],
    };
    let mut scorer = Scorer::new(&grid, T_S);
    for (k, c) in alarms.chars().filter(|c| !c.is_whitespace()).enumerate() {
        let t = k as f64 * T_S;
        scorer.update(t, if c == '1' { 3.0 } else { 1.0 }, 1.0, region(t));
    }
    (scorer.scores()[0], scorer.peak_ratio())
}

#[test]
fn alarm_inside_the_window_is_a_detection_with_its_latency() {
    //                 0-0.9      1.0-1.9    2.0-2.4 2.5-
    let (s, peak) = score("0000000000 0001111000 00000 00000", 1, region);
    assert_eq!(s.detected, Some(true));
    assert!((s.latency.unwrap() - 0.3).abs() < 1e-12);
    assert!(!s.false_alarm && s.fa_episodes == 0 && s.fa_time == 0.0);
    assert!(
        (s.fall.unwrap() - 1.7).abs() < 1e-12,
        "alarm falls at 1.7 s"
    );
    let (chatter, _) = score("0000000000 0011011010 00000 00000", 1, region);
    assert!(
        (chatter.fall.unwrap() - 1.9).abs() < 1e-12,
        "the last fall counts: {chatter:?}"
    );
    let (held, _) = score("0000000000 0011111111 00000 00000", 1, region);
    assert_eq!(
        held.fall, None,
        "on at the window's end: it never fell inside"
    );
    assert_eq!(s.clear_after_release, Some(0.0));
    assert!(
        (peak.unwrap() - 1.0).abs() < 1e-12,
        "peak ratio over healthy samples only"
    );
}

#[test]
fn alarms_before_onset_and_after_grace_are_false_but_not_inside_the_grace() {
    let (s, peak) = score("0110000100 0000000000 11111 00110", 1, region);
    assert_eq!(s.detected, Some(false));
    assert_eq!(s.latency, None);
    assert!(s.false_alarm);
    assert_eq!(s.fa_episodes, 3, "two before onset, one after grace");
    assert!((s.fa_time - 0.5).abs() < 1e-12);
    assert!((s.clear_after_release.unwrap() - 0.5).abs() < 1e-12);
    assert!((peak.unwrap() - 3.0).abs() < 1e-12);
}

#[test]
fn alarm_held_across_the_grace_end_starts_a_false_episode() {
    let (s, _) = score("0000000000 0011111111 11111 11000", 1, region);
    assert_eq!(s.detected, Some(true));
    assert_eq!(s.fa_episodes, 1);
    assert!((s.fa_time - 0.2).abs() < 1e-12);
    assert!((s.clear_after_release.unwrap() - 0.7).abs() < 1e-12);
}

#[test]
fn confirmation_count_delays_detection_and_suppresses_short_blips() {
    let seq = "0110000000 0111111000 00000 00000";
    let (s1, _) = score(seq, 1, region);
    let (s3, _) = score(seq, 3, region);
    assert!(s1.false_alarm);
    assert!(!s3.false_alarm, "a 2-sample blip does not survive n_c = 3");
    assert!((s1.latency.unwrap() - 0.1).abs() < 1e-12);
    assert!(
        (s3.latency.unwrap() - 0.3).abs() < 1e-12,
        "two more samples to confirm"
    );
}

#[test]
fn fault_free_run_has_no_detection_and_any_alarm_is_false() {
    let (s, peak) = score("0001100000 1", 1, |_| Region::Healthy);
    assert_eq!(s.detected, None);
    assert_eq!(s.latency, None);
    assert_eq!(s.fa_episodes, 2);
    assert!((s.fa_time - 0.3).abs() < 1e-12);
    assert!((peak.unwrap() - 3.0).abs() < 1e-12);
    assert_eq!(s.clear_after_release, None);
}
