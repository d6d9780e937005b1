//! The fault bookkeeping of `L` lanes, one implementation for the lanes of both plants
//! ([`FullLanes`](super::FullLanes), [`ReducedLanes`](super::ReducedLanes)): each lane's
//! fault and where it is in its life, what the fault does to the rod now (locked, jammed,
//! stuck), the jam watch, the substep of the next transition, and the divergence record.
//!
//! None of it depends on the plant: the plants keep their state and the fault's terms of
//! their derivative ([`Effect`] turned into damping and force by their own coefficients), and
//! call these methods at the same points of a substep. The scalar loop's code decides every
//! transition (`events::settle`, `events::upcoming`, `events::effect_of`); this is where the
//! lanes remember its answers, so that a substep with nothing due costs one comparison.

use super::{NEVER, due_index};
use crate::closed_loop::{Divergence, DivergenceReason};
use crate::events::{crosses, effect_of, next_event, settle, upcoming};
use crate::fault::{Effect, Fault, FaultKind, Phase};

/// Every lane's fault and its state (module docs). Lanes past the runs given have no fault
/// and are not live.
#[derive(Clone, Debug)]
pub struct FaultLanes<const L: usize> {
    pub(super) fault: [Option<Fault>; L],
    pub(super) phase: [Phase; L],
    /// Lanes that hold a run that has not diverged.
    pub(super) live: [bool; L],
    pub(super) diverged: [Option<Divergence>; L],
    /// The fault's effect now: `locked` while a jam or the load holds the rod (`stuck`),
    /// `jammed` while a jam does.
    pub(super) locked: [bool; L],
    pub(super) jammed: [bool; L],
    pub(super) stuck: [bool; L],
    /// The jam position a lane watches for now; NaN when it watches for none.
    pub(super) watch: [f64; L],
    /// Some lane watches for its jam position.
    pub(super) watching: bool,
    /// Bumped wherever some lane's phase may have changed ([`FaultLanes::phase_epoch`]).
    epoch: u64,
    /// End (index) of the first substep in which a lane's phase may change (or its jam watch
    /// start): at its end, or inside it.
    pub(super) transition_at: [u64; L],
    /// First substep end at which a lane starts watching for its jam position.
    watch_at: [u64; L],
    /// The smallest of `transition_at` and of `watch_at`.
    pub(super) next_transition: u64,
    pub(super) next_watch: u64,
    /// The substep, s.
    h: f64,
}

impl<const L: usize> FaultLanes<L> {
    /// No lane holds a run yet; substeps of `h` seconds.
    pub(super) fn new(h: f64) -> Self {
        Self {
            fault: [None; L],
            phase: [Phase::Pending; L],
            live: [false; L],
            diverged: [None; L],
            locked: [false; L],
            jammed: [false; L],
            stuck: [false; L],
            watch: [f64::NAN; L],
            watching: false,
            epoch: 0,
            transition_at: [NEVER; L],
            watch_at: [NEVER; L],
            next_transition: NEVER,
            next_watch: NEVER,
            h,
        }
    }

    /// Lane `i` holds a run with `fault`, from `t = 0`. The plant then applies the
    /// transitions due at 0 (`transition(i, 0)`), and after the last run [`Self::schedule`].
    pub(super) fn add(&mut self, i: usize, fault: Option<Fault>) {
        self.fault[i] = fault;
        self.live[i] = true;
        // The watch starts with the first substep that starts at or after the onset
        // (before, inside the substep with the onset, `eventful_substep` watches).
        self.watch_at[i] = match fault {
            Some(Fault {
                kind: FaultKind::Jam {
                    position: Some(_), ..
                },
                onset,
                ..
            }) => due_index(onset, self.h).saturating_add(1),
            _ => NEVER,
        };
    }

    /// The first watch and transition of every lane, once all are added.
    pub(super) fn schedule(&mut self) {
        self.next_watch = self.watch_at.iter().copied().min().unwrap_or(NEVER);
        self.rescan();
    }

    /// The next transition of any lane and whether some lane watches, after lanes changed.
    pub(super) fn rescan(&mut self) {
        self.next_transition = self.transition_at.iter().copied().min().unwrap_or(NEVER);
        self.watching = self.watch.iter().any(|x_j| !x_j.is_nan());
    }

    /// Lanes whose jam watch starts at substep end `n_end` start watching.
    #[cold]
    #[inline(never)]
    pub(super) fn start_watching(&mut self, n_end: u64) {
        for i in 0..L {
            if n_end >= self.watch_at[i] {
                self.watch_at[i] = NEVER;
                if let (
                    Phase::Pending,
                    Some(Fault {
                        kind:
                            FaultKind::Jam {
                                position: Some(x_j),
                                ..
                            },
                        ..
                    }),
                ) = (self.phase[i], self.fault[i])
                {
                    self.watch[i] = x_j;
                }
            }
        }
        self.watching = self.watch.iter().any(|x_j| !x_j.is_nan());
        self.next_watch = self.watch_at.iter().copied().min().unwrap_or(NEVER);
    }

    /// Some lane watching for its jam position crossed it over the last step, from `start`
    /// to `x`.
    #[inline(always)]
    pub(super) fn reached(&self, start: &[f64; L], x: &[f64; L]) -> bool {
        let mut reached = false;
        if self.watching {
            for i in 0..L {
                reached |= crosses(start[i], x[i], self.watch[i]);
            }
        }
        reached
    }

    /// Lane `i` crossed its jam position from `start` to `x`.
    pub(super) fn crossed(&self, i: usize, start: f64, x: f64) -> bool {
        crosses(start, x, self.watch[i])
    }

    /// Lane `i` has nothing due at substep end `n_end` besides what the step itself shows.
    pub(super) fn quiet(&self, i: usize, n_end: u64) -> bool {
        n_end < self.transition_at[i]
    }

    /// Lane `i`'s fault has an event inside the substep `[t0, t1]`, which must then be done
    /// again with the scalar loop's event code.
    pub(super) fn inside(&self, i: usize, t0: f64, t1: f64) -> bool {
        let phase = self.phase[i];
        self.fault[i].is_some_and(|f| next_event(&f, phase, t0, t1, self.h).is_some())
    }

    /// `ClosedLoop::update_fault`'s transition of lane `i` at substep end `n_end`, its rod at
    /// `x`, on a substep of `h` (the lanes' own, or the Lawson fallback's): whether the rod
    /// stops there (a lock), which the plant applies to its velocity. The plant then
    /// refreshes the lane.
    pub(super) fn settle(&mut self, i: usize, t: f64, h: f64, x: f64) -> bool {
        let Some(fault) = self.fault[i] else {
            return false;
        };
        let (phase, stop) = settle(&fault, self.phase[i], t, h, x);
        self.phase[i] = phase;
        if stop {
            self.stuck[i] = false;
        }
        stop
    }

    /// Lane `i`'s effect, jam watch and next transition from its phase, at substep end
    /// `n_now`: the fault's effect, which the plant turns into its terms (and the effect
    /// with the rod held, [`Effect::held_if`], into its Lawson table).
    pub(super) fn refresh(&mut self, i: usize, n_now: u64) -> Effect {
        // Every change of a phase (a transition, an event inside a step, a divergence) comes
        // with a refresh.
        self.epoch += 1;
        let effect = effect_of(self.phase[i], self.fault[i].as_ref());
        self.locked[i] = effect.held_if(self.stuck[i]).locked;
        self.jammed[i] = effect.locked;
        if self.phase[i] != Phase::Pending {
            self.watch[i] = f64::NAN;
        }
        // The substep in which the next event not yet due at `n_now` falls.
        let h = self.h;
        self.transition_at[i] = match self.fault[i] {
            Some(fault) if self.live[i] => upcoming(&fault, self.phase[i])
                .into_iter()
                .map(|e| due_index(e, h))
                .filter(|&n| n > n_now)
                .min()
                .unwrap_or(NEVER),
            _ => NEVER,
        };
        effect
    }

    /// Lane `i` diverged at `t` for `reason` (the first time it did: a stopped lane that
    /// fails again keeps its record). It watches for nothing from now on and is not held;
    /// the plant rests its state, refreshes the lane and then [frees](Self::free) it.
    pub(super) fn stop(&mut self, i: usize, t: f64, reason: DivergenceReason) {
        if self.live[i] {
            self.diverged[i] = Some(Divergence { t, reason });
            self.live[i] = false;
        }
        self.watch[i] = f64::NAN;
        self.stuck[i] = false;
    }

    /// A stopped lane's rod is neither locked nor jammed: it integrates a resting plant.
    pub(super) fn free(&mut self, i: usize) {
        self.locked[i] = false;
        self.jammed[i] = false;
    }
}

/// What a caller reads of the lanes' faults: per lane, or every lane at once in place.
impl<const L: usize> FaultLanes<L> {
    /// Lane `i` diverged: when and why.
    pub fn diverged(&self, i: usize) -> Option<Divergence> {
        self.diverged[i]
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

    /// Rods locked by a jam now ([`FaultLanes::jammed`]).
    pub fn jams(&self) -> &[bool; L] {
        &self.jammed
    }

    /// Where each lane's fault is in its life ([`FaultLanes::phase`]).
    pub fn phases(&self) -> &[Phase; L] {
        &self.phase
    }

    /// A number that changes whenever some lane's phase may have changed (and at times when
    /// none did): while it stays, [`FaultLanes::phases`] stays, and a reader of the phases
    /// that only reacts to their changes need not look at them.
    pub fn phase_epoch(&self) -> u64 {
        self.epoch
    }

    /// Lanes that hold a run that has not diverged ([`FaultLanes::diverged`]): idle lanes are
    /// not running, and a run stops running where it diverges.
    pub fn running(&self) -> &[bool; L] {
        &self.live
    }
}
