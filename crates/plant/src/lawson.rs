//! The integrator built for the full plant's stiff pair: Lawson (integrating-factor) RK4,
//! and the choice between it and classical RK4 ([`Integrator`]).
//!
//! The full plant is `z' = A(c(x), effect) z + b(t) + n(z)`, where `c = 1/C_H(x)` is the
//! only state-dependent coefficient of the linear part `A`, `b` the reference and constant
//! forces, and `n` the aero load beside `F_0`, `-K_aero |x|^alpha sgn(x) d(v) / M`
//! (`FullCoefficients::aero`: `d(v)` is `sgn(v)`, `tanh(v / v_s)` or 1 for the restoring form;
//! with the paper's load `-K_aero x sgn(v) / M`). RK4 must
//! resolve the hydraulic-motor pair (5.9e3 rad/s at 0.2 m): 12 substeps per millisecond at
//! least, 16 with margin. Lawson RK4 instead integrates `y = z - z_p` exactly through the
//! linear part, `y' = L y + g(z)`, with `L = A(c_k, effect)` at the point `c_k` of a per-run
//! table over `c` nearest the step's start, and RK4 only for the small, smooth remainder
//! `g = (0, load_0 - n_v(x, v), (c(x) - c_k) flow, 0)` (`n_v` the load's term of `v'`):
//! - `z_p(t)` solves `z' = L z + b(t)` in closed form: the command is held over a sample and
//!   the prefilter is exact, so `x_r(t) = x_c + (x_r0 - x_c) e^{-t/tau_r}` and
//!   `z_p = q_c (constant - load_0) + q_0 x_c + q_1 (x_r0 - x_c) e^{-t/tau_r}` with
//!   `q_c = -L^{-1} e_v`, `q_0 = -L^{-1} e_w c_r`, `q_1 = -(L + I/tau_r)^{-1} e_w c_r`. The
//!   large forcing (the reference through `K_P`, of order 1e9 in `w'`) never meets the
//!   quadrature, which would otherwise ring at the fast pair's frequency.
//! - `load_0`, the aero load at the step's start, is frozen into `b`: a constant part left in
//!   the remainder would bias the rest state and let `v` chatter about 0.
//! - A jammed rod has a fixed `c`: its `L` is built at the lock's own `c` (one point).
//! - With `alpha != 1`, `|x|^alpha` is computed once per step, at its start; the stages take
//!   it linearised about there ([`Near`]), an error of the order the steps already make in the
//!   load's part, and a step whose stages leave `1/16` of `|x_0|` is done again with the exact
//!   one at every stage (a `pow` is some 70 operations, more than the rest of a stage).
//!
//! **Steps.** One step of `T_s` is accurate except while the fast pair rings (its 4-6 rad
//! per sample are then more than the step's quadrature of the remainder resolves: up to 3.1
//! times the pressure tolerance at a command edge). So a lane takes `steps` (2) RK4 steps
//! per sample for 50 samples after anything that excites the pair (a command edge, a change
//! of the fault's phase; the pair decays at 430 1/s or faster, by 2e-4 in 20 ms) and
//! otherwise one step of `T_s` with the Lawson midpoint rule ([`midpoint`]: two evaluations
//! of the remainder instead of four), which is enough once the pair has decayed and the rod
//! slowed: about one sample in 50 of a lane is a ringing one. The window is longer than the
//! pair needs because the midpoint step costs pressure margin where the rod still moves fast
//! after a command edge; the midpoint rule in the ringing steps too misses the tolerance
//! (`docs/engine.md` has the errors over the bench campaign's runs for each choice).
//!
//! What the step does not handle is left to classical RK4 at `T_s / 32` over that step (the
//! caller's fallback, [`FINE_STEPS`] steps): an onset or a release inside it, the rod reaching
//! a jam position, and `sgn(v)` changing over it or at any of its stages (the load's jump
//! inside the step is otherwise a velocity error of ~1e-6 m/s that the hydraulic stiffness
//! turns into a pressure error near 1e-4 of the peak). That is one step in a few hundred.
//!
//! **Loads without a jump.** The restoring form and a smoothed sign are smooth in `v`: no
//! fallback at a sign change of `v`, no band about zero, no sticking. The remainder carries
//! the load explicitly, which is accurate while the load is not stiff over a step: the
//! restoring form's stiffness is not large next to the step (`K_aero / M` = 600 1/s^2 for a
//! 6e4 N/m hinge), but the quadrature of a large remainder through the ringing `e^{L h}` is
//! not accurate enough for hinge loads, so the linear part carries the restoring load's
//! tangent at the table point (`load_stiffness`; exact for `alpha = 1`) and the remainder only
//! its departure from it. Eq. 19 with `alpha = 1` and the exact sign is linear too over every
//! step the Lawson step keeps (`sgn(v)` that of the start: a stage across zero goes to the
//! fallback), so for a hinge-sized one ([`crate::FullPlant::lawson_tangent`]) the linear part
//! carries `K_aero sgn(v_0)`, from a table per sign of `v` ([`point`]'s `sign`), and the
//! remainder holds none of it. A smoothed sign acts near `v = 0` as a damping
//! `K_aero |x|^alpha / (M v_s)`, which a small `v_s` makes stiff:
//! [`crate::FullPlant::fits_lawson`] bounds it (`docs/engine.md`, "Loads in the lanes").
//!
//! **Where the rod comes to rest under the load's sign.** A force or friction fault can
//! hold the rod with `v` decaying to zero under one sign of the load. Two things need care
//! there:
//! - a stage on the other side of zero would put a wrong-signed load into the remainder, a
//!   kick of ~1e-5 m/s, enough to miss the position tolerance many times over: the sign test
//!   covers every stage.
//! - the Lawson `v` decays on towards zero (RK4's stagnates near -1e-12 m/s once `v h` is below
//!   the rounding of `x`) until rounding crosses it; each crossing would flip the load and kick
//!   the rod (creep of some 1e-8 m in a second). Within [`V_REST`] of zero the load keeps the
//!   step start's sign.
//!
//! Where the load's sign truly chatters (the net force within `+-K_aero |x|` at rest: a
//! sliding mode of the exact `sgn(v)`), every fixed-step scheme creeps by an amount linear in
//! its step, RK4 included. So the rod sticks there (`events::eventful_substep`): a step with
//! a stage across zero goes to the fallback, which locates the stick; a stuck rod steps
//! locked, from a lock table at its own `c`, and a step at whose end the load no longer holds
//! it goes to the fallback, which locates the release.
//!
//! `cargo run --release -p eha-campaign --example accuracy -- campaigns/bench.toml 160` checks
//! the tolerances over a campaign's own runs, and `lawson_meets_the_tolerances` in the lanes'
//! tests over the reference runs; the README ("Integrator and its accuracy") and
//! `docs/engine.md` have the figures.

// Rows of several arrays are walked by one index.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

use crate::fault::Effect;
use crate::model::FullCoefficients;

type M4 = SMatrix<f64, 4, 4>;
type V4 = SVector<f64, 4>;

/// How a closed loop integrates from one sample to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Integrator {
    /// Classical RK4 in `substeps` equal steps per sample: any plant, any load.
    Rk4 { substeps: u32 },
    /// Lawson RK4 (module docs): `steps` equal steps per sample while the fast pair rings
    /// (for 50 samples after a command edge or a change of the fault's phase), one step of
    /// `T_s` otherwise. The full plant with any load [`crate::FullPlant::fits_lawson`] takes,
    /// in [`crate::FullLanes`].
    Lawson { steps: u32 },
}

impl Integrator {
    /// RK4 at 16 substeps: accurate to 1e-8 m and 1e-4 of the peak pressure over the
    /// campaigns' parameter box with margin 3.4 on pressure (12 is the fewest that meet it).
    pub const RK4: Self = Self::Rk4 { substeps: 16 };
    /// Lawson RK4 at 2 steps per sample while the fast pair rings, one midpoint step otherwise,
    /// with a table
    /// of [`TABLE_POINTS`]: as accurate as [`Integrator::RK4`] (1 step everywhere misses).
    pub const LAWSON: Self = Self::Lawson { steps: 2 };

    /// Steps per sample period.
    pub fn steps(&self) -> u32 {
        match *self {
            Self::Rk4 { substeps } => substeps,
            Self::Lawson { steps } => steps,
        }
    }

    /// The name campaign files use: `rk4` or `lawson`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Rk4 { .. } => "rk4",
            Self::Lawson { .. } => "lawson",
        }
    }
}

/// Classical RK4 steps that redo one Lawson step holding an event or a sign change of `v`
/// (module docs): `T_s / 32` at 2 Lawson steps per sample.
pub(crate) const FINE_STEPS: u32 = 16;

/// Points of a table over `c`, uniform in `c` from `c(0)` to `c(TABLE_SPAN * L / 2)`. With
/// 128 the worst errors over the reference runs are a third of the tolerances (64: 0.7).
pub const TABLE_POINTS: usize = 128;

/// The table spans the rod positions up to this fraction of the half stroke; beyond, the
/// last point serves (a larger remainder, still integrated).
pub(crate) const TABLE_SPAN: f64 = 0.92;

/// Numbers a step reads of a table point, padded from 45 to whole cache lines.
pub(crate) const STRIDE: usize = 48;
/// Field offsets in a point: `c_k`, `e^{L h/2}` and `e^{L h}` column by column, `q_c`,
/// `q_0`, `q_1`; then the exponentials of a whole sample's step, `e^{L T_s/2}` and
/// `e^{L T_s}`, which a step of `T_s` reads in place of the first two.
pub(crate) const F_C: usize = 0;
pub(crate) const F_EH: usize = 1;
pub(crate) const F_E: usize = 17;
pub(crate) const F_QC: usize = 33;
pub(crate) const F_Q0: usize = 37;
pub(crate) const F_Q1: usize = 41;
/// The restoring load's linear coefficient at the point, `k_x` ([`load_stiffness`]).
pub(crate) const F_KX: usize = 45;
pub(crate) const F_BH: usize = 48;
pub(crate) const F_B: usize = 64;
/// Numbers per stored point.
pub(crate) const POINT: usize = 80;

/// One table point as [`POINT`] numbers.
pub(crate) type Point = [f64; POINT];

/// `1/C_H(x) = 2 a B / (a^2 - (S x)^2)`, as [`FullCoefficients::rates`] computes it.
#[inline(always)]
pub(crate) fn inv_capacity(co: &FullCoefficients, x: f64) -> f64 {
    let sx = co.s * x;
    co.two_a_b / (-sx).mul_add(sx, co.a_sq)
}

/// The linear part `A(c, effect)`: free with the damping `-m_F F_V / M` and the load's
/// stiffness `k_x` ([`load_stiffness`]), or locked (`x`, `v` constant).
fn linear(co: &FullCoefficients, c: f64, damping: f64, locked: bool, k_x: f64) -> M4 {
    let mut a = M4::zeros();
    if !locked {
        if k_x != 0.0 {
            a[(1, 0)] = -k_x;
        }
        a[(0, 1)] = 1.0;
        a[(1, 1)] = damping;
        a[(1, 2)] = co.s_over_m;
        a[(2, 1)] = -c * co.s;
        a[(3, 1)] = co.w_v;
    }
    a[(2, 2)] = -c * co.k_l;
    a[(2, 3)] = c * co.d;
    a[(3, 0)] = -co.w_xr;
    a[(3, 2)] = co.w_p;
    a[(3, 3)] = co.w_w;
    a
}

/// The restoring load's slope in `v'` at the rod position of the point `c`,
/// `k_x = K_aero alpha |x_c|^(alpha - 1) / M` (1/s^2; `|x_c|` at least 1 mm, where
/// `alpha < 1` makes the slope infinite at 0), which the linear part carries so that the
/// remainder holds only the load's departure from its tangent: with `alpha = 1` none at all.
/// A hinge load of 5e4 N/m left whole in the remainder costs the quadrature 10 times the
/// position tolerance (`docs/engine.md`, "Loads in the lanes"). Zero for eq. 19, whose slope
/// flips with `v` (and whose paper load must keep its tables bit for bit).
pub(crate) fn load_stiffness(co: &FullCoefficients, c: f64) -> f64 {
    if !co.restoring || co.k_aero_over_m == 0.0 {
        return 0.0;
    }
    if co.alpha == 1.0 {
        return co.k_aero_over_m;
    }
    let x_sq = (co.a_sq - co.two_a_b / c).max(0.0) / (co.s * co.s);
    co.k_aero_over_m * co.alpha * x_sq.sqrt().max(1e-3).powf(co.alpha - 1.0)
}

/// The table point at `c` for `effect` and steps from a `v` of `sign` (`+-1` where the linear
/// part carries eq. 19's tangent, [`crate::FullPlant::lawson_tangent`]; 0 elsewhere),
/// prefilter time constant `tau`, step `h` and sample period `t_s`; `None`
/// when `L` (or `L + I/tau`) is singular, where `z_p` has no closed form of this kind (no
/// physical plant: `det L = c_r S c D / M`).
pub(crate) fn point(
    co: &FullCoefficients,
    (effect, sign): (&Effect, f64),
    tau: f64,
    c: f64,
    h: f64,
    t_s: f64,
) -> Option<Point> {
    let (damping, _) = co.effect_terms(effect);
    let k_x = if effect.locked {
        0.0
    } else if sign != 0.0 {
        // Eq. 19's tangent for steps of that sign of `v` (`FullPlant::lawson_tangent`).
        sign * co.k_aero_over_m
    } else {
        load_stiffness(co, c)
    };
    let l = linear(co, c, damping, effect.locked, k_x);
    let (q_c, q_0, q_1) = if effect.locked {
        // The (p, w) block; `x` and `v` are constants, whose terms `L` itself carries.
        let b = Matrix2::new(l[(2, 2)], l[(2, 3)], l[(3, 2)], l[(3, 3)]);
        let f = Vector2::new(0.0, co.w_xr);
        let s0 = -(b.try_inverse()? * f);
        let s1 = -((b + Matrix2::identity() / tau).try_inverse()? * f);
        (
            V4::zeros(),
            V4::new(0.0, 0.0, s0[0], s0[1]),
            V4::new(0.0, 0.0, s1[0], s1[1]),
        )
    } else {
        let e_w = V4::new(0.0, 0.0, 0.0, co.w_xr);
        let inv = l.try_inverse()?;
        let inv1 = (l + M4::identity() / tau).try_inverse()?;
        (
            -(inv * V4::new(0.0, 1.0, 0.0, 0.0)),
            -(inv * e_w),
            -(inv1 * e_w),
        )
    };
    // `e^{L h}` as the square of `e^{L h/2}`: one matrix exponential per point, of `L`
    // balanced by the states' scales (`L` spans 1 to 1e9; unbalanced, the exponential's
    // relative error is near 1e-10 instead of rounding).
    let d = V4::new(0.1, 0.1, 1e6, 1e3);
    let balanced = M4::from_fn(|r, c| l[(r, c)] * d[c] / d[r]);
    let exp_half = |len: f64| {
        let half_b = (balanced * (0.5 * len)).exp();
        let half = M4::from_fn(|r, c| half_b[(r, c)] * d[r] / d[c]);
        (half, half * half)
    };
    let (half, full) = exp_half(h);
    // At 2 steps per sample the whole sample's half step is the small step (exactly: `h` is
    // `T_s / 2`, a power-of-two division).
    let (big_half, big) = if 2.0 * h == t_s {
        (full, full * full)
    } else {
        exp_half(t_s)
    };
    let mut out = [0.0; POINT];
    out[F_C] = c;
    out[F_KX] = k_x;
    for col in 0..4 {
        for row in 0..4 {
            out[F_EH + 4 * col + row] = half[(row, col)];
            out[F_E + 4 * col + row] = full[(row, col)];
            out[F_BH + 4 * col + row] = big_half[(row, col)];
            out[F_B + 4 * col + row] = big[(row, col)];
        }
    }
    for r in 0..4 {
        out[F_QC + r] = q_c[r];
        out[F_Q0 + r] = q_0[r];
        out[F_Q1 + r] = q_1[r];
    }
    let finite = out.iter().all(|v| v.is_finite());
    finite.then_some(out)
}

/// A run's table over `c` for one effect, its points computed when first used (a run visits
/// the part of the stroke its command and faults take it to).
#[derive(Clone, Debug)]
pub(crate) struct Table {
    pub(crate) c0: f64,
    pub(crate) inv_dc: f64,
    effect: Effect,
    /// The sign of `v` its steps start from where `L` carries eq. 19's tangent, else 0
    /// ([`point`]).
    sign: f64,
    /// Boxed: a table holds 128 points and a run visits a few dozen of them.
    points: Vec<Option<Box<Point>>>,
    /// A point was asked for and is singular.
    singular: Vec<bool>,
}

impl Table {
    /// [`TABLE_POINTS`] points over the span, for `effect` (not locked) and steps from a `v`
    /// of `sign` ([`point`]).
    pub(crate) fn new(co: &FullCoefficients, effect: Effect, half_stroke: f64, sign: f64) -> Self {
        let n = TABLE_POINTS;
        let c0 = inv_capacity(co, 0.0);
        let c1 = inv_capacity(co, TABLE_SPAN * half_stroke);
        Self {
            c0,
            inv_dc: (n - 1) as f64 / (c1 - c0),
            effect,
            sign,
            points: vec![None; n],
            singular: vec![false; n],
        }
    }

    /// The one point of a jammed rod, at its lock's `c`.
    pub(crate) fn lock(c: f64, effect: Effect) -> Self {
        Self {
            c0: c,
            inv_dc: 0.0,
            effect,
            sign: 0.0,
            points: vec![None],
            singular: vec![false],
        }
    }

    /// The effect the table is for.
    pub(crate) fn effect(&self) -> Effect {
        self.effect
    }

    /// Index of the last point, as a float (the clamp of [`nearest`]).
    pub(crate) fn last(&self) -> f64 {
        (self.points.len() - 1) as f64
    }

    /// Point `k`, computed now if not yet; `None` if singular.
    pub(crate) fn get(
        &mut self,
        co: &FullCoefficients,
        tau: f64,
        (h, t_s): (f64, f64),
        k: usize,
    ) -> Option<&Point> {
        if self.points[k].is_none() && !self.singular[k] {
            let c = if self.inv_dc == 0.0 {
                self.c0
            } else {
                self.c0 + k as f64 / self.inv_dc
            };
            self.points[k] = point(co, (&self.effect, self.sign), tau, c, h, t_s).map(Box::new);
            self.singular[k] = self.points[k].is_none();
        }
        self.points[k].as_deref()
    }
}

/// The index of the table point nearest `c`, for a table starting at `c0` with `inv_dc`
/// points per unit of `c` and `last + 1` points, as a float (rounded to nearest and clamped,
/// so that NaN and out-of-range `c` give a valid index). A float, so that the lanes' search
/// stays in vector registers: the conversion to an integer is left to the rare refill.
#[inline(always)]
pub(crate) fn nearest(c: f64, c0: f64, inv_dc: f64, last: f64) -> f64 {
    (c - c0).mul_add(inv_dc, 0.5).max(0.0).min(last).floor()
}

/// `1/(a^2 - (S x)^2)` from its value `r0` at a nearby `x` (the step's start): two Newton
/// steps for the reciprocal instead of a division, to a relative error of `e^4` with
/// `e = 1 - d r0`: for a rod moving 0.25 mm over the step, below 1e-12 at mid-stroke and
/// 2e-9 at 0.23 m; for 1 mm (2 m/s over a whole sample's step), within 1e-6. It enters
/// `c(x) - c_k` (itself up to 1e-2 of `c`) at most as 1e-4 of the remainder, which is itself
/// a correction. Divisions are the slowest instructions of the step.
#[inline(always)]
fn reciprocal_near(co: &FullCoefficients, r0: f64, x: f64) -> f64 {
    let sx = co.s * x;
    let d = (-sx).mul_add(sx, co.a_sq);
    let r = (-d).mul_add(r0, 2.0) * r0;
    (-d).mul_add(r, 2.0) * r
}

/// `1/(a^2 - (S x)^2)`, the reciprocal [`step`] starts from.
#[inline(always)]
pub(crate) fn capacity_reciprocal(co: &FullCoefficients, x: f64) -> f64 {
    let sx = co.s * x;
    1.0 / (-sx).mul_add(sx, co.a_sq)
}

/// What a step starts from: the point's `c_k`, the aero load at the start `load0` (frozen
/// into the forcing), the start `y0 = z - z_p(0)` and the particular solution `z_p` at half
/// the step and at its end.
struct Start {
    c_k: f64,
    load0: f64,
    near: Near,
    y0: [f64; 4],
    zph: [f64; 4],
    zp1: [f64; 4],
}

/// [`Start`] of a step from `z`, for [`step`] and [`midpoint`] alike.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn start<const LOAD: u8>(
    t: &impl Fn(usize) -> f64,
    co: &FullCoefficients,
    z: [f64; 4],
    near: Near,
    x_r0: f64,
    x_c: f64,
    (decay_half, decay_full): (f64, f64),
    constant: f64,
) -> Start {
    let load0 = residual_with::<LOAD>(co, t(F_KX), near.m0, z[0], z[1]);
    let cst = constant - load0;
    let dd = x_r0 - x_c;
    let (ddh, ddf) = (dd * decay_half, dd * decay_full);
    // Loops rather than `array::from_fn`: a closure's `mul_add` would be a library call.
    let mut zph = [0.0; 4];
    let mut zp1 = [0.0; 4];
    let mut y0 = [0.0; 4];
    for r in 0..4 {
        let base = t(F_QC + r).mul_add(cst, t(F_Q0 + r) * x_c);
        let q1 = t(F_Q1 + r);
        y0[r] = z[r] - q1.mul_add(dd, base);
        zph[r] = q1.mul_add(ddh, base);
        zp1[r] = q1.mul_add(ddf, base);
    }
    Start {
        c_k: t(F_C),
        load0,
        near,
        y0,
        zph,
        zp1,
    }
}

/// The stage both steps open with: the remainder `k1` at the start, `a = e^{L h/2} y0`, the
/// half step's state `y2 = a + h/2 e^{L h/2} k1 + z_p(h/2)` and the remainder `k2` there.
struct HalfStage {
    k1: (f64, f64),
    a: [f64; 4],
    y2: [f64; 4],
    k2: (f64, f64),
    /// `y2` is beyond the span of [`Near`].
    far: bool,
}

/// [`HalfStage`] of a step from `z`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn half_stage<const LOAD: u8, const NEAR: bool>(
    eh: impl Fn(usize, usize) -> f64,
    co: &FullCoefficients,
    (c_k, k_x, r0, load0): (f64, f64, f64, f64),
    near: &Near,
    z: [f64; 4],
    y0: [f64; 4],
    zph: [f64; 4],
    half: f64,
) -> HalfStage {
    let (k1, _) = remainder::<LOAD, NEAR>(co, (c_k, k_x), r0, z, load0, z[1], near);
    let a = mv(&eh, y0);
    let b1 = ap2(&eh, k1);
    let mut y2 = [0.0; 4];
    for r in 0..4 {
        y2[r] = b1[r].mul_add(half, a[r]) + zph[r];
    }
    let (k2, far) = remainder::<LOAD, NEAR>(co, (c_k, k_x), r0, y2, load0, z[1], near);
    HalfStage { k1, a, y2, k2, far }
}

/// One Lawson RK4 step of length `h` of one run from `z`, reading its table point through
/// `t(field)` (module docs): `near` the start's [`Near`] (made with this `NEAR`; its
/// `|x|^alpha` the exact one), `r0` the [`capacity_reciprocal`] at the start, the reference
/// `x_r0` there, the command `x_c`, the prefilter's decays over `h/2` and `h`, and the
/// constant term of `v'` (`-(F_0 + F_x)/M`, zero while locked), and the step `h` with
/// `h/2` and `h/6` (given, not computed: a division per lane in the lanes' loop keeps the
/// compiler from vectorising it). Returns the state at the step's end, and whether `v`
/// at some stage or at the end is on another side of zero than at the start, beyond
/// [`V_REST`]: the remainder then holds a jump of the load, `2 K_aero |x| / M`, that the
/// quadrature does not resolve (a kick of ~1e-5 m/s where the rod sticks with `v` near
/// zero), and the step must be redone. Written once for every lane, in a fixed order with `f64::mul_add` (one
/// rounding, on every machine), so that it gives the same bits in any lane and build.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn step<const LOAD: u8, const NEAR: bool>(
    t: impl Fn(usize) -> f64,
    co: &FullCoefficients,
    (z, near): ([f64; 4], Near),
    r0: f64,
    x_r0: f64,
    x_c: f64,
    decays: (f64, f64),
    constant: f64,
    (h, half, sixth): (f64, f64, f64),
) -> ([f64; 4], bool, bool) {
    let Start {
        c_k,
        load0,
        near,
        y0,
        zph,
        zp1,
    } = start::<LOAD>(&t, co, z, near, x_r0, x_c, decays, constant);
    let k_x = t(F_KX);
    let eh = |r: usize, col: usize| t(F_EH + 4 * col + r);
    let e = |r: usize, col: usize| t(F_E + 4 * col + r);
    let HalfStage {
        k1,
        a,
        y2,
        k2,
        far: far2,
    } = half_stage::<LOAD, NEAR>(eh, co, (c_k, k_x, r0, load0), &near, z, y0, zph, half);
    let y3 = [
        a[0] + zph[0],
        k2.0.mul_add(half, a[1]) + zph[1],
        k2.1.mul_add(half, a[2]) + zph[2],
        a[3] + zph[3],
    ];
    let (k3, far3) = remainder::<LOAD, NEAR>(co, (c_k, k_x), r0, y3, load0, z[1], &near);
    let ey = mv(e, y0);
    let b3 = ap2(eh, k3);
    let mut y4 = [0.0; 4];
    for r in 0..4 {
        y4[r] = b3[r].mul_add(h, ey[r]) + zp1[r];
    }
    let (k4, far4) = remainder::<LOAD, NEAR>(co, (c_k, k_x), r0, y4, load0, z[1], &near);
    let s1 = ap2(e, k1);
    let s23 = ap2(eh, (k2.0 + k3.0, k2.1 + k3.1));
    let k4 = [0.0, k4.0, k4.1, 0.0];
    let mut z1 = [0.0; 4];
    for r in 0..4 {
        let sum = s23[r].mul_add(2.0, s1[r]) + k4[r];
        z1[r] = sum.mul_add(sixth, ey[r]) + zp1[r];
    }
    let v0 = z[1];
    let flip = crosses_zero(v0, y2[1])
        | crosses_zero(v0, y3[1])
        | crosses_zero(v0, y4[1])
        | crosses_zero(v0, z1[1]);
    let (z1, flip) = sign_only::<LOAD>(co, v0, z1, flip);
    (z1, flip, far2 | far3 | far4)
}

/// One Lawson midpoint step (the exponential midpoint rule, order 2) of length `h`, with
/// `half = h/2`; otherwise as [`step`]: `y(h/2) = e^{L h/2} (y0 + h/2 g(z))`, then
/// `y(h) = e^{L h} y0 + h e^{L h/2} g(z(h/2))`. Two evaluations of the remainder instead of
/// four, about 60 % of the arithmetic of [`step`]: the quiet lanes' step of a whole sample,
/// where the remainder is small and smooth (module docs). The sign test as in [`step`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn midpoint<const LOAD: u8, const NEAR: bool>(
    t: impl Fn(usize) -> f64,
    co: &FullCoefficients,
    (z, near): ([f64; 4], Near),
    r0: f64,
    x_r0: f64,
    x_c: f64,
    decays: (f64, f64),
    constant: f64,
    (h, half): (f64, f64),
) -> ([f64; 4], bool, bool) {
    let Start {
        c_k,
        load0,
        near,
        y0,
        zph,
        zp1,
    } = start::<LOAD>(&t, co, z, near, x_r0, x_c, decays, constant);
    let eh = |r: usize, col: usize| t(F_EH + 4 * col + r);
    let e = |r: usize, col: usize| t(F_E + 4 * col + r);
    let HalfStage { y2, k2, far, .. } =
        half_stage::<LOAD, NEAR>(eh, co, (c_k, t(F_KX), r0, load0), &near, z, y0, zph, half);
    let ey = mv(e, y0);
    let b2 = ap2(eh, k2);
    let mut z1 = [0.0; 4];
    for r in 0..4 {
        z1[r] = b2[r].mul_add(h, ey[r]) + zp1[r];
    }
    let v0 = z[1];
    let flip = crosses_zero(v0, y2[1]) | crosses_zero(v0, z1[1]);
    let (z1, flip) = sign_only::<LOAD>(co, v0, z1, flip);
    (z1, flip, far)
}

/// A step's end `z1` and whether it is to be redone for a sign change of `v` (`flip`), for
/// a load with the exact sign's jump; a load without one (the restoring form, a smoothed
/// sign) is smooth in `v`: the step needs no redo and `v` no band ([`V_REST`]).
#[inline(always)]
fn sign_only<const LOAD: u8>(
    co: &FullCoefficients,
    v0: f64,
    mut z1: [f64; 4],
    flip: bool,
) -> ([f64; 4], bool) {
    let jumps = LOAD == 0 || co.exact_sign();
    let kept = keep_side(v0, z1[1]);
    z1[1] = if jumps { kept } else { z1[1] };
    (z1, flip & jumps)
}

/// `v` and `u` on different sides of zero, or one at zero and the other not: `sgn(v)`, and
/// with it the aero load, differs. Bit operations on the comparisons, no branch.
#[inline(always)]
pub(crate) fn sign_differs(v: f64, u: f64) -> bool {
    ((v > 0.0) != (u > 0.0)) | ((v < 0.0) != (u < 0.0))
}

/// The remainder `g(z)` against the point `c_k` with the load `load0` frozen, `1/C_H` from
/// the reciprocal `r0` at the step's start: only `v'` and `p'` have one. A function, not a
/// closure in [`step`]: a closure is compiled without the instruction set of the function it
/// is written in, so its `mul_add` would be a library call (closures here only index).
/// With `NEAR`, the load's `|x|^alpha` is `near`'s linearisation, and the second value says
/// that `z` is beyond its span; without, the exact one, and `false`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn remainder<const LOAD: u8, const NEAR: bool>(
    co: &FullCoefficients,
    (c_k, k_x): (f64, f64),
    r0: f64,
    z: [f64; 4],
    load0: f64,
    v0: f64,
    near: &Near,
) -> ((f64, f64), bool) {
    let dc = co.two_a_b.mul_add(reciprocal_near(co, r0, z[0]), -c_k);
    let flow = co.d.mul_add(z[3], (-co.s).mul_add(z[1], -(co.k_l * z[2])));
    // Within `V_REST` of zero the load keeps the start's sign (a smoothed sign's load there
    // is below `K_aero |x|^alpha V_REST / (M v_s)`: nothing).
    let v = if z[1].abs() <= V_REST { v0 } else { z[1] };
    let (magnitude, far) = if NEAR {
        near.at(co, z[0])
    } else {
        (co.magnitude::<LOAD>(z[0]), false)
    };
    let load = residual_with::<LOAD>(co, k_x, magnitude, z[0], v);
    ((load0 - load, dc * flow), far)
}

/// Stages within this fraction of `|x_0|` of the step's start `x_0` take `|x|^alpha`
/// linearised about it ([`Near`]).
pub(crate) const NEAR_SPAN: f64 = 1.0 / 16.0;

/// `|x|^alpha` about a step's start `x_0`, for its stages: `m_0 + alpha (m_0/|x_0|) (|x| -
/// |x_0|)` with `m_0 = |x_0|^alpha` from the one `pow` at the start, where a stage's `x` is
/// within [`NEAR_SPAN`] `|x_0|` of `x_0` (so on its side of zero); a stage beyond is `far`,
/// and the lanes do the step again with the exact `|x|^alpha` at every stage. One `pow` per
/// step instead of two (the midpoint step) or four (RK4); the linearisation is a few
/// operations of the ~70 of a `pow`.
///
/// Why it is accurate: the linearisation's error is the load's curvature term,
/// `|alpha (alpha - 1)| / 2 |xi|^(alpha - 2) d^2` for a stage at `d` from `x_0`, at most
/// `|alpha (alpha - 1)| / 2 (15/16)^(alpha - 2) / 256` of `m_0` at the span's edge and
/// `1e-7` of it for a rod at 0.1 m moving 0.3 m/s over a midpoint step of 1 ms. That is an
/// error of order `h^2` in a stage: the midpoint step keeps its order 2 (its own error in the
/// load's part is of that order, with the same curvature); the ringing RK4 steps drop to
/// order 2 in the load's part only, whose curvature term is some 1e-7 of a load that is at
/// most [`crate::LAWSON_REMAINDER_FORCE`] at the stroke's end. Measured against the converged
/// reference (`docs/accuracy.md`, "One `pow` per Lawson step"): `robustness.toml`'s worst
/// errors over 100 runs are the same to three digits, and a curved load of 200-300 N/m moves
/// the worst position error by 2 %. With `alpha = 1` the magnitude is `|x|` exactly, as
/// without.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Near {
    x0: f64,
    ax0: f64,
    m0: f64,
    slope: f64,
}

impl Near {
    /// About `x0`, with the exact `|x0|^alpha` (its one `pow`); the slope only with `NEAR`.
    /// The steps take it from their caller: the lanes compute it for every lane in a loop of
    /// its own before the step's ([`Near::parts`]), where the `pow` does not lengthen the
    /// step's loop (its temporaries spilled there).
    #[inline(always)]
    pub(crate) fn new<const LOAD: u8, const NEAR: bool>(co: &FullCoefficients, x0: f64) -> Self {
        let m0 = co.magnitude::<LOAD>(x0);
        let ax0 = x0.abs();
        let slope = if NEAR {
            let slope = co.alpha * m0 / ax0;
            // At `x0 = 0` every stage but one at 0 is far.
            if ax0 > 0.0 { slope } else { 0.0 }
        } else {
            0.0
        };
        Self { x0, ax0, m0, slope }
    }

    /// `|x0|^alpha` and the slope, to keep per lane.
    #[inline(always)]
    pub(crate) fn parts(&self) -> (f64, f64) {
        (self.m0, self.slope)
    }

    /// The `Near` of `x0` from its [`Near::parts`].
    #[inline(always)]
    pub(crate) fn from_parts(x0: f64, (m0, slope): (f64, f64)) -> Self {
        Self {
            x0,
            ax0: x0.abs(),
            m0,
            slope,
        }
    }

    /// `|x|^alpha` linearised about the start, and whether `x` is beyond the span (never
    /// with `alpha = 1`, where it is `|x|`). Selects, no branch.
    #[inline(always)]
    fn at(&self, co: &FullCoefficients, x: f64) -> (f64, bool) {
        let within = (x - self.x0).abs() <= NEAR_SPAN * self.ax0;
        let linear = self.slope.mul_add(x.abs() - self.ax0, self.m0);
        let exact = co.alpha == 1.0;
        let magnitude = if exact { x.abs() } else { linear };
        (magnitude, !(within | exact))
    }
}

/// The load's term of `v'` over `-1` beyond the part the linear part carries, `k_x x`
/// ([`load_stiffness`]), with `|x|^alpha` given as `magnitude`: the load's part of the
/// remainder. A select, so that with `k_x = 0` (eq. 19) it is the load's own bits.
#[inline(always)]
fn residual_with<const LOAD: u8>(
    co: &FullCoefficients,
    k_x: f64,
    magnitude: f64,
    x: f64,
    v: f64,
) -> f64 {
    let load = co.aero_with::<LOAD>(magnitude, x, v);
    if LOAD == 0 {
        return load;
    }
    let beyond = (-k_x).mul_add(x, load);
    if k_x == 0.0 { load } else { beyond }
}

/// Speeds, m/s, within which of zero the Lawson steps keep the load's sign of the step's
/// start. A rod held by a force (or a friction fault) comes to rest with `v` decaying to zero
/// under one sign of the load, the rest state sitting on the switch `v = 0`; the exact
/// solution never crosses it, but the particular solution's `v` carries rounding of ~1e-16
/// m/s, so the Lawson `v` crosses zero by rounding, the load's sign flips, and the rod is
/// kicked (~1e-7 m/s through the fallback, ~1e-5 in the step) again and again: it crept by up
/// to 3.6e-8 m in a second (4 runs in 160 of `campaigns/bench.toml`). RK4 does not cross: its
/// `v` stagnates near -1e-12 m/s once `v h` is below the rounding of `x`. Over a 40 s run the
/// band moves the rod by at most 4e-11 m, and a true reversal leaves it within a step.
pub(crate) const V_REST: f64 = 1e-12;

/// `sgn(v)` differs from the start's `v0` beyond the band [`V_REST`].
#[inline(always)]
fn crosses_zero(v0: f64, v: f64) -> bool {
    sign_differs(v0, v) & (v.abs() > V_REST)
}

/// `v1` at a step's end put back on the side of the start's `v0` where it crossed zero
/// within [`V_REST`]: the load keeps its sign into the next step.
#[inline(always)]
fn keep_side(v0: f64, v1: f64) -> f64 {
    let back = sign_differs(v0, v1) & (v1.abs() <= V_REST) & (v0 != 0.0);
    if back { v1.abs().copysign(v0) } else { v1 }
}

/// `m y`, summed over the columns in order with fused multiply-adds.
#[inline(always)]
fn mv(m: impl Fn(usize, usize) -> f64, y: [f64; 4]) -> [f64; 4] {
    let mut out = [0.0; 4];
    for r in 0..4 {
        let acc = m(r, 1).mul_add(y[1], m(r, 0) * y[0]);
        out[r] = m(r, 3).mul_add(y[3], m(r, 2).mul_add(y[2], acc));
    }
    out
}

/// `m (0, k_v, k_p, 0)`.
#[inline(always)]
fn ap2(m: impl Fn(usize, usize) -> f64, k: (f64, f64)) -> [f64; 4] {
    let mut out = [0.0; 4];
    for r in 0..4 {
        out[r] = m(r, 2).mul_add(k.1, m(r, 1) * k.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::load;
    use crate::params::{AeroLoad, Params};

    fn coefficients() -> FullCoefficients {
        FullCoefficients::new(&Params::default(), &AeroLoad::default())
    }

    /// `z_p` solves `z' = L z + b(t)`: at a held command and a prefilter at rest
    /// (`x_r = x_c`), `z_p` is the equilibrium `L z_p + b = 0`, checked on the row of `w'`
    /// and `p'` against the plant's own derivative with the load off.
    #[test]
    fn particular_solution_is_the_equilibrium() {
        let co = FullCoefficients {
            k_aero_over_m: 0.0,
            ..coefficients()
        };
        let x_c = 0.1;
        let c = inv_capacity(&co, 0.0);
        let pt = point(&co, (&Effect::NONE, 0.0), 0.3, c, 5e-4, 1e-3).expect("regular");
        let (_, constant) = co.effect_terms(&Effect::NONE);
        let zp: [f64; 4] = std::array::from_fn(|r| pt[F_QC + r] * constant + pt[F_Q0 + r] * x_c);
        // At rest the rod sits where the pressure balances F_0, near the command.
        let dz = co.rates::<0>(
            (zp[0], zp[1], zp[2], zp[3]),
            x_c,
            false,
            (-co.f_v * co.inv_m, constant),
        );
        // `rates` uses `c(x_p)`, the point `c(0)`: only the `p'` row sees the difference,
        // and it multiplies a zero flow at rest.
        for (r, d) in dz.iter().enumerate() {
            assert!(
                d.abs() < 1e-6 * (1.0 + zp[r].abs()),
                "row {r}: {d} at {zp:?}"
            );
        }
        assert!((zp[0] - x_c).abs() < 1e-3, "rest position {}", zp[0]);
        assert!(zp[1].abs() < 1e-12, "rest velocity {}", zp[1]);
    }

    /// Where the remainder vanishes the step is exact: with no aero load and `S = 0` in the
    /// flow (so `c` does not depend on `x` there) the plant is linear with `L` at every `c`,
    /// and one step agrees with RK4 at 1024 steps of `z' = L z + b(t)` to 1e-12 (to 1e-10
    /// only before the exponential was balanced), the midpoint step too. This checks the
    /// exponentials, the particular solution and the steps' algebra together.
    #[test]
    fn steps_are_exact_on_a_linear_plant() {
        let co = FullCoefficients {
            k_aero_over_m: 0.0,
            s: 0.0,
            ..coefficients()
        };
        let (h, tau) = (5e-4, 0.3);
        let c = inv_capacity(&co, 0.0);
        let pt = point(&co, (&Effect::NONE, 0.0), tau, c, h, 2.0 * h).expect("regular");
        let (damping, constant) = co.effect_terms(&Effect::NONE);
        let l = linear(&co, c, damping, false, 0.0);
        let (x_r0, x_c) = (0.05, 0.2);
        let decays = ((-0.5 * h / tau).exp(), (-h / tau).exp());
        let z0 = [0.01, 0.02, 1e5, 30.0];
        let f = |z: V4, x_r: f64| {
            let mut d = l * z;
            d[1] += constant;
            d[3] += co.w_xr * x_r;
            d
        };
        let n = 1024;
        let hf = h / n as f64;
        let x_r = |t: f64| x_c + (x_r0 - x_c) * (-t / tau).exp();
        let mut z = V4::from(z0);
        for j in 0..n {
            let t = j as f64 * hf;
            let k1 = f(z, x_r(t));
            let k2 = f(z + k1 * (0.5 * hf), x_r(t + 0.5 * hf));
            let k3 = f(z + k2 * (0.5 * hf), x_r(t + 0.5 * hf));
            let k4 = f(z + k3 * hf, x_r(t + hf));
            z += (k1 + (k2 + k3) * 2.0 + k4) * (hf / 6.0);
        }
        let r0 = capacity_reciprocal(&co, z0[0]);
        let t = |i| pt[i];
        let (rk4, _, _) = step::<0, false>(
            t,
            &co,
            (z0, Near::new::<0, false>(&co, z0[0])),
            r0,
            x_r0,
            x_c,
            decays,
            constant,
            (h, 0.5 * h, h / 6.0),
        );
        let near = Near::new::<0, false>(&co, z0[0]);
        let (mid, _, _) = midpoint::<0, false>(
            t,
            &co,
            (z0, near),
            r0,
            x_r0,
            x_c,
            decays,
            constant,
            (h, 0.5 * h),
        );
        for (name, got) in [("Lawson RK4", rk4), ("Lawson midpoint", mid)] {
            for r in 0..4 {
                assert!(
                    (got[r] - z[r]).abs() < 1e-12 * z[r].abs(),
                    "row {r}: {name} {} against fine RK4 {}",
                    got[r],
                    z[r]
                );
            }
            // And the step is not the identity: the state moved.
            assert!((got[2] - z0[2]).abs() > 1e3);
        }
    }

    #[test]
    fn nearest_rounds_and_clamps() {
        let k = |c| nearest(c, 1.0, 10.0, 127.0) as usize;
        assert_eq!(k(1.0), 0);
        assert_eq!(k(1.149), 1);
        assert_eq!(k(1.151), 2);
        assert_eq!(k(0.0), 0);
        assert_eq!(k(1e9), 127);
        assert_eq!(k(f64::NAN), 0);
        assert_eq!(nearest(5.0, 5.0, 0.0, 0.0), 0.0);
    }

    /// Two Newton steps from the start's reciprocal give the division's value to 1e-8
    /// relative across the fastest step's motion up to 0.23 m (1e-12 at mid-stroke), and
    /// within 1e-6 over 1 mm, four such steps.
    #[test]
    fn reciprocal_near_the_start_is_the_division() {
        let co = coefficients();
        for &x0 in &[0.0, 0.1, -0.2, 0.23] {
            let r0 = capacity_reciprocal(&co, x0);
            for &dx in &[0.0, 1e-5, -2.5e-4, 1e-3] {
                let exact = capacity_reciprocal(&co, x0 + dx);
                let rel = (reciprocal_near(&co, r0, x0 + dx) - exact).abs() / exact;
                let tol = match (dx.abs() <= 2.5e-4, x0.abs() <= 0.1) {
                    (true, true) => 1e-12,
                    (true, false) => 1e-8,
                    (false, _) => 1e-6,
                };
                assert!(rel < tol, "x0 {x0}, dx {dx}: {rel:e}");
            }
        }
    }

    #[test]
    fn singular_plants_have_no_point() {
        let co = FullCoefficients {
            w_xr: 0.0,
            ..coefficients()
        };
        assert!(
            point(
                &co,
                (&Effect::NONE, 0.0),
                0.3,
                inv_capacity(&co, 0.0),
                5e-4,
                1e-3
            )
            .is_none()
        );
    }

    /// [`Near`]: within its span the linearised `|x|^alpha` is within the curvature bound of
    /// its docs (`|alpha (alpha - 1)| / 2 (15/16)^(alpha - 2) (d/x_0)^2` of `|x_0|^alpha`, with
    /// room for rounding) and not `far`; beyond it, or across zero, `far`; with `alpha = 1`
    /// exactly `|x|` and never far; at a start of 0 every stage but 0 far. The error also
    /// falls as `d^2` (a wrong slope would leave it at `d`).
    #[test]
    fn near_linearises_within_its_span_and_marks_the_rest_far() {
        let with = |alpha: f64| {
            FullCoefficients::new(
                &Params::default(),
                &AeroLoad {
                    alpha,
                    ..AeroLoad::default()
                },
            )
        };
        for alpha in [0.5, 0.9, 1.1, 2.0] {
            let co = with(alpha);
            for x0 in [0.2, 0.1, -0.003, 1e-6, -1e-9] {
                let near = Near::new::<{ load::ALL }, true>(&co, x0);
                assert_eq!(near.m0, co.magnitude::<{ load::ALL }>(x0));
                let mut errors = Vec::new();
                for u in [
                    1e-4,
                    -1e-4,
                    1e-3,
                    -1e-3,
                    1.0 / 32.0,
                    -1.0 / 32.0,
                    0.0624,
                    -0.0624,
                ] {
                    let x = x0 + u * x0.abs();
                    let (m, far) = near.at(&co, x);
                    let exact = eha_simd::math::pow(x.abs(), alpha);
                    let bound = (alpha * (alpha - 1.0)).abs() / 2.0
                        * (15.0f64 / 16.0).powf(alpha - 2.0)
                        * u
                        * u
                        * near.m0;
                    let err = (m - exact).abs();
                    assert!(!far, "alpha {alpha}, x0 {x0}, u {u}");
                    assert!(
                        err <= bound * 1.01 + 4.0 * f64::EPSILON * exact,
                        "alpha {alpha}, x0 {x0}, u {u}: {err:e} > {bound:e}"
                    );
                    errors.push(err / near.m0);
                }
                // Ten times closer, a hundred times smaller (u = 1e-3 against 1e-4, when the
                // error is not rounding).
                if errors[2] > 1e-13 {
                    assert!(
                        errors[0] < errors[2] / 50.0,
                        "alpha {alpha}, x0 {x0}: {errors:?}"
                    );
                }
                for u in [0.0626, -0.0626, -2.0, 0.5] {
                    let (_, far) = near.at(&co, x0 + u * x0.abs());
                    assert!(far, "alpha {alpha}, x0 {x0}, u {u}");
                }
            }
            let zero = Near::new::<{ load::ALL }, true>(&co, 0.0);
            assert_eq!(zero.at(&co, 0.0), (0.0, false));
            assert!(zero.at(&co, 1e-12).1 && zero.at(&co, -1e-3).1);
        }
        let one = with(1.0);
        for x0 in [0.1, -0.05, 0.0] {
            let near = Near::new::<{ load::ALL }, true>(&one, x0);
            for x in [0.1, 0.1 + 1e-4, -0.07, 0.0, 1e-9] {
                assert_eq!(near.at(&one, x), (x.abs(), false), "x0 {x0}, x {x}");
            }
        }
    }

    /// The steps with `NEAR` against the exact `|x|^alpha` at every stage (a curved load of
    /// 300 N/m^0.9, the rod moving at 0.3 m/s): from 0.1 m they agree within the curvature
    /// bound (a wrong slope, tried at 1.001 times, is off by more) and say nothing is far;
    /// from 1e-6 m the stages cross zero, the linearised step
    /// is off the exact one, and both steps say so (`far`): the lanes then keep the exact one.
    #[test]
    fn near_steps_agree_with_the_exact_ones_within_the_span_and_say_far_beyond() {
        let co = FullCoefficients::new(
            &Params::default(),
            &AeroLoad {
                k_aero: 300.0,
                alpha: 0.9,
                ..AeroLoad::default()
            },
        );
        let (h, tau): (f64, f64) = (1e-3, 0.3);
        let (_, constant) = co.effect_terms(&Effect::NONE);
        let decays = ((-0.5 * h / tau).exp(), (-h / tau).exp());
        let stepped = |x0: f64| {
            let z0 = [x0, 0.3, 2e5, 300.0];
            let c = inv_capacity(&co, x0);
            let pt = point(&co, (&Effect::NONE, 0.0), tau, c, h, h).expect("regular");
            let t = |i| pt[i];
            let r0 = capacity_reciprocal(&co, x0);
            let (x_r0, x_c) = (x0 + 0.01, 0.2);
            let all = (h, 0.5 * h, h / 6.0);
            let mid = (h, 0.5 * h);
            const ALL: u8 = load::ALL;
            let near = (z0, Near::new::<ALL, true>(&co, x0));
            let exact = (z0, Near::new::<ALL, false>(&co, x0));
            [
                (
                    step::<ALL, true>(t, &co, near, r0, x_r0, x_c, decays, constant, all),
                    step::<ALL, false>(t, &co, exact, r0, x_r0, x_c, decays, constant, all),
                ),
                (
                    midpoint::<ALL, true>(t, &co, near, r0, x_r0, x_c, decays, constant, mid),
                    midpoint::<ALL, false>(t, &co, exact, r0, x_r0, x_c, decays, constant, mid),
                ),
            ]
        };
        // The curvature bound on `v'` (`Near`'s docs) for stages up to `|v| h` from the start,
        // over a step: `v` within `h` of it, `x` within `h^2`.
        let (alpha, x0, v0) = (0.9f64, 0.1f64, 0.3f64);
        let u = v0 * h / x0;
        let bound = co.k_aero_over_m * (alpha * (alpha - 1.0)).abs() / 2.0
            * (15.0f64 / 16.0).powf(alpha - 2.0)
            * u
            * u
            * x0.powf(alpha);
        for (near, exact) in stepped(x0) {
            assert!(!near.2 && !exact.2);
            let (dx, dv) = (
                (near.0[0] - exact.0[0]).abs(),
                (near.0[1] - exact.0[1]).abs(),
            );
            assert!(
                dv <= bound * h,
                "{dv:e} > {:e}: {near:?} against {exact:?}",
                bound * h
            );
            assert!(dx <= bound * h * h, "{dx:e}: {near:?} against {exact:?}");
            assert!((near.0[2] - exact.0[2]).abs() <= 1e-6 * exact.0[2].abs());
        }
        for (near, exact) in stepped(1e-6) {
            assert!(near.2, "far");
            assert!(!exact.2, "the exact step is never far");
            assert!(near.0[1] != exact.0[1], "{near:?} against {exact:?}");
        }
    }
}
