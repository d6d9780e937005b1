//! Several reduced-plant closed loops advanced together, one per SIMD lane: what
//! [`FullLanes`](super::FullLanes) is for the full plant, for [`ClosedLoop`]`<ReducedPlant,
//! 2>`, a layer over that scalar loop which calls its kernels and never the reverse.
//!
//! [`ReducedLanes`] holds `L` independent runs (each with its own parameters, load, command,
//! prefilter and fault) in structure-of-arrays form and advances them one sample at a time
//! with classical RK4 at the same number of substeps. The reduced loop is not stiff (poles
//! near -10.3 and -259 rad/s, `|lambda| h` at most 0.26 with one step per 1 ms sample), so it
//! has no scheme of its own beside RK4: the step count is what the accuracy requirement asks
//! for (`docs/accuracy.md`).
//!
//! **Bit for bit the scalar loop.** Each lane does the scalar loop's arithmetic in the same
//! order: the derivative ([`ReducedCoefficients::rates`], which `ReducedPlant::derivative`
//! calls too) and the RK4 step (module `rk4`) are the same code, and so are the test of a
//! substep to do again (`closed_loop::turned`), the rest test
//! ([`ReducedCoefficients::holds_at_rest`], the scalar `Rates::rests` of the reduced plant),
//! and the divergence test (`closed_loop::divergence`). A lane with an event inside the
//! substep (an onset or release there, its rod reaching its jam position, its `v` crossing
//! zero, or its stuck rod no longer held by the load) does the substep again from its start
//! with the scalar loop's own code (`events::eventful_substep`); transitions at a substep's end
//! are the scalar loop's `settle`. The fault bookkeeping runs only at the substeps where some
//! lane has something due, as in `FullLanes`. `reduced_lanes_match_the_scalar_loop_bit_for_bit`
//! checks every lane's state, phase and rest at every sample on every instruction set.
//!
//! **The load.** Every lane's load is [`AeroLoad::force`] and [`AeroLoad::stiction`], the
//! functions the scalar plant calls, so every load form runs here. Where every lane has the
//! paper's form (`alpha = 1`, exact sign), the lanes build each lane's load from its `K_aero`
//! and `F_0` with the form's fields as constants: the same function on an equal load, whose
//! branches on `alpha` and `v_s` then fold away, so the loop vectorises. Otherwise each lane
//! reads its own load as stored; that loop vectorises as far as `force` lets it.
//!
//! [`ClosedLoop`]: crate::ClosedLoop

use eha_simd::{Here, Isa, Kernel};

use super::FaultLanes;
use crate::closed_loop::{divergence, turned};
use crate::command::{Prefilter, SquareWave};
use crate::events::{Dynamics, Substep, eventful_substep};
use crate::fault::{Effect, Fault};
use crate::lawson::Integrator;
use crate::model::{Plant, ReducedCoefficients, ReducedPlant};
use crate::params::{AeroLoad, Params};
use crate::rk4::{Rates, Stages, rk4_step_flips};

/// One reduced-plant run for a lane: what [`crate::ClosedLoop::new`] takes besides the
/// sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedRun {
    pub plant: ReducedPlant,
    pub command: SquareWave,
    pub prefilter: Prefilter,
    pub fault: Option<Fault>,
}

/// The paper's load form with `K_aero = F_0 = 0`: a lane whose load equals this with its own
/// `K_aero` and `F_0` has that form ([`paper_form`]).
const PAPER_FORM: AeroLoad = AeroLoad {
    alpha: 1.0,
    v_s: 0.0,
    ..AeroLoad::NONE
};

/// `load` is the paper's form: equal to [`PAPER_FORM`] with its own `K_aero` and `F_0`, so
/// that [`AeroLoad::force`] and [`AeroLoad::stiction`] of that load give the same results
/// (a field added to [`AeroLoad`] takes `PAPER_FORM`'s value there, and a load with another
/// value for it does not have the form).
fn paper_form(load: &AeroLoad) -> bool {
    *load
        == AeroLoad {
            k_aero: load.k_aero,
            f_0: load.f_0,
            ..PAPER_FORM
        }
}

/// One lane's derivative under its fault effect, for the scalar kernels.
struct LaneRates {
    coef: ReducedCoefficients,
    load: AeroLoad,
    locked: bool,
    terms: (f64, f64),
}

impl Rates<2> for LaneRates {
    #[inline(always)]
    fn at(&self, z: [f64; 2], x_r: f64) -> [f64; 2] {
        let state = (z[0], z[1]);
        self.coef
            .rates(&self.load, state, x_r, self.locked, self.terms)
    }

    #[inline(always)]
    fn rests(&self, z: [f64; 2], x_r: f64) -> bool {
        self.coef.holds_at_rest(&self.load, z[0], x_r, self.terms)
    }
}

/// One lane's plant as the [`Dynamics`] of [`eventful_substep`].
struct LaneModel {
    coef: ReducedCoefficients,
    load: AeroLoad,
}

impl Dynamics<2> for LaneModel {
    #[inline(always)]
    fn under<'a>(&'a self, effect: &'a Effect) -> impl Rates<2> + 'a {
        LaneRates {
            coef: self.coef,
            load: self.load,
            locked: effect.locked,
            terms: self.coef.effect_terms(effect),
        }
    }
}

/// The lanes' state at the start of a substep, for the lanes handed to [`eventful_substep`].
#[derive(Clone, Copy, Debug)]
struct Start<const L: usize> {
    x: [f64; L],
    v: [f64; L],
    x_r: [f64; L],
}

/// `L` reduced-plant closed loops advanced together (module docs). Lanes past the runs given
/// are idle: they integrate a resting plant and report nothing.
#[derive(Clone, Debug)]
pub struct ReducedLanes<const L: usize> {
    // The plants: coefficients field by field, and loads.
    k: [f64; L],
    c: [f64; L],
    f_v: [f64; L],
    inv_m: [f64; L],
    half_stroke: [f64; L],
    /// Every lane's load as given.
    loads: [AeroLoad; L],
    /// Every load has the paper's form: the lanes read `k_aero` and `f_0` only.
    paper_form: bool,
    k_aero: [f64; L],
    f_0: [f64; L],
    // Command and prefilter.
    amplitude: [f64; L],
    period: [f64; L],
    prefilter: [Prefilter; L],
    decay_half: [f64; L],
    decay_full: [f64; L],
    // State and reference.
    x: [f64; L],
    v: [f64; L],
    x_r: [f64; L],
    /// The last RK4 step's `v` changed sides inside it (`rk4_step_flips`).
    flipped: [bool; L],
    /// The fault's damping `c'` and extra load `F_x` ([`ReducedCoefficients::effect_terms`]).
    damping: [f64; L],
    extra: [f64; L],
    start: Start<L>,
    /// Every lane's fault and its state, touched only when something is due.
    faults: FaultLanes<L>,
    runs: usize,
    sample: u64,
    t_s: f64,
    substeps: u32,
    h: f64,
    isa: Here,
}

impl<const L: usize> ReducedLanes<L> {
    /// Up to `L` runs at rest at mid-stroke at `t = 0`, sampled every `t_s` seconds and
    /// integrated by `integrator`, as [`crate::ClosedLoop::new`] sets one up.
    ///
    /// # Panics
    /// With more than `L` runs, an integrator other than RK4 (Lawson RK4 is the full plant's),
    /// or a sample period or step count that is not positive.
    pub fn new(runs: &[ReducedRun], t_s: f64, integrator: Integrator) -> Self {
        Self::with_isa(runs, t_s, integrator, Isa::detect())
    }

    /// [`ReducedLanes::new`] compiled for `isa` (which the machine must run): for tests that
    /// compare the instruction sets.
    pub fn with_isa(runs: &[ReducedRun], t_s: f64, integrator: Integrator, isa: Isa) -> Self {
        let Integrator::Rk4 { substeps } = integrator else {
            panic!("Lawson RK4 integrates the full plant only")
        };
        let Some(here) = Here::new(isa) else {
            panic!("this machine does not run {isa:?}")
        };
        assert!(runs.len() <= L, "{} runs for {L} lanes", runs.len());
        assert!(
            t_s > 0.0 && substeps > 0,
            "sample period and substeps must be positive"
        );
        let idle = ReducedPlant::new(Params::default(), AeroLoad::default());
        let ic = idle.coefficients();
        let h = t_s / f64::from(substeps);
        let idle_filter = Prefilter::default();
        let mut lanes = Self {
            k: [ic.k; L],
            c: [ic.c; L],
            f_v: [ic.f_v; L],
            inv_m: [ic.inv_m; L],
            half_stroke: [idle.half_stroke(); L],
            loads: [idle.load; L],
            paper_form: runs.iter().all(|r| paper_form(&r.plant.load)),
            k_aero: [idle.load.k_aero; L],
            f_0: [idle.load.f_0; L],
            amplitude: [0.0; L],
            period: [1.0; L],
            prefilter: [idle_filter; L],
            decay_half: [idle_filter.decay(0.5 * h); L],
            decay_full: [idle_filter.decay(h); L],
            x: [0.0; L],
            v: [0.0; L],
            x_r: [0.0; L],
            flipped: [false; L],
            damping: [ic.c; L],
            extra: [0.0; L],
            start: Start {
                x: [0.0; L],
                v: [0.0; L],
                x_r: [0.0; L],
            },
            faults: FaultLanes::new(h),
            runs: runs.len(),
            sample: 0,
            t_s,
            substeps,
            h,
            isa: here,
        };
        for (i, run) in runs.iter().enumerate() {
            let c = run.plant.coefficients();
            (lanes.k[i], lanes.c[i], lanes.f_v[i], lanes.inv_m[i]) = (c.k, c.c, c.f_v, c.inv_m);
            lanes.half_stroke[i] = run.plant.half_stroke();
            lanes.loads[i] = run.plant.load;
            lanes.k_aero[i] = run.plant.load.k_aero;
            lanes.f_0[i] = run.plant.load.f_0;
            lanes.amplitude[i] = run.command.amplitude;
            lanes.period[i] = run.command.period;
            lanes.prefilter[i] = run.prefilter;
            lanes.decay_half[i] = run.prefilter.decay(0.5 * h);
            lanes.decay_full[i] = run.prefilter.decay(h);
            lanes.faults.add(i, run.fault);
            lanes.transition(i, 0);
        }
        lanes.faults.schedule();
        lanes
    }

    /// Integrate every live lane from `t_k` to `t_{k+1}`. A lane that diverges stops there
    /// (see [`ReducedLanes::diverged`]); the others go on.
    pub fn advance(&mut self) {
        self.isa.run(Advance(self));
    }

    #[inline(always)]
    fn advance_body(&mut self) {
        if self.paper_form {
            self.sample_with::<true>();
        } else {
            self.sample_with::<false>();
        }
    }

    /// One sample, every lane's load read as [`ReducedLanes::load`]`::<PAPER>` reads it.
    #[inline(always)]
    fn sample_with<const PAPER: bool>(&mut self) {
        let t = self.time();
        let mut x_c = [0.0; L];
        for i in 0..L {
            let command = SquareWave {
                amplitude: self.amplitude[i],
                period: self.period[i],
            };
            x_c[i] = command.at(t);
        }
        let first = self.sample * u64::from(self.substeps);
        for s in 0..u64::from(self.substeps) {
            let n_end = first + s + 1;
            if n_end >= self.faults.next_watch {
                self.faults.start_watching(n_end);
            }
            let due = n_end >= self.faults.next_transition;
            self.rk4::<PAPER>(&x_c);
            if due || self.reached() || self.turned::<PAPER>() {
                self.events(&x_c, n_end);
            }
            if self.any_bad() {
                self.check(n_end);
            }
        }
        self.sample += 1;
    }

    /// Lane `i`'s load: built from its `K_aero` and `F_0` with the paper's form as constants
    /// when `PAPER` (every lane has that form, [`paper_form`]), as stored otherwise.
    #[inline(always)]
    fn load<const PAPER: bool>(&self, i: usize) -> AeroLoad {
        if PAPER {
            AeroLoad {
                k_aero: self.k_aero[i],
                f_0: self.f_0[i],
                ..PAPER_FORM
            }
        } else {
            self.loads[i]
        }
    }

    #[inline(always)]
    fn coefficients(&self, i: usize) -> ReducedCoefficients {
        ReducedCoefficients {
            k: self.k[i],
            c: self.c[i],
            f_v: self.f_v[i],
            inv_m: self.inv_m[i],
        }
    }

    /// One RK4 step of every lane: the arithmetic of `ClosedLoop::rk4` with
    /// [`ReducedPlant`]'s derivative, in the same order.
    #[inline(always)]
    fn rk4<const PAPER: bool>(&mut self, commands: &[f64; L]) {
        let h = self.h;
        for i in 0..L {
            let locked = self.faults.locked[i];
            let f = LaneRates {
                coef: self.coefficients(i),
                load: self.load::<PAPER>(i),
                locked,
                terms: (self.damping[i], self.extra[i]),
            };
            let z = [self.x[i], self.v[i]];
            // The substep's start, for a lane whose substep is done again (`events`): stored
            // in this loop, one pass over the lanes.
            [self.start.x[i], self.start.v[i]] = z;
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
            self.x_r[i] = x_r;
        }
    }

    /// Some lane watching for its jam position crossed it over the last step.
    #[inline(always)]
    fn reached(&self) -> bool {
        self.faults.reached(&self.start.x, &self.x)
    }

    /// Some live lane's rod came to rest or was freed over the last step, as
    /// `ClosedLoop::advance` tests it. While no live lane is stuck, a held lane cannot have
    /// been freed (`closed_loop::turned` is false for it), so the rest test, a derivative per
    /// lane, is left out.
    #[inline(always)]
    fn turned<const PAPER: bool>(&self) -> bool {
        let mut stuck = false;
        for i in 0..L {
            stuck |= self.faults.live[i] & self.faults.stuck[i];
        }
        let mut any = false;
        if stuck {
            for i in 0..L {
                any |= self.faults.live[i] & self.turned_lane::<PAPER>(i);
            }
        } else {
            for i in 0..L {
                let free_turned = self.flipped[i] | (self.start.v[i] == 0.0);
                any |= self.faults.live[i] & !self.faults.locked[i] & free_turned;
            }
        }
        any
    }

    /// [`ReducedLanes::turned`] of lane `i`: `closed_loop::turned` with the rest test
    /// evaluated (no short-circuit, to keep the loop vectorised).
    #[inline(always)]
    fn turned_lane<const PAPER: bool>(&self, i: usize) -> bool {
        let terms = (self.damping[i], self.extra[i]);
        let load = self.load::<PAPER>(i);
        let rests = self
            .coefficients(i)
            .holds_at_rest(&load, self.x[i], self.x_r[i], terms);
        let (locked, stuck) = (self.faults.locked[i], self.faults.stuck[i]);
        turned(locked, stuck, || rests, self.flipped[i], self.start.v[i])
    }

    /// Some lane's state is not finite or its rod left the stroke.
    #[inline(always)]
    fn any_bad(&self) -> bool {
        let mut bad = false;
        for i in 0..L {
            let finite = self.x[i].is_finite() & self.v[i].is_finite();
            bad |= !finite | (self.x[i].abs() > self.half_stroke[i]);
        }
        bad
    }

    /// The lanes with something due in the substep ending at `n_end`: a lane whose rod
    /// reached its jam position, came to rest or was freed, or with an onset or release
    /// inside the substep, does the substep again from its start as `ClosedLoop` does
    /// ([`eventful_substep`]); then every lane due applies the transitions due at the
    /// substep's end (`ClosedLoop::update_fault`).
    #[cold]
    #[inline(never)]
    fn events(&mut self, commands: &[f64; L], n_end: u64) {
        let start = self.start;
        let h = self.h;
        let t0 = (n_end - 1) as f64 * h;
        let t1 = n_end as f64 * h;
        for i in 0..L {
            let crossed = self.faults.crossed(i, start.x[i], self.x[i]);
            // The stored load: `force` gives its results on the paper form's too.
            let turned = self.faults.live[i] && self.turned_lane::<false>(i);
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
                let mut z = [start.x[i], start.v[i]];
                let mut x_r = start.x_r[i];
                let model = LaneModel {
                    coef: self.coefficients(i),
                    load: self.loads[i],
                };
                let faults = &mut self.faults;
                let fault = faults.fault[i];
                let (phase, stuck) = (&mut faults.phase[i], &mut faults.stuck[i]);
                eventful_substep(
                    &model,
                    fault.as_ref(),
                    &step,
                    &mut z,
                    &mut x_r,
                    phase,
                    stuck,
                );
                [self.x[i], self.v[i]] = z;
                self.x_r[i] = x_r;
            }
            self.transition(i, n_end);
        }
        self.faults.rescan();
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
    /// `n_now` ([`FaultLanes::refresh`]), and the fault's terms from them.
    fn refresh(&mut self, i: usize, n_now: u64) {
        let effect = self.faults.refresh(i, n_now);
        (self.damping[i], self.extra[i]) = self.coefficients(i).effect_terms(&effect);
    }

    /// `ClosedLoop::check` ([`divergence`]) of every live lane at substep end `n_end`; a lane
    /// that fails stops.
    #[cold]
    #[inline(never)]
    fn check(&mut self, n_end: u64) {
        let t = n_end as f64 * self.h;
        for i in 0..L {
            let Some(reason) = divergence([self.x[i], self.v[i]], self.half_stroke[i]) else {
                continue;
            };
            self.faults.stop(i, t, reason);
            // A stopped lane goes on integrating a resting plant, finite and out of the way.
            (self.x[i], self.v[i], self.x_r[i]) = (0.0, 0.0, 0.0);
            self.amplitude[i] = 0.0;
            self.refresh(i, n_end);
            self.faults.free(i);
            (self.damping[i], self.extra[i]) = self.coefficients(i).effect_terms(&Effect::NONE);
        }
        self.faults.rescan();
    }
}

/// What a caller reads off the lanes: per lane, or every lane at once in place.
impl<const L: usize> ReducedLanes<L> {
    /// Number of runs (the lanes in use, from lane 0).
    pub fn runs(&self) -> usize {
        self.runs
    }

    /// The instruction set the lanes run on.
    pub fn isa(&self) -> Isa {
        self.isa.isa()
    }

    /// Every lane has the paper's load form, and the lanes read it as such (module docs).
    pub fn paper_form(&self) -> bool {
        self.paper_form
    }

    /// Time of the current sample `t_k = k T_s`, s.
    pub fn time(&self) -> f64 {
        self.sample as f64 * self.t_s
    }

    /// Index `k` of the current sample.
    pub fn sample(&self) -> u64 {
        self.sample
    }

    /// Every lane's fault: its phase, whether the rod is jammed or stuck, and the divergence
    /// record. A diverged lane's other accessors are meaningless; its phase stays where the
    /// divergence left it.
    pub fn faults(&self) -> &FaultLanes<L> {
        &self.faults
    }

    /// Rod position `x` of lane `i`, m.
    pub fn position(&self, i: usize) -> f64 {
        self.x[i]
    }

    /// Rod velocity `v` of lane `i`, m/s.
    pub fn velocity(&self, i: usize) -> f64 {
        self.v[i]
    }

    /// Prefiltered reference `x_r` of lane `i`, m: the detectors' input `u`.
    pub fn reference(&self, i: usize) -> f64 {
        self.x_r[i]
    }

    /// Raw command `x_c` of lane `i` at the current sample, m.
    pub fn command(&self, i: usize) -> f64 {
        let command = SquareWave {
            amplitude: self.amplitude[i],
            period: self.period[i],
        };
        command.at(self.time())
    }

    /// Rod positions, m ([`ReducedLanes::position`]).
    pub fn positions(&self) -> &[f64; L] {
        &self.x
    }

    /// Prefiltered references, m ([`ReducedLanes::reference`]).
    pub fn references(&self) -> &[f64; L] {
        &self.x_r
    }
}

/// [`ReducedLanes::advance`] as a kernel compiled per instruction set.
struct Advance<'a, const L: usize>(&'a mut ReducedLanes<L>);

impl<const L: usize> Kernel for Advance<'_, L> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Here) {
        self.0.advance_body();
    }
}

#[cfg(test)]
#[path = "reduced_tests.rs"]
mod tests;
