//! Fault events at their own times, inside an integration step.
//!
//! A substep in which something happens is integrated in pieces: up to an onset or a release
//! at that event's time, and, while a jam at a position watches for the rod, up to the
//! instant the rod reaches the jam position, located by re-integrating the piece (a
//! safeguarded Newton iteration on the RK4 step's own length). So event times, and what the
//! plant does after them, do not depend on the substep grid; only events within
//! [`EVENT_TOL`] of a step boundary are taken at the boundary, still reported at their time.
//!
//! The rod's own events are located the same way, so that they converge with the scheme's
//! order too: a free rod's piece ends where its `v` reaches zero (a turn, or coming to rest
//! where the load holds it), and a rod the load held is free again at the located instant
//! it no longer does. Up to a turn the piece's stages see the load's sign of the side the rod
//! moves on, and a rod leaving rest that of the side it leaves to ([`OneSided`]): the exact
//! `sgn(v)` jumps by `2 K_aero |x|` there, and a stage on the wrong side of zero, or at zero
//! with `sgn(0) = 0`, made an error of first order in the step, large under hinge loads
//! (`docs/accuracy.md`, "Events converge with the scheme's order").
//!
//! [`eventful_substep`] is the one definition of such a substep, shared by
//! [`crate::ClosedLoop`] and the lanes ([`crate::FullLanes`]), which hand it the lanes with an
//! event in the current substep: their results stay the scalar loop's bit for bit. A substep
//! without an event is exactly the plain RK4 step.

use crate::command::Prefilter;
use crate::fault::{Effect, Fault, FaultKind, Phase};
use crate::rk4::{Rates, Stages, rk4_step};

/// Events within this fraction of a step of a step boundary are taken at the boundary (a
/// piece of step shorter than that is not worth integrating).
pub(crate) const EVENT_TOL: f64 = 1e-6;

/// A right-hand side under a given fault effect.
pub(crate) trait Dynamics<const N: usize> {
    fn under<'a>(&'a self, effect: &'a Effect) -> impl Rates<N> + 'a;
}

/// The substep being integrated: its start `t0`, length `h`, the command held over it, the
/// prefilter, and the prefilter's decay over half the step and the whole step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Substep {
    pub t0: f64,
    pub h: f64,
    pub x_c: f64,
    pub prefilter: Prefilter,
    pub decay_half: f64,
    pub decay_full: f64,
}

impl Substep {
    /// The reference stages over a piece of length `len` from the reference `x_r`: the
    /// precomputed decays for the whole step, so that an uneventful substep is the plain one.
    #[inline(always)]
    fn stages(&self, x_r: f64, len: f64) -> Stages {
        if len == self.h {
            Stages::new(x_r, self.x_c, self.decay_half, self.decay_full)
        } else {
            let decay = |dt| self.prefilter.decay(dt);
            Stages::new(x_r, self.x_c, decay(0.5 * len), decay(len))
        }
    }
}

/// The event at `event` (s) is due at time `t` on a step of `h`: at or before `t`, up to the
/// boundary tolerance.
#[inline(always)]
pub(crate) fn due(t: f64, event: f64, h: f64) -> bool {
    t >= event - EVENT_TOL * h
}

/// The times that may still change a fault in `phase` (or start a jam's watch): onset and
/// release, infinite where none.
#[inline]
pub(crate) fn upcoming(fault: &Fault, phase: Phase) -> [f64; 2] {
    match phase {
        Phase::Pending => [fault.onset, fault.release()],
        Phase::Engaged { .. } => [f64::INFINITY, fault.release()],
        Phase::Released { .. } | Phase::Missed => [f64::INFINITY; 2],
    }
}

/// The first event strictly inside `(t, t1)` beyond the boundary tolerance, if any.
#[inline]
pub(crate) fn next_event(fault: &Fault, phase: Phase, t: f64, t1: f64, h: f64) -> Option<f64> {
    let tol = EVENT_TOL * h;
    upcoming(fault, phase)
        .into_iter()
        .filter(|&e| e > t + tol && e < t1 - tol)
        .min_by(f64::total_cmp)
}

/// The jam position the rod is watched for at time `t`, if any: a jam at a position, pending,
/// from its onset on.
#[inline]
pub(crate) fn watched(fault: &Fault, phase: Phase, t: f64, h: f64) -> Option<f64> {
    match (phase, fault.kind) {
        (
            Phase::Pending,
            FaultKind::Jam {
                position: Some(x_j),
                ..
            },
        ) if due(t, fault.onset, h) => Some(x_j),
        _ => None,
    }
}

/// What a fault in `phase` does to the plant.
pub(crate) fn effect_of(phase: Phase, fault: Option<&Fault>) -> Effect {
    match (phase, fault) {
        (Phase::Engaged { .. }, Some(fault)) => match fault.kind {
            FaultKind::Jam { .. } => Effect {
                locked: true,
                ..Effect::NONE
            },
            FaultKind::Friction { multiplier } => Effect {
                friction: multiplier,
                ..Effect::NONE
            },
            FaultKind::Force { force } => Effect {
                load: force,
                ..Effect::NONE
            },
        },
        _ => Effect::NONE,
    }
}

/// The rod went from `x0` to `x1` through `x_j` (or touches it).
#[inline(always)]
pub(crate) fn crosses(x0: f64, x1: f64, x_j: f64) -> bool {
    (x0 - x_j) * (x1 - x_j) <= 0.0
}

/// The fault's phase after every transition due at time `t` (on a step of `h`, the rod at
/// `x`), and whether the rod must stop (a jam at its position engaging). Engagement and
/// release are reported at the event's own time (the onset, clamped to the run's start, or
/// the release), not at `t`.
pub(crate) fn settle(fault: &Fault, mut phase: Phase, t: f64, h: f64, x: f64) -> (Phase, bool) {
    let mut stop = false;
    // Each transition moves the phase forward; at most two can be due at once.
    for _ in 0..3 {
        let (next, s) = next_phase(fault, phase, t, h, x);
        stop |= s;
        if next == phase {
            break;
        }
        phase = next;
    }
    (phase, stop)
}

/// One transition of the fault's phase due at time `t`, and whether the rod must stop.
fn next_phase(fault: &Fault, phase: Phase, t: f64, h: f64, x: f64) -> (Phase, bool) {
    let due = |event: f64| due(t, event, h);
    let (onset, release) = (fault.onset.max(0.0), fault.release());
    match phase {
        Phase::Pending if due(release) => (Phase::Missed, false),
        Phase::Pending if due(onset) => match fault.kind {
            FaultKind::Jam {
                position: Some(_), ..
            } => (Phase::Pending, false),
            FaultKind::Jam { position: None, .. } => (
                Phase::Engaged {
                    since: onset,
                    at: x,
                },
                true,
            ),
            _ => (
                Phase::Engaged {
                    since: onset,
                    at: x,
                },
                false,
            ),
        },
        // The rod is free again from rest (its velocity is already zero if jammed).
        Phase::Engaged { since, .. } if due(release) => (
            Phase::Released {
                since,
                at: release.max(since),
            },
            false,
        ),
        phase => (phase, false),
    }
}

/// One substep from `t0` to `t0 + h` with the fault's events at their own times (module
/// docs) and the rod's rest under the load ([`crate::params::holds_at_rest`]): updates the
/// state `z`, the reference `x_r`, the fault's `phase` and whether the rod is `stuck`.
/// Transitions due at the substep's end are left to the caller ([`settle`] there), as for a
/// plain step. Written once for the scalar loop and the lanes (same arithmetic, same bits).
///
/// A free rod's piece takes the load's sign of its side of zero ([`OneSided`]) and ends where
/// `v` reaches zero, located by Newton on the piece's length; there the rod sticks if the
/// load holds it at rest (`v = 0` and `x` fixed, the hydraulics and motor going on as under a
/// jam), and otherwise leaves rest on the side of the net force. A stuck rod is free again,
/// from rest, at the first instant the load no longer holds it (bisection on the piece's
/// length). A piece whose stages all keep `v`'s side is the plain RK4 step, bit for bit.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn eventful_substep<const N: usize>(
    model: &impl Dynamics<N>,
    fault: Option<&Fault>,
    step: &Substep,
    z: &mut [f64; N],
    x_r: &mut f64,
    phase: &mut Phase,
    stuck: &mut bool,
) {
    let h = step.h;
    let t1 = step.t0 + h;
    // Offset into the substep reached so far.
    let mut off = 0.0f64;
    // Pieces ended at a turn of the rod so far: a bound against pieces shrinking to nothing
    // where rounding keeps turning it (then the rest of the substep is taken whole).
    let mut turns = 0u32;
    while off < h {
        let t = step.t0 + off;
        let end = fault
            .and_then(|f| next_event(f, *phase, t, t1, h))
            .map_or(h, |e| e - step.t0);
        let len = end - off;
        let effect = effect_of(*phase, fault);
        let free = model.under(&effect);
        if !effect.locked && !*stuck && z[1] == 0.0 && free.rests(*z, *x_r) {
            *stuck = true;
        }
        let moving = !effect.locked && !*stuck;
        let held = effect.held_if(true);
        let inner = model.under(if *stuck { &held } else { &effect });
        // The side of zero the rod's `v` is on, or leaves rest to: the load's sign over the
        // piece, which ends where `v` reaches zero.
        let dir = if !moving {
            0.0
        } else if z[1] == 0.0 {
            departure(&free, *z, *x_r)
        } else {
            z[1].signum()
        };
        let rates = OneSided { rates: &inner, dir };
        let piece = Piece {
            rates: &rates,
            step,
            z: *z,
            x_r: *x_r,
        };
        let (mut z1, mut x_r1) = piece.to(len);
        // Where `v` reaches zero inside, the piece ends there.
        let mut len = len;
        let mut turn = false;
        if dir != 0.0 && z1[1] * dir <= 0.0 && turns < MAX_TURNS {
            let theta = piece.reach(1, 0.0, dir, z1, len);
            if theta < len {
                (z1, x_r1) = piece.to(theta);
            }
            len = theta;
            z1[1] = 0.0;
            turn = true;
        }
        if let Some(x_j) = fault.and_then(|f| watched(f, *phase, t, h))
            && crosses(z[0], z1[0], x_j)
        {
            // Integrate free up to the crossing, lock there, go on locked.
            let g0 = z[0] - x_j;
            let theta = if g0 == 0.0 {
                0.0
            } else {
                piece.reach(0, x_j, g0, z1, len)
            };
            let (zc, x_rc) = if theta == len {
                (z1, x_r1)
            } else {
                piece.to(theta)
            };
            *z = zc;
            *x_r = x_rc;
            z[0] = x_j;
            z[1] = 0.0;
            *stuck = false;
            *phase = Phase::Engaged {
                since: t + theta,
                at: x_j,
            };
            off += theta;
            continue;
        }
        if turn {
            // At rest for an instant: the next piece sticks there if the load holds the rod,
            // or leaves rest on the side of the net force.
            *z = z1;
            *x_r = x_r1;
            turns += 1;
            if off + len < end {
                off += len;
                continue;
            }
        } else if *stuck && !free.rests(z1, x_r1) {
            // Freed inside: held up to the first instant the load no longer holds the rod,
            // free from rest from there.
            let theta = piece.first_freed(&free, len);
            let (zc, x_rc) = if theta == len {
                (z1, x_r1)
            } else {
                piece.to(theta)
            };
            *z = zc;
            *x_r = x_rc;
            z[1] = 0.0;
            *stuck = false;
            if theta < len {
                off += theta;
                continue;
            }
        } else {
            *z = z1;
            *x_r = x_r1;
        }
        if effect.locked || *stuck {
            z[1] = 0.0;
        }
        off = end;
        if end < h
            && let Some(fault) = fault
        {
            let (next, stop) = settle(fault, *phase, step.t0 + end, h, z[0]);
            *phase = next;
            if stop {
                z[1] = 0.0;
                *stuck = false;
            }
        }
    }
}

/// Turns of the rod located inside one substep at most; past them a piece is taken whole.
const MAX_TURNS: u32 = 8;

/// The side of zero a free rod at rest at `z` leaves to: that of the net force at rest
/// (`sgn(0) = 0` leaves the load's direction-dependent part out of it), or none where that
/// force is zero.
#[inline(always)]
fn departure<const N: usize>(free: &impl Rates<N>, z: [f64; N], x_r: f64) -> f64 {
    let net = free.at(z, x_r)[1];
    if net > 0.0 {
        1.0
    } else if net < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// A free rod's right-hand side with the load's sign that of the motion's side `dir` (+-1;
/// 0: the right-hand side as it is): at `v = 0` and past it, the field on that side carried
/// on smoothly. A piece of substep ends where `v` reaches zero, so its stages, which may
/// overshoot zero, see the field the rod moves in up to that instant.
///
/// Without it RK4 steps through the turn with a load that jumps by `2 K_aero |x|` between
/// stages, and a rod leaving rest gets `sgn(0) = 0` at its first stage, a slope wrong by
/// `K_aero |x| / M` (35 m/s^2 for a hinge load of 3e4 N/m at 0.1 m): errors of first order in
/// the step, which kept a release from rest from converging. The field on a side is the
/// derivative at `v = +-f64::MIN_POSITIVE`, where every other term is the one at `v = 0` to
/// rounding (velocity terms below 1e-290); past zero the jump between the sides is added to
/// the derivative at the state.
struct OneSided<'a, R> {
    rates: &'a R,
    dir: f64,
}

impl<R: Rates<N>, const N: usize> Rates<N> for OneSided<'_, R> {
    #[inline(always)]
    fn at(&self, z: [f64; N], x_r: f64) -> [f64; N] {
        let mut d = self.rates.at(z, x_r);
        if z[1] * self.dir > 0.0 || self.dir == 0.0 {
            return d;
        }
        // At or past `v = 0`: the field on the motion's side (no closure: it would not be
        // compiled for the caller's instruction set).
        let mut at = z;
        at[1] = self.dir * f64::MIN_POSITIVE;
        let on = self.rates.at(at, x_r);
        if z[1] == 0.0 {
            return on;
        }
        at[1] = -at[1];
        d[1] += on[1] - self.rates.at(at, x_r)[1];
        d
    }

    #[inline(always)]
    fn rests(&self, z: [f64; N], x_r: f64) -> bool {
        self.rates.rests(z, x_r)
    }
}

/// An RK4 step of any length from the start `(z, x_r)` of a piece of substep: methods, not
/// closures, so that inlined into a function compiled for an instruction set they are
/// compiled for it too (a closure's `mul_add` is a library call).
struct Piece<'a, R, const N: usize> {
    rates: &'a R,
    step: &'a Substep,
    z: [f64; N],
    x_r: f64,
}

impl<R: Rates<N>, const N: usize> Piece<'_, R, N> {
    /// The step of length `len`: the state and reference at its end.
    #[inline(always)]
    fn to(&self, len: f64) -> ([f64; N], f64) {
        rk4_step(self.rates, self.z, self.step.stages(self.x_r, len), len)
    }

    /// The first length in `(0, len]` at whose end the load no longer holds the rod at rest
    /// (`free` the right-hand side the rod is free under), to `1e-12 len`, for a rod held at
    /// 0 and not at `len`: bisection on the hold's test itself, returning the bracket's end
    /// where the rod is free (so that the state there is past the release).
    #[inline(always)]
    fn first_freed(&self, free: &impl Rates<N>, len: f64) -> f64 {
        let (mut a, mut b) = (0.0f64, len);
        while b - a > 1e-12 * len {
            let mid = 0.5 * (a + b);
            let (z, x_r) = self.to(mid);
            if free.rests(z, x_r) {
                a = mid;
            } else {
                b = mid;
            }
        }
        b
    }

    /// The length `theta` in `[0, len]` at which the piece's state `z[j]` reaches `target`,
    /// `g0` (nonzero) the sign of `z[j] - target` at the start and the step over `len` ending
    /// at `z1` on the other side (or on it): Newton on the step's length with the derivative
    /// of `z[j]` at the step's end as the slope, kept inside the bracket (bisection when it
    /// would leave it), to well below a picosecond. `j` is the position (a jam's) or the
    /// velocity (a turn of the rod).
    #[inline(always)]
    fn reach(&self, j: usize, target: f64, g0: f64, z1: [f64; N], len: f64) -> f64 {
        let g1 = z1[j] - target;
        if g1 == 0.0 {
            return len;
        }
        // Bracket [a, b] with g(a) of the sign of g0.
        let (mut a, mut b) = (0.0f64, len);
        let start = self.z[j] - target;
        let mut theta = if start == 0.0 {
            0.5 * len
        } else {
            len * (start / (start - g1))
        };
        if !(theta > a && theta < b) {
            theta = 0.5 * len;
        }
        for _ in 0..40 {
            let (z, x_r) = self.to(theta);
            let g = z[j] - target;
            if g == 0.0 {
                return theta;
            }
            if (g > 0.0) == (g0 > 0.0) {
                a = theta;
            } else {
                b = theta;
            }
            let slope = if j == 0 {
                z[1]
            } else {
                self.rates.at(z, x_r)[j]
            };
            let newton = theta - g / slope;
            let next = if newton > a && newton < b {
                newton
            } else {
                0.5 * (a + b)
            };
            if (next - theta).abs() <= 1e-10 * len || b - a <= 1e-10 * len {
                return next.clamp(0.0, len);
            }
            theta = next;
        }
        theta
    }
}
