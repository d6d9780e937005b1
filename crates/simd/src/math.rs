//! `x^a` and `tanh`, written so that a loop over lanes vectorises them: straight-line
//! arithmetic, fused multiply-adds, bit operations and selects, no library call and no
//! branch. `f64::powf` and `f64::tanh` are calls into the C library, which stop a loop
//! from vectorising; in the plant's lanes one such call per lane and stage costs more than
//! the rest of the step.
//!
//! The algorithms are those of fdlibm (Sun Microsystems, 1993; as in FreeBSD's and musl's
//! `e_log.c`/`log.c` and `e_exp.c`/`exp.c`, coefficients from there): `ln` reduces `x` to
//! `m 2^k` with `m` in `[sqrt(1/2), sqrt(2))` and evaluates `ln m` through
//! `s = (m - 1)/(m + 1)` and a minimax polynomial in `s^2`; `exp` reduces to
//! `r = y - k ln 2`, `|r| <= ln 2 / 2`, and evaluates `e^r = 1 + r + r c/(2 - c)` with a
//! minimax polynomial `c`. [`pow`] keeps `ln x` as a sum of two doubles (the exact `k ln2_hi`
//! and the rest), so that its error does not grow with `|ln x|` (the simple `exp(a ln x)`
//! loses `|a ln x|` ulp): the tests measure at most 2 ulp against `f64::powf` over the
//! ranges a plant meets. [`tanh`] goes through `expm1`, whose relative accuracy near zero the
//! `exp`-based `1 - 2/(e^{2u} + 1)` lacks: at most 3 ulp against `f64::tanh`.
//!
//! Why not a crate: `wide` has `f64x4::pow_f64x4`, but chooses its instructions by
//! compile-time `cfg(target_feature)`, so in a function compiled for AVX2 at run time
//! (`crate::Here::run`) it still runs its baseline (SSE2) code, two numbers at a time, and its
//! types do not fit the lanes' `[f64; L]` loops, which the compiler vectorises at each
//! instruction set's width. `libm` and `micromath` are scalar with branches (they handle
//! every special case of the C standard). The functions here are a few dozen lines, give
//! the same bits on every instruction set (only correctly rounded operations, in a fixed
//! order) and are tested against the standard library.

// The coefficients as fdlibm prints them (17+ digits), so that they read against its source;
// each rounds to the double fdlibm uses.
#![allow(clippy::excessive_precision)]

/// `1.5 * 2^52`: `(y + ROUND) - ROUND` is `y` rounded to the nearest integer (ties to
/// even) for `|y| < 2^51`, and the low bits of `y + ROUND` hold that integer.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// `2^52`: `from_bits(TWO52.to_bits() | n) - TWO52` is the integer `n < 2^52` as a float.
const TWO52: f64 = 4_503_599_627_370_496.0;

const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
const INV_LN2: f64 = std::f64::consts::LOG2_E;

// fdlibm `e_exp.c`.
const P1: f64 = 1.666_666_666_666_660_190_37e-01;
const P2: f64 = -2.777_777_777_701_559_338_42e-03;
const P3: f64 = 6.613_756_321_437_934_361_17e-05;
const P4: f64 = -1.653_390_220_546_525_153_90e-06;
const P5: f64 = 4.138_136_797_057_238_460_39e-08;

// fdlibm `e_log.c`.
const LG1: f64 = 6.666_666_666_666_735_130e-01;
const LG2: f64 = 3.999_999_999_940_941_908e-01;
const LG3: f64 = 2.857_142_874_366_239_149e-01;
const LG4: f64 = 2.222_219_843_214_978_396e-01;
const LG5: f64 = 1.818_357_216_161_805_012e-01;
const LG6: f64 = 1.531_383_769_920_937_332e-01;
const LG7: f64 = 1.479_819_860_511_658_591e-01;

/// `a` where `c` holds, else `b`, as bit operations: compilers keep these in vector
/// registers where an `if` on floats sometimes became a branch per lane.
#[inline(always)]
fn select(c: bool, a: f64, b: f64) -> f64 {
    let m = u64::from(c).wrapping_neg();
    f64::from_bits(a.to_bits() & m | b.to_bits() & !m)
}

/// `ln x` for a positive normal `x`, as `(hi, lo)` with `hi = k ln2_hi` exact and `lo` the
/// rest (fdlibm's `log` without its last additions).
#[inline(always)]
fn ln_parts(x: f64) -> (f64, f64) {
    // Move the mantissa into [sqrt(1/2), sqrt(2)) and the exponent with it.
    let ix = x
        .to_bits()
        .wrapping_add((0x3ff0_0000_u64 - 0x3fe6_a09e) << 32);
    let k = f64::from_bits(TWO52.to_bits() | (ix >> 52)) - (TWO52 + 1023.0);
    let m = f64::from_bits((ix & 0x000f_ffff_ffff_ffff).wrapping_add(0x3fe6_a09e_u64 << 32));
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * w.mul_add(w.mul_add(LG6, LG4), LG2);
    let t2 = z * w.mul_add(w.mul_add(w.mul_add(LG7, LG5), LG3), LG1);
    let r = t2 + t1;
    let rest = s.mul_add(hfsq + r, k * LN2_LO) - hfsq + f;
    (k * LN2_HI, rest)
}

/// `e^(hi + lo)` for `hi` in `[-708, 709]` and `|lo|` below an ulp or so of `hi`.
#[inline(always)]
fn exp_parts(hi: f64, lo: f64) -> f64 {
    let t = hi.mul_add(INV_LN2, ROUND);
    let k = t - ROUND;
    let r_hi = (-k).mul_add(LN2_HI, hi);
    let r_lo = k.mul_add(LN2_LO, -lo);
    let r = r_hi - r_lo;
    let tt = r * r;
    let c = (-tt).mul_add(
        tt.mul_add(tt.mul_add(tt.mul_add(tt.mul_add(P5, P4), P3), P2), P1),
        r,
    );
    let y = 1.0 - ((r_lo - (r * c) / (2.0 - c)) - r_hi);
    // 2^k from the integer in `t`'s low bits.
    let n = t.to_bits().wrapping_sub(ROUND.to_bits());
    y * f64::from_bits(n.wrapping_add(1023) << 52)
}

/// `x^a` for `x >= 0` and `a > 0`: within 2 ulp of `f64::powf` (module docs). Zero for `x`
/// below `2^-1000` (or a result below `e^-708`, where `powf` gives a subnormal or zero),
/// infinite for a result beyond `e^709`; NaN for a NaN or infinite `x`.
#[inline(always)]
pub fn pow(x: f64, a: f64) -> f64 {
    const TINY: f64 = 9.332_636_185_032_189e-302; // 2^-1000
    let ok = x >= TINY;
    let (h, l) = ln_parts(select(ok, x, 1.0));
    let (hi, lo) = (h + l, (h - (h + l)) + l);
    let y_hi = a * hi;
    let y_lo = a.mul_add(hi, -y_hi) + a * lo;
    let e = exp_parts(y_hi.clamp(-708.0, 709.0), y_lo);
    let e = select(y_hi > 709.0, f64::INFINITY, e);
    // `x * 0` is NaN for a NaN or infinite `x`, zero otherwise.
    select(ok & (y_hi >= -708.0), e, 0.0) + x * 0.0
}

/// `e^y - 1` for `y` in `[-40, 0]`, with the relative accuracy of `exp` near zero.
#[inline(always)]
fn expm1_neg(y: f64) -> f64 {
    let t = y.mul_add(INV_LN2, ROUND);
    let k = t - ROUND;
    let r_hi = (-k).mul_add(LN2_HI, y);
    let r_lo = k * LN2_LO;
    let r = r_hi - r_lo;
    let tt = r * r;
    let c = (-tt).mul_add(
        tt.mul_add(tt.mul_add(tt.mul_add(tt.mul_add(P5, P4), P3), P2), P1),
        r,
    );
    // e^r - 1, then 2^k (1 + (e^r - 1)) - 1 with 2^k - 1 exact.
    let em1 = ((r * c) / (2.0 - c) - r_lo) + r_hi;
    let n = t.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f64::from_bits(n.wrapping_add(1023) << 52);
    scale.mul_add(em1, scale - 1.0)
}

/// `tanh u`, within 3 ulp of `f64::tanh` (module docs); NaN for NaN.
#[inline(always)]
pub fn tanh(u: f64) -> f64 {
    // tanh |u| = -t / (t + 2) with t = e^{-2|u|} - 1; beyond |u| = 20 it is 1 in doubles.
    let y = -2.0 * u.abs();
    let y = select(y < -40.0, -40.0, y);
    let t = expm1_neg(y);
    (-t / (t + 2.0)).copysign(u)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        assert_eq!(
            a.is_sign_negative(),
            b.is_sign_negative(),
            "{a} against {b}"
        );
        a.to_bits().abs_diff(b.to_bits())
    }

    /// A portable generator for test points (SplitMix64).
    fn uniforms(n: usize) -> impl Iterator<Item = f64> {
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        (0..n).map(move |_| {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        })
    }

    #[test]
    fn pow_is_within_two_ulp_of_powf() {
        // Positions from 1e-12 m to the stroke and beyond (log-uniform), exponents 0.1-4
        // (a campaign's range), with the paper's neighbourhood 0.9-1.1 in particular.
        let mut worst = 0;
        let us: Vec<f64> = uniforms(400_000).collect();
        for pair in us.chunks(2) {
            let x = 10f64.powf(-12.0 + 13.0 * pair[0]);
            for a in [0.1 + 3.9 * pair[1], 0.9 + 0.2 * pair[1]] {
                let (got, want) = (pow(x, a), x.powf(a));
                worst = worst.max(ulps(got, want));
                assert!(ulps(got, want) <= 2, "{x}^{a}: {got:e} against {want:e}");
            }
        }
        assert!(
            worst >= 1,
            "a test that sees no rounding difference sees nothing"
        );
        for (x, a) in [
            (1.0, 1.1),
            (0.25, 1.0),
            (0.5, 2.0),
            (2.0, 3.0),
            (1e-300, 0.5),
        ] {
            assert!(ulps(pow(x, a), x.powf(a)) <= 1, "{x}^{a}");
        }
    }

    #[test]
    fn pow_special_values() {
        assert_eq!(pow(0.0, 0.9), 0.0);
        assert_eq!(pow(1e-310, 1.1), 0.0, "subnormal input");
        assert_eq!(pow(1e-200, 4.0), 0.0, "result below e^-708");
        assert_eq!(pow(1e200, 4.0), f64::INFINITY);
        assert!(pow(f64::NAN, 1.1).is_nan());
        assert!(pow(f64::INFINITY, 1.1).is_nan());
        assert_eq!(pow(1.0, 1.1), 1.0);
    }

    #[test]
    fn tanh_is_within_three_ulp_of_std() {
        // `v / v_s` over the speeds and smoothing velocities a plant meets, both signs.
        let mut worst = 0;
        for u in uniforms(300_000) {
            let x = 10f64.powf(-12.0 + 14.0 * u);
            for x in [x, -x] {
                let (got, want) = (tanh(x), x.tanh());
                worst = worst.max(ulps(got, want));
                assert!(ulps(got, want) <= 3, "tanh {x}: {got:e} against {want:e}");
            }
        }
        assert!(
            worst >= 1,
            "a test that sees no rounding difference sees nothing"
        );
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(50.0), 1.0);
        assert_eq!(tanh(-1e300), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    /// The functions in a loop compiled for every instruction set give the bits of the plain
    /// call.
    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        use crate::{Here, Isa, Kernel};
        struct Both<'a>(&'a [f64; 64], &'a mut [f64; 64], &'a mut [f64; 64]);
        impl Kernel for Both<'_> {
            type Output = ();
            #[inline(always)]
            fn run(self, _: Here) {
                for i in 0..64 {
                    self.1[i] = pow(self.0[i], 1.07);
                    self.2[i] = tanh(self.0[i] - 0.1);
                }
            }
        }
        let xs: [f64; 64] = std::array::from_fn(|i| 1e-4 * (1.3f64).powi(i as i32));
        let want_p = xs.map(|x| pow(x, 1.07).to_bits());
        let want_t = xs.map(|x| tanh(x - 0.1).to_bits());
        for isa in Isa::all_here() {
            let (mut p, mut t) = ([0.0; 64], [0.0; 64]);
            isa.run(Both(&xs, &mut p, &mut t));
            assert_eq!(p.map(f64::to_bits), want_p, "{isa:?}");
            assert_eq!(t.map(f64::to_bits), want_t, "{isa:?}");
        }
    }
}
