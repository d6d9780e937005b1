//! The position command and its prefilter (spec section 3).

/// Square-wave position command between 0 and `amplitude`, high during the first half of
/// each period (`x_c = A` for `t mod P_c < P_c / 2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SquareWave {
    /// Amplitude `A`, m. Default 0.2 (paper).
    pub amplitude: f64,
    /// Period `P_c`, s. Default 10 (paper).
    pub period: f64,
}

impl Default for SquareWave {
    fn default() -> Self {
        Self {
            amplitude: 0.2,
            period: 10.0,
        }
    }
}

impl SquareWave {
    /// The command at time `t` (s). Times within a part in 10^9 of an edge count as past it, so
    /// that edges on the sample grid (`k T_s` with `T_s = 1e-3`) switch on that sample despite
    /// the rounding of `k T_s`.
    #[inline(always)]
    pub fn at(&self, t: f64) -> f64 {
        let half_periods = (2.0 * t / self.period * (1.0 + 1e-9)).floor();
        // `half_periods.rem_euclid(2.0)` without its `fmod` call, so that the lane-batched loop
        // vectorises it: exact for every integral value, and NaN for infinities as `fmod` is.
        let parity = half_periods - 2.0 * (0.5 * half_periods).floor();
        if parity < 0.5 { self.amplitude } else { 0.0 }
    }
}

/// First-order prefilter `x_r' = (x_c - x_r) / tau_r` with `x_c` held over each interval,
/// solved exactly: the reference position reaching the controller and the detectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prefilter {
    /// Time constant `tau_r`, s. Default 0.3 (paper).
    pub tau_r: f64,
}

impl Default for Prefilter {
    fn default() -> Self {
        Self { tau_r: 0.3 }
    }
}

impl Prefilter {
    /// Decay factor `exp(-dt / tau_r)` over an interval `dt` (s).
    #[inline]
    pub fn decay(&self, dt: f64) -> f64 {
        (-dt / self.tau_r).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_wave_switches_on_the_sample_grid() {
        let cmd = SquareWave::default();
        let t_s = 1e-3;
        assert_eq!(cmd.at(0.0), 0.2);
        assert_eq!(cmd.at(4999.0 * t_s), 0.2);
        assert_eq!(cmd.at(5000.0 * t_s), 0.0, "falls at 5 s on the sample");
        assert_eq!(cmd.at(9999.0 * t_s), 0.0);
        assert_eq!(cmd.at(10000.0 * t_s), 0.2, "rises at 10 s on the sample");
        assert_eq!(cmd.at(25_000.0 * t_s), 0.0);
        assert_eq!(cmd.at(24_999.0 * t_s), 0.2);
    }

    #[test]
    fn parity_without_fmod_is_rem_euclid() {
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            2.0,
            -3.0,
            2f64.powi(52) + 1.0,
            2f64.powi(60),
        ];
        values.extend((0..2000).map(|k| f64::from(k) - 1000.0));
        values.extend([f64::INFINITY, f64::NEG_INFINITY, f64::NAN]);
        for h in values {
            let parity = h - 2.0 * (0.5 * h).floor();
            assert_eq!(parity < 0.5, h.rem_euclid(2.0) < 0.5, "{h}");
        }
    }

    #[test]
    fn prefilter_decay_composes() {
        let f = Prefilter::default();
        let whole = f.decay(1e-3);
        let parts = f.decay(2.5e-4).powi(4);
        assert!((whole - parts).abs() < 1e-15);
        assert!((f.decay(0.3) - (-1.0f64).exp()).abs() < 1e-15);
    }
}
