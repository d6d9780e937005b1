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
//! `reference_runs_meet_the_tolerances_at_the_accurate_substeps` check. The campaigns use 16
//! (worst 1.3e-9 m and 2.9e-5: a margin of 3.4 on the pressure). Position error
//! below about 1e-9 m does not shrink with the step: the load's `sgn(v)` switches inside a
//! step (without it, `K_aero = 0`, the error falls to 1e-11 m at 12 substeps). The
//! prefilter is solved exactly inside each step (the command is held over the sample), so
//! the reference has no integration error.
//!
//! The step ([`rk4_step`]) is written with `f64::mul_add`, correctly rounded on every machine,
//! and [`ClosedLoop::advance`] runs a build with fused multiply-add instructions where the
//! machine has them (same results, faster). The lane-batched loop ([`crate::FullLanes`])
//! shares the step, so its results are this loop's bit for bit.
//!
//! Events happen at their own times, not on the step grid (module `events`): a substep
//! with an onset or a release inside is split there, and a jam at a given position engages
//! at the located instant the rod reaches that position, locking it exactly there. The
//! engagement and release times reported are those instants. A rod that comes to rest where
//! the load holds it (its direction-dependent part outweighing the other forces) sticks, and
//! is freed when the load no longer holds it, both at located instants too: a plain substep
//! whose `v` crosses zero at a stage or at its end, or whose stuck rod the load no longer
//! holds, is done again with the event code. That is the Filippov solution of the exact
//! sign's discontinuous equation (README, "Rest under the load"); without it the sign
//! chatters in every step and RK4 creeps by an amount linear in its step.

use nalgebra::SVector;

use crate::command::{Prefilter, SquareWave};
use crate::events::{Dynamics, Substep, due, eventful_substep, settle, upcoming, watched};
use crate::fault::{Effect, Fault, FaultKind, Phase};
use crate::model::Plant;
use crate::params::holds_at_rest;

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
    /// The machine has fused multiply-add instructions.
    fused: bool,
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
            fused: has_fma(),
        };
        sim.update_fault(0.0);
        sim
    }

    /// Integrate from `t_k` to `t_{k+1}`.
    pub fn advance(&mut self) -> Result<(), Divergence> {
        #[cfg(target_arch = "x86_64")]
        if self.fused {
            // SAFETY: `fused` is set only where the machine has FMA.
            return unsafe { self.advance_fused() };
        }
        self.advance_body()
    }

    /// [`ClosedLoop::advance`] compiled with fused multiply-add instructions: the same
    /// results as without (`f64::mul_add` is correctly rounded either way), faster.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    fn advance_fused(&mut self) -> Result<(), Divergence> {
        self.advance_body()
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
                let (z0, x_r0) = (self.z, self.x_r);
                let effect = self.held_effect();
                let flips = self.rk4(x_c, &effect);
                if effect.locked {
                    self.z[1] = 0.0;
                }
                // The rod may have come to rest or been freed inside: the substep again, with
                // that instant located.
                let turned = if effect.locked {
                    self.stuck && !self.rests()
                } else {
                    flips | (z0[1] == 0.0)
                };
                if turned {
                    (self.z, self.x_r) = (z0, x_r0);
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
    /// load ([`eventful_substep`]), out of line (the plain steps' loop stays small), with
    /// fused multiply-add instructions where the machine has them.
    #[inline(never)]
    fn eventful(&mut self, x_c: f64, n: u64) {
        #[cfg(target_arch = "x86_64")]
        if self.fused {
            // SAFETY: `fused` is set only where the machine has FMA.
            return unsafe { self.eventful_fused(x_c, n) };
        }
        self.eventful_body(x_c, n);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    fn eventful_fused(&mut self, x_c: f64, n: u64) {
        self.eventful_body(x_c, n);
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
        let (z, x_r, flips) = rk4_step_flips(&f, self.z.into(), stages, self.h);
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
        if !self.z.iter().all(|v| v.is_finite()) {
            return Err(Divergence {
                t,
                reason: DivergenceReason::NonFinite,
            });
        }
        let half_stroke = self.plant.half_stroke();
        if self.z[0].abs() > half_stroke {
            let reason = DivergenceReason::LeftStroke {
                x: self.z[0],
                half_stroke,
            };
            return Err(Divergence { t, reason });
        }
        Ok(())
    }

    /// What the fault does to the plant now.
    pub fn effect(&self) -> Effect {
        effect_of(self.phase, self.fault.as_ref())
    }

    /// The rod is at rest, held there by the load's direction-dependent part (a sliding mode
    /// of the exact `sgn(v)`; README, "Rest under the load").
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

/// The machine has fused multiply-add instructions.
pub(crate) fn has_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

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
    /// ([`crate::params::holds_at_rest`]).
    fn rests(&self, z: [f64; N], x_r: f64) -> bool;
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

/// One classical RK4 step of `z' = f(z, x_r)` over `h` with the reference `stages`; returns
/// the new state and the reference at the end. The one definition of the step, shared by
/// [`ClosedLoop`] and the lanes ([`crate::FullLanes`]), written with `f64::mul_add` (one
/// rounding per multiply-add, the same on every machine).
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
/// step after step (`events::eventful_substep` takes it as the rod coming to rest).
#[inline(always)]
pub(crate) fn rk4_step_flips<const N: usize>(
    f: &impl Rates<N>,
    z: [f64; N],
    stages: Stages,
    h: f64,
) -> ([f64; N], f64, bool) {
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
    let z1: [f64; N] =
        from_fn(|j| ((k2[j] + k3[j]).mul_add(2.0, k1[j]) + k4[j]).mul_add(sixth, z[j]));
    let v0 = z[1];
    let flips = (v0 != 0.0)
        & ((v0 * y2[1] <= 0.0) | (v0 * y3[1] <= 0.0) | (v0 * y4[1] <= 0.0) | (v0 * z1[1] <= 0.0));
    (z1, stages.end, flips)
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

#[cfg(test)]
#[path = "closed_loop_tests.rs"]
mod tests;
