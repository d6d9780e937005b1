//! The alarm decision (spec section 8), separate from the detectors so that any detector can
//! be scored against any threshold.

/// The paper's load bounds: an estimate within `K_MAX |y| + F_0MAX` is a healthy load.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadBounds {
    /// Largest load gradient `K_MAX`, N/m. Default 5 (paper).
    pub k_max: f64,
    /// Largest constant load `F_0MAX`, N. Default 100 (paper).
    pub f_0max: f64,
}

impl Default for LoadBounds {
    fn default() -> Self {
        Self {
            k_max: 5.0,
            f_0max: 100.0,
        }
    }
}

impl LoadBounds {
    /// The bound `K_MAX |y| + F_0MAX` in N at measured position `y` (m). The lanes compute
    /// every lane's with this too.
    #[inline(always)]
    pub fn at(&self, y: f64) -> f64 {
        self.k_max * y.abs() + self.f_0max
    }
}

/// The thresholds a campaign scores: every `gamma` with every confirmation count `n_c`.
/// Points are ordered gamma-major: index `i_gamma * n_confirmations + i_n_c`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Threshold multipliers on the bound, dimensionless, positive, increasing.
    pub gammas: Vec<f64>,
    /// Confirmation counts, samples, at least 1, increasing.
    pub confirmations: Vec<u32>,
}

impl Default for Grid {
    /// The paper's single threshold: `gamma = 1`, `n_c = 1`.
    fn default() -> Self {
        Self {
            gammas: vec![1.0],
            confirmations: vec![1],
        }
    }
}

impl Grid {
    /// Number of (gamma, n_c) points.
    pub fn len(&self) -> usize {
        self.gammas.len() * self.confirmations.len()
    }

    /// True when the grid has no point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The (gamma, n_c) points in order.
    pub fn points(&self) -> impl Iterator<Item = (f64, u32)> + '_ {
        self.gammas
            .iter()
            .flat_map(|&g| self.confirmations.iter().map(move |&n| (g, n)))
    }
}

/// `|F_hat| = a` is above the threshold `gamma * bound`, strictly (NaN is above none): the
/// alarm's test, for one tally ([`Decision::update`]) or every lane at once.
#[inline(always)]
pub(crate) fn exceeds(a: f64, gamma: f64, bound: f64) -> bool {
    a > gamma * bound
}

/// `a_k = 1` once `|F_hat| > gamma * bound` has held for `n_c` consecutive samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub gamma: f64,
    pub n_c: u32,
    run: u32,
}

impl Decision {
    pub fn new(gamma: f64, n_c: u32) -> Self {
        Self { gamma, n_c, run: 0 }
    }

    /// Feed one sample; returns the decision `a_k`.
    #[inline]
    pub fn update(&mut self, f_hat: f64, bound: f64) -> bool {
        self.run = if exceeds(f_hat.abs(), self.gamma, bound) {
            self.run.saturating_add(1)
        } else {
            0
        };
        self.run >= self.n_c
    }

    /// Account for `n` more samples above the threshold at once: `n` calls of
    /// [`Decision::update`] with an exceeding estimate.
    #[inline]
    pub fn exceed_for(&mut self, n: u64) {
        self.run = (u64::from(self.run) + n).min(u64::from(u32::MAX)) as u32;
    }

    /// No exceedance is being counted: the last sample was within the threshold (or none
    /// came yet).
    #[inline]
    pub fn at_rest(&self) -> bool {
        self.run == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confirmation_count_delays_and_filters_the_alarm() {
        let mut d = Decision::new(1.0, 3);
        let out: Vec<bool> = [150.0, 150.0, 50.0, 150.0, 150.0, 150.0, 150.0, -150.0, 20.0]
            .iter()
            .map(|&f| d.update(f, 100.0))
            .collect();
        assert_eq!(
            out,
            [false, false, false, false, false, true, true, true, false]
        );
    }

    #[test]
    fn gamma_scales_the_bound_and_the_test_is_strict() {
        let bounds = LoadBounds::default();
        assert_eq!(bounds.at(-0.2), 101.0);
        let mut d = Decision::new(2.0, 1);
        assert!(
            !d.update(202.0, bounds.at(0.2)),
            "|F| = gamma * bound is not an alarm"
        );
        assert!(d.update(202.5, bounds.at(0.2)));
    }

    #[test]
    fn grid_points_are_gamma_major() {
        let grid = Grid {
            gammas: vec![1.0, 2.0],
            confirmations: vec![1, 5, 10],
        };
        let pts: Vec<_> = grid.points().collect();
        assert_eq!(grid.len(), 6);
        assert_eq!(pts[1], (1.0, 5));
        assert_eq!(pts[3], (2.0, 1));
    }
}
