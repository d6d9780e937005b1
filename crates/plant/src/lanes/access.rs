//! What a caller reads off the lanes: per lane through accessors, or every lane at once in
//! place.

use super::{FullLanes, Isa};
use crate::closed_loop::Divergence;
use crate::command::SquareWave;
use crate::fault::Phase;
use crate::lawson::Integrator;

impl<const L: usize> FullLanes<L> {
    /// The integrator the lanes use.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Lawson steps lane `i` did again with classical RK4 so far (zero with RK4): the
    /// scheme's fallback, for diagnostics.
    pub fn fallback_steps(&self, i: usize) -> u64 {
        self.lawson.as_ref().map_or(0, |law| law.fine_steps(i))
    }

    /// Number of runs (the lanes in use, from lane 0).
    pub fn runs(&self) -> usize {
        self.runs
    }

    /// The instruction set the lanes run on.
    pub fn isa(&self) -> Isa {
        self.isa.isa()
    }

    /// Time of the current sample `t_k = k T_s`, s.
    pub fn time(&self) -> f64 {
        self.sample as f64 * self.t_s
    }

    /// Index `k` of the current sample.
    pub fn sample(&self) -> u64 {
        self.sample
    }

    /// Lane `i` diverged: when and why. Its other accessors are then meaningless, except
    /// [`FullLanes::phase`], which stays where the divergence left it.
    pub fn diverged(&self, i: usize) -> Option<Divergence> {
        self.diverged[i]
    }

    /// Rod position `x` of lane `i`, m.
    pub fn position(&self, i: usize) -> f64 {
        self.x[i]
    }

    /// Rod velocity `v` of lane `i`, m/s.
    pub fn velocity(&self, i: usize) -> f64 {
        self.v[i]
    }

    /// Chamber pressure difference `p` of lane `i`, Pa.
    pub fn pressure(&self, i: usize) -> f64 {
        self.p[i]
    }

    /// Motor speed `w` of lane `i`, rad/s.
    pub fn motor_speed(&self, i: usize) -> f64 {
        self.w[i]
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

    /// Where lane `i`'s fault is in its life.
    pub fn phase(&self, i: usize) -> Phase {
        self.phase[i]
    }

    /// A fault is engaged in lane `i` now (any kind).
    pub fn fault_active(&self, i: usize) -> bool {
        matches!(self.phase[i], Phase::Engaged { .. })
    }

    /// Lane `i`'s rod is locked by a jam now.
    pub fn jammed(&self, i: usize) -> bool {
        self.jammed[i]
    }

    /// Lane `i`'s rod is at rest, held there by the load ([`crate::ClosedLoop::stuck`]).
    pub fn stuck(&self, i: usize) -> bool {
        self.stuck[i]
    }
}

/// Every lane at once, read in place: for callers that take the lanes' sample as arrays (the
/// campaign's observers), where the per-lane accessors above would copy each lane out.
impl<const L: usize> FullLanes<L> {
    /// Rod positions, m ([`FullLanes::position`]).
    pub fn positions(&self) -> &[f64; L] {
        &self.x
    }

    /// Prefiltered references, m ([`FullLanes::reference`]).
    pub fn references(&self) -> &[f64; L] {
        &self.x_r
    }

    /// Rods locked by a jam now ([`FullLanes::jammed`]).
    pub fn jams(&self) -> &[bool; L] {
        &self.jammed
    }

    /// Where each lane's fault is in its life ([`FullLanes::phase`]).
    pub fn phases(&self) -> &[Phase; L] {
        &self.phase
    }

    /// A number that changes whenever some lane's phase may have changed (and at times when
    /// none did): while it stays, [`FullLanes::phases`] stays, and a reader of the phases
    /// that only reacts to their changes need not look at them.
    pub fn phase_epoch(&self) -> u64 {
        self.epoch
    }

    /// Lanes that hold a run that has not diverged ([`FullLanes::diverged`]): idle lanes are
    /// not running, and a run stops running where it diverges.
    pub fn running(&self) -> &[bool; L] {
        &self.live
    }
}
