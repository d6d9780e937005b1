//! The classical RK4 step, the one kernel of the fixed-step integration: [`rk4_step`] of a
//! right-hand side ([`Rates`]) with the prefiltered reference at its stages ([`Stages`]).
//!
//! The closed loop (`closed_loop`), the event code (`events`) and the lanes all step with it,
//! so a lane's arithmetic is the scalar loop's. It is written with `f64::mul_add`, one correct
//! rounding per multiply-add whether it becomes an instruction or a library call, so its
//! results are the same on every machine and every instruction set; Rust never reassociates
//! nor contracts `a * b + c` by itself.

/// The prefiltered reference at the start, middle and end of a step, with the command held:
/// the prefilter solved exactly.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stages {
    start: f64,
    half: f64,
    end: f64,
}

impl Stages {
    /// From the reference `x_r` at the start, the command `x_c` and the prefilter's decay
    /// over half a step and a whole one.
    #[inline(always)]
    pub(crate) fn new(x_r: f64, x_c: f64, decay_half: f64, decay_full: f64) -> Self {
        Self {
            start: x_r,
            half: (x_r - x_c).mul_add(decay_half, x_c),
            end: (x_r - x_c).mul_add(decay_full, x_c),
        }
    }
}

/// A right-hand side `z' = f(z, x_r)` for [`rk4_step`]. A trait with an always-inlined
/// method rather than a closure: a closure is compiled without the instruction set of the
/// function it is written in (`#[target_feature]`), so its `mul_add`s would be library calls.
pub(crate) trait Rates<const N: usize> {
    fn at(&self, z: [f64; N], x_r: f64) -> [f64; N];

    /// The load holds a rod at rest at `z` (its `v` taken as zero) with the reference `x_r`,
    /// under this right-hand side's effect, which must not be locked
    /// ([`crate::holds_at_rest`]).
    fn rests(&self, z: [f64; N], x_r: f64) -> bool;
}

/// One classical RK4 step of `z' = f(z, x_r)` over `h` with the reference `stages`; returns
/// the new state and the reference at the end.
#[inline(always)]
pub(crate) fn rk4_step<const N: usize>(
    f: &impl Rates<N>,
    z: [f64; N],
    stages: Stages,
    h: f64,
) -> ([f64; N], f64) {
    let (z, x_r, _) = rk4_step_flips(f, z, stages, h);
    (z, x_r)
}

/// [`rk4_step`], and whether the rod's velocity `z[1]` at a stage or at the end is on the
/// other side of zero than at the start, or on it (never for a start at zero): the load's
/// sign then changed inside the step. Where the load can hold the rod at rest, its sliding
/// mode shows as such stage crossings with the end's `v` on the start's side, chattering
/// step after step (the event code takes it as the rod coming to rest).
#[inline(always)]
pub(crate) fn rk4_step_flips<const N: usize>(
    f: &impl Rates<N>,
    z: [f64; N],
    stages: Stages,
    h: f64,
) -> ([f64; N], f64, bool) {
    let (z1, x_r, flips, _) = rk4_step_increment(f, z, stages, h);
    (z1, x_r, flips)
}

/// [`rk4_step_flips`], and what rounding left out of the new position: `x_0 + increment -
/// x_1` with the step's increment exact to rounding, for a reference that keeps the position
/// as a compensated sum ([`crate::ClosedLoop::with_compensated_position`]).
#[inline(always)]
pub(crate) fn rk4_step_increment<const N: usize>(
    f: &impl Rates<N>,
    z: [f64; N],
    stages: Stages,
    h: f64,
) -> ([f64; N], f64, bool, f64) {
    use std::array::from_fn;
    let half = 0.5 * h;
    let k1 = f.at(z, stages.start);
    let y2 = from_fn(|j| k1[j].mul_add(half, z[j]));
    let k2 = f.at(y2, stages.half);
    let y3 = from_fn(|j| k2[j].mul_add(half, z[j]));
    let k3 = f.at(y3, stages.half);
    let y4 = from_fn(|j| k3[j].mul_add(h, z[j]));
    let k4 = f.at(y4, stages.end);
    let sixth = h / 6.0;
    let sums: [f64; N] = from_fn(|j| (k2[j] + k3[j]).mul_add(2.0, k1[j]) + k4[j]);
    let z1: [f64; N] = from_fn(|j| sums[j].mul_add(sixth, z[j]));
    let v0 = z[1];
    let flips = (v0 != 0.0)
        & ((v0 * y2[1] <= 0.0) | (v0 * y3[1] <= 0.0) | (v0 * y4[1] <= 0.0) | (v0 * z1[1] <= 0.0));
    // `z0 - z1` is exact (Sterbenz) for a step that moves the position by less than itself.
    let lost = sums[0].mul_add(sixth, z[0] - z1[0]);
    (z1, stages.end, flips, lost)
}
