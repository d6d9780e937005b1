//! Cost of the Lawson (integrating-factor) RK4 of `lawson.rs` in SIMD lanes, before anyone
//! integrates it: 16 runs advanced together at 2 Lawson steps per sample, each lane gathering
//! its own entry of its own run's table over `c = 1/C_H` at every step.
//!
//! `cargo run --release -p eha-plant --example lawson_lanes [repetitions]` (default 7)
//!
//! The step is the prototype's, operation for operation (plain multiplies and adds, no FMA
//! contraction, nalgebra's column order for the matrix-vector products), for the free plant:
//! the runs are `bench_like_runs()` with their faults removed (a force would only change the
//! constant term; friction and jams need a second table and events, left out here). A step
//! over which `sgn(v)` changes is redone, in a cold per-lane path, with classical RK4 at
//! `T_s / 32` as the prototype's full scheme does (`fallback`), or not (`plain`); the number
//! of such steps is reported.
//!
//! The table of a lane is `N` points (`c_k`, `e^{L h/2}`, `e^{L h}`, `q_c`, `q_0`, `q_1`:
//! 45 numbers, padded to 48) in one of three layouts:
//! - `field-major`, `[field][point][lane]`: all lanes at the same point read contiguous
//!   memory, but 16 lanes at different points touch 45 x 16 cache lines, and the fields are
//!   `N x 16 x 8` bytes apart (8 or 16 KiB: the same L1 set);
//! - `point-major`, `[lane][point][field]`: a lane's point is 6 contiguous cache lines;
//! - `cached`: point-major, plus each lane's current point copied into a `[field][lane]`
//!   block (6 KiB) that the step reads with plain vector loads; a first pass over the lanes
//!   finds every lane's point and copies only those that changed, at the few steps where
//!   some lane's did.
//!
//! The `entry 0` variants read point 0 for every lane whatever its `c` (field-major: plain
//! vector loads, but from 45 lines of one L1 set): the step without its gathers (its results
//! are wrong, the arithmetic is the same). On AVX-512 the gathered layouts compile to 45
//! `vgatherqpd` per 8 lanes and step; on AVX2 LLVM emits no gather instruction (it takes
//! them as slow without `-C target-cpu`) but scalar loads and inserts.
//!
//! Measured (`cargo run --release -p eha-plant --example lawson_lanes 15`, 2-core AVX-512 KVM
//! guest, noisy; ns per run and sample, medians of 15 interleaved, 16 lanes, fault-free):
//!
//! | case                                    | AVX-512 | AVX2  |
//! |-----------------------------------------|---------|-------|
//! | Lawson 2/sample, table 64, field-major  | 48      | 63    |
//! | Lawson 2/sample, table 128, field-major | 53      | 66    |
//! | Lawson 2/sample, table 64, point-major  | 33      | 44    |
//! | Lawson 2/sample, table 128, point-major | 33      | 44    |
//! | Lawson 2/sample, table 64, cached       | 22.5    | 28.6  |
//! | Lawson 2/sample, table 128, cached      | 22.5    | 28.6  |
//! | the same with the flip fallback         | +0.3-1  | +0.2-1|
//! | entry 0 (no gather), field-major        | 20      | 30    |
//! | `FullLanes::<16>` RK4, 4 substeps       | 14.7    | 24-33 |
//! | `FullLanes::<16>` RK4, 16 substeps      | 57      | 96-134|
//!
//! Setup: one run's table 45 us at 64 points, 90 us at 128 (scalar nalgebra), against
//! 0.9 ms for the run's 40 s in the lanes. Some lane's point changes at 2.3% of the steps
//! (table 64) or 4.7% (table 128) over 16 lanes. The lanes are bit for bit the scalar
//! prototype (both layouts, both instruction sets, flip counts too); with the flip fallback
//! every run meets the accuracy requirement against RK4 at 128 (worst max|dp|/peak 7.2e-5 at
//! table 64, 2.8e-5 at 128; max|dx| 3.0e-10 m), without it two runs miss the pressure
//! tolerance at table 64 (1.7e-4, 1.9e-4) and one at 128 (1.2e-4).

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]

use std::hint::black_box;
use std::time::Instant;

use eha_plant::reference_runs::{Errors, Trajectory, bench_like_runs, errors, trajectory};
use eha_plant::{
    Effect, FullCoefficients, FullLanes, FullPlant, Integrator, Isa, LaneRun, Plant, Prefilter,
    SquareWave,
};
use nalgebra::{SMatrix, SVector};

type M4 = SMatrix<f64, 4, 4>;
type V4 = SVector<f64, 4>;

const LANES: usize = 16;
const SAMPLES: usize = 40_000;
const T_S: f64 = 1e-3;
const SUBSTEPS: u32 = 2;
/// Fine RK4 steps over a step where `sgn(v)` flips (`T_s / 32`, as the prototype's).
const FLIP_RK4: u32 = 32 / SUBSTEPS;
/// The table spans `c(0)..c(X_MAX)` (the prototype's).
const X_MAX: f64 = 0.23;
/// Numbers per table point (45 used).
const STRIDE: usize = 48;
const F_C: usize = 0;
const F_EH: usize = 1;
const F_E: usize = 17;
const F_QC: usize = 33;
const F_Q0: usize = 37;
const F_Q1: usize = 41;

/// Table layouts.
const FIELD_MAJOR: u8 = 0;
const POINT_MAJOR: u8 = 1;
/// Point-major, each lane's current point copied into a `[field][lane]` block and copied
/// again only at the steps where some lane's point changes.
const CACHED: u8 = 2;

// ---------------------------------------------------------------------------------------
// The scalar prototype (lawson.rs), free plant only.

#[inline(always)]
fn inv_capacity(two_a_b: f64, a_sq: f64, s: f64, x: f64) -> f64 {
    let sx = s * x;
    two_a_b / (a_sq - sx * sx)
}

fn linear(co: &FullCoefficients, c: f64, damping: f64) -> M4 {
    let mut a = M4::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 1)] = damping;
    a[(1, 2)] = co.s_over_m;
    a[(2, 1)] = -c * co.s;
    a[(3, 1)] = co.w_v;
    a[(2, 2)] = -c * co.k_l;
    a[(2, 3)] = c * co.d;
    a[(3, 0)] = -co.w_xr;
    a[(3, 2)] = co.w_p;
    a[(3, 3)] = co.w_w;
    a
}

/// One table point of the free plant.
#[derive(Clone, Copy)]
struct Point {
    c: f64,
    q_c: V4,
    q_0: V4,
    q_1: V4,
    half: M4,
    full: M4,
}

impl Point {
    fn new(co: &FullCoefficients, tau: f64, c: f64, h: f64) -> Self {
        let (damping, _) = co.effect_terms(&Effect::NONE);
        let e_w = V4::new(0.0, 0.0, 0.0, co.w_xr);
        let l = linear(co, c, damping);
        let inv = l.try_inverse().expect("invertible");
        let inv1 = (l + M4::identity() / tau)
            .try_inverse()
            .expect("invertible");
        let half = (l * (0.5 * h)).exp();
        Self {
            c,
            q_c: -(inv * V4::new(0.0, 1.0, 0.0, 0.0)),
            q_0: -(inv * e_w),
            q_1: -(inv1 * e_w),
            half,
            full: half * half,
        }
    }
}

/// A run's free table over `c`, `n` points uniform in `c`.
struct Table {
    c0: f64,
    inv_dc: f64,
    points: Vec<Point>,
}

impl Table {
    fn new(co: &FullCoefficients, tau: f64, n: usize, h: f64) -> Self {
        let (c0, c1) = (
            inv_capacity(co.two_a_b, co.a_sq, co.s, 0.0),
            inv_capacity(co.two_a_b, co.a_sq, co.s, X_MAX),
        );
        let dc = (c1 - c0) / (n - 1) as f64;
        Self {
            c0,
            inv_dc: 1.0 / dc,
            points: (0..n)
                .map(|k| Point::new(co, tau, c0 + k as f64 * dc, h))
                .collect(),
        }
    }

    fn nearest(&self, c: f64) -> &Point {
        let k = ((c - self.c0) * self.inv_dc + 0.5).max(0.0) as usize;
        &self.points[k.min(self.points.len() - 1)]
    }
}

#[inline(always)]
fn aero(k_aero_over_m: f64, x: f64, v: f64) -> f64 {
    let kx = k_aero_over_m * x;
    if v > 0.0 {
        kx
    } else if v < 0.0 {
        -kx
    } else {
        0.0
    }
}

fn remainder(co: &FullCoefficients, z: &V4, c_k: f64, load0: f64) -> (f64, f64) {
    let (x, v, p, w) = (z[0], z[1], z[2], z[3]);
    let dc = inv_capacity(co.two_a_b, co.a_sq, co.s, x) - c_k;
    let flow = co.d * w - co.s * v - co.k_l * p;
    (load0 - aero(co.k_aero_over_m, x, v), dc * flow)
}

fn apply2(m: &M4, k: (f64, f64)) -> V4 {
    m.column(1) * k.0 + m.column(2) * k.1
}

/// The prototype's `lawson_step`, free plant.
fn lawson_step(
    co: &FullCoefficients,
    pt: &Point,
    z: &V4,
    (x_r0, x_c): (f64, f64),
    (decay_half, decay_full): (f64, f64),
    constant: f64,
    h: f64,
) -> V4 {
    let load0 = aero(co.k_aero_over_m, z[0], z[1]);
    let base = pt.q_c * (constant - load0) + pt.q_0 * x_c;
    let d = x_r0 - x_c;
    let zp0 = base + pt.q_1 * d;
    let zph = base + pt.q_1 * (d * decay_half);
    let zp1 = base + pt.q_1 * (d * decay_full);
    let c_k = pt.c;
    let y0 = z - zp0;
    let (eh, e) = (&pt.half, &pt.full);
    let k1 = remainder(co, z, c_k, load0);
    let a = eh * y0;
    let y2 = a + apply2(eh, k1) * (0.5 * h);
    let k2 = remainder(co, &(y2 + zph), c_k, load0);
    let mut y3 = a;
    y3[1] += 0.5 * h * k2.0;
    y3[2] += 0.5 * h * k2.1;
    let k3 = remainder(co, &(y3 + zph), c_k, load0);
    let ey = e * y0;
    let y4 = ey + apply2(eh, k3) * h;
    let k4 = remainder(co, &(y4 + zp1), c_k, load0);
    let mut sum = apply2(e, k1) + apply2(eh, (k2.0 + k3.0, k2.1 + k3.1)) * 2.0;
    sum[1] += k4.0;
    sum[2] += k4.1;
    ey + sum * (h / 6.0) + zp1
}

/// Classical RK4 of the full plant over one step of `h`, in `n` steps (the prototype's).
fn rk4(plant: &FullPlant, pf: &Prefilter, z: &V4, x_r: f64, x_c: f64, h: f64, n: u32) -> (V4, f64) {
    let hf = h / f64::from(n);
    let (dh, df) = (pf.decay(0.5 * hf), pf.decay(hf));
    let effect = Effect::NONE;
    let (mut z, mut x_r) = (*z, x_r);
    for _ in 0..n {
        let (xh, x1) = ((x_r - x_c) * dh + x_c, (x_r - x_c) * df + x_c);
        let k1 = plant.derivative(&z, x_r, &effect);
        let k2 = plant.derivative(&(z + k1 * (0.5 * hf)), xh, &effect);
        let k3 = plant.derivative(&(z + k2 * (0.5 * hf)), xh, &effect);
        let k4 = plant.derivative(&(z + k3 * hf), x1, &effect);
        z += (k1 + (k2 + k3) * 2.0 + k4) * (hf / 6.0);
        x_r = x1;
    }
    (z, x_r)
}

/// The scalar prototype's trajectory of a fault-free run, and its count of flip steps.
fn scalar_trajectory(run: &LaneRun, n: usize, fallback: bool) -> (Trajectory, u32) {
    let co = *run.plant.coefficients();
    let h = T_S / f64::from(SUBSTEPS);
    let pf = run.prefilter;
    let table = Table::new(&co, pf.tau_r, n, h);
    let decays = (pf.decay(0.5 * h), pf.decay(h));
    let (_, constant) = co.effect_terms(&Effect::NONE);
    let mut traj = Trajectory {
        x: Vec::with_capacity(SAMPLES),
        p: Vec::with_capacity(SAMPLES),
    };
    let (mut z, mut x_r, mut flips) = (V4::zeros(), 0.0, 0);
    for k in 0..SAMPLES {
        let x_c = run.command.at(k as f64 * T_S);
        for _ in 0..SUBSTEPS {
            let pt = table.nearest(inv_capacity(co.two_a_b, co.a_sq, co.s, z[0]));
            let z1 = lawson_step(&co, pt, &z, (x_r, x_c), decays, constant, h);
            if eha_plant::sgn(z1[1]) != eha_plant::sgn(z[1]) {
                flips += 1;
                if fallback {
                    (z, x_r) = rk4(&run.plant, &pf, &z, x_r, x_c, h, FLIP_RK4);
                    continue;
                }
            }
            z = z1;
            x_r = (x_r - x_c) * decays.1 + x_c;
        }
        traj.x.push(z[0]);
        traj.p.push(z[2]);
    }
    (traj, flips)
}

// ---------------------------------------------------------------------------------------
// The lanes.

/// `L` fault-free runs advanced together with the Lawson step, a table of `N` points per run
/// in `LAYOUT`; `ENTRY0` reads point 0 for every lane (no gathers, wrong results).
struct LawsonLanes<const L: usize, const N: usize, const LAYOUT: u8, const ENTRY0: bool> {
    tab: Box<[f64]>,
    c0: [f64; L],
    inv_dc: [f64; L],
    // The remainder's coefficients.
    two_a_b: [f64; L],
    a_sq: [f64; L],
    s: [f64; L],
    d: [f64; L],
    k_l: [f64; L],
    k_aero_over_m: [f64; L],
    constant: [f64; L],
    decay_half: [f64; L],
    decay_full: [f64; L],
    command: [SquareWave; L],
    // State.
    x: [f64; L],
    v: [f64; L],
    p: [f64; L],
    w: [f64; L],
    x_r: [f64; L],
    /// Steps over which a lane's `sgn(v)` flipped.
    flips: [u32; L],
    /// `CACHED`: the lanes' current points, field by field, and their indices.
    cur: Box<[[f64; L]; STRIDE]>,
    k_cur: [usize; L],
    /// `CACHED`: steps, and steps at which some lane's point changed.
    steps: u64,
    refills: u64,
    /// Redo those steps with fine RK4.
    fallback: bool,
    runs: Vec<LaneRun>,
    sample: u64,
    h: f64,
    isa: Isa,
}

/// `m y`, summed over the columns in order as nalgebra's matrix-vector product does.
#[inline(always)]
fn mv(m: impl Fn(usize, usize) -> f64, y: [f64; 4]) -> [f64; 4] {
    let mut out = [0.0; 4];
    for r in 0..4 {
        out[r] = m(r, 0) * y[0] + m(r, 1) * y[1] + m(r, 2) * y[2] + m(r, 3) * y[3];
    }
    out
}

/// `m (0, k_v, k_p, 0)`.
#[inline(always)]
fn ap2(m: impl Fn(usize, usize) -> f64, k: (f64, f64)) -> [f64; 4] {
    let mut out = [0.0; 4];
    for r in 0..4 {
        out[r] = m(r, 1) * k.0 + m(r, 2) * k.1;
    }
    out
}

/// Where field `f` of point `k` of lane `i` is.
#[inline(always)]
fn at<const L: usize, const N: usize, const LAYOUT: u8>(i: usize, k: usize, f: usize) -> usize {
    if LAYOUT == FIELD_MAJOR {
        (f * N + k) * L + i
    } else {
        (i * N + k) * STRIDE + f
    }
}

impl<const L: usize, const N: usize, const LAYOUT: u8, const ENTRY0: bool>
    LawsonLanes<L, N, LAYOUT, ENTRY0>
{
    /// Exactly `L` fault-free runs (their tables built here).
    fn new(runs: &[LaneRun], fallback: bool, isa: Isa) -> Self {
        assert_eq!(runs.len(), L);
        assert!(
            runs.iter()
                .all(|r| r.fault.is_none() && r.plant.fits_lanes())
        );
        assert!(isa.runs_here());
        let h = T_S / f64::from(SUBSTEPS);
        let mut tab = vec![0.0; L * N * STRIDE].into_boxed_slice();
        let mut lanes = Self {
            tab: Box::new([]),
            c0: [0.0; L],
            inv_dc: [0.0; L],
            two_a_b: [0.0; L],
            a_sq: [0.0; L],
            s: [0.0; L],
            d: [0.0; L],
            k_l: [0.0; L],
            k_aero_over_m: [0.0; L],
            constant: [0.0; L],
            decay_half: [0.0; L],
            decay_full: [0.0; L],
            command: [SquareWave::default(); L],
            x: [0.0; L],
            v: [0.0; L],
            p: [0.0; L],
            w: [0.0; L],
            x_r: [0.0; L],
            flips: [0; L],
            cur: Box::new([[0.0; L]; STRIDE]),
            k_cur: [usize::MAX; L],
            steps: 0,
            refills: 0,
            fallback,
            runs: runs.to_vec(),
            sample: 0,
            h,
            isa,
        };
        for (i, run) in runs.iter().enumerate() {
            let co = *run.plant.coefficients();
            let pf = run.prefilter;
            let table = Table::new(&co, pf.tau_r, N, h);
            lanes.c0[i] = table.c0;
            lanes.inv_dc[i] = table.inv_dc;
            for (k, pt) in table.points.iter().enumerate() {
                let mut put = |f: usize, value: f64| tab[at::<L, N, LAYOUT>(i, k, f)] = value;
                put(F_C, pt.c);
                for col in 0..4 {
                    for row in 0..4 {
                        put(F_EH + 4 * col + row, pt.half[(row, col)]);
                        put(F_E + 4 * col + row, pt.full[(row, col)]);
                    }
                }
                for r in 0..4 {
                    put(F_QC + r, pt.q_c[r]);
                    put(F_Q0 + r, pt.q_0[r]);
                    put(F_Q1 + r, pt.q_1[r]);
                }
            }
            lanes.two_a_b[i] = co.two_a_b;
            lanes.a_sq[i] = co.a_sq;
            lanes.s[i] = co.s;
            lanes.d[i] = co.d;
            lanes.k_l[i] = co.k_l;
            lanes.k_aero_over_m[i] = co.k_aero_over_m;
            lanes.constant[i] = co.effect_terms(&Effect::NONE).1;
            lanes.decay_half[i] = pf.decay(0.5 * h);
            lanes.decay_full[i] = pf.decay(h);
            lanes.command[i] = run.command;
        }
        lanes.tab = tab;
        lanes
    }

    fn advance(&mut self) {
        match self.isa {
            // SAFETY: `new` only accepts an instruction set the machine runs.
            Isa::Avx512 => unsafe { self.advance_avx512() },
            Isa::Avx2 => unsafe { self.advance_avx2() },
            Isa::Portable => self.advance_body(),
        }
    }

    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    fn advance_avx512(&mut self) {
        self.advance_body();
    }

    #[target_feature(enable = "avx2,fma")]
    fn advance_avx2(&mut self) {
        self.advance_body();
    }

    #[inline(always)]
    fn advance_body(&mut self) {
        let t = self.sample as f64 * T_S;
        let mut x_c = [0.0; L];
        for i in 0..L {
            x_c[i] = self.command[i].at(t);
        }
        for _ in 0..SUBSTEPS {
            let start = (self.x, self.v, self.p, self.w, self.x_r);
            let flipped = self.step(&x_c);
            if flipped {
                self.flip_steps(&x_c, start);
            }
        }
        self.sample += 1;
    }

    /// One Lawson step of every lane (the prototype's arithmetic); some lane's `sgn(v)`
    /// flipped over it.
    #[inline(always)]
    fn step(&mut self, x_cs: &[f64; L]) -> bool {
        let h = self.h;
        let mut flipped = false;
        if LAYOUT == CACHED {
            let mut ks = [0usize; L];
            let mut changed = false;
            for i in 0..L {
                let c = inv_capacity(self.two_a_b[i], self.a_sq[i], self.s[i], self.x[i]);
                ks[i] = self.nearest(i, c);
                changed |= ks[i] != self.k_cur[i];
            }
            self.steps += 1;
            if changed {
                self.refill(&ks);
            }
        }
        for i in 0..L {
            let (x, v, p, w) = (self.x[i], self.v[i], self.p[i], self.w[i]);
            let (two_a_b, a_sq, s) = (self.two_a_b[i], self.a_sq[i], self.s[i]);
            let (d_h, k_l, kam) = (self.d[i], self.k_l[i], self.k_aero_over_m[i]);
            let x_c = x_cs[i];
            let c = inv_capacity(two_a_b, a_sq, s, x);
            let k = if ENTRY0 || LAYOUT == CACHED {
                0
            } else {
                self.nearest(i, c)
            };
            let t = |f: usize| {
                if LAYOUT == CACHED {
                    self.cur[f][i]
                } else {
                    // SAFETY: `k < N` and `f < STRIDE`, so the index is inside the table.
                    unsafe { *self.tab.get_unchecked(at::<L, N, LAYOUT>(i, k, f)) }
                }
            };
            let eh = &|r: usize, col: usize| t(F_EH + 4 * col + r);
            let e = &|r: usize, col: usize| t(F_E + 4 * col + r);
            let c_k = t(F_C);
            let rem = |z: [f64; 4], load0: f64| {
                let dc = inv_capacity(two_a_b, a_sq, s, z[0]) - c_k;
                let flow = d_h * z[3] - s * z[1] - k_l * z[2];
                (load0 - aero(kam, z[0], z[1]), dc * flow)
            };
            let z = [x, v, p, w];
            let load0 = aero(kam, x, v);
            let cst = self.constant[i] - load0;
            let dd = self.x_r[i] - x_c;
            let (ddh, ddf) = (dd * self.decay_half[i], dd * self.decay_full[i]);
            let mut zph = [0.0; 4];
            let mut zp1 = [0.0; 4];
            let mut y0 = [0.0; 4];
            for r in 0..4 {
                let base = t(F_QC + r) * cst + t(F_Q0 + r) * x_c;
                let q1 = t(F_Q1 + r);
                y0[r] = z[r] - (base + q1 * dd);
                zph[r] = base + q1 * ddh;
                zp1[r] = base + q1 * ddf;
            }
            let k1 = rem(z, load0);
            let a = mv(eh, y0);
            let b1 = ap2(eh, k1);
            let mut y2 = [0.0; 4];
            for r in 0..4 {
                y2[r] = a[r] + b1[r] * (0.5 * h) + zph[r];
            }
            let k2 = rem(y2, load0);
            let y3 = [
                a[0] + zph[0],
                a[1] + 0.5 * h * k2.0 + zph[1],
                a[2] + 0.5 * h * k2.1 + zph[2],
                a[3] + zph[3],
            ];
            let k3 = rem(y3, load0);
            let ey = mv(e, y0);
            let b3 = ap2(eh, k3);
            let mut y4 = [0.0; 4];
            for r in 0..4 {
                y4[r] = ey[r] + b3[r] * h + zp1[r];
            }
            let k4 = rem(y4, load0);
            let s1 = ap2(e, k1);
            let s23 = ap2(eh, (k2.0 + k3.0, k2.1 + k3.1));
            let mut z1 = [0.0; 4];
            for r in 0..4 {
                let mut sum = s1[r] + s23[r] * 2.0;
                if r == 1 {
                    sum += k4.0;
                } else if r == 2 {
                    sum += k4.1;
                }
                z1[r] = ey[r] + sum * (h / 6.0) + zp1[r];
            }
            flipped |= eha_plant::sgn(z1[1]) != eha_plant::sgn(v);
            [self.x[i], self.v[i], self.p[i], self.w[i]] = z1;
            self.x_r[i] = (self.x_r[i] - x_c) * self.decay_full[i] + x_c;
        }
        flipped
    }

    /// The prototype's nearest point of lane `i` to `c`, clamped before the conversion.
    #[inline(always)]
    fn nearest(&self, i: usize, c: f64) -> usize {
        let u = ((c - self.c0[i]) * self.inv_dc[i] + 0.5)
            .max(0.0)
            .min((N - 1) as f64);
        u as i32 as usize
    }

    /// `CACHED`: copy the lanes' points `ks` that changed into `cur`.
    #[inline(never)]
    fn refill(&mut self, ks: &[usize; L]) {
        self.refills += 1;
        for i in 0..L {
            if ks[i] != self.k_cur[i] {
                let point = &self.tab[at::<L, N, POINT_MAJOR>(i, ks[i], 0)..][..STRIDE];
                for f in 0..STRIDE {
                    self.cur[f][i] = point[f];
                }
                self.k_cur[i] = ks[i];
            }
        }
    }

    /// Count the lanes whose `sgn(v)` flipped over the step from `start`, and with the
    /// fallback redo it with fine RK4.
    #[cold]
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn flip_steps(
        &mut self,
        x_cs: &[f64; L],
        start: ([f64; L], [f64; L], [f64; L], [f64; L], [f64; L]),
    ) {
        let (x, v, p, w, x_r) = start;
        for i in 0..L {
            if eha_plant::sgn(self.v[i]) == eha_plant::sgn(v[i]) {
                continue;
            }
            self.flips[i] += 1;
            if self.fallback {
                let run = &self.runs[i];
                let z = V4::new(x[i], v[i], p[i], w[i]);
                let (z, xr) = rk4(
                    &run.plant,
                    &run.prefilter,
                    &z,
                    x_r[i],
                    x_cs[i],
                    self.h,
                    FLIP_RK4,
                );
                [self.x[i], self.v[i], self.p[i], self.w[i]] = [z[0], z[1], z[2], z[3]];
                self.x_r[i] = xr;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Measurements.

/// The bench-like runs without their faults, cycled to `LANES`.
fn runs() -> Vec<LaneRun> {
    let base: Vec<LaneRun> = bench_like_runs()
        .into_iter()
        .map(|r| LaneRun {
            fault: None,
            ..r.run
        })
        .collect();
    // Lanes past the ten runs repeat them with another command, so that no two lanes move
    // together (which would flatter the cached layout's refill count).
    (0..LANES)
        .map(|i| {
            let mut run = base[i % base.len()];
            if i >= base.len() {
                run.command.period *= 1.37;
                run.command.amplitude *= 0.83;
            }
            run
        })
        .collect()
}

/// The lanes' trajectories and flip counts.
fn lane_trajectories<const N: usize, const LAYOUT: u8>(
    runs: &[LaneRun],
    fallback: bool,
    isa: Isa,
) -> (Vec<Trajectory>, [u32; LANES], f64) {
    let mut sim = LawsonLanes::<LANES, N, LAYOUT, false>::new(runs, fallback, isa);
    let mut trajs: Vec<Trajectory> = (0..LANES)
        .map(|_| Trajectory {
            x: Vec::with_capacity(SAMPLES),
            p: Vec::with_capacity(SAMPLES),
        })
        .collect();
    for _ in 0..SAMPLES {
        sim.advance();
        for (i, t) in trajs.iter_mut().enumerate() {
            t.x.push(sim.x[i]);
            t.p.push(sim.p[i]);
        }
    }
    let refills = sim.refills as f64 / sim.steps.max(1) as f64;
    (trajs, sim.flips, refills)
}

fn layout_name(layout: u8) -> &'static str {
    match layout {
        FIELD_MAJOR => "field-major",
        POINT_MAJOR => "point-major",
        _ => "cached",
    }
}

/// One timed pass of the Lawson lanes (setup outside the timing): wall time in ns.
fn time_lawson<const N: usize, const LAYOUT: u8, const ENTRY0: bool>(
    runs: &[LaneRun],
    fallback: bool,
    isa: Isa,
) -> f64 {
    let mut sim = LawsonLanes::<LANES, N, LAYOUT, ENTRY0>::new(runs, fallback, isa);
    let start = Instant::now();
    for _ in 0..SAMPLES {
        sim.advance();
    }
    let ns = start.elapsed().as_secs_f64() * 1e9;
    black_box(sim.x);
    ns
}

fn time_rk4(runs: &[LaneRun], substeps: u32, isa: Isa) -> f64 {
    let start = Instant::now();
    let mut sim = FullLanes::<LANES>::with_isa(runs, T_S, Integrator::Rk4 { substeps }, isa);
    for _ in 0..SAMPLES {
        sim.advance();
    }
    let ns = start.elapsed().as_secs_f64() * 1e9;
    black_box(sim.position(0));
    ns
}

fn median(mut t: Vec<f64>) -> (f64, f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0], t[t.len() - 1])
}

fn worst(a: &[Trajectory], b: &[Trajectory]) -> (f64, f64) {
    a.iter().zip(b).fold((0.0f64, 0.0f64), |(dx, dp), (a, b)| {
        let e: Errors = errors(a, b);
        (dx.max(e.dx), dp.max(e.dp))
    })
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let reps: usize = args.first().map_or(7, |s| s.parse().expect("repetitions"));
    let runs = runs();
    let distinct = bench_like_runs().len().min(LANES);
    let names: Vec<&str> = bench_like_runs().iter().map(|r| r.name).collect();
    let isas: Vec<Isa> = [Isa::Avx512, Isa::Avx2]
        .into_iter()
        .filter(|isa| isa.runs_here())
        .collect();

    // Correctness: lanes against the scalar prototype, both against RK4 at 128.
    println!("correctness, {distinct} fault-free runs (faults removed), 2 Lawson steps/sample");
    let fine: Vec<Trajectory> = runs[..distinct]
        .iter()
        .map(|r| trajectory(r, T_S, 128, SAMPLES).expect("stable"))
        .collect();
    for fallback in [false, true] {
        for n in [64usize, 128] {
            let scalar: Vec<(Trajectory, u32)> = runs[..distinct]
                .iter()
                .map(|r| scalar_trajectory(r, n, fallback))
                .collect();
            let scalar_t: Vec<Trajectory> = scalar.iter().map(|s| s.0.clone()).collect();
            for &isa in &isas {
                for layout in [FIELD_MAJOR, POINT_MAJOR, CACHED] {
                    let (lanes, flips, refills) = match (n, layout) {
                        (64, FIELD_MAJOR) => {
                            lane_trajectories::<64, FIELD_MAJOR>(&runs, fallback, isa)
                        }
                        (64, POINT_MAJOR) => {
                            lane_trajectories::<64, POINT_MAJOR>(&runs, fallback, isa)
                        }
                        (64, _) => lane_trajectories::<64, CACHED>(&runs, fallback, isa),
                        (_, FIELD_MAJOR) => {
                            lane_trajectories::<128, FIELD_MAJOR>(&runs, fallback, isa)
                        }
                        (_, POINT_MAJOR) => {
                            lane_trajectories::<128, POINT_MAJOR>(&runs, fallback, isa)
                        }
                        _ => lane_trajectories::<128, CACHED>(&runs, fallback, isa),
                    };
                    let (dx, dp) = worst(&lanes[..distinct], &scalar_t);
                    let same_flips = scalar.iter().zip(&flips).all(|(s, &f)| s.1 == f);
                    let bitwise = lanes[..distinct].iter().zip(&scalar_t).all(|(a, b)| a == b);
                    println!(
                        "  table {n:3} {:8} {isa:?} {:11}: lanes vs scalar max|dx| {dx:.3e} m, \
                         max|dp|/peak {dp:.3e}, bit for bit {bitwise}, same flip counts \
                         {same_flips}{}",
                        if fallback { "fallback" } else { "plain" },
                        layout_name(layout),
                        if layout == CACHED {
                            format!(", refills at {:.1}% of steps", 100.0 * refills)
                        } else {
                            String::new()
                        }
                    );
                }
            }
            println!(
                "  table {n:3} {:8}: against RK4 at 128, run by run (max|dx| m, max|dp|/peak, \
                 flip steps)",
                if fallback { "fallback" } else { "plain" }
            );
            for (j, ((s, flips), f)) in scalar.iter().zip(&fine).enumerate() {
                let e = errors(s, f);
                println!(
                    "    {:40} {:10.3e} {:10.3e} {:5}{}",
                    names[j],
                    e.dx,
                    e.dp,
                    flips,
                    if e.meet_tolerances() { "" } else { "  *" }
                );
            }
        }
    }
    println!();

    // Setup: one run's table.
    let co = *runs[1].plant.coefficients();
    let tau = runs[1].prefilter.tau_r;
    for n in [64usize, 128] {
        let (med, lo, hi) = median(
            (0..reps.max(5))
                .map(|_| {
                    let start = Instant::now();
                    black_box(Table::new(&co, tau, n, T_S / f64::from(SUBSTEPS)));
                    start.elapsed().as_secs_f64() * 1e6
                })
                .collect(),
        );
        println!("setup, one run's table of {n:3}: {med:7.1} us ({lo:.1}-{hi:.1})");
    }
    println!();

    // Speed.
    type Case<'a> = (String, Box<dyn Fn() -> f64 + 'a>);
    let runs = &runs;
    let mut cases: Vec<Case> = Vec::new();
    for &isa in &isas {
        for fallback in [false, true] {
            let fb = if fallback { "fallback" } else { "plain" };
            let name = |n: usize, layout: &str| format!("Lawson {isa:?} table {n:3} {layout} {fb}");
            cases.push((
                name(64, "field-major"),
                Box::new(move || time_lawson::<64, FIELD_MAJOR, false>(runs, fallback, isa)),
            ));
            cases.push((
                name(128, "field-major"),
                Box::new(move || time_lawson::<128, FIELD_MAJOR, false>(runs, fallback, isa)),
            ));
            cases.push((
                name(64, "point-major"),
                Box::new(move || time_lawson::<64, POINT_MAJOR, false>(runs, fallback, isa)),
            ));
            cases.push((
                name(128, "point-major"),
                Box::new(move || time_lawson::<128, POINT_MAJOR, false>(runs, fallback, isa)),
            ));
            cases.push((
                name(64, "cached"),
                Box::new(move || time_lawson::<64, CACHED, false>(runs, fallback, isa)),
            ));
            cases.push((
                name(128, "cached"),
                Box::new(move || time_lawson::<128, CACHED, false>(runs, fallback, isa)),
            ));
        }
        cases.push((
            format!("Lawson {isa:?} entry 0 field-major (no gather)"),
            Box::new(move || time_lawson::<64, FIELD_MAJOR, true>(runs, false, isa)),
        ));
        cases.push((
            format!("Lawson {isa:?} entry 0 point-major"),
            Box::new(move || time_lawson::<64, POINT_MAJOR, true>(runs, false, isa)),
        ));
        for substeps in [4u32, 16] {
            cases.push((
                format!("FullLanes<16> RK4 {isa:?} {substeps:2} substeps"),
                Box::new(move || time_rk4(runs, substeps, isa)),
            ));
        }
    }
    let mut times = vec![Vec::new(); cases.len()];
    for _ in 0..reps {
        for (i, (_, f)) in cases.iter().enumerate() {
            times[i].push(f() / (LANES * SAMPLES) as f64);
        }
    }
    println!(
        "case                                                 ns/run-sample (median of {reps}; min-max)"
    );
    for ((name, _), t) in cases.iter().zip(times) {
        let (med, lo, hi) = median(t);
        println!("{name:52} {med:7.2}  ({lo:.2}-{hi:.2})");
    }
}
