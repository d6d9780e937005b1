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

/// The scorer as first written (a struct per grid point, one loop with every branch, no
/// shortcut), to check the faster one against.
struct Reference {
    tallies: Vec<Tally>,
    engaged: bool,
    t_on: Option<f64>,
    peak_ratio: Option<f64>,
}

#[derive(Clone, Copy)]
struct Tally {
    decision: crate::decision::Decision,
    alarm: bool,
    false_alarm: bool,
    detected_at: Option<f64>,
    fall: Option<f64>,
    clear_after_release: Option<f64>,
    fa_samples: u64,
    fa_episodes: u32,
}

impl Reference {
    fn new(grid: &Grid) -> Self {
        let tallies = grid
            .points()
            .map(|(gamma, n_c)| Tally {
                decision: crate::decision::Decision::new(gamma, n_c),
                alarm: false,
                false_alarm: false,
                detected_at: None,
                fall: None,
                clear_after_release: None,
                fa_samples: 0,
                fa_episodes: 0,
            })
            .collect();
        Self {
            tallies,
            engaged: false,
            t_on: None,
            peak_ratio: None,
        }
    }

    fn update(
        &mut self,
        t: f64,
        f_hat: f64,
        bound: f64,
        region: Region,
        mut alarm_out: impl FnMut(usize, bool),
    ) {
        let is_false = region.alarm_is_false();
        if is_false {
            let ratio = f_hat.abs() / bound;
            self.peak_ratio = Some(self.peak_ratio.map_or(ratio, |p| p.max(ratio)));
        }
        if let Region::Fault { t_on } = region {
            self.engaged = true;
            self.t_on = Some(t_on);
        }
        let release = region.release();
        for (i, tally) in self.tallies.iter_mut().enumerate() {
            let alarm = tally.decision.update(f_hat, bound);
            alarm_out(i, alarm);
            if let Region::Fault { .. } = region
                && alarm
                && tally.detected_at.is_none()
            {
                tally.detected_at = Some(t);
            }
            if let Region::Fault { .. } = region
                && tally.detected_at.is_some()
            {
                if tally.alarm && !alarm {
                    tally.fall = Some(t);
                } else if alarm {
                    tally.fall = None;
                }
            }
            if let Some(t_off) = release
                && tally.clear_after_release.is_none()
                && !alarm
            {
                tally.clear_after_release = Some((t - t_off).max(0.0));
            }
            let false_now = is_false && alarm;
            if false_now {
                tally.fa_samples += 1;
                if !tally.false_alarm {
                    tally.fa_episodes += 1;
                }
            }
            tally.false_alarm = false_now;
            tally.alarm = alarm;
        }
    }

    fn scores(&self) -> Vec<Score> {
        self.tallies
            .iter()
            .map(|t| Score {
                gamma: t.decision.gamma,
                n_c: t.decision.n_c,
                detected: self.engaged.then_some(t.detected_at.is_some()),
                latency: t
                    .detected_at
                    .zip(self.t_on)
                    .map(|(t_det, t_on)| t_det - t_on),
                false_alarm: t.fa_episodes > 0,
                fa_episodes: t.fa_episodes,
                fa_time: t.fa_samples as f64 * T_S,
                fall: t.fall,
                clear_after_release: t.clear_after_release,
            })
            .collect()
    }
}

/// The scorer's update (shortcuts for samples below every threshold and for samples within
/// the band of settled alarms, one loop per kind of region) decides and scores exactly as
/// the update first written, on estimates that walk below and above every threshold through
/// all four regions, with long runs above every threshold in three and between thresholds in
/// three.
#[test]
fn update_is_the_reference_update() {
    let grid = Grid {
        gammas: vec![1.0, 1.25, 1.5, 2.0],
        confirmations: vec![1, 3, 10],
    };
    for seed in 1..6u64 {
        let mut fast = Scorer::new(&grid, T_S);
        let mut reference = Reference::new(&grid);
        let mut state = 0x2545_f491_4f6c_dd1du64 ^ seed;
        let (mut shortcuts, mut counted, mut partial) = (0, 0, 0);
        for k in 0..4000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            // Bursts at random; before the release at 2 s, an alarm on every point that falls
            // and stays off, then one that outlasts the release.
            let burst = (k + 31 * seed as usize) % 97 < 12;
            let long = [500..700, 1200..1400, 1940..1960, 2000..2010, 2600..2800];
            // Long runs between the thresholds: the alarms below on, those above off.
            let between = [300..450, 1500..1700, 3000..3300];
            let size = if long.iter().any(|r| r.contains(&k)) {
                3.0
            } else if between.iter().any(|r| r.contains(&k)) {
                1.3 + 0.1 * u
            } else if (1960..2000).contains(&k) {
                0.0
            } else if burst {
                2.5 * u + 0.5
            } else {
                0.9 * u
            };
            let f_hat = if k % 2 == 0 { size } else { -size };
            let t = k as f64 * 1e-3;
            let region = region(t);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let was_quiet = fast.quiet;
            if let Some(band) = fast.settled
                && band.kind == region.kind()
                && band.holds(f_hat, 1.0)
            {
                // Every alarm on, or those below the estimate.
                if band.hi.is_infinite() {
                    counted += 1;
                } else {
                    partial += 1;
                }
            }
            fast.update_with(t, f_hat, 1.0, region, |i, alarm| a.push((i, alarm)));
            reference.update(t, f_hat, 1.0, region, |i, alarm| b.push((i, alarm)));
            assert_eq!(a, b, "seed {seed}, sample {k}");
            if k % 50 == 0 {
                assert_eq!(fast.scores(), reference.scores(), "seed {seed}, sample {k}");
            }
            if was_quiet && f_hat.abs() <= 1.0 {
                shortcuts += 1;
            }
        }
        assert!(shortcuts > 1000, "the shortcut was taken {shortcuts} times");
        assert!(counted > 400, "{counted} saturated samples counted");
        assert!(partial > 400, "{partial} samples counted in a partial band");
        assert_eq!(fast.scores(), reference.scores());
        assert_eq!(fast.peak_ratio(), reference.peak_ratio);
        assert!(
            fast.scores().iter().any(|s| s.fall.is_some()),
            "{:?}",
            fast.scores()
        );
        assert!(fast.scores().iter().any(|s| s.fa_episodes > 1));
        assert!(
            fast.scores()
                .iter()
                .any(|s| s.clear_after_release.is_some_and(|c| c > 0.0))
        );
    }
}

/// The peak ratio skips the division for samples that cannot be a new peak, and still equals
/// the largest `|F_hat| / bound` exactly, also for estimates within an ulp of the peak.
#[test]
fn peak_ratio_is_the_largest_quotient() {
    let grid = Grid::default();
    let mut state = 0x1234_5678_9abc_def1u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for round in 0..50 {
        let mut scorer = Scorer::new(&grid, T_S);
        let mut peak: Option<f64> = None;
        for k in 0..2000 {
            let bound = 100.0 + 20.0 * next();
            let f_hat = match (k + round) % 5 {
                // Next to the peak so far, by a few ulps either way.
                0 | 1 => peak.map_or(50.0, |p| {
                    let x = p * bound;
                    let ulps = (next() * 16.0) as i64 - 8;
                    f64::from_bits((x.to_bits() as i64 + ulps) as u64)
                }),
                2 => -(150.0 * next()),
                3 => f64::NAN,
                _ => 120.0 * next(),
            };
            scorer.update(k as f64 * T_S, f_hat, bound, Region::Healthy);
            let ratio = f_hat.abs() / bound;
            peak = Some(peak.map_or(ratio, |p| p.max(ratio)));
            assert_eq!(
                scorer.peak_ratio().map(f64::to_bits),
                peak.map(f64::to_bits),
                "round {round}, sample {k}"
            );
        }
    }
}

/// The shortcut's proof, on its own: wherever [`keeps_peak`] holds, `max` keeps the peak
/// bit for bit, for peaks and bounds across the range (subnormal, tiny, huge, infinite, NaN,
/// zero and negative bounds) and estimates within a few ulps of `peak * bound` either way.
#[test]
fn keeps_peak_proves_the_peak_stays() {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut bits = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let specials = [
        0.0,
        -1.0,
        f64::MIN_POSITIVE,
        f64::MIN_POSITIVE * 0.5,
        f64::INFINITY,
        f64::NAN,
        1e-300,
        1e300,
    ];
    let (mut kept, mut tried) = (0u32, 0u32);
    // Positive finite floats of any exponent, now and then a special value.
    let any = |bits: u64| {
        if bits.is_multiple_of(16) {
            specials[(bits >> 4) as usize % specials.len()]
        } else {
            f64::from_bits(bits >> 2)
        }
    };
    for _ in 0..200_000 {
        let (peak, bound) = (any(bits()), any(bits()));
        let x = peak * bound;
        let ulps = (bits() % 33) as i64 - 16;
        let a = if x.is_finite() && x > 0.0 {
            f64::from_bits((x.to_bits() as i64 + ulps).max(0) as u64)
        } else {
            any(bits())
        };
        tried += 1;
        if keeps_peak(a, peak_floor(peak), bound) {
            kept += 1;
            assert_eq!(
                peak.max(a / bound).to_bits(),
                peak.to_bits(),
                "peak {peak:e}, bound {bound:e}, |f_hat| {a:e}"
            );
        }
    }
    // The shortcut is taken often enough to matter, and not always.
    assert!(kept > tried / 50 && kept < tried, "{kept} of {tried}");
}
