//! Each continuous randomised quantity of a campaign as a function of one standard normal:
//! `x = F^{-1}(Phi(z))`, `F` the quantity's distribution function. For `z` standard normal,
//! `Phi(z)` is uniform on (0, 1) and `x` has exactly the distribution `F` (the inverse
//! transform), so tilting `z` tilts `x` and the likelihood ratio is the one of `z` alone.
//!
//! Which quantities are tilted: `uniform`, `log_uniform` and `normal` (truncated or not, with
//! `sd > 0`). A `choice` (discrete) is not: it is drawn from its own distribution, as is the
//! fault mix (the rare-event runs are all fault-free), so neither enters the weight. Fixed
//! values are not quantities at all.
//!
//! The upper half (`z > 0`) is computed from the upper tail (`1 - Phi(z) = Phi(-z)`), where
//! `1 - u` would lose the digits that place `x` near its upper end.

use eha_campaign::{Dist, Tail};
use statrs::distribution::{ContinuousCDF, Normal};

fn std_normal() -> Normal {
    Normal::standard()
}

/// Whether the importance sampling tilts this quantity (module docs).
pub fn is_tilted(dist: &Dist) -> bool {
    match dist {
        Dist::Uniform { .. } | Dist::LogUniform { .. } => true,
        Dist::Normal { sd, .. } => *sd > 0.0,
        Dist::Fixed { .. } | Dist::Choice { .. } => false,
    }
}

/// `F^{-1}(Phi(z))` for a tilted quantity ([`is_tilted`]).
///
/// # Panics
/// For a distribution that is not tilted.
pub fn from_normal(dist: &Dist, z: f64) -> f64 {
    assert!(is_tilted(dist), "{dist:?} is not tilted");
    if let Dist::Normal {
        mean,
        sd,
        min: None,
        max: None,
    } = *dist
    {
        return mean + sd * z;
    }
    let n = std_normal();
    // Lower tail Phi(z) for z <= 0, upper tail Phi(-z) above, each exact where it is small.
    let tail = if z <= 0.0 {
        Tail::Lower(n.cdf(z))
    } else {
        Tail::Upper(n.cdf(-z))
    };
    dist.quantile_tail(tail)
}

/// `Phi^{-1}(F(x))`, the inverse of [`from_normal`].
///
/// # Panics
/// For a distribution that is not tilted.
pub fn to_normal(dist: &Dist, x: f64) -> f64 {
    let n = std_normal();
    let u = match *dist {
        Dist::Uniform { min, max } => (x - min) / (max - min),
        Dist::LogUniform { min, max } => (x.ln() - min.ln()) / (max.ln() - min.ln()),
        Dist::Normal { mean, sd, min, max } if sd > 0.0 => {
            if min.is_none() && max.is_none() {
                return (x - mean) / sd;
            }
            let a = min.map_or(f64::NEG_INFINITY, |m| (m - mean) / sd);
            let b = max.map_or(f64::INFINITY, |m| (m - mean) / sd);
            let (pa, pb) = (cdf(a), cdf(b));
            (cdf((x - mean) / sd) - pa) / (pb - pa)
        }
        _ => panic!("{dist:?} is not tilted"),
    };
    n.inverse_cdf(u.clamp(0.0, 1.0))
}

/// `Phi`, with the infinities of an absent truncation bound.
fn cdf(s: f64) -> f64 {
    if s == f64::NEG_INFINITY {
        0.0
    } else if s == f64::INFINITY {
        1.0
    } else {
        std_normal().cdf(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn cases() -> Vec<Dist> {
        vec![
            Dist::Uniform {
                min: -60.0,
                max: 60.0,
            },
            Dist::LogUniform {
                min: 1e-5,
                max: 1e-4,
            },
            // bench.toml's bulk modulus: truncated at +-2.67 sd.
            Dist::Normal {
                mean: 1e9,
                sd: 1.5e8,
                min: Some(0.6e9),
                max: Some(1.4e9),
            },
            // One-sided and off-centre.
            Dist::Normal {
                mean: 5.0,
                sd: 1.0,
                min: Some(5.5),
                max: None,
            },
            Dist::Normal {
                mean: 0.0,
                sd: 2.0,
                min: None,
                max: None,
            },
        ]
    }

    /// Two-sample Kolmogorov-Smirnov statistic.
    fn ks(mut a: Vec<f64>, mut b: Vec<f64>) -> f64 {
        a.sort_by(f64::total_cmp);
        b.sort_by(f64::total_cmp);
        let (mut i, mut j, mut d) = (0, 0, 0.0_f64);
        while i < a.len() && j < b.len() {
            if a[i] <= b[j] {
                i += 1;
            } else {
                j += 1;
            }
            d = d.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
        }
        d
    }

    #[test]
    fn the_map_gives_the_quantity_its_own_distribution() {
        // Two samples of 20 000, one drawn as a campaign draws (`Dist::sample`), one mapped
        // from standard normals. KS critical value at a false-failure rate of 1e-6:
        // sqrt(-ln(0.5e-6) / 2) sqrt(2 / n) = 0.0269.
        let n = 20_000;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for dist in cases() {
            let drawn: Vec<f64> = (0..n).map(|_| dist.sample(&mut rng)).collect();
            let mapped: Vec<f64> = (0..n)
                .map(|_| from_normal(&dist, StandardNormal.sample(&mut rng)))
                .collect();
            let (lo, hi) = dist.support();
            assert!(mapped.iter().all(|x| (lo..=hi).contains(x)), "{dist:?}");
            let d = ks(drawn, mapped);
            assert!(d < 0.0269, "{dist:?}: KS distance {d}");
        }
    }

    #[test]
    fn the_median_and_the_tails_are_where_they_belong() {
        let u = Dist::Uniform { min: 2.0, max: 5.0 };
        assert!((from_normal(&u, 0.0) - 3.5).abs() < 1e-12);
        let l = Dist::LogUniform {
            min: 1.0,
            max: 100.0,
        };
        assert!((from_normal(&l, 0.0) - 10.0).abs() < 1e-9);
        let t = Dist::Normal {
            mean: 1e9,
            sd: 1.5e8,
            min: Some(0.6e9),
            max: Some(1.4e9),
        };
        assert!((from_normal(&t, 0.0) - 1e9).abs() < 1e-3);
        // Far in the tail the value approaches its end without passing it, from each side.
        for z in [6.0, 9.0, 40.0] {
            let top = from_normal(&u, z);
            assert!(top <= 5.0 && top > 5.0 - 3.0 * 1e-8, "{z}: {top}");
            let bottom = from_normal(&u, -z);
            assert!((2.0..2.0 + 3.0 * 1e-8).contains(&bottom), "{z}: {bottom}");
        }
        // P(uniform above 5 - 3 Phi(-6)) = Phi(-6): the upper tail keeps its digits.
        let phi6 = std_normal().cdf(-6.0);
        assert!(((5.0 - from_normal(&u, 6.0)) / 3.0 / phi6 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn to_normal_inverts_from_normal() {
        for dist in cases() {
            for z in [-4.0, -1.5, -0.2, 0.0, 0.3, 1.0, 2.5, 4.0] {
                let back = to_normal(&dist, from_normal(&dist, z));
                assert!((back - z).abs() < 1e-6, "{dist:?} at {z}: {back}");
            }
        }
    }

    #[test]
    fn only_continuous_quantities_are_tilted() {
        assert!(!is_tilted(&Dist::fixed(1.0)));
        assert!(!is_tilted(&Dist::Choice {
            values: vec![5.0, 10.0],
            weights: None
        }));
        assert!(!is_tilted(&Dist::Normal {
            mean: 1.0,
            sd: 0.0,
            min: None,
            max: None
        }));
        assert!(cases().iter().all(is_tilted));
    }
}
