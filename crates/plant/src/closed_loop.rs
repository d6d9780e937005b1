//! The closed loop advanced one sample period at a time: command, prefilter, fault timeline
//! and the fixed-step integrator.
//!
//! Integrator: classical Runge-Kutta 4 with `substeps` equal steps per sample period. The
//! full plant's fast pair (|lambda| 3.8e3-5.9e3 rad/s up to 0.2 m) puts `|lambda| h` near 1
//! at `h = T_s / 4`, inside RK4's stability region (2.8 on the imaginary axis). Accuracy
//! against 128 substeps (issue 2: rod position within 1e-8 m and pressure within 1e-4 of its
//! peak at every sample; `examples/convergence.rs` has the figures): the paper's run meets
//! it at 4 substeps (8.4e-9 m, 1.8e-5); the bench-like reference runs need 12 (worst
//! 1.6e-9 m and 8.5e-5, both just after a jam locks or frees a moving rod; at 8, pressure
//! errors reach 3.4e-4 after jams and command steps), which the tests
//! `integrator_converges_on_the_paper_run` and
//! `reference_runs_meet_the_tolerances_at_the_accurate_substeps` check. RK4 campaigns take
//! 16 ([`crate::Integrator::RK4`]; worst 1.3e-9 m and 2.9e-5: a margin of 3.4 on the
//! pressure). Position error below about 1e-9 m does not shrink with the step: the load's
//! `sgn(v)` switches inside a step (without it, `K_aero = 0`, the error falls to 1e-11 m at
//! 12 substeps). The
//! prefilter is solved exactly inside each step (the command is held over the sample), so
//! the reference has no integration error.
//!
//! The step (module `rk4`) is written with `f64::mul_add`, correctly rounded on every machine,
//! and [`ClosedLoop::advance`] runs a build for the widest instruction set the machine has
//! (`eha_simd::Isa::run`: same results, with fused multiply-add instructions faster). The
//! lane-batched loop ([`crate::FullLanes`]) is a layer over this one: it takes the same step,
//! the same event code and the same tests ([`turned`], [`divergence`]), so its results are
//! this loop's bit for bit.
//!
//! Events happen at their own times, not on the step grid (module `events`): a substep
//! with an onset or a release inside is split there, and a jam at a given position engages
//! at the located instant the rod reaches that position, locking it exactly there. The
//! engagement and release times reported are those instants. A rod that comes to rest where
//! the load holds it (its direction-dependent part outweighing the other forces) sticks, and
//! is freed when the load no longer holds it, both at located instants too: a plain substep
//! whose `v` crosses zero at a stage or at its end, or whose stuck rod the load no longer
//! holds, is done again with the event code. That is the Filippov solution of the exact
//! sign's discontinuous equation (`docs/accuracy.md`, "Rest under the load"); without it the
//! sign chatters in every step and RK4 creeps by an amount linear in its step. The event code
//! also ends a piece where the rod turns, and steps up to it with the load's sign of the
//! rod's side of zero, so that turns and departures from rest converge with RK4's order.

use eha_simd::{Here, Kernel};
use nalgebra::SVector;

use crate::command::{Prefilter, SquareWave};
use crate::events::{
    Dynamics, Substep, due, effect_of, eventful_substep, settle, upcoming, watched,
};
use crate::fault::{Effect, Fault, Phase};
use crate::model::Plant;
use crate::params::holds_at_rest;
use crate::rk4::{Rates, Stages, rk4_step_flips, rk4_step_increment};

/// Why a run stopped being physical.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DivergenceReason {
    /// The rod left the stroke: `|x| > L/2`.
    LeftStroke { x: f64, half_stroke: f64 },
    /// A state became NaN or infinite.
    NonFinite,
}

/// A run that diverged: when and why. It is data, recorded with the run, not a crash.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("plant diverged at t = {t:.6} s: {reason}")]
pub struct Divergence {
    /// Simulated time, s.
    pub t: f64,
    pub reason: DivergenceReason,
}

impl std::fmt::Display for DivergenceReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LeftStroke { x, half_stroke } => {
                write!(
                    f,
                    "rod left the stroke (x = {x:.4} m, |x| > L/2 = {half_stroke} m)"
                )
            }
            Self::NonFinite => write!(f, "state is not finite"),
        }
    }
}

impl DivergenceReason {
    /// Short machine-readable name: `left_stroke`, `non_finite`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::LeftStroke { .. } => "left_stroke",
            Self::NonFinite => "non_finite",
        }
    }
}

/// A plant in its loop: command, prefilter, optional fault, and the integrator state.
#[derive(Clone, Debug)]
pub struct ClosedLoop<P, const N: usize> {
    plant: P,
    command: SquareWave,
    fault: Option<Fault>,
    phase: Phase,
    /// The rod is at rest, held by the load (`events::eventful_substep`).
    stuck: bool,
    z: SVector<f64, N>,
    x_r: f64,
    sample: u64,
    t_s: f64,
    substeps: u32,
    h: f64,
    prefilter: Prefilter,
    decay_half: f64,
    decay_full: f64,
    /// What the steps are compiled for: the widest this machine runs (all give the same
    /// results; the vector ones have fused multiply-add instructions).
    isa: Here,
    /// The low part of a compensated position, `None` in the product's loop
    /// ([`ClosedLoop::with_compensated_position`]).
    x_lo: Option<f64>,
}

impl<P: Plant<N>, const N: usize> ClosedLoop<P, N> {
    /// A loop at rest at mid-stroke at `t = 0` (all states zero), sampled every `t_s` seconds
    /// and integrated with `substeps` RK4 steps per sample.
    pub fn new(
        plant: P,
        command: SquareWave,
        prefilter: Prefilter,
        fault: Option<Fault>,
        t_s: f64,
        substeps: u32,
    ) -> Self {
        assert!(
            t_s > 0.0 && substeps > 0,
            "sample period and substeps must be positive"
        );
        let h = t_s / f64::from(substeps);
        let mut sim = Self {
            plant,
            command,
            fault,
            phase: Phase::Pending,
            stuck: false,
            z: SVector::zeros(),
            x_r: 0.0,
            sample: 0,
            t_s,
            substeps,
            h,
            prefilter,
            decay_half: prefilter.decay(0.5 * h),
            decay_full: prefilter.decay(h),
            isa: Here::detect(),
            x_lo: None,
        };
        sim.update_fault(0.0);
        sim
    }

    /// This loop with its plain RK4 steps keeping the rod position as a compensated sum (the
    /// rounding of each step's update carried into the next), for references only: where a
    /// rod creeps at the edge of rest, `v h` falls below the rounding of `x` and a plain sum
    /// stops moving the rod, so that `v` no longer decays but stays at a floor of about
    /// `ulp(x) / h`, which grows as the step shrinks (`docs/accuracy.md`, "Hinge loads over
    /// 200 runs"). The steps with events are as in the plain loop.
    pub fn with_compensated_position(mut self) -> Self {
        self.x_lo = Some(0.0);
        self
    }

    /// Integrate from `t_k` to `t_{k+1}`.
    pub fn advance(&mut self) -> Result<(), Divergence> {
        self.isa.run(Advance(self))
    }

    #[inline(always)]
    fn advance_body(&mut self) -> Result<(), Divergence> {
        let x_c = self.command.at(self.time());
        let first = self.sample * u64::from(self.substeps);
        // Nothing can happen before the sample's end (no event, no jam watch): plain steps.
        let quiet = self.fault.is_none_or(|fault| {
            let (t0, t1) = (
                first as f64 * self.h,
                (first + u64::from(self.substeps)) as f64 * self.h,
            );
            watched(&fault, self.phase, t0, self.h).is_none()
                && upcoming(&fault, self.phase)
                    .iter()
                    .all(|&e| !due(t1, e, self.h))
        });
        for i in 0..u64::from(self.substeps) {
            let t_end = (first + i + 1) as f64 * self.h;
            if quiet {
                let (z0, x_r0, lo0) = (self.z, self.x_r, self.x_lo);
                let effect = self.held_effect();
                let flips = self.rk4(x_c, &effect);
                if effect.locked {
                    self.z[1] = 0.0;
                }
                // The rod may have come to rest or been freed inside: the substep again, with
                // that instant located.
                if turned(effect.locked, self.stuck, || self.rests(), flips, z0[1]) {
                    (self.z, self.x_r, self.x_lo) = (z0, x_r0, lo0);
                    self.eventful(x_c, first + i);
                }
            } else {
                self.eventful(x_c, first + i);
            }
            if !quiet {
                self.update_fault(t_end);
            }
            self.check(t_end)?;
        }
        self.sample += 1;
        Ok(())
    }

    /// Substep `n` with the fault's events at their own times and the rod's rest under the
    /// load ([`eventful_substep`]), out of line (the plain steps' loop stays small), compiled
    /// for the loop's instruction set.
    #[inline(never)]
    fn eventful(&mut self, x_c: f64, n: u64) {
        self.isa.run(Eventful(self, x_c, n));
    }

    #[inline(always)]
    fn eventful_body(&mut self, x_c: f64, n: u64) {
        let step = Substep {
            t0: n as f64 * self.h,
            h: self.h,
            x_c,
            prefilter: self.prefilter,
            decay_half: self.decay_half,
            decay_full: self.decay_full,
        };
        let mut z: [f64; N] = self.z.into();
        let model = PlantModel(&self.plant);
        let fault = self.fault.as_ref();
        let (x_r, phase, stuck) = (&mut self.x_r, &mut self.phase, &mut self.stuck);
        eventful_substep(&model, fault, &step, &mut z, x_r, phase, stuck);
        self.z = SVector::from(z);
    }

    /// One plain RK4 substep; whether `v` changed sides inside it ([`rk4_step_flips`]).
    #[inline(always)]
    fn rk4(&mut self, x_c: f64, effect: &Effect) -> bool {
        let stages = Stages::new(self.x_r, x_c, self.decay_half, self.decay_full);
        let f = PlantRates {
            plant: &self.plant,
            effect,
        };
        let (z, x_r, flips) = match self.x_lo {
            None => rk4_step_flips(&f, self.z.into(), stages, self.h),
            Some(lo) => {
                let (mut z, x_r, flips, lost) =
                    rk4_step_increment(&f, self.z.into(), stages, self.h);
                // Two-sum of the new position and everything rounding has left out so far.
                let carry = lost + lo;
                let hi = z[0] + carry;
                self.x_lo = Some(carry - (hi - z[0]));
                z[0] = hi;
                (z, x_r, flips)
            }
        };
        self.z = SVector::from(z);
        self.x_r = x_r;
        flips
    }

    /// Apply the transitions due at time `t`: onset of faults that engage at onset, release.
    fn update_fault(&mut self, t: f64) {
        let Some(fault) = self.fault else { return };
        let (phase, stop) = settle(&fault, self.phase, t, self.h, self.z[0]);
        self.phase = phase;
        if stop {
            self.z[1] = 0.0;
            self.stuck = false;
        }
    }

    /// The effect the plant integrates under: the fault's, locked while the load holds the
    /// rod at rest.
    fn held_effect(&self) -> Effect {
        self.effect().held_if(self.stuck)
    }

    /// The load holds the rod at rest at the current state (`v` taken as zero).
    fn rests(&self) -> bool {
        let effect = self.effect();
        let f = PlantRates {
            plant: &self.plant,
            effect: &effect,
        };
        f.rests(self.z.into(), self.x_r)
    }

    fn check(&self, t: f64) -> Result<(), Divergence> {
        match divergence(self.z.into(), self.plant.half_stroke()) {
            Some(reason) => Err(Divergence { t, reason }),
            None => Ok(()),
        }
    }

    /// What the fault does to the plant now.
    pub fn effect(&self) -> Effect {
        effect_of(self.phase, self.fault.as_ref())
    }

    /// The rod is at rest, held there by the load's direction-dependent part (a sliding mode
    /// of the exact `sgn(v)`; `docs/accuracy.md`, "Rest under the load").
    pub fn stuck(&self) -> bool {
        self.stuck
    }

    /// Time of the current sample `t_k = k T_s`, s.
    pub fn time(&self) -> f64 {
        self.sample as f64 * self.t_s
    }

    /// Index `k` of the current sample.
    pub fn sample(&self) -> u64 {
        self.sample
    }

    /// The full state now.
    pub fn state(&self) -> &SVector<f64, N> {
        &self.z
    }

    /// Rod position `x`, m.
    pub fn position(&self) -> f64 {
        self.z[0]
    }

    /// Rod velocity `v`, m/s.
    pub fn velocity(&self) -> f64 {
        self.z[1]
    }

    /// Chamber pressure difference `p`, Pa, where the plant models it.
    pub fn pressure(&self) -> Option<f64> {
        self.plant.pressure(&self.z)
    }

    /// Prefiltered reference `x_r`, m: the detectors' input `u`.
    pub fn reference(&self) -> f64 {
        self.x_r
    }

    /// Raw command `x_c` at the current sample, m.
    pub fn command(&self) -> f64 {
        self.command.at(self.time())
    }

    /// Where the fault is in its life.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The fault, if the run has one.
    pub fn fault(&self) -> Option<&Fault> {
        self.fault.as_ref()
    }

    /// A fault is engaged now (any kind).
    pub fn fault_active(&self) -> bool {
        matches!(self.phase, Phase::Engaged { .. })
    }

    /// The rod is locked by a jam now.
    pub fn jammed(&self) -> bool {
        self.effect().locked
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }
}

/// [`ClosedLoop::advance`] as a kernel compiled per instruction set.
struct Advance<'a, P, const N: usize>(&'a mut ClosedLoop<P, N>);

impl<P: Plant<N>, const N: usize> Kernel for Advance<'_, P, N> {
    type Output = Result<(), Divergence>;

    #[inline(always)]
    fn run(self, _: Here) -> Self::Output {
        self.0.advance_body()
    }
}

/// [`ClosedLoop::eventful`] as a kernel compiled per instruction set.
struct Eventful<'a, P, const N: usize>(&'a mut ClosedLoop<P, N>, f64, u64);

impl<P: Plant<N>, const N: usize> Kernel for Eventful<'_, P, N> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Here) {
        self.0.eventful_body(self.1, self.2);
    }
}

/// After a plain substep that started with velocity `v0`: the rod may have come to rest or
/// been freed inside it, so that the substep is to be done again with the event code, which
/// locates that instant. Held (`locked`, by a jam or by the load), it may have been freed if
/// the load held it (`stuck`) and no longer `rests()` there; free, if its velocity changed
/// sides at a stage or at the end (`flips`, [`rk4_step_flips`]) or started at zero. The one
/// test, for the scalar loop and the lanes (which pass `rests` evaluated: `&` has no
/// short-circuit to keep their loop vectorised).
#[inline(always)]
pub(crate) fn turned(
    locked: bool,
    stuck: bool,
    rests: impl FnOnce() -> bool,
    flips: bool,
    v0: f64,
) -> bool {
    if locked {
        stuck && !rests()
    } else {
        flips | (v0 == 0.0)
    }
}

/// Why the state `z` (position first) with the stroke's half `half_stroke` is no longer
/// physical, if it is not: a state not finite, or the rod out of the stroke.
#[inline(always)]
pub(crate) fn divergence<const N: usize>(
    z: [f64; N],
    half_stroke: f64,
) -> Option<DivergenceReason> {
    if !z.iter().all(|v| v.is_finite()) {
        Some(DivergenceReason::NonFinite)
    } else if z[0].abs() > half_stroke {
        Some(DivergenceReason::LeftStroke {
            x: z[0],
            half_stroke,
        })
    } else {
        None
    }
}

/// A plant's derivative under a fault effect.
struct PlantRates<'a, P> {
    plant: &'a P,
    effect: &'a Effect,
}

/// A plant as the [`Dynamics`] of [`eventful_substep`].
struct PlantModel<'a, P>(&'a P);

impl<P: Plant<N>, const N: usize> Dynamics<N> for PlantModel<'_, P> {
    #[inline(always)]
    fn under<'a>(&'a self, effect: &'a Effect) -> impl Rates<N> + 'a {
        PlantRates {
            plant: self.0,
            effect,
        }
    }
}

impl<P: Plant<N>, const N: usize> Rates<N> for PlantRates<'_, P> {
    #[inline(always)]
    fn at(&self, z: [f64; N], x_r: f64) -> [f64; N] {
        self.plant
            .derivative(&SVector::from(z), x_r, self.effect)
            .into()
    }

    #[inline(always)]
    fn rests(&self, z: [f64; N], x_r: f64) -> bool {
        let mut z = SVector::from(z);
        z[1] = 0.0;
        // With `sgn(0) = 0` the derivative at rest has no direction-dependent load.
        let net = self.plant.derivative(&z, x_r, self.effect)[1];
        holds_at_rest(net, self.plant.stiction(&z))
    }
}

#[cfg(test)]
#[path = "closed_loop_tests.rs"]
mod tests;
