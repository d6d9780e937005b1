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

/// The largest float `gamma` in `[lo, hi)` whose product with the bound is below `|F_hat|`:
/// `critical` finds it exactly, with the product normal, subnormal or next to overflow.
#[test]
fn critical_gamma_is_the_last_float_above() {
    let mut rng = Rng(0x5851_f42d_4c95_7f2d);
    let (mut tried, mut far) = (0u32, 0u32);
    for _ in 0..200_000 {
        let (lo, hi) = (0.5, 200.0);
        let scale = [1.0, 1e-310, 1e-320, 1e300, 1e-5][rng.below(5)];
        let bound = (0.1 + 100.0 * rng.unit()) * scale;
        let a = match rng.below(3) {
            // Next to a threshold, by a few ulps either way.
            0 => {
                let x = (lo + (hi - lo) * rng.unit()) * bound;
                f64::from_bits((x.to_bits() as i64 + rng.below(9) as i64 - 4) as u64)
            }
            _ => (lo + (hi - lo) * rng.unit()) * bound,
        };
        if !exceeds(a, lo, bound) || exceeds(a, hi, bound) {
            continue;
        }
        tried += 1;
        let g = critical(a, bound, lo, hi);
        let up = f64::from_bits(g.to_bits() + 1);
        assert!(
            (lo..hi).contains(&g) && exceeds(a, g, bound) && !exceeds(a, up, bound),
            "a {a:e}, bound {bound:e}: {g:e}"
        );
        far += u32::from(g.to_bits().abs_diff((a / bound).to_bits()) > 2);
    }
    // Subnormal products put the answer far from the quotient now and then.
    assert!(tried > 100_000 && far > 1000, "{tried} {far}");
}

/// A scorer's `Debug` shows the grid's gammas and the level table's size, not the table's
/// thousands of entries (on a grid like `tune.toml`'s it printed some 3 000 numbers).
#[test]
fn a_scorer_prints_its_gammas_not_its_level_table() {
    let grid = Grid {
        gammas: (0..75).map(|i| 0.5 + 0.05 * f64::from(i)).collect(),
        confirmations: vec![1, 5, 20],
    };
    let scorer = Scorer::new(&grid, T_S);
    let printed = format!("{scorer:?}");
    let table = scorer.levels.starts.len();
    assert!(printed.contains(&format!("buckets: {table}")), "{printed}");
    assert!(
        printed.contains("sorted: [0.5, 0.55, 0.6,"),
        "the gammas are shown"
    );
    assert!(
        table > 3000 && printed.len() < 8000,
        "{} characters",
        printed.len()
    );
}

/// The level table counts the gammas at or below a float as a binary search does, on grids
/// with ties, with gammas closer than a bucket (many to a bucket), spanning 600 binades, of
/// one gamma, and at the gammas themselves, their neighbours and floats between; a table
/// one bucket off (tried: `starts` shifted by one) fails it.
#[test]
fn levels_are_the_binary_search() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let clustered: Vec<f64> = (0..300).map(|i| 1.0 + 1e-9 * f64::from(i)).collect();
    let grids: Vec<Vec<f64>> = vec![
        (0..51)
            .map(|i| 0.5 + 0.05 * f64::from(i))
            .chain([3.5, 10.0, 200.0])
            .collect(),
        vec![2.0, 1.0, 1.5, 1.0, 3.0, 3.0, 3.0],
        clustered.iter().copied().chain([1.5, 7.0]).collect(),
        vec![1e-300, 1e-5, 1.0, 1e5, 1e300],
        vec![1.25],
        (0..1000).map(|i| 0.5 * 1.006f64.powi(i)).collect(),
    ];
    let mut tried = 0u32;
    for gammas in grids {
        let mut sorted = gammas.clone();
        sorted.sort_by(f64::total_cmp);
        let levels = Levels::new(sorted.clone());
        assert!(levels.starts.len() <= 1 << LEVEL_BUCKET_BITS);
        let (lo, hi) = (sorted[0].to_bits(), sorted[sorted.len() - 1].to_bits());
        let near = sorted.iter().flat_map(|g| {
            let b = g.to_bits();
            [b.saturating_sub(1), b, b + 1]
        });
        let random: Vec<u64> = (0..20_000)
            .map(|_| lo + rng.bits() % (hi - lo + 1))
            .collect();
        for bits in near.chain(random).filter(|b| (lo..=hi).contains(b)) {
            let g = f64::from_bits(bits);
            let want = sorted.partition_point(|&x| x <= g) as u32;
            assert_eq!(levels.of(g), want, "{g:e} on {gammas:?}");
            tried += 1;
        }
    }
    assert!(tried > 100_000, "{tried}");
}

/// xorshift64: the tests' reproducible randomness.
struct Rng(u64);

impl Rng {
    fn bits(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unit(&mut self) -> f64 {
        (self.bits() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.bits() % n as u64) as usize
    }
}

/// One sample: time, estimate, bound, region.
type Sample = (f64, f64, f64, Region);

/// A run of a few thousand samples as a campaign's may be, at random: no fault, a fault that
/// never engages, one that engages and releases with a grace of 0 to 300 samples, or one
/// still engaged where the run stops (as a diverged run does); estimates that stay in one
/// mode for a while: noise about the lowest thresholds, plateaus between two gammas, above
/// every gamma, ramps through the grid, exactly at a gamma's product or an ulp off it (ties),
/// zero and NaN; bounds of the paper's kind, now and then NaN, below zero in some runs. With
/// the run's grace time, s.
fn mixed_run(rng: &mut Rng, gammas: &[f64]) -> (Vec<Sample>, f64) {
    let t_s = 1e-3;
    let n = 500 + rng.below(3500);
    let (on, off, grace) = match rng.below(5) {
        0 | 1 => (usize::MAX, usize::MAX, 0),
        2 => {
            // Still engaged at the end of the run.
            let on = rng.below(n);
            (on, usize::MAX, 0)
        }
        _ => {
            let on = rng.below(n / 2);
            let off = on + 1 + rng.below(n - on);
            (on, off, [0, 1, 7, 50, 300][rng.below(5)])
        }
    };
    let t_on = on as f64 * t_s - 3e-4;
    let t_off = off as f64 * t_s - 2e-4;
    let f_0 = match rng.below(12) {
        0 => -20.0,
        1 => -0.4,
        _ => 100.0,
    };
    let g_lo = gammas.iter().copied().fold(f64::INFINITY, f64::min);
    let g_hi = gammas.iter().copied().fold(0.0, f64::max);
    let pick = |rng: &mut Rng| gammas[rng.below(gammas.len())];
    let (mut mode, mut left, mut level, mut sigma) = (0, 0, 1.0, 1.0);
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        if left == 0 {
            mode = rng.below(8);
            let span = [400, 40, 5][rng.below(3)];
            left = 1 + rng.below(span);
            level = match rng.below(3) {
                0 => pick(rng),
                1 => g_lo + (g_hi - g_lo) * rng.unit(),
                _ => g_hi * (1.0 + rng.unit()),
            };
            sigma = g_lo * (0.3 + 0.9 * rng.unit());
        }
        left -= 1;
        let y = if rng.below(500) == 0 {
            f64::NAN
        } else {
            0.3 * (rng.unit() - 0.5)
        };
        let bound = 5.0 * y.abs() + f_0;
        let ratio = match mode {
            // Noise about the lowest gammas.
            0 | 1 => sigma * (rng.unit() + rng.unit() + rng.unit()) / 1.5,
            // A plateau between two gammas, or above them all, with a little jitter.
            2 | 3 => level * (1.0 + 1e-3 * (rng.unit() - 0.5)),
            4 => g_hi * (1.5 + rng.unit()),
            // A ramp through the grid.
            5 => g_hi * 1.2 * (left as f64 / 40.0).min(1.0),
            _ => -1.0,
        };
        let f_hat = match mode {
            // Exactly a gamma's product, or an ulp either way.
            6 => {
                let x = pick(rng) * bound;
                let ulps = rng.below(3) as i64 - 1;
                f64::from_bits((x.to_bits() as i64 + ulps).max(0) as u64)
            }
            7 if rng.below(2) == 0 => 0.0,
            7 => {
                if rng.below(4) == 0 {
                    f64::NAN
                } else {
                    sigma * rng.unit() * bound
                }
            }
            _ => ratio * bound,
        };
        let f_hat = if rng.below(2) == 0 { f_hat } else { -f_hat };
        let region = if k < on {
            Region::Healthy
        } else if k < off {
            Region::Fault { t_on }
        } else if k < off + grace {
            Region::Grace { t_off }
        } else {
            Region::Released { t_off }
        };
        samples.push((k as f64 * t_s, f_hat, bound, region));
    }
    (samples, grace as f64 * t_s)
}

/// The grids the comparison scores on: the tune campaign's 75 gammas with its `n_c`, the
/// bench campaign's, a grid out of order with a gamma twice, one point, and 1 000 gammas.
fn grids() -> Vec<Grid> {
    let tune: Vec<f64> = (0..51)
        .map(|i| 0.5 + 0.05 * f64::from(i))
        .chain((0..14).map(|i| 3.5 + 0.5 * f64::from(i)))
        .chain([
            12.0, 15.0, 20.0, 30.0, 50.0, 75.0, 100.0, 125.0, 150.0, 200.0,
        ])
        .collect();
    vec![
        Grid {
            gammas: tune,
            confirmations: vec![1, 5, 20],
        },
        Grid {
            gammas: vec![1.0, 1.25, 1.5, 2.0],
            confirmations: vec![1, 10],
        },
        Grid {
            gammas: vec![2.0, 1.0, 1.5, 1.0, 3.0],
            confirmations: vec![3, 1, 2],
        },
        Grid::default(),
        Grid {
            gammas: (0..1000).map(|i| 0.5 * 1.006f64.powi(i)).collect(),
            confirmations: vec![1, 10],
        },
    ]
}

/// The grid-free scorer scores as today's per-point scorer (`score_grid.rs`) at every
/// (run, gamma, n_c) of 400 mixed runs on five grids (with their grace times, so that
/// partial bands in the fault window are counted where the grace outlasts the windows), also part-way through each run, and
/// decides as it does at every point of every sample. Its false-alarm gammas are exact: a
/// false alarm at every grid gamma up to one, none above, and (today's scorer at the gamma
/// itself and the next float) exactly at the gammas up to it between grid points too.
#[test]
fn the_scorer_is_the_grid_scorer() {
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let (mut saturated, mut partial, mut runs_between) = (0u64, 0u64, 0u32);
    // Samples counted in a band where some `n_c`'s confirmed level is still below it.
    let (mut lagging_saturated, mut lagging_partial) = (0u64, 0u64);
    // Of those, in the fault window and in the grace time.
    let (mut lagging_fault, mut lagging_grace) = (0u64, 0u64);
    let (mut detected, mut fallen, mut cleared, mut episodes) = (0u32, 0u32, 0u32, 0u32);
    for (g, grid) in grids().iter().enumerate() {
        let runs = if grid.gammas.len() > 100 { 40 } else { 120 };
        for run in 0..runs {
            let (samples, t_grace) = mixed_run(&mut rng, &grid.gammas);
            let mut scorer = Scorer::new(grid, 1e-3).with_grace(t_grace);
            let mut oracle = super::grid::GridScorer::new(grid, 1e-3);
            let check_alarms = grid.len() <= 300;
            let mut want = Vec::new();
            for (k, &(t, f_hat, bound, region)) in samples.iter().enumerate() {
                match scorer.settled() {
                    Some(b) if b.kind == region.kind() && b.holds(f_hat, bound) => {
                        saturated += u64::from(b.hi.is_infinite());
                        partial += u64::from(b.hi.is_finite());
                        let lags = scorer.lags();
                        lagging_saturated += u64::from(lags && b.hi.is_infinite());
                        lagging_partial += u64::from(lags && b.hi.is_finite());
                        lagging_fault += u64::from(lags && matches!(region, Region::Fault { .. }));
                        lagging_grace += u64::from(lags && matches!(region, Region::Grace { .. }));
                    }
                    _ => {}
                }
                scorer.update(t, f_hat, bound, region);
                want.clear();
                oracle.update_with(t, f_hat, bound, region, |_, a| want.push(a));
                if check_alarms {
                    for (i, &a) in want.iter().enumerate() {
                        assert_eq!(
                            scorer.alarm(i),
                            a,
                            "grid {g}, run {run}, sample {k}, point {i}"
                        );
                    }
                }
                if k % 997 == 0 {
                    assert_eq!(
                        scorer.scores(),
                        oracle.scores(),
                        "grid {g}, run {run}, sample {k}"
                    );
                }
            }
            let scores = scorer.scores();
            assert_eq!(scores, oracle.scores(), "grid {g}, run {run}");
            assert_eq!(
                scorer.peak_ratio().map(f64::to_bits),
                oracle.peak_ratio().map(f64::to_bits)
            );
            detected += u32::from(scores.iter().any(|s| s.detected == Some(true)));
            fallen += u32::from(scores.iter().any(|s| s.fall.is_some()));
            cleared += u32::from(scores.iter().any(|s| s.clear_after_release > Some(0.0)));
            episodes += u32::from(scores.iter().any(|s| s.fa_episodes > 1));
            // The false-alarm gammas, on the grid and between its points.
            let gamma_max = grid.gammas.iter().copied().fold(0.0, f64::max);
            for (&n_c, fa) in grid.confirmations.iter().zip(scorer.fa_gammas()) {
                for s in scores.iter().filter(|s| s.n_c == n_c) {
                    assert_eq!(
                        s.false_alarm,
                        fa.is_some_and(|f| s.gamma <= f),
                        "{s:?} {fa:?}"
                    );
                }
                let Some(fa) = fa.filter(|&f| f < gamma_max) else {
                    continue;
                };
                let up = f64::from_bits(fa.to_bits() + 1);
                let around = Grid {
                    gammas: vec![fa, up],
                    confirmations: vec![n_c],
                };
                let mut at = super::grid::GridScorer::new(&around, 1e-3);
                for &(t, f_hat, bound, region) in &samples {
                    at.update(t, f_hat, bound, region);
                }
                let fas: Vec<bool> = at.scores().iter().map(|s| s.false_alarm).collect();
                assert_eq!(fas, [true, false], "grid {g}, run {run}, n_c {n_c}, {fa:e}");
                runs_between += u32::from(!grid.gammas.contains(&fa));
            }
        }
    }
    assert!(
        saturated > 10_000 && partial > 1_000,
        "{saturated} {partial}"
    );
    assert!(
        lagging_saturated > 5_000
            && lagging_partial > 5_000
            && lagging_fault > 5_000
            && lagging_grace > 200,
        "{lagging_saturated} {lagging_partial} {lagging_fault} {lagging_grace}"
    );
    assert!(
        detected > 100 && fallen > 50 && cleared > 20 && episodes > 50 && runs_between > 20,
        "{detected} {fallen} {cleared} {episodes} {runs_between}"
    );
}

/// A partial detection held through the fault window, then a release with no grace time and
/// a short false alarm above it: the first false windows reach back into the fault window,
/// whose samples' ratios set the false-alarm gamma. The scorer, told the grace is 0, does not
/// count those samples (it would not know their ratios) and finds the gamma exactly; with a
/// grace that outlasts the windows it counts them.
#[test]
fn a_short_grace_keeps_the_fault_windows_exact() {
    let grid = Grid {
        gammas: vec![1.0, 2.0, 3.0],
        confirmations: vec![5],
    };
    let t_s = 1e-3;
    let mut rng = Rng(7);
    let samples: Vec<Sample> = (0..400)
        .map(|k| {
            let t = k as f64 * t_s;
            let (ratio, region) = match k {
                0..100 => (0.5, Region::Healthy),
                100..300 => (2.5 + 1e-3 * rng.unit(), Region::Fault { t_on: 0.1 }),
                300..303 => (2.9, Region::Released { t_off: 0.3 }),
                _ => (0.5, Region::Released { t_off: 0.3 }),
            };
            (t, ratio * 100.0, 100.0, region)
        })
        .collect();
    let mut oracle = super::grid::GridScorer::new(&grid, t_s);
    let mut counted = Vec::new();
    for t_grace in [0.0, 1.0] {
        let mut scorer = Scorer::new(&grid, t_s).with_grace(t_grace);
        let mut n = 0;
        for &(t, f_hat, bound, region) in &samples {
            n += u32::from(scorer.settled().is_some_and(|b| b.holds(f_hat, bound)));
            scorer.update(t, f_hat, bound, region);
            if t_grace == 0.0 {
                oracle.update(t, f_hat, bound, region);
            }
        }
        assert_eq!(scorer.scores(), oracle.scores());
        counted.push(n);
        if t_grace == 0.0 {
            // The window of the last of the three samples at 2.9 holds two of the fault
            // window's last samples, near 2.5.
            let fa = scorer.fa_gammas()[0].unwrap();
            assert!((2.5..2.502).contains(&fa), "{fa}");
            let around = Grid {
                gammas: vec![fa, f64::from_bits(fa.to_bits() + 1)],
                confirmations: vec![5],
            };
            let mut at = super::grid::GridScorer::new(&around, t_s);
            for &(t, f_hat, bound, region) in &samples {
                at.update(t, f_hat, bound, region);
            }
            let fas: Vec<bool> = at.scores().iter().map(|s| s.false_alarm).collect();
            assert_eq!(fas, [true, false]);
        }
    }
    assert!(counted[0] == 0 && counted[1] > 150, "{counted:?}");
}
