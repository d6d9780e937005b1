//! Distributions of randomised quantities, as campaign files write them.
//!
//! A bare number is a fixed value; a table names its distribution:
//!
//! ```toml
//! k_aero = 4.0                                               # fixed
//! f_0 = { dist = "uniform", min = 0.0, max = 50.0 }
//! b = { dist = "normal", mean = 1.0e9, sd = 1.5e8, min = 4e8 } # optionally truncated
//! j = { dist = "log_uniform", min = 5e-7, max = 2e-6 }
//! period = { dist = "choice", values = [5.0, 10.0], weights = [1.0, 3.0] }
//! ```

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

/// A distribution of one real quantity.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    Fixed {
        value: f64,
    },
    Uniform {
        min: f64,
        max: f64,
    },
    /// Normal, truncated to `[min, max]` where given (by rejection).
    Normal {
        mean: f64,
        sd: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
    },
    /// `exp(uniform(ln min, ln max))`, for scale parameters spanning decades.
    LogUniform {
        min: f64,
        max: f64,
    },
    /// One of `values`, with `weights` (default: equal).
    Choice {
        values: Vec<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weights: Option<Vec<f64>>,
    },
}

/// A bound or value as a reader writes it: `1e-30`, not thirty zeros.
fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-3..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl Dist {
    pub fn fixed(value: f64) -> Self {
        Dist::Fixed { value }
    }

    /// Check the parameters and that every value the distribution can produce lies in
    /// `[lo, hi]`. The message says what is wrong and what is allowed.
    pub fn check(&self, lo: f64, hi: f64) -> Result<(), String> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be finite, got {v}"))
            }
        };
        // The bounds as a reader writes them: `> 0` rather than the smallest positive double.
        let range = match (lo, hi) {
            (f64::NEG_INFINITY, f64::INFINITY) => "any finite value".to_string(),
            (f64::MIN_POSITIVE, f64::INFINITY) => "values > 0".to_string(),
            (f64::MIN_POSITIVE, hi) => format!("values in (0, {}]", num(hi)),
            (lo, f64::INFINITY) => format!("values >= {}", num(lo)),
            (lo, hi) => format!("values in [{}, {}]", num(lo), num(hi)),
        };
        let support = match self {
            Dist::Fixed { value } => {
                finite("value", *value)?;
                (*value, *value)
            }
            Dist::Uniform { min, max } | Dist::LogUniform { min, max } => {
                finite("min", *min)?;
                finite("max", *max)?;
                if min > max {
                    return Err(format!("min {min} > max {max}: the range is inverted"));
                }
                if min == max {
                    return Err(format!(
                        "min = max = {min}: the range is empty; write the fixed value {min} instead"
                    ));
                }
                if matches!(self, Dist::LogUniform { .. }) && *min <= 0.0 {
                    return Err(format!("log_uniform needs min > 0, got {min}"));
                }
                (*min, *max)
            }
            Dist::Normal { mean, sd, min, max } => {
                finite("mean", *mean)?;
                finite("sd", *sd)?;
                if *sd < 0.0 {
                    return Err(format!("sd must be >= 0, got {sd}"));
                }
                let (a, b) = (
                    min.unwrap_or(f64::NEG_INFINITY),
                    max.unwrap_or(f64::INFINITY),
                );
                if a > b {
                    return Err(format!("min {a} > max {b}: the range is inverted"));
                }
                // Rejection sampling needs a window with real probability mass.
                if a > mean + 5.0 * sd || b < mean - 5.0 * sd {
                    return Err(format!(
                        "truncation [{a}, {b}] lies beyond 5 sd of the mean {mean}: almost no mass"
                    ));
                }
                if *sd == 0.0 && (*mean < a || *mean > b) {
                    return Err(format!("mean {mean} outside [{a}, {b}] with sd = 0"));
                }
                if *sd == 0.0 { (*mean, *mean) } else { (a, b) }
            }
            Dist::Choice { values, weights } => {
                if values.is_empty() {
                    return Err("choice needs at least one value".into());
                }
                for v in values {
                    finite("values", *v)?;
                }
                if let Some(w) = weights {
                    check_weights(w, values.len())?;
                }
                let lo_v = values.iter().copied().fold(f64::INFINITY, f64::min);
                let hi_v = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (lo_v, hi_v)
            }
        };
        if support.0 < lo || support.1 > hi {
            let what = if let Dist::Normal { .. } = self {
                "can produce values outside the allowed range (truncate it with min/max)"
            } else {
                "produces values outside the allowed range"
            };
            return Err(format!(
                "{what}: allowed {range}, this gives [{}, {}]",
                num(support.0),
                num(support.1)
            ));
        }
        Ok(())
    }

    /// The smallest and largest values the distribution can produce (infinite for a normal
    /// without bounds), for a distribution that passed [`Dist::check`].
    pub fn support(&self) -> (f64, f64) {
        let fold = |vs: &[f64]| {
            let lo = vs.iter().copied().fold(f64::INFINITY, f64::min);
            (lo, vs.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        };
        match self {
            Dist::Fixed { value } => (*value, *value),
            Dist::Uniform { min, max } | Dist::LogUniform { min, max } => (*min, *max),
            Dist::Normal { mean, sd, .. } if *sd == 0.0 => (*mean, *mean),
            Dist::Normal { min, max, .. } => (
                min.unwrap_or(f64::NEG_INFINITY),
                max.unwrap_or(f64::INFINITY),
            ),
            Dist::Choice { values, .. } => fold(values),
        }
    }

    /// Largest absolute value the distribution can produce.
    pub fn max_abs(&self) -> f64 {
        match self {
            Dist::Fixed { value } => value.abs(),
            Dist::Uniform { min, max } | Dist::LogUniform { min, max } => min.abs().max(max.abs()),
            Dist::Normal { min, max, .. } => min
                .map_or(f64::INFINITY, f64::abs)
                .max(max.map_or(f64::INFINITY, f64::abs)),
            Dist::Choice { values, .. } => values.iter().map(|v| v.abs()).fold(0.0, f64::max),
        }
    }

    /// The inverse distribution function at `u` in `(0, 1)`: the value `x` with
    /// `P(X <= x) = u` (for a `choice`, the value whose share of `[0, 1)` holds `u`). For `u`
    /// uniform on `(0, 1)`, `x` has this distribution (the inverse transform), which is how a
    /// quasi-random point becomes a campaign's draw.
    pub fn quantile(&self, u: f64) -> f64 {
        if u <= 0.5 {
            self.quantile_tail(Tail::Lower(u))
        } else {
            self.quantile_tail(Tail::Upper(1.0 - u))
        }
    }

    /// [`Dist::quantile`] from whichever tail probability is small, so that a value near the
    /// upper end keeps its digits (`1 - u` would lose them where `u` is near 1).
    pub fn quantile_tail(&self, tail: Tail) -> f64 {
        use statrs::distribution::{ContinuousCDF, Normal};
        let n = Normal::standard();
        // Phi, with the infinities of an absent truncation bound.
        let cdf = |s: f64| match s {
            f64::NEG_INFINITY => 0.0,
            f64::INFINITY => 1.0,
            s => n.cdf(s),
        };
        match *self {
            Dist::Fixed { value } => value,
            Dist::Uniform { min, max } => match tail {
                Tail::Lower(p) => min + (max - min) * p,
                Tail::Upper(q) => max - (max - min) * q,
            },
            Dist::LogUniform { min, max } => {
                let (a, b) = (min.ln(), max.ln());
                let l = match tail {
                    Tail::Lower(p) => a + (b - a) * p,
                    Tail::Upper(q) => b - (b - a) * q,
                };
                l.exp().clamp(min, max)
            }
            Dist::Normal { mean, sd: 0.0, .. } => mean,
            Dist::Normal { mean, sd, min, max } => {
                let a = min.map_or(f64::NEG_INFINITY, |m| (m - mean) / sd);
                let b = max.map_or(f64::INFINITY, |m| (m - mean) / sd);
                let s = match tail {
                    // Lower tail: Phi(s) = Phi(a) + p (Phi(b) - Phi(a)).
                    Tail::Lower(p) => {
                        let (pa, pb) = (cdf(a), cdf(b));
                        n.inverse_cdf(pa + p * (pb - pa))
                    }
                    // Upper tail: Phi(-s) = Phi(-b) + q (Phi(-a) - Phi(-b)).
                    Tail::Upper(q) => {
                        let (qa, qb) = (cdf(-a), cdf(-b));
                        -n.inverse_cdf(qb + q * (qa - qb))
                    }
                };
                (mean + sd * s).clamp(
                    min.unwrap_or(f64::NEG_INFINITY),
                    max.unwrap_or(f64::INFINITY),
                )
            }
            Dist::Choice {
                ref values,
                ref weights,
            } => {
                let u = match tail {
                    Tail::Lower(p) => p,
                    Tail::Upper(q) => 1.0 - q,
                };
                values[index_at(u, weights.as_deref(), values.len())]
            }
        }
    }

    /// Draw one value. Fixed values draw nothing.
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        match self {
            Dist::Fixed { value } => *value,
            Dist::Uniform { min, max } => {
                if min == max {
                    *min
                } else {
                    rng.random_range(*min..=*max)
                }
            }
            Dist::LogUniform { min, max } => {
                if min == max {
                    *min
                } else {
                    rng.random_range(min.ln()..=max.ln()).exp()
                }
            }
            Dist::Normal { mean, sd, min, max } => {
                let (a, b) = (
                    min.unwrap_or(f64::NEG_INFINITY),
                    max.unwrap_or(f64::INFINITY),
                );
                loop {
                    let z: f64 = StandardNormal.sample(rng);
                    let v = mean + sd * z;
                    if v >= a && v <= b {
                        return v;
                    }
                }
            }
            Dist::Choice { values, weights } => values[pick(rng, weights.as_deref(), values.len())],
        }
    }
}

/// A probability given from the tail where it is small: `Lower(p)` is `P(X <= x) = p`,
/// `Upper(q)` is `P(X > x) = q` (see [`Dist::quantile_tail`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tail {
    Lower(f64),
    Upper(f64),
}

/// Weights must be finite, non-negative, and not all zero.
pub(crate) fn check_weights(w: &[f64], n: usize) -> Result<(), String> {
    if w.len() != n {
        return Err(format!("{} weights for {n} values", w.len()));
    }
    if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
        return Err("weights must be finite and >= 0".into());
    }
    if w.iter().sum::<f64>() <= 0.0 {
        return Err("weights sum to zero".into());
    }
    Ok(())
}

/// Index drawn with the given weights (equal when `None`).
pub(crate) fn pick(rng: &mut impl Rng, weights: Option<&[f64]>, n: usize) -> usize {
    let Some(w) = weights else {
        return rng.random_range(0..n);
    };
    let total: f64 = w.iter().sum();
    let mut u = rng.random_range(0.0..total);
    for (i, wi) in w.iter().enumerate() {
        if u < *wi {
            return i;
        }
        u -= wi;
    }
    w.iter().rposition(|x| *x > 0.0).unwrap_or(0)
}

/// The index whose share of `[0, 1)` holds `u`, shares by `weights` (equal when `None`): the
/// inverse of [`pick`]'s distribution function, for a quasi-random `u`. Indices of zero weight
/// are never returned.
pub(crate) fn index_at(u: f64, weights: Option<&[f64]>, n: usize) -> usize {
    let Some(w) = weights else {
        return ((u * n as f64) as usize).min(n - 1);
    };
    let total: f64 = w.iter().sum();
    let mut t = u * total;
    for (i, wi) in w.iter().enumerate() {
        if t < *wi {
            return i;
        }
        t -= wi;
    }
    w.iter().rposition(|x| *x > 0.0).unwrap_or(0)
}

/// A number or a distribution table (serde's untagged enums lose the inner error messages).
pub(crate) fn deserialize_dist<'de, D: Deserializer<'de>>(d: D) -> Result<Dist, D::Error> {
    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Dist;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a number or a table like { dist = \"uniform\", min = 0, max = 1 }")
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<Dist, E> {
            Ok(Dist::fixed(v))
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Dist, E> {
            Ok(Dist::fixed(v as f64))
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Dist, E> {
            Ok(Dist::fixed(v as f64))
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Dist, A::Error> {
            Dist::deserialize(de::value::MapAccessDeserializer::new(map))
        }
    }
    d.deserialize_any(V)
}

/// A field that is a number or a distribution table.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Param(pub Dist);

impl<'de> Deserialize<'de> for Param {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        deserialize_dist(d).map(Param)
    }
}

impl From<f64> for Param {
    fn from(v: f64) -> Self {
        Param(Dist::fixed(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[derive(Deserialize)]
    struct Doc {
        x: Param,
    }

    fn parse(text: &str) -> Result<Dist, String> {
        toml::from_str::<Doc>(text)
            .map(|d| d.x.0)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn numbers_and_tables_parse() {
        assert_eq!(parse("x = 3").unwrap(), Dist::fixed(3.0));
        assert_eq!(parse("x = 2.5").unwrap(), Dist::fixed(2.5));
        assert_eq!(
            parse("x = { dist = \"uniform\", min = 1, max = 2 }").unwrap(),
            Dist::Uniform { min: 1.0, max: 2.0 }
        );
        let err = parse("x = { dist = \"uniform\", min = 1, mx = 2 }").unwrap_err();
        assert!(err.contains("mx"), "{err}");
        let err = parse("x = { dist = \"gauss\", mean = 1 }").unwrap_err();
        assert!(err.contains("gauss"), "{err}");
    }

    #[test]
    fn check_rejects_impossible_values() {
        let inverted = Dist::Uniform { min: 2.0, max: 1.0 };
        assert!(inverted.check(0.0, 10.0).unwrap_err().contains("inverted"));
        let empty = Dist::LogUniform { min: 2.0, max: 2.0 };
        assert!(
            empty
                .check(0.0, 10.0)
                .unwrap_err()
                .contains("range is empty")
        );
        let negative = Dist::fixed(-1e9).check(f64::MIN_POSITIVE, f64::INFINITY);
        assert!(
            negative.unwrap_err().contains("allowed values > 0"),
            "no 2.2e-308"
        );
        let normal = Dist::Normal {
            mean: 1e9,
            sd: 3e8,
            min: None,
            max: None,
        };
        assert!(
            normal
                .check(0.0, f64::INFINITY)
                .unwrap_err()
                .contains("truncate")
        );
        let truncated = Dist::Normal {
            mean: 1e9,
            sd: 3e8,
            min: Some(2e8),
            max: None,
        };
        assert!(truncated.check(0.0, f64::INFINITY).is_ok());
        assert!(
            Dist::LogUniform { min: 0.0, max: 1.0 }
                .check(0.0, 1.0)
                .is_err()
        );
        assert!(
            Dist::fixed(-1.0)
                .check(0.0, 1.0)
                .unwrap_err()
                .contains("allowed")
        );
        let choice = Dist::Choice {
            values: vec![1.0, 2.0],
            weights: Some(vec![0.0, 0.0]),
        };
        assert!(choice.check(0.0, 5.0).unwrap_err().contains("zero"));
    }

    #[test]
    fn samples_stay_in_support_and_have_the_right_mean() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let cases = [
            (Dist::Uniform { min: 1.0, max: 3.0 }, 2.0),
            (
                Dist::Normal {
                    mean: 5.0,
                    sd: 1.0,
                    min: Some(5.0),
                    max: None,
                },
                5.0 + 0.797_884_6,
            ),
            (
                Dist::LogUniform {
                    min: 1.0,
                    max: std::f64::consts::E,
                },
                std::f64::consts::E - 1.0,
            ),
            (
                Dist::Choice {
                    values: vec![0.0, 1.0],
                    weights: Some(vec![1.0, 3.0]),
                },
                0.75,
            ),
        ];
        for (dist, mean) in cases {
            let n = 40_000;
            let xs: Vec<f64> = (0..n).map(|_| dist.sample(&mut rng)).collect();
            let m = xs.iter().sum::<f64>() / n as f64;
            assert!(
                (m - mean).abs() < 0.02,
                "{dist:?}: mean {m}, expected {mean}"
            );
            assert!(dist.check(-1e9, f64::INFINITY).is_ok(), "{dist:?}");
        }
    }

    /// The inverse distribution function against closed forms, inside the support, and
    /// increasing; the upper tail keeps its digits.
    #[test]
    fn quantile_inverts_the_distribution_function() {
        let u = Dist::Uniform { min: 1.0, max: 3.0 };
        assert_eq!(u.quantile(0.25), 1.5);
        assert_eq!(u.quantile(0.75), 2.5);
        let l = Dist::LogUniform {
            min: 1e-5,
            max: 1e-3,
        };
        assert!((l.quantile(0.5) - 1e-4).abs() < 1e-16);
        let n = Dist::Normal {
            mean: 5.0,
            sd: 2.0,
            min: None,
            max: None,
        };
        // Phi(1) = 0.841344746...
        assert!((n.quantile(0.841_344_746_068_543) - 7.0).abs() < 1e-8);
        // Truncated at the mean: the median of the upper half is mean + sd Phi^-1(0.75).
        let half = Dist::Normal {
            mean: 5.0,
            sd: 2.0,
            min: Some(5.0),
            max: None,
        };
        assert!((half.quantile(0.5) - (5.0 + 2.0 * 0.674_489_750_196_082)).abs() < 1e-8);
        let c = Dist::Choice {
            values: vec![10.0, 20.0, 30.0],
            weights: Some(vec![1.0, 0.0, 3.0]),
        };
        assert_eq!(c.quantile(0.2), 10.0);
        assert_eq!(c.quantile(0.26), 30.0, "a zero weight takes no share");
        let equal = Dist::Choice {
            values: vec![1.0, 2.0],
            weights: None,
        };
        assert_eq!((equal.quantile(0.49), equal.quantile(0.51)), (1.0, 2.0));
        assert_eq!(Dist::fixed(4.0).quantile(0.9), 4.0);
        // Upper tail from its own probability: 1 - 1e-12 rounds, Upper(1e-12) does not.
        let x = u.quantile_tail(Tail::Upper(1e-12));
        assert!(x < 3.0 && (3.0 - x - 2e-12).abs() < 1e-15, "{x}");
        let bench_b = Dist::Normal {
            mean: 1e9,
            sd: 1.5e8,
            min: Some(0.6e9),
            max: Some(1.4e9),
        };
        for d in [u, l, n, half, c, bench_b] {
            let (lo, hi) = d.support();
            let mut last = f64::NEG_INFINITY;
            for k in 1..1000 {
                let x = d.quantile(f64::from(k) / 1000.0);
                assert!(x >= lo && x <= hi && x >= last, "{d:?} at {k}: {x}");
                last = x;
            }
        }
    }
}
