//! The lanes with the Lawson integrator ([`crate::Integrator::Lawson`], whose kernels are the
//! crate's `lawson` module): every lane takes the Lawson step from its own table point, and a
//! lane whose step holds something the step does not handle (an event, the rod reaching its
//! jam position, `sgn(v)` changing) does that step again from its start with classical RK4 at
//! [`FINE_STEPS`] steps and the scalar loop's event code ([`eventful_substep`]).
//!
//! **Quiet and ringing lanes.** A lane rings (takes `steps` steps per sample) for
//! [`RING_SAMPLES`] after a command edge or a change of its fault's phase, and in a sample
//! with an event due, with `steps` RK4 steps; otherwise it is quiet and takes one midpoint
//! step of `T_s`. A sample is a pass over all lanes with the midpoint step, then, if some
//! lane rings, `steps` passes over all lanes with the RK4 step; after each pass the lanes it
//! was not for are put back. One scheme and one step length per pass keep the loop
//! vectorised (per-lane step lengths in one pass cost half as much again). Whether a lane
//! rings depends on that lane alone, so its results do not depend on its neighbours.
//!
//! **Vectorisation is fragile here.** The compiler vectorises the step's loop only if
//! nothing in it can alias the state it stores (stores and reads through `self.lawson`, a
//! box, are done outside the loop or on copies), no per-lane select or restore sits in or
//! next to it; otherwise it falls back to scalar code, 2.5-3 times the instructions
//! (valgrind's instruction count on the example `lanes_speed` shows it at once). Selects by a
//! lane's kind elsewhere are bit operations on a mask as wide as the numbers ([`pick`]): `if`
//! selects and `||` on `bool`s came out as scalar branches. And with the table block borrowed
//! inside the loop (through its box), the AVX-512 build read every table field with a gather
//! (`vgatherqpd`) instead of a plain load: a reference to the block is taken before the loop.
//! `objdump -d target/release/eha-mc | grep gather` within the lanes' functions shows it.
//!
//! **The table point in the lanes.** Each lane's current point is copied into a
//! `[field][lane]` block read with plain vector loads; a first pass over the lanes finds each
//! lane's nearest point and copies only those that changed (some lane's does at a few percent
//! of the steps), which costs less than gathering the point from the tables at every step.
//! Points are computed when a lane first needs them. `docs/engine.md` has the figures.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]

use eha_simd::{Here, Kernel};

use super::{F_POW, F_TANH, FullLanes};
use crate::events::Substep;
use crate::fault::Effect;
use crate::lawson::{
    self, F_B, F_BH, F_E, F_EH, FINE_STEPS, Near, STRIDE, TABLE_POINTS, Table, capacity_reciprocal,
    inv_capacity, nearest,
};
use crate::model::load;

/// Samples after a command edge or a change of its fault's phase during which a lane takes
/// its `steps` Lawson steps per sample; otherwise it takes one step of `T_s`. The fast pair,
/// excited by those, decays at 430 1/s or faster: by 2e-4 in 20 ms. One step of `T_s`
/// misses the pressure tolerance while it rings (the step's quadrature of the remainder does
/// not resolve its 4-6 rad per sample), by up to 3.1x at a command edge; 20 samples would
/// cover that, and the 30 more keep the midpoint step off the rod's fast motion after an
/// edge (`lawson.rs`: the worst pressure error over 2 640 bench runs 8.8e-5 of the peak
/// with 20, 7.6e-5 with 50).
pub(crate) const RING_SAMPLES: u64 = 50;

/// `a` where the mask `m` is all ones, `b` where it is zero: a select by bit operations,
/// which the lanes' loops vectorise (the compiler turned `if` selects on a lane's kind of
/// step into scalar conditional moves, a lane at a time).
#[inline(always)]
fn pick(m: u64, a: f64, b: f64) -> f64 {
    f64::from_bits(a.to_bits() & m | b.to_bits() & !m)
}

/// Lane `i`'s [`Near`] at `x0` from [`FullLanes::near_parts`], or made here where the load has
/// no `pow`.
#[inline(always)]
fn near_of<const LOAD: u8, const NEAR: bool, const L: usize>(
    co: &crate::FullCoefficients,
    x0: f64,
    parts: &[[f64; L]; 2],
    i: usize,
) -> Near {
    if LOAD & load::POW != 0 {
        Near::from_parts(x0, (parts[0][i], parts[1][i]))
    } else {
        Near::new::<LOAD, NEAR>(co, x0)
    }
}

/// A quiet pass's (`QUIET`) midpoint step of `T_s` or a ringing pass's RK4 step of `h`, with
/// the step lengths `(h, h/2, h/6)` of [`FullLanes::pass_steps`]. A function, not a closure:
/// a closure is compiled without the kernel's instruction set (`lawson.rs`, `remainder`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn lawson_step<const QUIET: bool, const LOAD: u8, const NEAR: bool>(
    t: impl Fn(usize) -> f64,
    co: &crate::FullCoefficients,
    start: ([f64; 4], Near),
    r0: f64,
    x_r: f64,
    x_c: f64,
    decays: (f64, f64),
    constant: f64,
    (h, half, sixth): (f64, f64, f64),
) -> ([f64; 4], bool, bool) {
    if QUIET {
        lawson::midpoint::<LOAD, NEAR>(t, co, start, r0, x_r, x_c, decays, constant, (h, half))
    } else {
        lawson::step::<LOAD, NEAR>(
            t,
            co,
            start,
            r0,
            x_r,
            x_c,
            decays,
            constant,
            (h, half, sixth),
        )
    }
}

/// Which of a lane's tables its effect uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Which {
    Free = 0,
    Friction = 1,
    Lock = 2,
}

/// One lane's tables: free, with its friction fault engaged, and locked at its jam; where
/// the linear part carries eq. 19's tangent ([`crate::FullPlant::lawson_tangent`]), the first
/// two are for steps from `v > 0` (or `v = 0`, which every step leaves through the fallback)
/// and `negative` holds their versions for steps from `v < 0`, made when first used.
#[derive(Clone, Debug)]
struct Tables {
    free: Table,
    friction: Option<Table>,
    lock: Option<Table>,
    negative: [Option<Table>; 2],
}

/// Keys of the tables for steps from `v < 0` are this far past the others' (three kinds of
/// table, [`Which`], of [`TABLE_POINTS`] points each).
const NEGATIVE_KEYS: f64 = (3 * TABLE_POINTS) as f64;

/// The Lawson part of [`FullLanes`]: tables, the lanes' current points, and the fallback's
/// prefilter decays.
#[derive(Clone, Debug)]
pub(super) struct LawsonLanes<const L: usize> {
    tables: Vec<Tables>,
    which: [Which; L],
    /// `which * TABLE_POINTS`, the first key of the lane's table.
    base: [f64; L],
    /// All ones where the lane's linear part carries eq. 19's tangent, whose sign is that of
    /// `v` at the step's start: a step from `v < 0` reads the table for that sign.
    signed: [u64; L],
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
    /// All ones where the lane takes the small steps in the current sample, zero where it
    /// takes one of `T_s`: a mask as wide as the lanes' numbers, so that the loops selecting
    /// by it vectorise (a `bool` per lane did not).
    ring: [u64; L],
}

impl<const L: usize> LawsonLanes<L> {
    pub(super) fn new() -> Self {
        Self {
            tables: Vec::with_capacity(L),
            which: [Which::Free; L],
            base: [0.0; L],
            signed: [0; L],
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
            ring: [!0; L],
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
        let sign = self.table_sign(i);
        let law = self.lawson.as_mut().expect("Lawson lanes");
        law.signed[i] = u64::from(self.coef.tangent[i]).wrapping_neg();
        let tables = Tables {
            free: Table::new(&co, Effect::NONE, half_stroke, sign),
            friction: None,
            lock: None,
            negative: [None, None],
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

    /// The sign of `v` lane `i`'s free and friction tables are for: `+1` where they carry eq.
    /// 19's tangent (the negative set is made apart, [`Tables`]), 0 elsewhere.
    fn table_sign(&self, i: usize) -> f64 {
        if self.coef.tangent[i] { 1.0 } else { 0.0 }
    }

    /// Lane `i` integrates under `effect` from now, with its rod at `x`: pick (or build) the
    /// table, and drop the current point.
    pub(super) fn lawson_select(&mut self, i: usize, effect: &Effect) {
        let co = self.coef.get(i);
        let (x, half_stroke) = (self.x[i], self.coef.half_stroke[i]);
        let sign = self.table_sign(i);
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let tables = &mut law.tables[i];
        let (which, table) = if effect.locked {
            // A jammed rod's `c` is fixed: `L` at its own `c`.
            let lock = Table::lock(inv_capacity(&co, x), *effect);
            (Which::Lock, &*tables.lock.insert(lock))
        } else if effect.friction != 1.0 {
            let friction = tables
                .friction
                .get_or_insert_with(|| Table::new(&co, *effect, half_stroke, sign));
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

    /// One sample of every live lane with the Lawson steps (module docs): a pass in which
    /// every quiet lane takes its one midpoint step of `T_s`, then, if some lane rings, the
    /// ringing lanes' `steps` RK4 steps of `h`, each a pass of every lane; the lanes a pass
    /// is not for compute with the others and are put back after it.
    #[inline(always)]
    pub(super) fn lawson_sample(&mut self, x_c: &[f64; L]) {
        let steps = u64::from(self.substeps);
        let first = self.sample * steps;
        let (any_ring, all_ring) = self.lawson_ring(x_c, first + steps);
        if !all_ring {
            let n_end = first + 1;
            if n_end >= self.faults.next_watch {
                self.faults.start_watching(n_end);
            }
            let due = n_end >= self.faults.next_transition;
            let r0 = self.lawson_points(false);
            let mut redo = match self.load {
                0 => self.lawson_pass::<true, 0, false>(x_c, &r0),
                load::GENERAL => self.lawson_pass::<true, { load::GENERAL }, false>(x_c, &r0),
                F_POW => self.lawson_pass::<true, F_POW, true>(x_c, &r0),
                F_TANH => self.lawson_pass::<true, F_TANH, false>(x_c, &r0),
                _ => self.lawson_pass::<true, { load::ALL }, true>(x_c, &r0),
            };
            if any_ring {
                redo = self.lawson_restore(true);
            }
            if redo || due || self.reached() {
                self.lawson_events(x_c, n_end, true);
            }
            if self.any_bad() {
                self.check(n_end);
            }
        }
        if any_ring {
            for pass in 0..steps {
                let n_end = first + pass + 1;
                if n_end >= self.faults.next_watch {
                    self.faults.start_watching(n_end);
                }
                let due = n_end >= self.faults.next_transition;
                let r0 = self.lawson_points(true);
                let mut redo = match self.load {
                    0 => self.lawson_pass::<false, 0, false>(x_c, &r0),
                    load::GENERAL => self.lawson_pass::<false, { load::GENERAL }, false>(x_c, &r0),
                    F_POW => self.lawson_pass::<false, F_POW, true>(x_c, &r0),
                    F_TANH => self.lawson_pass::<false, F_TANH, false>(x_c, &r0),
                    _ => self.lawson_pass::<false, { load::ALL }, true>(x_c, &r0),
                };
                if !all_ring {
                    redo = self.lawson_restore(false);
                }
                if redo || due || self.reached() {
                    self.lawson_events(x_c, n_end, false);
                }
                if self.any_bad() {
                    self.check(n_end);
                }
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
        // Copies, selects and `|` rather than stores through `law`, branches and `||`: the
        // loop then vectorises (scalar, it was 5 % of a campaign's instructions).
        let mut ring = [0; L];
        let mut ring_until = law.ring_until;
        let (last_x_c, fine_only, fixed) = (law.last_x_c, law.fine_only, !law.adaptive);
        let transition_at = &self.faults.transition_at;
        let (mut any, mut all) = (0, !0);
        for i in 0..L {
            let edge = x_c[i] != last_x_c[i];
            ring_until[i] = if edge {
                k + RING_SAMPLES
            } else {
                ring_until[i]
            };
            let rings = u64::from(fixed)
                | u64::from(ring_until[i] > k)
                | u64::from(transition_at[i] <= n_last)
                | u64::from(fine_only[i]);
            ring[i] = rings.wrapping_neg();
            any |= ring[i];
            all &= ring[i];
        }
        law.ring_until = ring_until;
        law.last_x_c = *x_c;
        law.ring = ring;
        (any != 0, all != 0)
    }

    /// Find the nearest table point, for its kind of step, of every lane (of the ringing ones
    /// only if `keep_quiet`: the quiet ones are done with the sample) and copy the ones that
    /// changed; returns each lane's `1/(a^2 - (S x)^2)` at the step's start, which the step
    /// starts from.
    #[inline(always)]
    fn lawson_points(&mut self, keep_quiet: bool) -> [f64; L] {
        let law = self.lawson.as_ref().expect("Lawson lanes");
        let mut ks = [0.0; L];
        let mut r0 = [0.0; L];
        let mut changed = false;
        for i in 0..L {
            let co = self.coef.get(i);
            r0[i] = capacity_reciprocal(&co, self.x[i]);
            let c = co.two_a_b * r0[i];
            let k = nearest(c, law.c0[i], law.inv_dc[i], law.last[i]);
            // Keys of small-step points are even, of whole-sample ones odd; those of the
            // tables for steps from `v < 0` past the others.
            let big = !law.ring[i];
            let odd = f64::from_bits(1.0f64.to_bits() & big);
            let negative = law.signed[i] & u64::from(self.v[i] < 0.0).wrapping_neg();
            let base = law.base[i] + pick(negative, NEGATIVE_KEYS, 0.0);
            let key = (base + k).mul_add(2.0, odd);
            ks[i] = pick(u64::from(keep_quiet).wrapping_neg() & big, law.key[i], key);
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
            let half_stroke = self.coef.half_stroke[i];
            let key = ks[i] as usize;
            let (k, big) = ((key / 2) % TABLE_POINTS, key % 2 == 1);
            let negative = key / 2 >= 3 * TABLE_POINTS;
            let tables = &mut law.tables[i];
            let table = match (law.which[i], negative) {
                (Which::Free, false) => &mut tables.free,
                (Which::Friction, false) => tables.friction.as_mut().expect("selected"),
                // A locked rod has no load term in `L` (and rests at `v = +0`).
                (Which::Lock, _) => tables.lock.as_mut().expect("selected"),
                (which, true) => {
                    let positive = match which {
                        Which::Free => &tables.free,
                        _ => tables.friction.as_ref().expect("selected"),
                    };
                    let effect = positive.effect();
                    tables.negative[which as usize]
                        .get_or_insert_with(|| Table::new(&co, effect, half_stroke, -1.0))
                }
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

    /// One step of every lane, keeping each lane's start for the fallback: a quiet pass
    /// (`QUIET`) the midpoint step of `T_s`, otherwise the RK4 step of `h`; some lane's step is
    /// to be done again. The lanes the pass is not for are put back by
    /// [`Self::lawson_restore`]. One loop for all lanes and one scheme per pass: a choice of
    /// step length or scheme per lane inside the loop kept it from vectorising. With `NEAR`
    /// (loads with `alpha != 1`) the stages take `|x|^alpha` linearised about the step's start
    /// (`lawson.rs`, `Near`), and a lane whose stages went beyond its span has its step done
    /// again with the exact one ([`Self::lawson_exact`]): which way a lane goes depends on it
    /// alone.
    #[inline(always)]
    fn lawson_pass<const QUIET: bool, const LOAD: u8, const NEAR: bool>(
        &mut self,
        x_cs: &[f64; L],
        r0: &[f64; L],
    ) -> bool {
        let parts = self.near_parts::<LOAD, NEAR>(&self.x);
        let (decay_half, decay_full, lengths) = self.pass_steps::<QUIET>();
        let law = self.lawson.as_mut().expect("Lawson lanes");
        // Written here and copied out after the loop: a store through `law` inside it could
        // alias the lanes' state for all the compiler knows, and the loop would not vectorise;
        // for the same reason the decays are copies, not references into `law`.
        let mut redo = [false; L];
        let mut far = [0; L];
        let fine_only = law.fine_only;
        let stuck = self.faults.stuck;
        let cur: &[[f64; L]; STRIDE] = &law.cur;
        let mut any = false;
        let mut any_far = 0;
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
            let decays = (decay_half[i], decay_full[i]);
            let t = |f: usize| cur[f][i];
            let (x_r, constant) = (self.x_r[i], self.constant[i]);
            let near = near_of::<LOAD, NEAR, L>(&co, z[0], &parts, i);
            let (z1, flip, beyond) = lawson_step::<QUIET, LOAD, NEAR>(
                t,
                &co,
                (z, near),
                r0[i],
                x_r,
                x_c,
                decays,
                constant,
                lengths,
            );
            // A locked lane's `L` keeps `v` at zero; the sign test needs no exception.
            redo[i] = flip | fine_only[i];
            any |= redo[i];
            far[i] = u64::from(beyond).wrapping_neg();
            any_far |= far[i];
            [self.x[i], self.v[i], self.p[i], self.w[i]] = z1;
            self.x_r[i] = (self.x_r[i] - x_c).mul_add(decays.1, x_c);
        }
        if NEAR && any_far != 0 {
            self.lawson_exact::<QUIET, LOAD>(x_cs, r0, &far, &mut redo);
            any = redo.iter().any(|&r| r);
        }
        // A rod the load held at rest and no longer holds is freed inside the step: tested
        // after the loop, and only when some lane is stuck (the stick bound of a general load
        // is a `pow` per lane).
        if stuck.iter().any(|&s| s) {
            for i in 0..L {
                let co = self.coef.get(i);
                let freed =
                    stuck[i] & !co.holds_at_rest::<LOAD>(self.x[i], self.p[i], self.constant[i]);
                redo[i] |= freed;
                any |= freed;
            }
        }
        self.lawson.as_mut().expect("Lawson lanes").redo = redo;
        any
    }

    /// A pass's prefilter decays over half its step and a whole one, and its step lengths
    /// `(h, h/2, h/6)`: a quiet pass's (`QUIET`) step is `T_s`, a ringing one's `h`.
    #[inline(always)]
    fn pass_steps<const QUIET: bool>(&self) -> ([f64; L], [f64; L], (f64, f64, f64)) {
        let law = self.lawson.as_ref().expect("Lawson lanes");
        let (decay_half, decay_full, h) = if QUIET {
            (law.big_half, law.big_full, self.t_s)
        } else {
            (self.decay_half, self.decay_full, self.h)
        };
        (decay_half, decay_full, (h, 0.5 * h, h / 6.0))
    }

    /// Each lane's [`Near`] parts at `x` (its `|x|^alpha`, and with `NEAR` the slope) where the
    /// load has `alpha != 1`: a loop of its own before the step's, so that the `pow` does not
    /// lengthen that loop (inside it, its temporaries spilled: 381 instructions an iteration
    /// against 225 with `alpha = 1`). Nothing otherwise ([`near_of`]).
    #[inline(always)]
    fn near_parts<const LOAD: u8, const NEAR: bool>(&self, x: &[f64; L]) -> [[f64; L]; 2] {
        let mut parts = [[0.0; L]; 2];
        if LOAD & load::POW != 0 {
            for i in 0..L {
                let co = self.coef.get(i);
                (parts[0][i], parts[1][i]) = Near::new::<LOAD, NEAR>(&co, x[i]).parts();
            }
        }
        parts
    }

    /// The pass's step again from each lane's start with the exact `|x|^alpha` at every stage,
    /// kept in the lanes `far` marks (all ones) and dropped in the others; their `redo` set
    /// anew. A loop of its own after the pass's, so that both vectorise; only in a pass where
    /// some lane's rod came within 16 times a stage's travel of zero (3.9 % of the passes of
    /// `robustness.toml`'s 32 lanes, `benches/README.md`).
    #[inline(always)]
    fn lawson_exact<const QUIET: bool, const LOAD: u8>(
        &mut self,
        x_cs: &[f64; L],
        r0: &[f64; L],
        far: &[u64; L],
        redo: &mut [bool; L],
    ) {
        let (decay_half, decay_full, lengths) = self.pass_steps::<QUIET>();
        let law = self.lawson.as_ref().expect("Lawson lanes");
        let fine_only = law.fine_only;
        let cur: &[[f64; L]; STRIDE] = &law.cur;
        let s = &self.start;
        let parts = self.near_parts::<LOAD, false>(&s.x);
        for i in 0..L {
            let co = self.coef.get(i);
            let z = [s.x[i], s.v[i], s.p[i], s.w[i]];
            let near = near_of::<LOAD, false, L>(&co, z[0], &parts, i);
            let decays = (decay_half[i], decay_full[i]);
            let t = |f: usize| cur[f][i];
            let (x_r, x_c, constant) = (s.x_r[i], x_cs[i], self.constant[i]);
            let (z1, flip, _) = lawson_step::<QUIET, LOAD, false>(
                t,
                &co,
                (z, near),
                r0[i],
                x_r,
                x_c,
                decays,
                constant,
                lengths,
            );
            let m = far[i];
            self.x[i] = pick(m, z1[0], self.x[i]);
            self.v[i] = pick(m, z1[1], self.v[i]);
            self.p[i] = pick(m, z1[2], self.p[i]);
            self.w[i] = pick(m, z1[3], self.w[i]);
            let again = flip | fine_only[i];
            redo[i] = if m != 0 { again } else { redo[i] };
        }
    }

    /// After a pass that was not theirs, the lanes that `ringing` (or, if not, the quiet ones)
    /// go back to the pass's start: a ringing lane to its sample's start after the quiet
    /// pass, a quiet one to its sample's end after a ringing pass. Only the other lanes'
    /// steps are to be redone; whether some is. Out of line, and only in samples where some
    /// lanes ring and some do not: next to the step's loop it keeps that loop from
    /// vectorising.
    #[inline(never)]
    fn lawson_restore(&mut self, ringing: bool) -> bool {
        let law = self.lawson.as_mut().expect("Lawson lanes");
        let mut any = false;
        for i in 0..L {
            if (law.ring[i] != 0) == ringing {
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

    /// The lanes of a pass (the quiet ones if `quiet`, else the ringing ones) with something
    /// in the step ending at `n_end`. A ringing lane to be redone (a sign change of `v`, a singular table, an onset or release inside, the
    /// rod reaching its jam position) does its step again with the fallback; then every
    /// ringing lane due applies the transitions due at the step's end, as the RK4 lanes do. A
    /// quiet lane (one step of `T_s`) has no event due in its sample; one
    /// to be redone does its whole sample again with the fallback. A lane whose fault changed
    /// phase (an onset, a lock, a release) rings from the next sample; a sign change of `v`
    /// alone does not excite the fast pair (the load's jump is `2 K_aero |x|`, a newton), so
    /// its fallback step opens no window.
    #[cold]
    #[inline(never)]
    fn lawson_events(&mut self, commands: &[f64; L], n_end: u64, quiet: bool) {
        // Out of line, it is compiled for the lanes' instruction set on its own (else every
        // `mul_add` of the fallback's RK4 would be a call of the library's `fma`).
        self.isa.run(LawsonEvents {
            lanes: self,
            commands,
            n_end,
            quiet,
        });
    }

    #[inline(always)]
    fn lawson_events_body(&mut self, commands: &[f64; L], n_end: u64, quiet: bool) {
        let h = self.h;
        let (t0, t1) = ((n_end - 1) as f64 * h, n_end as f64 * h);
        let steps = u64::from(self.substeps);
        let rings_from = self.sample + 1 + RING_SAMPLES;
        for i in 0..L {
            let law = self.lawson.as_ref().expect("Lawson lanes");
            let big = law.ring[i] == 0;
            if big != quiet {
                continue;
            }
            let crossed = self.faults.crossed(i, self.start.x[i], self.x[i]);
            let before = self.faults.phase[i];
            if big {
                if law.redo[i] || crossed {
                    for s in 0..steps {
                        if s > 0 {
                            self.save_start_of(i);
                        }
                        self.lawson_fallback(i, commands[i], n_end + s);
                        self.transition(i, n_end + s);
                    }
                    if self.faults.phase[i] != before {
                        self.lawson.as_mut().expect("Lawson lanes").ring_until[i] = rings_from;
                    }
                }
                continue;
            }
            let due = !self.faults.quiet(i, n_end);
            let inside = due && self.faults.inside(i, t0, t1);
            let redo = law.redo[i] || crossed || inside;
            if redo {
                self.lawson_fallback(i, commands[i], n_end);
            }
            if redo || due {
                self.transition(i, n_end);
                if self.faults.phase[i] != before {
                    self.lawson.as_mut().expect("Lawson lanes").ring_until[i] = rings_from;
                }
            }
        }
        self.faults.rescan();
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
        let first = (n_end - 1) * u64::from(FINE_STEPS);
        for j in 0..u64::from(FINE_STEPS) {
            let n = first + j;
            let step = Substep {
                t0: n as f64 * hf,
                h: hf,
                x_c,
                prefilter: self.prefilter[i],
                decay_half: fine_half,
                decay_full: fine_full,
            };
            self.eventful_of(i, &step, &mut z, &mut x_r);
            if self.faults.settle(i, (n + 1) as f64 * hf, hf, z[0]) {
                z[1] = 0.0;
            }
        }
        [self.x[i], self.v[i], self.p[i], self.w[i]] = z;
        self.x_r[i] = x_r;
    }
}

/// [`FullLanes::lawson_events`] as a kernel compiled per instruction set.
struct LawsonEvents<'a, const L: usize> {
    lanes: &'a mut FullLanes<L>,
    commands: &'a [f64; L],
    n_end: u64,
    quiet: bool,
}

impl<const L: usize> Kernel for LawsonEvents<'_, L> {
    type Output = ();

    #[inline(always)]
    fn run(self, _: Here) {
        (self.lanes).lawson_events_body(self.commands, self.n_end, self.quiet);
    }
}
