//! The box a worst-case search explores: each randomised quantity of a campaign as a function
//! of one coordinate `u` in `[0, 1]`, over the quantity's support.
//!
//! - `uniform`: linear from `min` to `max`.
//! - `log_uniform`: linear in `ln x`, so a decade takes as much of `u` as any other.
//! - `normal`: linear over its truncation window cut to `mean +- 4 sd` ([`NORMAL_REACH_SD`]),
//!   where an untruncated normal has no support bound; 4 sd hold all but 6e-5 of its mass.
//! - `choice`: the values of positive weight, ascending, each taking an equal share of `u`
//!   (a weight says how often a campaign draws a value, not whether the worst case may use it).
//!
//! Fixed values are not coordinates. The same idea as `eha_rare::space`, which maps each
//! quantity from a standard normal for importance sampling; a search needs a bounded box.

use eha_campaign::{Campaign, Dist};

/// How far an untruncated side of a normal reaches, in standard deviations.
pub const NORMAL_REACH_SD: f64 = 4.0;

/// One coordinate of the box.
#[derive(Clone, Debug, PartialEq)]
pub enum Axis {
    /// `lo + u (hi - lo)`.
    Linear { lo: f64, hi: f64 },
    /// `exp(ln lo + u (ln hi - ln lo))`.
    Log { lo: f64, hi: f64 },
    /// `values[floor(u n)]`, the last for `u = 1`.
    Choice { values: Vec<f64> },
}

impl Axis {
    /// The axis of a validated distribution, `None` for a fixed value.
    pub fn of(dist: &Dist) -> Option<Axis> {
        match dist {
            Dist::Fixed { .. } => None,
            Dist::Uniform { min, max } => Some(Axis::Linear { lo: *min, hi: *max }),
            Dist::LogUniform { min, max } => Some(Axis::Log { lo: *min, hi: *max }),
            Dist::Normal { sd, .. } if *sd == 0.0 => None,
            Dist::Normal { mean, sd, .. } => {
                // The support (the truncation window, infinite where there is none), cut to
                // the reach.
                let (lo, hi) = dist.support();
                let reach = NORMAL_REACH_SD * sd;
                Some(Axis::Linear {
                    lo: lo.max(mean - reach),
                    hi: hi.min(mean + reach),
                })
            }
            Dist::Choice { values, weights } => {
                let mut kept: Vec<f64> = values
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| weights.as_ref().is_none_or(|w| w[*i] > 0.0))
                    .map(|(_, v)| *v)
                    .collect();
                kept.sort_by(f64::total_cmp);
                kept.dedup();
                Some(Axis::Choice { values: kept })
            }
        }
    }

    /// The value at `u`, clamped to `[0, 1]`: always inside the quantity's support.
    pub fn value(&self, u: f64) -> f64 {
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        // The ends exactly, not through a logarithm's rounding.
        if let (Axis::Linear { lo, hi } | Axis::Log { lo, hi }, 0.0 | 1.0) = (self, u) {
            return if u == 0.0 { *lo } else { *hi };
        }
        match self {
            Axis::Linear { lo, hi } => (lo + u * (hi - lo)).clamp(*lo, *hi),
            Axis::Log { lo, hi } => (lo.ln() + u * (hi.ln() - lo.ln())).exp().clamp(*lo, *hi),
            Axis::Choice { values } => {
                let n = values.len();
                values[((u * n as f64) as usize).min(n - 1)]
            }
        }
    }

    /// The smallest and largest value of the axis.
    pub fn range(&self) -> (f64, f64) {
        match self {
            Axis::Linear { lo, hi } | Axis::Log { lo, hi } => (*lo, *hi),
            Axis::Choice { values } => (values[0], values[values.len() - 1]),
        }
    }

    /// What the axis is, as a reader writes it (`log 1e-5 .. 1e-4`).
    pub fn describe(&self) -> String {
        match self {
            Axis::Linear { lo, hi } => format!("linear {lo:e} .. {hi:e}"),
            Axis::Log { lo, hi } => format!("log {lo:e} .. {hi:e}"),
            Axis::Choice { values } => format!("choice {values:?}"),
        }
    }
}

/// A randomised quantity as a coordinate of the box.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantity {
    /// The key [`eha_campaign::Campaign::scenario_with`] draws it under (`b`, `load.f_0`), or
    /// `fault.jam.lock` for where a jam locks (1: at onset, 0: at its position).
    pub key: &'static str,
    /// Its key in the campaign file (`truth.b`, `load.f_0`).
    pub name: String,
    pub axis: Axis,
    /// Its distribution in the campaign (the jam's lock: 1 with the probability
    /// `lock_at_onset`), for studies that sample the box by the campaign's law rather than
    /// search it ([`Domain::quantiles`]).
    pub dist: Dist,
}

impl Quantity {
    /// The quantity of a distribution that is not fixed (`None` for a fixed one).
    pub fn of(key: &'static str, dist: &Dist) -> Option<Self> {
        Axis::of(dist).map(|axis| Self::new(key, axis, dist.clone()))
    }

    pub fn new(key: &'static str, axis: Axis, dist: Dist) -> Self {
        Self {
            key,
            name: Campaign::file_key(key),
            axis,
            dist,
        }
    }
}

/// The box: one coordinate per randomised quantity.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Domain {
    pub quantities: Vec<Quantity>,
}

impl Domain {
    pub fn dim(&self) -> usize {
        self.quantities.len()
    }

    /// The quantities' campaign keys (`truth.b`, `load.f_0`), in coordinate order.
    pub fn names(&self) -> Vec<&str> {
        self.quantities.iter().map(|q| q.name.as_str()).collect()
    }

    /// Every quantity's value at the point `u` of the unit box.
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        assert_eq!(u.len(), self.dim(), "one coordinate per quantity");
        self.quantities
            .iter()
            .zip(u)
            .map(|(q, u)| q.axis.value(*u))
            .collect()
    }

    /// Every quantity's value at the point `u` of the unit cube by its distribution: the
    /// inverse distribution function of each coordinate ([`Dist::quantile`]), so that `u`
    /// uniform gives the campaign's law (where [`Domain::values`] spans the support evenly).
    pub fn quantiles(&self, u: &[f64]) -> Vec<f64> {
        assert_eq!(u.len(), self.dim(), "one coordinate per quantity");
        self.quantities
            .iter()
            .zip(u)
            .map(|(q, u)| q.dist.quantile(*u))
            .collect()
    }

    /// The value of quantity `key` among `values`, if it is a coordinate.
    pub fn value_of(&self, key: &str, values: &[f64]) -> Option<f64> {
        self.quantities
            .iter()
            .position(|q| q.key == key)
            .map(|i| values[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_axis_stays_in_its_support_and_reaches_both_ends() {
        let dists = [
            Dist::Uniform {
                min: -60.0,
                max: 60.0,
            },
            Dist::LogUniform {
                min: 1e-5,
                max: 1e-4,
            },
            Dist::Normal {
                mean: 1e9,
                sd: 1.5e8,
                min: Some(0.6e9),
                max: Some(1.4e9),
            },
            Dist::Normal {
                mean: 5.0,
                sd: 1.0,
                min: Some(5.5),
                max: None,
            },
            Dist::Choice {
                values: vec![20.0, 5.0, 10.0],
                weights: None,
            },
        ];
        for dist in dists {
            let axis = Axis::of(&dist).unwrap();
            let (lo, hi) = dist.support();
            let (a, b) = axis.range();
            assert!(a >= lo && b <= hi, "{dist:?}: {a} {b}");
            for k in -10..=110 {
                let v = axis.value(f64::from(k) / 100.0);
                assert!((a..=b).contains(&v), "{dist:?} at {k}: {v}");
            }
            assert_eq!(
                (axis.value(0.0), axis.value(1.0)),
                (a, b),
                "{dist:?}: the ends exactly"
            );
        }
        // The one-sided normal reaches 4 sd above its mean.
        let one_sided = Axis::of(&Dist::Normal {
            mean: 5.0,
            sd: 1.0,
            min: Some(5.5),
            max: None,
        });
        assert_eq!(one_sided, Some(Axis::Linear { lo: 5.5, hi: 9.0 }));
    }

    #[test]
    fn log_axis_is_linear_in_the_logarithm_and_choices_share_u_equally() {
        let log = Axis::of(&Dist::LogUniform {
            min: 1.0,
            max: 100.0,
        })
        .unwrap();
        assert!((log.value(0.5) - 10.0).abs() < 1e-12);
        let choice = Axis::of(&Dist::Choice {
            values: vec![20.0, 5.0, 10.0, 40.0],
            weights: Some(vec![1.0, 1.0, 3.0, 0.0]),
        })
        .unwrap();
        // 40 has no weight: never drawn, so not part of the box.
        assert_eq!(
            choice,
            Axis::Choice {
                values: vec![5.0, 10.0, 20.0]
            }
        );
        let picks: Vec<f64> = [0.0, 0.33, 0.34, 0.66, 0.67, 1.0]
            .iter()
            .map(|u| choice.value(*u))
            .collect();
        assert_eq!(picks, [5.0, 5.0, 10.0, 10.0, 20.0, 20.0]);
        assert_eq!(Axis::of(&Dist::fixed(3.0)), None);
    }
}
