//! Several full-plant closed loops advanced together, one per SIMD lane: a layer over the
//! scalar loop ([`ClosedLoop`]) that calls its kernels and never the reverse.
//!
//! [`FullLanes`] holds `L` independent runs of [`ClosedLoop`]`<FullPlant, 4>` (each with its
//! own parameters, load, command, prefilter and fault) in structure-of-arrays form, and
//! advances them all one sample at a time with the same RK4 substeps. The integration is one
//! loop over the lanes whose body is the scalar step, so the compiler turns it into vector
//! instructions; it is compiled for each instruction set and the widest the machine runs is
//! chosen at run time (`eha_simd::Isa::run`), so no `-C target-cpu` is needed.
//!
//! **Bit for bit the scalar loop.** Each lane does the scalar loop's arithmetic in the same
//! order: the derivative ([`FullCoefficients::rates`](crate::FullCoefficients::rates)) and the RK4 step (module `rk4`) are the
//! same code, and so are the tests of a substep to do again (`closed_loop::turned`) and of a
//! divergence (`closed_loop::divergence`). So every lane's trajectory, event times and
//! divergence are exactly those of `ClosedLoop` on the same run, on every instruction set;
//! `lanes_match_the_scalar_loop_bit_for_bit` checks it on mixed lanes. The fault bookkeeping
//! (jam watch, onset, release, divergence check) is the scalar loop's too, but runs only at the
//! substeps where a lane has something due, found with one comparison per substep; the
//! jam-position and divergence checks are vectorised tests whose rare hits fall back to the
//! per-lane code. A lane with an event inside the substep (an onset or release there, or its
//! rod reaching its jam position) does that substep again from its start with the scalar
//! loop's own code for it (`events::eventful_substep`), so events happen at their own times in
//! the lanes as in the scalar loop. So does a lane whose `v` crossed zero in the substep (at a
//! stage or at its end) or whose rod, stuck at rest, the load no longer holds: the scalar loop
//! locates the rod's rest and release there (`ClosedLoop::stuck`).
//!
//! **Every load.** The load enters through one function, `FullCoefficients::aero` (the
//! derivative, the rest test, the Lawson remainder), in two versions: the paper's load alone
//! (`alpha = 1`, exact sign, eq. 19) and every form, `|x|^alpha` and `tanh` included, with
//! [`eha_simd::math`]'s branch-free kernels, which vectorise where `powf` and `tanh` are
//! library calls. The general version gives the paper's load the same bits, so the lanes
//! take the short one only when all their runs have the paper's load (`general`): a batch of
//! paper runs costs what it did, and each lane's results are the scalar loop's on any mix.
//! Sticking and the fallback at a sign change of `v` concern eq. 19 with the exact sign
//! only; the restoring form and a smoothed sign have no jump to locate.
//!
//! **Lawson RK4.** With [`Integrator::Lawson`] the lanes take the integrator built for the
//! stiff pair instead (submodule `lawson`): one step per sample, 2 while the fast pair rings,
//! instead of 16; each lane from its own table; steps with an event or a sign change of `v`
//! done again with RK4 at `T_s / 32` and the scalar event code. Its kernels are scalar and
//! live below the lanes (the crate's `lawson` module: the tables, the step, the midpoint
//! step), but its driver (which lanes ring, the table points, the fallback) exists only here,
//! once: a scalar copy of it would be a second implementation to keep in step. So one lane
//! (`FullLanes::<1>`, portable) is the one-run Lawson path, and lanes of any width and
//! instruction set give its results bit for bit (`lawson_lanes_match_one_lane_bit_for_bit`).
//! `docs/engine.md` has the lanes' measured costs.
//!
//! [`ClosedLoop`]: crate::ClosedLoop

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]

use eha_simd::{Here, Isa, Kernel};

use crate::closed_loop::{divergence, turned};
use crate::command::{Prefilter, SquareWave};
use crate::events::{Substep, due, eventful_substep};
use crate::fault::{Effect, Fault};
use crate::lawson::Integrator;
use crate::model::{FullPlant, load};
use crate::params::{AeroLoad, Params};
use crate::rk4::{Stages, rk4_step_flips};

mod access;
mod coefficients;
mod faults;
mod lawson;
mod reduced;

use coefficients::{Coefficients, LaneModel, LaneRates};
pub use faults::FaultLanes;
use lawson::LawsonLanes;
pub use reduced::{ReducedLanes, ReducedRun};

/// One run for a lane: what [`crate::ClosedLoop::new`] takes besides the sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneRun {
    pub plant: FullPlant,
    pub command: SquareWave,
    pub prefilter: Prefilter,
    pub fault: Option<Fault>,
}

/// The lanes' state at the start of a substep, for the lanes handed to [`eventful_substep`].
#[derive(Clone, Copy, Debug)]
struct Start<const L: usize> {
    x: [f64; L],
    v: [f64; L],
    p: [f64; L],
    w: [f64; L],
    x_r: [f64; L],
}

/// The load versions the hot loops are compiled in besides `0` and `load::ALL`.
const F_POW: u8 = load::GENERAL | load::POW;
const F_TANH: u8 = load::GENERAL | load::TANH;

/// A substep index that never comes.
const NEVER: u64 = u64::MAX;

/// `L` full-plant closed loops advanced together (module docs). Lanes past the runs given
/// are idle: they integrate a resting plant and report nothing.
#[derive(Clone, Debug)]
pub struct FullLanes<const L: usize> {
    coef: Coefficients<L>,
    amplitude: [f64; L],
    period: [f64; L],
    prefilter: [Prefilter; L],
    decay_half: [f64; L],
    decay_full: [f64; L],
    // State and reference.
    x: [f64; L],
    v: [f64; L],
    p: [f64; L],
    w: [f64; L],
    x_r: [f64; L],
    /// The fault's terms of `v'` per lane, from its effect now.
    damping: [f64; L],
    constant: [f64; L],
    /// The last RK4 step's `v` changed sides inside it (`rk4_step_flips`).
    flipped: [bool; L],
    /// The loads of the lanes (`FullCoefficients::load_flags`, or-ed): the hot loops take the
    /// version of the load that all of them need (`crate::model::load`).
    load: u8,
    /// The state at the start of the current substep, when a lane may need it.
    start: Start<L>,
    /// Every lane's fault and its state, touched only when something is due.
    faults: FaultLanes<L>,
    runs: usize,
    sample: u64,
    t_s: f64,
    /// Steps per sample, of RK4 or Lawson RK4.
    substeps: u32,
    h: f64,
    integrator: Integrator,
    /// The Lawson integrator's tables and points, with [`Integrator::Lawson`].
    lawson: Option<Box<LawsonLanes<L>>>,
    isa: Here,
}

impl<const L: usize> FullLanes<L> {
    /// Up to `L` runs at rest at mid-stroke at `t = 0`, sampled every `t_s` seconds and
    /// integrated by `integrator`; with [`Integrator::Rk4`] as [`crate::ClosedLoop::new`]
    /// sets one up.
    ///
    /// # Panics
    /// With more than `L` runs, a run whose plant does not [fit the
    /// lanes](FullPlant::fits_lanes) (with Lawson RK4: [`FullPlant::fits_lawson`]), or a
    /// sample period or step count that is not positive.
    pub fn new(runs: &[LaneRun], t_s: f64, integrator: Integrator) -> Self {
        Self::with_isa(runs, t_s, integrator, Isa::detect())
    }

    /// [`FullLanes::new`] compiled for `isa` (which the machine must run): for tests that
    /// compare the instruction sets.
    pub fn with_isa(runs: &[LaneRun], t_s: f64, integrator: Integrator, isa: Isa) -> Self {
        let substeps = integrator.steps();
        let Some(here) = Here::new(isa) else {
            panic!("this machine does not run {isa:?}")
        };
        assert!(runs.len() <= L, "{} runs for {L} lanes", runs.len());
        assert!(
            t_s > 0.0 && substeps > 0,
            "sample period and substeps must be positive"
        );
        assert!(
            runs.iter().all(|r| r.plant.fits_lanes()),
            "a plant's load does not fit the lanes"
        );
        if matches!(integrator, Integrator::Lawson { .. }) {
            assert!(
                runs.iter().all(|r| r.plant.fits_lawson(t_s)),
                "a plant's load is too stiff for Lawson RK4 (FullPlant::fits_lawson)"
            );
        }
        let idle = FullPlant::new(Params::default(), AeroLoad::default());
        let h = t_s / f64::from(substeps);
        let idle_filter = Prefilter::default();
        let mut lanes = Self {
            coef: Coefficients::splat(&idle),
            amplitude: [0.0; L],
            period: [1.0; L],
            prefilter: [idle_filter; L],
            decay_half: [idle_filter.decay(0.5 * h); L],
            decay_full: [idle_filter.decay(h); L],
            x: [0.0; L],
            v: [0.0; L],
            p: [0.0; L],
            w: [0.0; L],
            x_r: [0.0; L],
            damping: [0.0; L],
            constant: [0.0; L],
            flipped: [false; L],
            // A load whose tangent the Lawson tables carry needs the version of the step
            // that subtracts it from the load (`residual`); its bits are those of the paper's.
            load: runs.iter().fold(0, |f, r| {
                let tangent =
                    r.plant.lawson_tangent() && matches!(integrator, Integrator::Lawson { .. });
                f | r.plant.coefficients().load_flags() | if tangent { load::GENERAL } else { 0 }
            }),
            start: Start {
                x: [0.0; L],
                v: [0.0; L],
                p: [0.0; L],
                w: [0.0; L],
                x_r: [0.0; L],
            },
            faults: FaultLanes::new(h),
            runs: runs.len(),
            sample: 0,
            t_s,
            substeps,
            h,
            integrator,
            lawson: match integrator {
                Integrator::Lawson { .. } => Some(Box::new(LawsonLanes::new())),
                Integrator::Rk4 { .. } => None,
            },
            isa: here,
        };
        for (i, run) in runs.iter().enumerate() {
            lanes.coef.set(i, &run.plant);
            lanes.amplitude[i] = run.command.amplitude;
            lanes.period[i] = run.command.period;
            lanes.prefilter[i] = run.prefilter;
            lanes.decay_half[i] = run.prefilter.decay(0.5 * h);
            lanes.decay_full[i] = run.prefilter.decay(h);
            lanes.faults.add(i, run.fault);
            if lanes.lawson.is_some() {
                lanes.lawson_lane(i);
            }
            lanes.transition(i, 0);
        }
        if lanes.lawson.is_some() {
            // Idle lanes: tables of the idle plant (lanes are set up in order, runs first).
            for i in runs.len()..L {
                lanes.lawson_lane(i);
                lanes.lawson_select(i, &Effect::NONE);
            }
        }
        lanes.faults.schedule();
        lanes
    }

    /// Integrate every live lane from `t_k` to `t_{k+1}`. A lane that diverges stops there
    /// (see [`FullLanes::diverged`]); the others go on.
    pub fn advance(&mut self) {
        self.isa.run(Advance(self));
    }

    #[inline(always)]
    fn advance_body(&mut self) {
        let t = self.time();
        let mut x_c = [0.0; L];
        for i in 0..L {
            let command = SquareWave {
                amplitude: self.amplitude[i],
                period: self.period[i],
            };
            x_c[i] = command.at(t);
        }
        if self.lawson.is_some() {
            return self.lawson_sample(&x_c);
        }
        let first = self.sample * u64::from(self.substeps);
        for s in 0..u64::from(self.substeps) {
            let n_end = first + s + 1;
            if n_end >= self.faults.next_watch {
                self.faults.start_watching(n_end);
            }
            let due = n_end >= self.faults.next_transition;
            let turned = match self.load {
                0 => self.rk4_turned::<0>(&x_c),
                load::GENERAL => self.rk4_turned::<{ load::GENERAL }>(&x_c),
                F_POW => self.rk4_turned::<F_POW>(&x_c),
                F_TANH => self.rk4_turned::<F_TANH>(&x_c),
                _ => self.rk4_turned::<{ load::ALL }>(&x_c),
            };
            if due || self.reached() || turned {
                self.events(&x_c, n_end);
            }
            if self.any_bad() {
                self.check(n_end);
            }
        }
        self.sample += 1;
    }

    /// One RK4 step of every lane and whether some lane turned ([`FullLanes::turned`]).
    #[inline(always)]
    fn rk4_turned<const LOAD: u8>(&mut self, x_c: &[f64; L]) -> bool {
        self.rk4::<LOAD>(x_c);
        self.turned::<LOAD>()
    }

    /// Keep lane `i`'s state as the start of the current step.
    fn save_start_of(&mut self, i: usize) {
        self.start.x[i] = self.x[i];
        self.start.v[i] = self.v[i];
        self.start.p[i] = self.p[i];
        self.start.w[i] = self.w[i];
        self.start.x_r[i] = self.x_r[i];
    }

    /// Some lane watching for its jam position crossed it over the last step.
    #[inline(always)]
    fn reached(&self) -> bool {
        self.faults.reached(&self.start.x, &self.x)
    }

    /// Some live lane's rod came to rest or was freed over the last step, as
    /// `ClosedLoop::advance` tests it: a free rod's `v` reached zero (or started at zero), a
    /// stuck one is no longer held by the load.
    #[inline(always)]
    fn turned<const LOAD: u8>(&self) -> bool {
        let mut any = false;
        for i in 0..L {
            any |= self.faults.live[i] & self.turned_lane::<LOAD>(i);
        }
        any
    }

    /// [`FullLanes::turned`] of lane `i`.
    #[inline(always)]
    fn turned_lane<const LOAD: u8>(&self, i: usize) -> bool {
        let rests = self
            .coef
            .get(i)
            .holds_at_rest::<LOAD>(self.x[i], self.p[i], self.constant[i]);
        let (locked, stuck) = (self.faults.locked[i], self.faults.stuck[i]);
        turned(locked, stuck, || rests, self.flipped[i], self.start.v[i])
    }

    /// Some lane's state is not finite or its rod left the stroke.
    #[inline(always)]
    fn any_bad(&self) -> bool {
        let mut bad = false;
        for i in 0..L {
            let finite = self.x[i].is_finite()
                & self.v[i].is_finite()
                & self.p[i].is_finite()
                & self.w[i].is_finite();
            bad |= !finite | (self.x[i].abs() > self.coef.half_stroke[i]);
        }
        bad
    }

    /// One RK4 step of every lane: the arithmetic of `ClosedLoop::rk4` with
    /// [`FullPlant`]'s derivative, in the same order.
    #[inline(always)]
    fn rk4<const LOAD: u8>(&mut self, commands: &[f64; L]) {
        let h = self.h;
        for i in 0..L {
            let c = self.coef.get(i);
            let locked = self.faults.locked[i];
            // A locked lane's velocity is +0 at every stage (set so at the lock and after every
            // locked step, and `v' = 0`), as `rates` requires.
            let f = LaneRates::<LOAD> {
                coef: c,
                locked,
                terms: (self.damping[i], self.constant[i]),
            };
            let z = [self.x[i], self.v[i], self.p[i], self.w[i]];
            // The substep's start, for a lane whose substep is done again (`events`): stored
            // in this loop, not copied before it, one pass over the lanes.
            [
                self.start.x[i],
                self.start.v[i],
                self.start.p[i],
                self.start.w[i],
            ] = z;
            self.start.x_r[i] = self.x_r[i];
            let stages = Stages::new(
                self.x_r[i],
                commands[i],
                self.decay_half[i],
                self.decay_full[i],
            );
            let (z, x_r, flips) = rk4_step_flips(&f, z, stages, h);
            self.flipped[i] = flips;
            self.x[i] = z[0];
            self.v[i] = if locked { 0.0 } else { z[1] };
            self.p[i] = z[2];
            self.w[i] = z[3];
            self.x_r[i] = x_r;
        }
    }

    /// The lanes with something due in the substep ending at `n_end`: a lane whose rod
    /// reached its jam position, or with an onset or release inside the substep, does the
    /// substep again from its `start` as `ClosedLoop` does ([`eventful_substep`]); then every
    /// lane due applies the transitions due at the substep's end (`ClosedLoop::update_fault`).
    #[cold]
    #[inline(never)]
    fn events(&mut self, commands: &[f64; L], n_end: u64) {
        let start = self.start;
        let h = self.h;
        let t0 = (n_end - 1) as f64 * h;
        let t1 = n_end as f64 * h;
        for i in 0..L {
            let crossed = self.faults.crossed(i, start.x[i], self.x[i]);
            let turned = self.faults.live[i] && self.turned_lane::<{ load::ALL }>(i);
            if !crossed && !turned && self.faults.quiet(i, n_end) {
                continue;
            }
            if crossed || turned || self.faults.inside(i, t0, t1) {
                let step = Substep {
                    t0,
                    h,
                    x_c: commands[i],
                    prefilter: self.prefilter[i],
                    decay_half: self.decay_half[i],
                    decay_full: self.decay_full[i],
                };
                let mut z = [start.x[i], start.v[i], start.p[i], start.w[i]];
                let mut x_r = start.x_r[i];
                self.eventful_of(i, &step, &mut z, &mut x_r);
                [self.x[i], self.v[i], self.p[i], self.w[i]] = z;
                self.x_r[i] = x_r;
            }
            self.transition(i, n_end);
        }
        self.faults.rescan();
    }

    /// [`eventful_substep`] of lane `i` (its plant, fault, phase and rest) from `(z, x_r)`.
    #[inline(always)]
    fn eventful_of(&mut self, i: usize, step: &Substep, z: &mut [f64; 4], x_r: &mut f64) {
        let model = LaneModel(self.coef.get(i));
        let faults = &mut self.faults;
        let fault = faults.fault[i];
        let (phase, stuck) = (&mut faults.phase[i], &mut faults.stuck[i]);
        eventful_substep(&model, fault.as_ref(), step, z, x_r, phase, stuck);
    }

    /// `ClosedLoop::update_fault` of lane `i` at substep end `n_end`.
    #[cold]
    #[inline(never)]
    fn transition(&mut self, i: usize, n_end: u64) {
        if self
            .faults
            .settle(i, n_end as f64 * self.h, self.h, self.x[i])
        {
            self.v[i] = 0.0;
        }
        self.refresh(i, n_end);
    }

    /// Lane `i`'s effect, jam watch and next transition from its phase, at substep end
    /// `n_now` ([`FaultLanes::refresh`]), and the fault's terms and Lawson table from them.
    fn refresh(&mut self, i: usize, n_now: u64) {
        let effect = self.faults.refresh(i, n_now);
        if self.lawson.is_some() {
            self.lawson_select(i, &effect.held_if(self.faults.stuck[i]));
        }
        (self.damping[i], self.constant[i]) = self.coef.get(i).effect_terms(&effect);
    }

    /// `ClosedLoop::check` ([`divergence`]) of every live lane at substep end `n_end`; a lane that fails stops.
    #[cold]
    #[inline(never)]
    fn check(&mut self, n_end: u64) {
        let t = n_end as f64 * self.h;
        for i in 0..L {
            let z = [self.x[i], self.v[i], self.p[i], self.w[i]];
            let Some(reason) = divergence(z, self.coef.half_stroke[i]) else {
                continue;
            };
            self.faults.stop(i, t, reason);
            // A stopped lane goes on integrating a resting plant, finite and out of the way.
            (self.x[i], self.v[i], self.p[i], self.w[i], self.x_r[i]) = (0.0, 0.0, 0.0, 0.0, 0.0);
            self.amplitude[i] = 0.0;
            self.refresh(i, n_end);
            self.faults.free(i);
            (self.damping[i], self.constant[i]) = self.coef.get(i).effect_terms(&Effect::NONE);
            if self.lawson.is_some() {
                self.lawson_select(i, &Effect::NONE);
            }
        }
        self.faults.rescan();
    }
}

/// [`FullLanes::advance`] as a kernel compiled per instruction set.
struct Advance<'a, const L: usize>(&'a mut FullLanes<L>);

impl<const L: usize> Kernel for Advance<'_, L> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Here) {
        self.0.advance_body();
    }
}

/// The first step boundary `n` at which the event at `event` (s) is due, on a step of `h`.
fn due_index(event: f64, h: f64) -> u64 {
    first_index(|n| due(n as f64 * h, event, h), event / h)
}

/// The first `n` at which the non-decreasing `pred` holds, searched from `guess`; [`NEVER`]
/// when it never does within any run.
fn first_index(pred: impl Fn(u64) -> bool, guess: f64) -> u64 {
    // No run gets near 2^52 substeps; beyond it `n as f64` is no longer exact.
    const FAR: f64 = 4.0e15;
    if guess.is_nan() || guess > FAR {
        return NEVER;
    }
    let mut n = guess.max(0.0).ceil() as u64;
    while n > 0 && pred(n - 1) {
        n -= 1;
    }
    while !pred(n) {
        n += 1;
        if n as f64 > FAR {
            return NEVER;
        }
    }
    n
}

#[cfg(test)]
mod tests;
