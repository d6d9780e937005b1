//! The lanes with the Lawson integrator ([`crate::Integrator::Lawson`], the scheme in
//! `lawson.rs`): every lane takes the Lawson step from its own table point, and a lane whose
//! step holds something the step does not handle (an event, the rod reaching its jam
//! position, `sgn(v)` changing) does that step again from its start with classical RK4 at
//! [`FINE_STEPS`] steps and the scalar loop's event code ([`eventful_substep`]).
//!
//! **Quiet and ringing lanes.** A lane rings (takes `steps` steps per sample) for
//! [`RING_SAMPLES`] after a command edge or a change of its fault's phase, and in a sample
//! with an event due; otherwise it is quiet and takes one step of `T_s`. A sample is one
//! pass over the lanes in which each takes its first step (of `T_s` or of `h`, by its kind),
//! then, if some lane rings, `steps - 1` passes for the ringing lanes' other steps, in which
//! the quiet lanes compute and are put back. Whether a lane rings depends on that lane alone,
//! so its results do not depend on its neighbours. Measured (`cargo run --release -p
//! eha-plant --example lanes_speed 7 16 0`): 16.7 ns per run-sample on AVX-512 and 18.4 on
//! AVX2 at 16 lanes, against 62 for RK4 at 16 substeps in the same process (28-30 with 2
//! steps in every sample).
//!
//! **Vectorisation is fragile here.** The compiler vectorises the step's loop only if
//! nothing in it can alias the state it stores (stores and reads through `self.lawson`, a
//! box, are done outside the loop or on copies), no per-lane select or restore sits in or
//! next to it, and per-lane step lengths come as separate arrays (an array of tuples does
//! not do); otherwise it falls back to scalar code, 2.5-3 times the instructions
//! (valgrind's instruction count on `lanes_speed` shows it at once: 825 million against
//! 2 240 million).
//!
//! **The table point in the lanes.** Each lane's current point is copied into a
//! `[field][lane]` block read with plain vector loads; a first pass over the lanes finds each
//! lane's nearest point and copies only those that changed (some lane's does at a few percent
//! of the steps). Gathering the point from the tables at every step instead costs half as
//! much again (measured on the prototype, example `lawson_lanes` of commit `ec97c4e`).
//! Points are computed when a lane first needs them.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]

use super::{FullLanes, Isa, LaneModel, NEVER};
use crate::closed_loop::{Stages, rk4_step};
use crate::events::{Dynamics, Substep, crosses, eventful_substep, next_event, settle};
use crate::fault::Effect;
use crate::lawson::{
    self, F_B, F_BH, F_E, F_EH, FINE_STEPS, STRIDE, TABLE_POINTS, Table, capacity_reciprocal,
    inv_capacity, nearest,
};

/// Samples after a command edge or a change of its fault's phase during which a lane takes
/// its `steps` Lawson steps per sample; otherwise it takes one step of `T_s`. The fast pair,
/// excited by those, decays at 430 1/s or faster: by 2e-4 in 20 ms. One step of `T_s`
/// misses the pressure tolerance only while it rings (the step's quadrature of the
/// remainder does not resolve its 4-6 rad per sample), by up to 3.1x at a command edge.
pub(crate) const RING_SAMPLES: u64 = 20;

/// Which of a lane's tables its effect uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Which {
    Free = 0,
    Friction = 1,
    Lock = 2,
}

/// One lane's tables: free, with its friction fault engaged, and locked at its jam.
#[derive(Clone, Debug)]
struct Tables {
    free: Table,
    friction: Option<Table>,
    lock: Option<Table>,
}

/// The Lawson part of [`FullLanes`]: tables, the lanes' current points, and the fallback's
/// prefilter decays.
#[derive(Clone, Debug)]
pub(super) struct LawsonLanes<const L: usize> {
    tables: Vec<Tables>,
    which: [Which; L],
    /// `which * TABLE_POINTS`, the first key of the lane's table.
    base: [f64; L],
    /// Each lane's current point, field by field.
    cur: Box<[[f64; L]; STRIDE]>,
    /// The point in `cur`: `which * TABLE_POINTS + k` (a float, as the search computes it),
    /// NaN for none.
    key: [f64; L],
    // The current table's start, points per unit of `c` and last index.
    c0: [f64; L],
    inv_dc: [f64; L],
    last: [f64; L],
    /// The lane's table has a singular point: every step is the fallback's.
    fine_only: [bool; L],
    /// The lane's last step is to be done again with the fallback.
    redo: [bool; L],
    /// Steps each lane did with the fallback.
    fine_steps: [u64; L],
    /// The prefilter's decays over half a fallback step and a whole one.
    fine_half: [f64; L],
    fine_full: [f64; L],
    /// The prefilter's decays over half a sample and a whole one, for a step of `T_s`.
    big_half: [f64; L],
    big_full: [f64; L],
    /// Whether quiet lanes take one step of `T_s` (with more than one step per sample).
    adaptive: bool,
    /// A lane takes the small steps in samples before this one.
    ring_until: [u64; L],
    /// The command of the previous sample: an edge starts a ring window.
    last_x_c: [f64; L],
    /// The lane takes the small steps in the current sample.
    ring: [bool; L],
}

impl<const L: usize> LawsonLanes<L> {
    pub(super) fn new() -> Self {
        Self {
            tables: Vec::with_capacity(L),
            which: [Which::Free; L],
            base: [0.0; L],
            cur: Box::new([[0.0; L]; STRIDE]),
            key: [f64::NAN; L],
            c0: [0.0; L],
            inv_dc: [0.0; L],
            last: [0.0; L],
            fine_only: [false; L],
            redo: [false; L],
            fine_steps: [0; L],
            fine_half: [0.0; L],
            fine_full: [0.0; L],
            big_half: [0.0; L],
            big_full: [0.0; L],
            adaptive: false,
            ring_until: [0; L],
            last_x_c: [0.0; L],
            ring: [true; L],
        }
    }

    /// Steps lane `i` did with the fallback so far.
    pub(super) fn fine_steps(&self, i: usize) -> u64 {
        self.fine_steps[i]
    }
}

impl<const L: usize> FullLanes<L> {
    /// Set up lane `i`'s tables (its free table, no point computed yet) and decays, after
    /// lanes `0..i`.
    pub(super) fn lawson_lane(&mut self, i: usize) {
        let co = self.coef.get(i);
        let half_stroke = self.coef.half_stroke[i];
        let hf = self.h / f64::from(FINE_STEPS);
        let pf = self.prefilter[i];
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let tables = Tables {
            free: Table::new(&co, Effect::NONE, half_stroke),
            friction: None,
            lock: None,
        };
        // Lanes are set up once each, in order (`FullLanes::with_isa`).
        assert_eq!(law.tables.len(), i, "lanes set up out of order");
        law.tables.push(tables);
        law.fine_half[i] = pf.decay(0.5 * hf);
        law.fine_full[i] = pf.decay(hf);
        law.big_half[i] = pf.decay(0.5 * self.t_s);
        law.big_full[i] = pf.decay(self.t_s);
        law.adaptive = self.substeps > 1;
    }

    /// Lane `i` integrates under `effect` from now, with its rod at `x`: pick (or build) the
    /// table, and drop the current point.
    pub(super) fn lawson_select(&mut self, i: usize, effect: &Effect) {
        let co = self.coef.get(i);
        let (x, half_stroke) = (self.x[i], self.coef.half_stroke[i]);
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let tables = &mut law.tables[i];
        let (which, table) = if effect.locked {
            // A jammed rod's `c` is fixed: `L` at its own `c`.
            let lock = Table::lock(inv_capacity(&co, x), *effect);
            (Which::Lock, &*tables.lock.insert(lock))
        } else if effect.friction != 1.0 {
            let friction = tables
                .friction
                .get_or_insert_with(|| Table::new(&co, *effect, half_stroke));
            (Which::Friction, &*friction)
        } else {
            // A force fault changes only the constant term: the free table serves.
            (Which::Free, &tables.free)
        };
        law.c0[i] = table.c0;
        law.inv_dc[i] = table.inv_dc;
        law.last[i] = table.last();
        law.which[i] = which;
        law.base[i] = (which as usize * TABLE_POINTS) as f64;
        law.key[i] = f64::NAN;
        law.fine_only[i] = false;
    }

    /// One sample of every live lane with the Lawson step (module docs): a pass in which
    /// every lane takes its first step (the quiet lanes their only one, of `T_s`), then, if
    /// some lane rings, the ringing lanes' further steps, the quiet lanes put back after each.
    #[inline(always)]
    pub(super) fn lawson_sample(&mut self, x_c: &[f64; L]) {
        let steps = u64::from(self.substeps);
        let first = self.sample * steps;
        let (any_ring, all_ring) = self.lawson_ring(x_c, first + steps);
        // Pass 0 is every lane's first step (the quiet lanes' only one, of `T_s`; the ringing
        // lanes' first of `h`), the further passes the ringing lanes' other steps.
        let passes = if any_ring { steps } else { 1 };
        for pass in 0..passes {
            let n_end = first + pass + 1;
            if n_end >= self.next_watch {
                self.start_watching(n_end);
            }
            let due = n_end >= self.next_transition;
            let r0 = self.lawson_points(pass);
            let mut redo = self.lawson_step(x_c, &r0);
            if pass > 0 && !all_ring {
                redo = self.lawson_restore();
            }
            if redo || due || self.reached() {
                self.lawson_events(x_c, n_end, pass);
            }
            if self.any_bad() {
                self.check(n_end);
            }
        }
        self.sample += 1;
    }

    /// Which lanes take the small steps this sample (its last step ends at `n_last`): all
    /// without adaptivity; otherwise those in a ring window (opened here by a command edge)
    /// or with an event due in the sample. Whether some lane does, and whether all do.
    #[inline(always)]
    fn lawson_ring(&mut self, x_c: &[f64; L], n_last: u64) -> (bool, bool) {
        let k = self.sample;
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let mut ring = [true; L];
        let mut ring_until = law.ring_until;
        let (mut any, mut all) = (false, true);
        for i in 0..L {
            if x_c[i] != law.last_x_c[i] {
                ring_until[i] = k + RING_SAMPLES;
            }
            ring[i] = !law.adaptive
                || ring_until[i] > k
                || self.transition_at[i] <= n_last
                || law.fine_only[i];
            any |= ring[i];
            all &= ring[i];
        }
        law.ring_until = ring_until;
        law.last_x_c = *x_c;
        law.ring = ring;
        (any, all)
    }

    /// Find the nearest table point, for its kind of step, of every lane stepping in pass
    /// `pass` (the first: all; later ones: the ringing lanes) and copy the ones that changed;
    /// returns each lane's `1/(a^2 - (S x)^2)` at the step's start, which the step starts from.
    #[inline(always)]
    fn lawson_points(&mut self, pass: u64) -> [f64; L] {
        let law = self.lawson.as_ref().expect("Lawson lanes");
        let mut ks = [0.0; L];
        let mut r0 = [0.0; L];
        let mut changed = false;
        for i in 0..L {
            let co = self.coef.get(i);
            r0[i] = capacity_reciprocal(&co, self.x[i]);
            let c = co.two_a_b * r0[i];
            let k = nearest(c, law.c0[i], law.inv_dc[i], law.last[i]);
            // Keys of small-step points are even, of whole-sample ones odd.
            let big = !law.ring[i];
            let key = (law.base[i] + k).mul_add(2.0, if big { 1.0 } else { 0.0 });
            // After the first pass only ringing lanes step: the quiet ones keep their point.
            ks[i] = if pass > 0 && big { law.key[i] } else { key };
            // NaN keys (none yet) never compare equal; a refill skips them.
            changed |= ks[i] != law.key[i];
        }
        if changed {
            self.lawson_refill(&ks);
        }
        r0
    }

    /// Copy the points `ks` of the lanes whose point changed into the current block,
    /// computing them first if no step used them yet.
    #[cold]
    #[inline(never)]
    fn lawson_refill(&mut self, ks: &[f64; L]) {
        let (h, t_s) = (self.h, self.t_s);
        for i in 0..L {
            let law = self.lawson.as_mut().expect("Lawson lanes");
            if ks[i] == law.key[i] || ks[i].is_nan() {
                continue;
            }
            let co = self.coef.get(i);
            let tau = self.prefilter[i].tau_r;
            let key = ks[i] as usize;
            let (k, big) = ((key / 2) % TABLE_POINTS, key % 2 == 1);
            let tables = &mut law.tables[i];
            let table = match law.which[i] {
                Which::Free => &mut tables.free,
                Which::Friction => tables.friction.as_mut().expect("selected"),
                Which::Lock => tables.lock.as_mut().expect("selected"),
            };
            match table.get(&co, tau, (h, t_s), k) {
                Some(point) => {
                    for f in 0..STRIDE {
                        law.cur[f][i] = point[f];
                    }
                    if big {
                        for f in 0..16 {
                            law.cur[F_EH + f][i] = point[F_BH + f];
                            law.cur[F_E + f][i] = point[F_B + f];
                        }
                    }
                }
                None => law.fine_only[i] = true,
            }
            law.key[i] = ks[i];
        }
    }

    /// One Lawson step of every lane, each of its kind's length (a quiet lane's `T_s`, a
    /// ringing one's `h`), keeping each lane's start for the fallback; some lane's step is to
    /// be done again. After the first pass the quiet lanes are put back by
    /// [`Self::lawson_restore`].
    #[inline(always)]
    fn lawson_step(&mut self, x_cs: &[f64; L], r0: &[f64; L]) -> bool {
        let law = self.lawson.as_mut().expect("Lawson lanes");
        // Each lane's step length and decays, by its kind, as copies made before the loop.
        let mut decay_half = self.decay_half;
        let mut decay_full = self.decay_full;
        let (mut hs, mut halves, mut sixths) = ([self.h; L], [0.5 * self.h; L], [self.h / 6.0; L]);
        let t_s = self.t_s;
        for i in 0..L {
            if !law.ring[i] {
                hs[i] = t_s;
                halves[i] = 0.5 * t_s;
                sixths[i] = t_s / 6.0;
                decay_half[i] = law.big_half[i];
                decay_full[i] = law.big_full[i];
            }
        }
        // Written here and copied out after the loop: a store through `law` inside it could
        // alias the lanes' state for all the compiler knows, and the loop would not vectorise;
        // for the same reason the decays are copies, not references into `law`.
        let mut redo = [false; L];
        let fine_only = law.fine_only;
        let mut any = false;
        for i in 0..L {
            let co = self.coef.get(i);
            let z = [self.x[i], self.v[i], self.p[i], self.w[i]];
            // Stored here rather than copied before the loop: one pass over the lanes.
            [
                self.start.x[i],
                self.start.v[i],
                self.start.p[i],
                self.start.w[i],
            ] = z;
            self.start.x_r[i] = self.x_r[i];
            let x_c = x_cs[i];
            let cur = &law.cur;
            let decays = (decay_half[i], decay_full[i]);
            let z1 = lawson::step(
                |f| cur[f][i],
                &co,
                z,
                r0[i],
                self.x_r[i],
                x_c,
                decays,
                self.constant[i],
                (hs[i], halves[i], sixths[i]),
            );
            // A locked lane's `L` keeps `v` at zero; the sign test needs no exception.
            let (v0, v1) = (z[1], z1[1]);
            let flip = ((v0 > 0.0) != (v1 > 0.0)) | ((v0 < 0.0) != (v1 < 0.0));
            redo[i] = flip | fine_only[i];
            any |= redo[i];
            [self.x[i], self.v[i], self.p[i], self.w[i]] = z1;
            self.x_r[i] = (self.x_r[i] - x_c).mul_add(decays.1, x_c);
        }
        law.redo = redo;
        any
    }

    /// After the first pass, the quiet lanes (done with their sample) go back to where it
    /// left them, and only the ringing lanes' steps are to be redone; whether some is. Out of
    /// line, and only in samples where some lanes ring and some do not: next to the step's
    /// loop it keeps that loop from vectorising.
    #[inline(never)]
    fn lawson_restore(&mut self) -> bool {
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let mut any = false;
        for i in 0..L {
            if !law.ring[i] {
                self.x[i] = self.start.x[i];
                self.v[i] = self.start.v[i];
                self.p[i] = self.start.p[i];
                self.w[i] = self.start.w[i];
                self.x_r[i] = self.start.x_r[i];
                law.redo[i] = false;
            }
            any |= law.redo[i];
        }
        any
    }

    /// The lanes of pass `pass` with something in the step ending at `n_end`. A ringing lane
    /// to be redone (a sign change of `v`, a singular table, an onset or release inside, the
    /// rod reaching its jam position) does its step again with the fallback; then every
    /// ringing lane due applies the transitions due at the step's end, as the RK4 lanes do. A
    /// quiet lane (one step of `T_s`, in the first pass) has no event due in its sample; one
    /// to be redone does its whole sample again with the fallback. A lane whose fault changed
    /// phase (an onset, a lock, a release) rings from the next sample; a sign change of `v`
    /// alone does not excite the fast pair (the load's jump is `2 K_aero |x|`, a newton), so
    /// its fallback step opens no window.
    #[cold]
    #[inline(never)]
    fn lawson_events(&mut self, commands: &[f64; L], n_end: u64, pass: u64) {
        #[cfg(target_arch = "x86_64")]
        if self.isa != Isa::Portable {
            // SAFETY: the lanes only take an instruction set the machine runs, and both
            // vector sets include FMA.
            return unsafe { self.lawson_events_fma(commands, n_end, pass) };
        }
        self.lawson_events_body(commands, n_end, pass);
    }

    /// [`Self::lawson_events`] with fused multiply-add instructions: out of line, it would
    /// otherwise call the library's `fma` for every `mul_add` of the fallback's RK4.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    fn lawson_events_fma(&mut self, commands: &[f64; L], n_end: u64, pass: u64) {
        self.lawson_events_body(commands, n_end, pass);
    }

    #[inline(always)]
    fn lawson_events_body(&mut self, commands: &[f64; L], n_end: u64, pass: u64) {
        let h = self.h;
        let (t0, t1) = ((n_end - 1) as f64 * h, n_end as f64 * h);
        let steps = u64::from(self.substeps);
        let rings_from = self.sample + 1 + RING_SAMPLES;
        for i in 0..L {
            let law = self.lawson.as_ref().expect("Lawson lanes");
            let big = !law.ring[i];
            if big && pass > 0 {
                continue;
            }
            let crossed = crosses(self.start.x[i], self.x[i], self.watch[i]);
            let before = self.phase[i];
            if big {
                if law.redo[i] || crossed {
                    for s in 0..steps {
                        if s > 0 {
                            self.save_start_of(i);
                        }
                        self.lawson_fallback(i, commands[i], n_end + s);
                        self.transition(i, n_end + s);
                    }
                    if self.phase[i] != before {
                        self.lawson.as_mut().expect("Lawson lanes").ring_until[i] = rings_from;
                    }
                }
                continue;
            }
            let due = n_end >= self.transition_at[i];
            let inside = due
                && self.fault[i]
                    .is_some_and(|f| next_event(&f, self.phase[i], t0, t1, h).is_some());
            let redo = law.redo[i] || crossed || inside;
            if redo {
                self.lawson_fallback(i, commands[i], n_end);
            }
            if redo || due {
                self.transition(i, n_end);
                if self.phase[i] != before {
                    self.lawson.as_mut().expect("Lawson lanes").ring_until[i] = rings_from;
                }
            }
        }
        self.next_transition = self.transition_at.iter().copied().min().unwrap_or(NEVER);
        self.watching = self.watch.iter().any(|x_j| !x_j.is_nan());
    }

    /// Lane `i`'s step ending at `n_end` again from its start, with [`FINE_STEPS`] classical
    /// RK4 steps and the fault's events at their own times ([`eventful_substep`]), the
    /// transitions due at each fine step's end applied there.
    #[inline(always)]
    fn lawson_fallback(&mut self, i: usize, x_c: f64, n_end: u64) {
        let law = self.lawson.as_mut().expect("Lawson lanes");
        law.fine_steps[i] += 1;
        let (fine_half, fine_full) = (law.fine_half[i], law.fine_full[i]);
        let hf = self.h / f64::from(FINE_STEPS);
        let s = &self.start;
        let mut z = [s.x[i], s.v[i], s.p[i], s.w[i]];
        let mut x_r = s.x_r[i];
        let model = LaneModel(self.coef.get(i));
        let first = (n_end - 1) * u64::from(FINE_STEPS);
        for j in 0..u64::from(FINE_STEPS) {
            let n = first + j;
            match self.fault[i] {
                Some(fault) => {
                    let step = Substep {
                        t0: n as f64 * hf,
                        h: hf,
                        x_c,
                        prefilter: self.prefilter[i],
                        decay_half: fine_half,
                        decay_full: fine_full,
                    };
                    let phase = &mut self.phase[i];
                    eventful_substep(&model, &fault, &step, &mut z, &mut x_r, phase);
                    let (next, stop) = settle(&fault, *phase, (n + 1) as f64 * hf, hf, z[0]);
                    *phase = next;
                    if stop {
                        z[1] = 0.0;
                    }
                }
                None => {
                    let rates = model.under(&Effect::NONE);
                    let stages = Stages::new(x_r, x_c, fine_half, fine_full);
                    (z, x_r) = rk4_step(&rates, z, stages, hf);
                }
            }
        }
        [self.x[i], self.v[i], self.p[i], self.w[i]] = z;
        self.x_r[i] = x_r;
    }
}
