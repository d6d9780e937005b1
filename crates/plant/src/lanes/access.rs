//! What a caller reads off the lanes: per lane through accessors, or every lane at once in
//! place.

use super::{FaultLanes, FullLanes, Isa};
use crate::command::SquareWave;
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
}
