//! The oracle's own check: today's scorer, with its shortcuts, is the plain loop over every
//! point with every branch.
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
        let mut fast = GridScorer::new(&grid, T_S);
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
