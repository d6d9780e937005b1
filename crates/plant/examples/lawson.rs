//! Prototype: a Lawson (integrating-factor) RK4 built for the full plant's stiff pair, scalar,
//! measured against RK4 at 128 substeps on the bench-like reference runs.
//!
//! `cargo run --release -p eha-plant --example lawson [repetitions]` (default 5)
//!
//! The plant is `z' = A(c(x), effect) z + b(t) + n(z)` with `c = 1/C_H(x)` the only
//! state-dependent coefficient of the linear part. Per run a table over `c`
//! (`Options::table` points from `c(0)` to `c(X_MAX)`, uniform in `c`) holds, for
//! `L = A(c_k, effect)`, the exponentials `e^{L h/2}` and `e^{L h}` (its square) and three
//! vectors that give a particular solution `z_p(t)` of
//! `z' = L z + b(t)` in closed form: `b` is the constant `F_0/F_x` term and `K_P x_r(t)` in
//! `w'`, with `x_r(t) = x_c + (x_r0 - x_c) e^{-t/tau_r}` exactly (command held), so
//! `z_p = q_c (-(F_0 + F_x)/M) + q_0 x_c + q_1 (x_r0 - x_c) e^{-t/tau_r}`,
//! `q_c = -L^{-1} e_v`, `q_0 = -L^{-1} e_w c_r`, `q_1 = -(L + I/tau_r)^{-1} e_w c_r`.
//! Lawson RK4 then integrates `y = z - z_p` with `y' = L y + g(z)`, whose remainder
//! `g = (0, -K_aero x sgn(v)/M, (c(x) - c_k) flow, 0)` is small and smooth: the large
//! forcing (the reference through `K_P`, of order 1e9 in `w'`) is in `z_p`, so the step does
//! not have to integrate `e^{L s} b` by quadrature (plain Lawson would, and it oscillates at
//! the fast pair's frequency, 4-6 rad per millisecond). `c_k` is the table point nearest
//! `c(x)` at each step's start. While jammed (`x` fixed, `v = 0`) `L` acts on `(p, w)` with
//! the `-c_r x` term in `w'`, and `z_p` solves the `(p, w)` block.
//!
//! Fault events are taken from the RK4 reference at 128 substeps (engagement and release
//! instants, as `Phase` reports them); a step with an event inside is split there, with the
//! exponentials of the piece's length computed on the spot (rare: a few per run).
//!
//! Three things the measurements showed were needed (each is an `Options` field, and the
//! summary table compares them):
//! - the aero load frozen at each step's start goes into `b` (so into `z_p`), leaving only
//!   its change in the remainder: with all of it in the remainder, the quadrature against the
//!   fast pair biases the rest state, `v` then chatters about 0 and the rod drifts by up to
//!   2.6e-6 m while resting (the load's Filippov band is `2 K_aero x / k` wide). Always on.
//! - `exact_lock`: a jammed rod has a fixed `c`, so its `L` is built at the lock's own `c`
//!   (one 4x4 exponential, under a microsecond) instead of the table's nearest point.
//! - `flip_rk4`: a step over which `sgn(v)` changes (about one per command step, 5-17 per
//!   run) is redone with classical RK4 at `T_s / 32`: the load's jump inside a 0.5-1 ms step
//!   is otherwise a velocity error of ~1e-6 m/s, which the hydraulic stiffness turns into a
//!   pressure error near 1e-4 of the peak.
//!
//! Linear interpolation of the table in `c` (`interp`) helps at 1 substep and hurts at 2 and
//! 4: the interpolated exponentials and `z_p` are no longer exact for the interpolated `L`.
//! `table = 0` computes the exponentials at every step's own `c`: the scheme's limit.
//!
//! Output: every variant's worst errors over the ten runs, the full scheme run by run, then
//! the costs: per-run setup (the tables) and ns per sample of the scalar loop next to
//! `ClosedLoop` RK4 at 4, 12 and 16 substeps, medians of the repetitions in one process.

use std::hint::black_box;
use std::time::Instant;

use eha_plant::reference_runs::{Errors, NamedRun, Trajectory, bench_like_runs, errors};
use eha_plant::{ClosedLoop, Effect, FaultKind, FullCoefficients, LaneRun, Phase, Plant};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

type M4 = SMatrix<f64, 4, 4>;
type V4 = SVector<f64, 4>;

const SAMPLES: usize = 40_000;
const T_S: f64 = 1e-3;
const REFERENCE: u32 = 128;
/// The table spans `c(0)..c(X_MAX)`; beyond, the last point (larger remainder).
const X_MAX: f64 = 0.23;

/// `1/C_H(x)`, as the plant computes it. (Plain multiply-adds throughout this example: its
/// code is compiled without FMA instructions, where `f64::mul_add` is a library call.)
#[inline(always)]
fn inv_capacity(c: &FullCoefficients, x: f64) -> f64 {
    let sx = c.s * x;
    c.two_a_b / (c.a_sq - sx * sx)
}

/// The linear part `A(c, effect)`: free with the damping `-m_F F_V / M`, or locked.
fn linear(co: &FullCoefficients, c: f64, damping: f64, locked: bool) -> M4 {
    let mut a = M4::zeros();
    if !locked {
        a[(0, 1)] = 1.0;
        a[(1, 1)] = damping;
        a[(1, 2)] = co.s_over_m;
        a[(2, 1)] = -c * co.s;
        a[(3, 1)] = co.w_v;
    }
    a[(2, 2)] = -c * co.k_l;
    a[(2, 3)] = c * co.d;
    a[(3, 0)] = -co.w_xr;
    a[(3, 2)] = co.w_p;
    a[(3, 3)] = co.w_w;
    a
}

/// The exponentials of one table point at one step length.
#[derive(Clone, Copy)]
struct Exps {
    half: M4,
    full: M4,
}

impl Exps {
    /// `e^{L h}` as the square of `e^{L h/2}`: one matrix exponential per point.
    fn new(l: &M4, h: f64) -> Self {
        let half = (l * (0.5 * h)).exp();
        Self {
            half,
            full: half * half,
        }
    }
}

/// One table point: `c_k`, its `L`, the particular solution's vectors and the exponentials.
#[derive(Clone, Copy)]
struct Point {
    c: f64,
    l: M4,
    q_c: V4,
    q_0: V4,
    q_1: V4,
    exps: Exps,
}

impl Point {
    fn new(co: &FullCoefficients, effect: &Effect, tau: f64, c: f64, h: f64) -> Self {
        let (damping, _) = co.effect_terms(effect);
        let e_w = V4::new(0.0, 0.0, 0.0, co.w_xr);
        let l = linear(co, c, damping, effect.locked);
        let (q_c, q_0, q_1) = if effect.locked {
            // The (p, w) block; x and v are constants.
            let b = Matrix2::new(l[(2, 2)], l[(2, 3)], l[(3, 2)], l[(3, 3)]);
            let f = Vector2::new(0.0, co.w_xr);
            let s0 = -(b.try_inverse().expect("invertible") * f);
            let s1 = -((b + Matrix2::identity() / tau)
                .try_inverse()
                .expect("invertible")
                * f);
            (
                V4::zeros(),
                V4::new(0.0, 0.0, s0[0], s0[1]),
                V4::new(0.0, 0.0, s1[0], s1[1]),
            )
        } else {
            let inv = l.try_inverse().expect("invertible");
            let inv1 = (l + M4::identity() / tau)
                .try_inverse()
                .expect("invertible");
            (
                -(inv * V4::new(0.0, 1.0, 0.0, 0.0)),
                -(inv * e_w),
                -(inv1 * e_w),
            )
        };
        Self {
            c,
            l,
            q_c,
            q_0,
            q_1,
            exps: Exps::new(&l, h),
        }
    }
}

/// A table for one effect (free, friction, locked) over `c`.
struct Table {
    c0: f64,
    inv_dc: f64,
    locked: bool,
    points: Vec<Point>,
}

impl Table {
    fn new(co: &FullCoefficients, effect: &Effect, tau: f64, n: usize, h: f64) -> Self {
        // `n = 0` asks for no table (exponentials at every step): a placeholder of 2.
        let n = n.max(2);
        let (c0, c1) = (inv_capacity(co, 0.0), inv_capacity(co, X_MAX));
        let dc = (c1 - c0) / (n - 1) as f64;
        Self {
            c0,
            inv_dc: 1.0 / dc,
            locked: effect.locked,
            points: (0..n)
                .map(|k| Point::new(co, effect, tau, c0 + k as f64 * dc, h))
                .collect(),
        }
    }

    /// A table of the one point `c`: for a jammed rod, whose `c` does not change.
    fn single(co: &FullCoefficients, effect: &Effect, tau: f64, c: f64, h: f64) -> Self {
        Self {
            c0: c,
            inv_dc: 0.0,
            locked: effect.locked,
            points: vec![Point::new(co, effect, tau, c, h)],
        }
    }

    /// The point at `c` interpolated linearly between its two neighbours: `L`, `z_p`'s
    /// vectors and the exponentials (these to second order in the spacing).
    #[inline(always)]
    fn interpolated(&self, c: f64) -> Point {
        let last = self.points.len() - 1;
        let u = ((c - self.c0) * self.inv_dc).clamp(0.0, last as f64);
        let k = (u.floor() as usize).min(last - 1);
        let th = u - k as f64;
        let (a, b) = (&self.points[k], &self.points[k + 1]);
        let lerp_m = |x: &M4, y: &M4| x + (y - x) * th;
        let lerp_v = |x: &V4, y: &V4| x + (y - x) * th;
        Point {
            c: a.c + (b.c - a.c) * th,
            l: lerp_m(&a.l, &b.l),
            q_c: lerp_v(&a.q_c, &b.q_c),
            q_0: lerp_v(&a.q_0, &b.q_0),
            q_1: lerp_v(&a.q_1, &b.q_1),
            exps: Exps {
                half: lerp_m(&a.exps.half, &b.exps.half),
                full: lerp_m(&a.exps.full, &b.exps.full),
            },
        }
    }

    #[inline(always)]
    fn nearest(&self, c: f64) -> &Point {
        // Rounded to nearest (`as` truncates; `round` is a library call on baseline x86-64).
        let k = ((c - self.c0) * self.inv_dc + 0.5).max(0.0) as usize;
        &self.points[k.min(self.points.len() - 1)]
    }
}

/// The aero load's term of `v'` over `-1`, `K_aero x sgn(v) / M`.
#[inline(always)]
fn aero(co: &FullCoefficients, x: f64, v: f64) -> f64 {
    let kx = co.k_aero_over_m * x;
    if v > 0.0 {
        kx
    } else if v < 0.0 {
        -kx
    } else {
        0.0
    }
}

/// The remainder `g(z) = f(z) - L z - b`: the aero load's change since the step's start
/// (`load0`, frozen into `b`) and `(c(x) - c_k) flow`. Only `v'` and `p'` have one.
#[inline(always)]
fn remainder(co: &FullCoefficients, z: &V4, c_k: f64, load0: f64, locked: bool) -> (f64, f64) {
    let (x, v, p, w) = (z[0], z[1], z[2], z[3]);
    let dc = inv_capacity(co, x) - c_k;
    if locked {
        return (0.0, dc * (co.d * w - co.k_l * p));
    }
    let flow = co.d * w - co.s * v - co.k_l * p;
    (load0 - aero(co, x, v), dc * flow)
}

/// `m (0, k_v, k_p, 0)`.
#[inline(always)]
fn apply2(m: &M4, k: (f64, f64)) -> V4 {
    m.column(1) * k.0 + m.column(2) * k.1
}

/// One Lawson RK4 step of length `h` from `z` with the reference `x_r0`, the command `x_c`
/// held, the prefilter's decays over `h/2` and `h`, and the constant `v'` term.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn lawson_step(
    co: &FullCoefficients,
    pt: &Point,
    exps: &Exps,
    locked: bool,
    z: &V4,
    (x_r0, x_c): (f64, f64),
    (decay_half, decay_full): (f64, f64),
    constant: f64,
    h: f64,
) -> V4 {
    // The load frozen at the step's start joins the constant term of `v'`, so that the
    // remainder has no constant part (a constant one would be integrated by quadrature
    // against the fast pair's oscillation: a bias of the rest state, and a spurious drift
    // once `v` chatters about 0).
    let load0 = if locked { 0.0 } else { aero(co, z[0], z[1]) };
    let base = pt.q_c * (constant - load0) + pt.q_0 * x_c;
    let d = x_r0 - x_c;
    let zp0 = base + pt.q_1 * d;
    let zph = base + pt.q_1 * (d * decay_half);
    let zp1 = base + pt.q_1 * (d * decay_full);
    let c_k = pt.c;
    let y0 = z - zp0;
    let (eh, e) = (&exps.half, &exps.full);
    let k1 = remainder(co, z, c_k, load0, locked);
    let a = eh * y0;
    let y2 = a + apply2(eh, k1) * (0.5 * h);
    let k2 = remainder(co, &(y2 + zph), c_k, load0, locked);
    let mut y3 = a;
    y3[1] += 0.5 * h * k2.0;
    y3[2] += 0.5 * h * k2.1;
    let k3 = remainder(co, &(y3 + zph), c_k, load0, locked);
    let ey = e * y0;
    let y4 = ey + apply2(eh, k3) * h;
    let k4 = remainder(co, &(y4 + zp1), c_k, load0, locked);
    let mut sum = apply2(e, k1) + apply2(eh, (k2.0 + k3.0, k2.1 + k3.1)) * 2.0;
    sum[1] += k4.0;
    sum[2] += k4.1;
    let mut z1 = ey + sum * (h / 6.0) + zp1;
    if locked {
        z1[1] = 0.0;
    }
    z1
}

/// A fault's timeline as the reference found it: engagement and release instants (s), the
/// lock position of a jam at a given position, and the effect while engaged.
#[derive(Clone, Copy, Debug)]
struct Timeline {
    engage: f64,
    release: f64,
    lock_at: Option<f64>,
    effect: Effect,
}

fn effect_of(kind: FaultKind) -> Effect {
    match kind {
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
    }
}

/// The reference trajectory (RK4 at `REFERENCE` substeps) and its fault timeline.
fn reference(run: &LaneRun) -> (Trajectory, Option<Timeline>) {
    let (traj, _, timeline) = reference_v(run);
    (traj, timeline)
}

/// [`reference`] with the velocity at every sample.
fn reference_v(run: &LaneRun) -> (Trajectory, Vec<f64>, Option<Timeline>) {
    let mut vel = Vec::with_capacity(SAMPLES);
    let mut sim = ClosedLoop::new(
        run.plant,
        run.command,
        run.prefilter,
        run.fault,
        T_S,
        REFERENCE,
    );
    let mut traj = Trajectory {
        x: Vec::with_capacity(SAMPLES),
        p: Vec::with_capacity(SAMPLES),
    };
    for _ in 0..SAMPLES {
        sim.advance().expect("stable at 128 substeps");
        traj.x.push(sim.position());
        traj.p.push(sim.pressure().expect("full plant"));
        vel.push(sim.velocity());
    }
    let timeline = run.fault.and_then(|f| {
        let (engage, release) = match sim.phase() {
            Phase::Engaged { since, .. } => (since, f64::INFINITY),
            Phase::Released { since, at } => (since, at),
            Phase::Pending | Phase::Missed => return None,
        };
        let lock_at = match f.kind {
            FaultKind::Jam { position, .. } => position,
            _ => None,
        };
        Some(Timeline {
            engage,
            release,
            lock_at,
            effect: effect_of(f.kind),
        })
    });
    (traj, vel, timeline)
}

/// The scheme's options.
#[derive(Clone, Copy, Debug)]
struct Options {
    /// Lawson steps per sample.
    substeps: u32,
    /// Points of each effect's table over `c`.
    table: usize,
    /// While jammed, use the exact `c` of the lock (exponentials computed at the lock) rather
    /// than the table's nearest point.
    exact_lock: bool,
    /// A step over which `sgn(v)` changes is redone with this many classical RK4 steps of the
    /// full plant (0: off).
    flip_rk4: u32,
    /// Interpolate the table linearly in `c` rather than take its nearest point.
    interp: bool,
}

impl Options {
    fn plain(substeps: u32, table: usize) -> Self {
        Self {
            substeps,
            table,
            exact_lock: false,
            flip_rk4: 0,
            interp: false,
        }
    }
}

/// The Lawson loop of one run: its tables.
struct Lawson {
    co: FullCoefficients,
    run: LaneRun,
    free: Table,
    faulty: Option<Table>,
    timeline: Option<Timeline>,
    opts: Options,
    h: f64,
    decays: (f64, f64),
}

/// Events within this fraction of a step of its boundary are taken at the boundary.
const EVENT_TOL: f64 = 1e-6;

/// Counts of the special steps of a run.
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    flips: u32,
    pieces: u32,
}

impl Lawson {
    fn new(run: &LaneRun, timeline: Option<Timeline>, opts: Options) -> Self {
        let co = *run.plant.coefficients();
        let h = T_S / f64::from(opts.substeps);
        let tau = run.prefilter.tau_r;
        let free = Table::new(&co, &Effect::NONE, tau, opts.table, h);
        let faulty = timeline.and_then(|tl| {
            // A force changes only `b`: the free table serves. An exact lock builds its
            // one-point table at the lock.
            (tl.effect.friction != 1.0 || (tl.effect.locked && !opts.exact_lock))
                .then(|| Table::new(&co, &tl.effect, tau, opts.table, h))
        });
        Self {
            co,
            run: *run,
            free,
            faulty,
            timeline,
            opts,
            h,
            decays: (run.prefilter.decay(0.5 * h), run.prefilter.decay(h)),
        }
    }

    fn effect_at(&self, t: f64) -> Effect {
        match self.timeline {
            Some(tl) if t >= tl.engage && t < tl.release => tl.effect,
            _ => Effect::NONE,
        }
    }

    fn table<'a>(&'a self, effect: &Effect, lock: Option<&'a Table>) -> &'a Table {
        if effect.locked && self.opts.exact_lock {
            lock.expect("lock table")
        } else if effect.locked || effect.friction != 1.0 {
            self.faulty.as_ref().expect("fault table")
        } else {
            &self.free
        }
    }

    /// A piece of step of length `len` (exponentials on the spot unless it is a whole step).
    #[inline(always)]
    fn piece(
        &self,
        table: &Table,
        z: &V4,
        x_r: f64,
        x_c: f64,
        effect: &Effect,
        len: f64,
    ) -> (V4, f64) {
        let exact;
        let pt = if self.opts.table == 0 && !(effect.locked && self.opts.exact_lock) {
            // No table: the exponentials at this step's `c` (slow; the limit of the table).
            let tau = self.run.prefilter.tau_r;
            let c = inv_capacity(&self.co, z[0]);
            exact = Point::new(&self.co, effect, tau, c, len);
            &exact
        } else if self.opts.interp && table.points.len() > 1 {
            exact = table.interpolated(inv_capacity(&self.co, z[0]));
            &exact
        } else {
            table.nearest(inv_capacity(&self.co, z[0]))
        };
        let (_, constant) = self.co.effect_terms(effect);
        let constant = if table.locked { 0.0 } else { constant };
        let owned;
        let (exps, decays) = if len == self.h && self.opts.table != 0 {
            (&pt.exps, self.decays)
        } else {
            let pf = self.run.prefilter;
            owned = Exps::new(&pt.l, len);
            (&owned, (pf.decay(0.5 * len), pf.decay(len)))
        };
        let z1 = lawson_step(
            &self.co,
            pt,
            exps,
            table.locked,
            z,
            (x_r, x_c),
            decays,
            constant,
            len,
        );
        (z1, (x_r - x_c) * decays.1 + x_c)
    }

    /// Classical RK4 of the full plant over one whole step, in `n` steps.
    fn rk4(&self, z: &V4, x_r: f64, x_c: f64, effect: &Effect, n: u32) -> (V4, f64) {
        let hf = self.h / f64::from(n);
        let pf = self.run.prefilter;
        let (dh, df) = (pf.decay(0.5 * hf), pf.decay(hf));
        let plant = &self.run.plant;
        let (mut z, mut x_r) = (*z, x_r);
        for _ in 0..n {
            let (xh, x1) = ((x_r - x_c) * dh + x_c, (x_r - x_c) * df + x_c);
            let k1 = plant.derivative(&z, x_r, effect);
            let k2 = plant.derivative(&(z + k1 * (0.5 * hf)), xh, effect);
            let k3 = plant.derivative(&(z + k2 * (0.5 * hf)), xh, effect);
            let k4 = plant.derivative(&(z + k3 * hf), x1, effect);
            z += (k1 + (k2 + k3) * 2.0 + k4) * (hf / 6.0);
            x_r = x1;
        }
        (z, x_r)
    }

    /// Apply the event at `t` if one is due there; a lock with `exact_lock` builds its table.
    fn apply_event(&self, t_event: f64, z: &mut V4, lock: &mut Option<Table>) {
        let Some(tl) = self.timeline else { return };
        if t_event == tl.engage && tl.effect.locked {
            if let Some(x_j) = tl.lock_at {
                z[0] = x_j;
            }
            z[1] = 0.0;
            if self.opts.exact_lock {
                let c = inv_capacity(&self.co, z[0]);
                let tau = self.run.prefilter.tau_r;
                *lock = Some(Table::single(&self.co, &tl.effect, tau, c, self.h));
            }
        }
    }

    fn trajectory(&self) -> Trajectory {
        self.trajectory_v().0
    }

    /// The trajectory, the velocity at every sample, and the special steps.
    fn trajectory_v(&self) -> (Trajectory, Vec<f64>, Counts) {
        let mut vel = Vec::with_capacity(SAMPLES);
        let mut traj = Trajectory {
            x: Vec::with_capacity(SAMPLES),
            p: Vec::with_capacity(SAMPLES),
        };
        let mut counts = Counts::default();
        let (mut z, mut x_r) = (V4::zeros(), 0.0);
        let mut lock: Option<Table> = None;
        let events: Vec<f64> = self
            .timeline
            .map(|tl| vec![tl.engage, tl.release])
            .unwrap_or_default();
        let mut next = 0; // index of the next event not yet applied
        let tol = EVENT_TOL * self.h;
        let substeps = u64::from(self.opts.substeps);
        for k in 0..SAMPLES as u64 {
            let x_c = self.run.command.at(k as f64 * T_S);
            let first = k * substeps;
            for i in 0..substeps {
                let (t0, t1) = ((first + i) as f64 * self.h, (first + i + 1) as f64 * self.h);
                let mut t = t0;
                // Events at the step's start.
                while next < events.len() && events[next] <= t + tol {
                    self.apply_event(events[next], &mut z, &mut lock);
                    next += 1;
                }
                while next < events.len() && events[next] < t1 - tol {
                    let e = events[next];
                    let effect = self.effect_at(0.5 * (t + e));
                    let table = self.table(&effect, lock.as_ref());
                    (z, x_r) = self.piece(table, &z, x_r, x_c, &effect, e - t);
                    self.apply_event(e, &mut z, &mut lock);
                    next += 1;
                    t = e;
                    counts.pieces += 1;
                }
                let effect = self.effect_at(0.5 * (t + t1));
                let table = self.table(&effect, lock.as_ref());
                if t == t0 {
                    // A whole step is exactly `h` (the grid's `t1 - t0` is not, by rounding).
                    let (z1, x_r1) = self.piece(table, &z, x_r, x_c, &effect, self.h);
                    if self.opts.flip_rk4 > 0
                        && !effect.locked
                        && eha_plant::sgn(z1[1]) != eha_plant::sgn(z[1])
                    {
                        (z, x_r) = self.rk4(&z, x_r, x_c, &effect, self.opts.flip_rk4);
                        counts.flips += 1;
                    } else {
                        (z, x_r) = (z1, x_r1);
                    }
                } else {
                    (z, x_r) = self.piece(table, &z, x_r, x_c, &effect, t1 - t);
                    counts.pieces += 1;
                }
                // Events at the step's end are applied at the next step's start (the sample
                // reads the state before a lock's velocity reset, as the reference's does).
                assert!(z.iter().all(|v| v.is_finite()), "diverged");
            }
            traj.x.push(z[0]);
            traj.p.push(z[2]);
            vel.push(z[1]);
        }
        (traj, vel, counts)
    }
}

/// The median of `reps` timings of `f`, in ns per sample.
fn median_ns(reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            black_box(f());
            start.elapsed().as_secs_f64() * 1e9 / SAMPLES as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

/// The full scheme: exact `c` while jammed, fine RK4 over the steps where `sgn(v)` flips
/// (steps of `T_s / 32`).
fn full(substeps: u32, table: usize) -> Options {
    Options {
        substeps,
        table,
        exact_lock: true,
        flip_rk4: 32 / substeps,
        interp: false,
    }
}

/// `--trace RUN SUBSTEPS FROM TO EVERY [plain]`: reference and Lawson (table 32) side by side.
fn trace(args: &[String]) {
    let num = |i: usize| args[i].parse::<f64>().expect("number");
    let runs = bench_like_runs();
    let r = &runs[num(0) as usize];
    let (fine, v_fine, tl) = reference_v(&r.run);
    let opts = if args.get(5).is_some_and(|a| a == "plain") {
        Options::plain(num(1) as u32, 32)
    } else {
        full(num(1) as u32, 32)
    };
    let (law, v_law, counts) = Lawson::new(&r.run, tl, opts).trajectory_v();
    let (from, to, every) = (num(2) as usize, num(3) as usize, num(4) as usize);
    println!("{} {opts:?} {counts:?}", r.name);
    for k in (from..to).step_by(every) {
        println!(
            "{:8.3} x {:.12} dx {:10.3e} v_ref {:10.3e} v_law {:10.3e} dp {:10.3e}",
            (k + 1) as f64 * T_S,
            fine.x[k],
            law.x[k] - fine.x[k],
            v_fine[k],
            v_law[k],
            law.p[k] - fine.p[k]
        );
    }
}

/// Errors of every run under `opts`, printed as a table when `detail`; returns the worst
/// position and pressure errors and whether all runs meet both.
fn measure(
    runs: &[NamedRun],
    refs: &[(Trajectory, Option<Timeline>)],
    opts: Options,
    detail: bool,
) -> (f64, f64, bool) {
    if detail {
        println!("Lawson RK4 {opts:?}, against RK4 at {REFERENCE}");
        println!(
            "{:40} {:>11} {:>8} {:>12} {:>8} {:>6} {:>6}",
            "run", "max|dx| (m)", "at t (s)", "max|dp|/peak", "at t (s)", "flips", "pieces"
        );
    }
    let (mut worst_dx, mut worst_dp, mut all) = (0.0f64, 0.0f64, true);
    for (r, (fine, tl)) in runs.iter().zip(refs) {
        let (traj, _, counts) = Lawson::new(&r.run, *tl, opts).trajectory_v();
        let e: Errors = errors(&traj, fine);
        let time = |k: usize| (k + 1) as f64 * T_S;
        if detail {
            println!(
                "{:40} {:11.3e} {:8.3} {:12.3e} {:8.3} {:6} {:6}{}",
                r.name,
                e.dx,
                time(e.dx_at),
                e.dp,
                time(e.dp_at),
                counts.flips,
                counts.pieces,
                if e.meet_tolerances() { "" } else { "  *" }
            );
        }
        worst_dx = worst_dx.max(e.dx);
        worst_dp = worst_dp.max(e.dp);
        all &= e.meet_tolerances();
    }
    let verdict = if all { "meets both" } else { "* misses" };
    if detail {
        println!("worst: max|dx| = {worst_dx:.3e} m, max|dp|/peak = {worst_dp:.3e}: {verdict}\n");
    }
    (worst_dx, worst_dp, all)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "--trace") {
        return trace(&args[1..]);
    }
    let reps: usize = args.first().map_or(5, |s| s.parse().expect("repetitions"));
    let runs: Vec<NamedRun> = bench_like_runs();
    let refs: Vec<_> = runs.iter().map(|r| reference(&r.run)).collect();
    for (r, (_, tl)) in runs.iter().zip(&refs) {
        if let Some(tl) = tl {
            println!(
                "{:40} engages {:.9} s, releases {:.9} s",
                r.name, tl.engage, tl.release
            );
        }
    }
    println!();

    // Worst over the runs of every variant, then the full scheme run by run.
    println!(
        "{:>8} {:>5} {:>6} {:>5} {:>6} {:>11} {:>12}",
        "substeps", "table", "exact", "flip", "interp", "max|dx| (m)", "max|dp|/peak"
    );
    for &substeps in &[1u32, 2, 4] {
        for &table in &[16usize, 32, 64, 128, 0] {
            let variants = [
                Options::plain(substeps, table),
                Options {
                    exact_lock: true,
                    ..Options::plain(substeps, table)
                },
                full(substeps, table),
                Options {
                    interp: true,
                    ..full(substeps, table)
                },
            ];
            for opts in variants {
                let (dx, dp, all) = measure(&runs, &refs, opts, false);
                println!(
                    "{:8} {:5} {:>6} {:5} {:>6} {:11.3e} {:12.3e}{}",
                    substeps,
                    table,
                    opts.exact_lock,
                    opts.flip_rk4,
                    opts.interp,
                    dx,
                    dp,
                    if all { "" } else { "  *" }
                );
            }
        }
    }
    println!();
    for &substeps in &[1u32, 2, 4] {
        for &table in &[16usize, 32, 64] {
            measure(&runs, &refs, full(substeps, table), true);
        }
    }
    measure(&runs, &refs, full(2, 128), true);

    // Costs.
    let pick = [1usize, 8]; // a fault-free run and a jam
    for &i in &pick {
        let (r, (_, tl)) = (&runs[i], &refs[i]);
        println!("costs on \"{}\" ({reps} reps, median)", r.name);
        for &table in &[16usize, 32, 64, 128] {
            let mut t: Vec<f64> = (0..reps.max(5))
                .map(|_| {
                    let start = Instant::now();
                    black_box(Lawson::new(&r.run, *tl, full(2, table)));
                    start.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            t.sort_by(f64::total_cmp);
            println!(
                "  setup, table of {table:3} ({} effect table(s)): {:8.1} us",
                if tl.is_some_and(|tl| tl.effect.friction != 1.0) {
                    2
                } else {
                    1
                },
                t[t.len() / 2]
            );
        }
        let co = *r.run.plant.coefficients();
        let mut t: Vec<f64> = (0..reps.max(5))
            .map(|_| {
                let start = Instant::now();
                let effect = Effect {
                    locked: true,
                    ..Effect::NONE
                };
                black_box(Table::single(&co, &effect, 0.3, co.two_a_b / co.a_sq, 5e-4));
                start.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!(
            "  one-point lock table (at each jam): {:8.1} us",
            t[t.len() / 2]
        );
        let configs = [
            Options::plain(1, 32),
            full(1, 32),
            Options::plain(2, 64),
            full(2, 64),
            full(2, 128),
            full(4, 16),
            full(4, 64),
        ];
        for opts in configs {
            let sim = Lawson::new(&r.run, *tl, opts);
            let ns = median_ns(reps, || sim.trajectory().x[SAMPLES - 1]);
            println!(
                "  Lawson RK4, {} substep(s), table {:3}, exact lock {:5}, flip fallback {:2}: \
                 {ns:6.1} ns/sample",
                opts.substeps, opts.table, opts.exact_lock, opts.flip_rk4
            );
        }
        for &substeps in &[4u32, 12, 16] {
            let ns = median_ns(reps, || {
                let run = &r.run;
                let mut sim = ClosedLoop::new(
                    run.plant,
                    run.command,
                    run.prefilter,
                    run.fault,
                    T_S,
                    substeps,
                );
                for _ in 0..SAMPLES {
                    sim.advance().expect("stable");
                }
                sim.position()
            });
            println!("  ClosedLoop RK4, {substeps:2} substeps: {ns:6.1} ns/sample");
        }
        println!();
    }
}
