//! The two truth plants: the full nonlinear model (eq. 16) and the reduced closed loop (eq. 18).
//!
//! State convention shared by both: `z[0]` is the rod position `x` (m, from mid-stroke) and
//! `z[1]` the rod velocity `v` (m/s); the full plant adds `z[2]` the chamber pressure
//! difference `p` (Pa) and `z[3]` the motor speed `w` (rad/s).

use nalgebra::SVector;

use crate::fault::Effect;
use crate::params::{AeroLoad, LoadForm, Params, holds_at_rest};

/// State of the full plant `(x, v, p, w)`.
pub type FullState = SVector<f64, 4>;
/// State of the reduced plant `(x, v)`.
pub type ReducedState = SVector<f64, 2>;

/// A truth plant under PD position control: fills the state derivative from the state, the
/// reference position `x_r` (m) and the fault effect. The controller is inside, because the
/// reduced model folds it into its coefficients.
pub trait Plant<const N: usize> {
    /// The state derivative `z'`.
    fn derivative(&self, z: &SVector<f64, N>, x_r: f64, effect: &Effect) -> SVector<f64, N>;

    /// Chamber pressure difference in Pa, where the plant models it.
    fn pressure(&self, _z: &SVector<f64, N>) -> Option<f64> {
        None
    }

    /// Half the stroke, m: a state with `|x|` beyond it has left the actuator.
    fn half_stroke(&self) -> f64;

    /// The load's direction-dependent part at `z` as an acceleration opposing the motion
    /// ([`AeroLoad::stiction`] over the mass): a rod at rest stays there while it outweighs
    /// the other forces ([`crate::params::holds_at_rest`]). Zero for a load without a jump.
    fn stiction(&self, _z: &SVector<f64, N>) -> f64 {
        0.0
    }
}

/// The full nonlinear plant of paper eq. 16 with its PD controller, motor inductance neglected.
///
/// Build it with [`FullPlant::new`]: it keeps the coefficients of its derivative, computed
/// once from `params` and `load`, so changing those fields afterwards does not change the
/// plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullPlant {
    pub params: Params,
    pub load: AeroLoad,
    coef: FullCoefficients,
}

impl FullPlant {
    pub fn new(params: Params, load: AeroLoad) -> Self {
        Self {
            params,
            load,
            coef: FullCoefficients::new(&params, &load),
        }
    }

    /// The derivative's coefficients.
    pub fn coefficients(&self) -> &FullCoefficients {
        &self.coef
    }

    /// [`crate::FullLanes`] with RK4 takes this plant: every load (both forms, any `alpha`,
    /// exact or smoothed sign), each lane giving [`crate::ClosedLoop`]'s results bit for bit.
    /// The lanes need a load whose numbers are finite and an exponent above zero (a
    /// campaign's ranges ensure both).
    pub fn fits_lanes(&self) -> bool {
        let l = &self.load;
        l.k_aero.is_finite() && l.f_0.is_finite() && l.alpha.is_finite() && l.alpha > 0.0
    }

    /// Lawson RK4 ([`crate::Integrator::Lawson`], sample period `t_s`) integrates this plant
    /// to the accuracy requirement: the plant [fits the lanes](Self::fits_lanes) and its load
    /// is eq. 19 with the exact sign (sign changes and sticking go to the fallback), the
    /// restoring form, or eq. 19 with a smoothing velocity `v_s` that is not stiff at `t_s`:
    /// `K_aero (L/2)^alpha T_s / (M v_s)`, the load's damping rate near `v = 0` at the stroke's
    /// end times the step, at most [`LAWSON_SMOOTH_STIFFNESS`]. The Lawson step treats the
    /// load explicitly: a smaller `v_s` makes it a stiff damping the step does not resolve
    /// (`docs/engine.md`, "Loads in the lanes"); use RK4 there. And the load the remainder
    /// carries, `K_aero (L/2)^alpha` at the stroke's end, at most [`LAWSON_REMAINDER_FORCE`],
    /// except where `alpha = 1` and the linear part carries the load whole: the restoring form,
    /// and eq. 19 with the exact sign past that size ([`FullPlant::lawson_tangent`]). A
    /// hinge-sized load in the remainder (eq. 19 before its tangent went into the linear part,
    /// or either form's departure from its tangent with `alpha != 1`) is more than its
    /// quadrature through the fast pair's ringing resolves (measured: margins 0.2-0.8 on 40 s
    /// runs with 1e4-5e4 N/m).
    pub fn fits_lawson(&self, t_s: f64) -> bool {
        let l = &self.load;
        let reach = self.load_reach();
        let smooth = l.form == LoadForm::Eq19 && l.v_s > 0.0;
        let stiffness = reach * t_s / (self.params.m * l.v_s);
        let linear = (l.form == LoadForm::Restoring && l.alpha == 1.0) || self.lawson_tangent();
        self.fits_lanes()
            && (!smooth || stiffness <= LAWSON_SMOOTH_STIFFNESS)
            && (linear || reach <= LAWSON_REMAINDER_FORCE)
    }

    /// The load's size at the stroke's end beside `F_0`, `|K_aero| (L/2)^alpha` (N).
    fn load_reach(&self) -> f64 {
        self.load.k_aero.abs() * self.load.magnitude(self.half_stroke())
    }

    /// Lawson RK4's linear part carries this eq. 19 load's tangent with the sign of `v`,
    /// `K_aero sgn(v_0)` for a step that starts at `v_0` (a table per sign; a step across
    /// `v = 0` goes to the fallback as before): the load is then linear in the state over
    /// every step the Lawson step takes, and its remainder holds none of it, as with the
    /// restoring form. Only where the load would be too large for the remainder
    /// ([`LAWSON_REMAINDER_FORCE`]), so that smaller loads keep their results bit for bit, and
    /// only with `alpha = 1` and the exact sign, where the tangent is the load.
    pub fn lawson_tangent(&self) -> bool {
        let l = &self.load;
        self.coef.paper() && self.load_reach() > LAWSON_REMAINDER_FORCE && l.k_aero.is_finite()
    }

    /// The load is the paper's, `alpha = 1` with the exact sign in eq. 19, which the lanes
    /// integrate with the derivative's shortest form (`FullCoefficients::rates::<0>`).
    pub fn paper_load(&self) -> bool {
        self.coef.paper()
    }
}

/// The most [`FullPlant::fits_lawson`] takes of a smoothed sign's stiffness
/// `K_aero (L/2)^alpha T_s / (M v_s)`.
pub const LAWSON_SMOOTH_STIFFNESS: f64 = 0.05;

/// The largest load at the stroke's end, `K_aero (L/2)^alpha` in N, that
/// [`FullPlant::fits_lawson`] takes in the Lawson remainder (all loads but those with
/// `alpha = 1` whose tangent the linear part carries: the restoring form, and eq. 19 with the
/// exact sign beyond this size, [`FullPlant::lawson_tangent`]): the paper's load bound
/// `F_0MAX`, 80 times the paper's campaigns' largest (5 N/m at 0.25 m); hinge loads of
/// 1e4-5e4 N/m in the remainder miss the tolerances, and sizes in between were not measured.
pub const LAWSON_REMAINDER_FORCE: f64 = 100.0;

/// Which loads a version of [`FullCoefficients::aero`] (and of the code over it) takes: the
/// flags of its `LOAD` parameter. `0` is the paper's load alone.
pub mod load {
    /// A load other than the paper's: `alpha = 1` with the restoring form or a smoothed sign.
    pub const GENERAL: u8 = 1;
    /// ... and `alpha != 1`.
    pub const POW: u8 = 2;
    /// ... and a smoothed sign.
    pub const TANH: u8 = 4;
    /// Every load.
    pub const ALL: u8 = GENERAL | POW | TANH;
}

/// The full plant's derivative as linear combinations with folded coefficients, written
/// with fused multiply-adds: one division per evaluation (in `1/C_H`) instead of five, and
/// about half the operations of eq. 16 as printed. RK4 chains 16 evaluations per sample, so
/// this is most of a run's arithmetic.
///
/// With the PD law inserted, `J w' = (K_i/R)(K_P (x_r - x) - K_D v - K_emf w) - K_dP S p`
/// is `w' = c_r (x_r - x) + c_v v + c_w w + c_p p`; `M v' = S p - m_F F_V v - F_aero - F_x`
/// with the load's `F_0` folded into the constant term and its other part from
/// [`FullCoefficients::aero`] (with the paper's load, `K_aero x sgn(v)`); and
/// `1/C_H = B/(a + S x) + B/(a - S x) = 2 a B / (a^2 - (S x)^2)` with `a = V_0 + L S / 2`.
/// `f64::mul_add` is one correctly rounded operation on every machine (a fused
/// instruction where there is one, the C library's `fma` elsewhere), so the results do not
/// depend on the machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullCoefficients {
    /// `c_r = (K_i/R) K_P / J`, 1/(m s^2) in rad.
    pub w_xr: f64,
    /// `c_v = -(K_i/R) K_D / J`.
    pub w_v: f64,
    /// `c_w = -(K_i/R) K_emf / J`, 1/s.
    pub w_w: f64,
    /// `c_p = -K_dP S / J`.
    pub w_p: f64,
    /// `S / M`, m^2/kg.
    pub s_over_m: f64,
    /// `1 / M`, 1/kg.
    pub inv_m: f64,
    /// `K_aero / M`, 1/(s^2 m^(alpha - 1)).
    pub k_aero_over_m: f64,
    /// The load's exponent `alpha`.
    pub alpha: f64,
    /// `1 / v_s`, s/m, for eq. 19 with a smoothed sign; zero with the exact sign and for the
    /// restoring form.
    pub inv_v_s: f64,
    /// The load is of the restoring form (no `sgn(v)`).
    pub restoring: bool,
    /// `F_0`, N.
    pub f_0: f64,
    /// `F_V`, N s/m.
    pub f_v: f64,
    /// `S`, m^2.
    pub s: f64,
    /// `D`, m^3/rad.
    pub d: f64,
    /// `K_L`, m^3/(s Pa).
    pub k_l: f64,
    /// `a^2 = (V_0 + L S / 2)^2`, m^6.
    pub a_sq: f64,
    /// `2 a B`, m^3 Pa.
    pub two_a_b: f64,
}

impl FullCoefficients {
    pub fn new(p: &Params, load: &AeroLoad) -> Self {
        let a = p.v_0 + 0.5 * p.l * p.s;
        let (ki_over_r, inv_j, inv_m) = (p.k_i / p.r, 1.0 / p.j, 1.0 / p.m);
        Self {
            w_xr: ki_over_r * p.k_p * inv_j,
            w_v: -(ki_over_r * p.k_d * inv_j),
            w_w: -(ki_over_r * p.k_emf * inv_j),
            w_p: -(p.k_dp * p.s * inv_j),
            s_over_m: p.s * inv_m,
            inv_m,
            k_aero_over_m: load.k_aero * inv_m,
            alpha: load.alpha,
            inv_v_s: if load.form == LoadForm::Eq19 && load.v_s > 0.0 {
                1.0 / load.v_s
            } else {
                0.0
            },
            restoring: load.form == LoadForm::Restoring,
            f_0: load.f_0,
            f_v: p.f_v,
            s: p.s,
            d: p.d,
            k_l: p.k_l,
            a_sq: a * a,
            two_a_b: 2.0 * a * p.b,
        }
    }

    /// The fault's terms of `v'`: the damping `-m_F F_V / M` (1/s) and the constant
    /// `-(F_0 + F_x) / M` (m/s^2).
    #[inline(always)]
    pub fn effect_terms(&self, effect: &Effect) -> (f64, f64) {
        (
            -(effect.friction * self.f_v * self.inv_m),
            -((self.f_0 + effect.load) * self.inv_m),
        )
    }

    /// `(x', p', w')` and the rod's driving acceleration `S p / M - m_F F_V v / M` plus the
    /// constant term, the parts of the derivative that do not depend on the load's form.
    #[inline(always)]
    fn common(&self, (x, v, p, w): (f64, f64, f64, f64), x_r: f64, terms: (f64, f64)) -> [f64; 4] {
        let w_dot = self.w_p.mul_add(
            p,
            self.w_w
                .mul_add(w, self.w_v.mul_add(v, self.w_xr * (x_r - x))),
        );
        let sx = self.s * x;
        let inv_c = self.two_a_b / (-sx).mul_add(sx, self.a_sq);
        let flow = (-self.k_l).mul_add(p, (-self.s).mul_add(v, self.d * w));
        let (damping, constant) = terms;
        let drive = damping.mul_add(v, self.s_over_m.mul_add(p, constant));
        [v, drive, flow * inv_c, w_dot]
    }

    /// The load is the paper's: eq. 19, `alpha = 1`, the exact sign.
    #[inline(always)]
    pub fn paper(&self) -> bool {
        self.alpha == 1.0 && self.exact_sign()
    }

    /// The load jumps with the sign of `v` (eq. 19 with the exact sign): the rod can stick.
    #[inline(always)]
    pub fn exact_sign(&self) -> bool {
        !self.restoring & (self.inv_v_s == 0.0)
    }

    /// The load's part beside `F_0` as a term of `v'` over `-1`,
    /// `K_aero |x|^alpha sgn(x) d(v) / M` with `d(v)` = `sgn(v)`, `tanh(v / v_s)` or 1 (the
    /// restoring form): the one function the scalar derivative, the lanes, the Lawson
    /// remainder and the rest test all call, so that they agree bit for bit. `LOAD` (the
    /// flags of [`load`]) says which loads it must take: `0` the paper's only
    /// ([`FullCoefficients::paper`]), `K_aero x sgn(v) / M` with no exponent or `tanh`
    /// computed; with [`load::GENERAL`] the other forms, with [`load::POW`] `alpha != 1`, with
    /// [`load::TANH`] a smoothed sign. Each version gives the same bits on every load it
    /// takes (`copysign(|x|, x)` is `x`), so a batch of lanes takes the version its loads
    /// need. Selects, no branches: a loop over lanes vectorises it, `pow` and `tanh` included
    /// ([`eha_simd::math`]).
    #[inline(always)]
    pub fn aero<const LOAD: u8>(&self, x: f64, v: f64) -> f64 {
        self.aero_with::<LOAD>(self.magnitude::<LOAD>(x), x, v)
    }

    /// [`FullCoefficients::aero`] with `|x|^alpha` given as `magnitude` (unused by the paper's
    /// load, `LOAD = 0`): the Lawson steps' stages pass one linearised about the step's start
    /// (`lawson.rs`, `Near`); `aero` passes the exact one, so that the two agree bit for bit
    /// where the magnitudes do.
    #[inline(always)]
    pub(crate) fn aero_with<const LOAD: u8>(&self, magnitude: f64, x: f64, v: f64) -> f64 {
        let signed = if LOAD != 0 {
            self.k_aero_over_m * magnitude.copysign(x)
        } else {
            self.k_aero_over_m * x
        };
        let exact = if v > 0.0 {
            signed
        } else if v < 0.0 {
            -signed
        } else {
            0.0
        };
        if LOAD == 0 {
            return exact;
        }
        let direction_dependent = if LOAD & load::TANH != 0 {
            let smooth = signed * eha_simd::math::tanh(v * self.inv_v_s);
            if self.inv_v_s > 0.0 { smooth } else { exact }
        } else {
            exact
        };
        if self.restoring {
            signed
        } else {
            direction_dependent
        }
    }

    /// The stick bound as an acceleration, `K_aero |x|^alpha sgn(x) / M` with the exact sign
    /// ([`AeroLoad::stiction`]), zero for loads without a jump.
    #[inline(always)]
    pub fn bound<const LOAD: u8>(&self, x: f64) -> f64 {
        if LOAD == 0 {
            return self.k_aero_over_m * x;
        }
        let signed = self.k_aero_over_m * self.magnitude::<LOAD>(x).copysign(x);
        if self.exact_sign() { signed } else { 0.0 }
    }

    /// `|x|^alpha`, computed only in the versions that take `alpha != 1` ([`load::POW`]).
    #[inline(always)]
    pub(crate) fn magnitude<const LOAD: u8>(&self, x: f64) -> f64 {
        if LOAD & load::POW == 0 {
            return x.abs();
        }
        let power = eha_simd::math::pow(x.abs(), self.alpha);
        if self.alpha == 1.0 { x.abs() } else { power }
    }

    /// The flags of [`load`] this plant's load needs.
    pub fn load_flags(&self) -> u8 {
        if self.paper() {
            return 0;
        }
        let pow = if self.alpha == 1.0 { 0 } else { load::POW };
        let tanh = if self.inv_v_s > 0.0 { load::TANH } else { 0 };
        load::GENERAL | pow | tanh
    }

    /// A rod at rest at `x` with pressure `p` stays at rest under the constant term
    /// `constant` of `v'` ([`FullCoefficients::effect_terms`]): the stick bound
    /// ([`FullCoefficients::bound`]) outweighs `S p / M + constant`, the derivative's `v'` at
    /// `v = 0` (in magnitude the same number [`FullCoefficients::rates`] gives there, the
    /// exact sign's load being zero at `v = 0`; [`holds_at_rest`]). Never for a load without
    /// a jump.
    #[inline(always)]
    pub fn holds_at_rest<const LOAD: u8>(&self, x: f64, p: f64, constant: f64) -> bool {
        holds_at_rest(self.s_over_m.mul_add(p, constant), self.bound::<LOAD>(x))
    }

    /// The full plant's derivative `(x', v', p', w')` at state `(x, v, p, w)` and reference
    /// `x_r`, the load from [`FullCoefficients::aero`] (`LOAD` as there), the fault entering
    /// as `locked` and its [`FullCoefficients::effect_terms`]. A locked rod must come with
    /// `v = +0`: `x' = v` is then zero and the flow has no term from the rod's motion, with no
    /// select. Written without branches beyond selects so that the lane-batched loop
    /// ([`crate::FullLanes`]) vectorises the very same arithmetic: its results are the scalar
    /// loop's, bit for bit.
    #[inline(always)]
    pub fn rates<const LOAD: u8>(
        &self,
        z: (f64, f64, f64, f64),
        x_r: f64,
        locked: bool,
        terms: (f64, f64),
    ) -> [f64; 4] {
        let [x_dot, drive, p_dot, w_dot] = self.common(z, x_r, terms);
        let load = self.aero::<LOAD>(z.0, z.1);
        let v_dot = if locked { 0.0 } else { drive - load };
        [x_dot, v_dot, p_dot, w_dot]
    }
}

impl Plant<4> for FullPlant {
    // Always inlined: RK4 chains 16 calls per sample and a call per stage costs ~20 % of a
    // run (benches/README.md).
    #[inline(always)]
    fn derivative(&self, z: &FullState, x_r: f64, effect: &Effect) -> FullState {
        // The rod held by a jam does not move, whatever `z[1]` says (the closed loop keeps it
        // at +0 then).
        let (x, v) = (z[0], if effect.locked { 0.0 } else { z[1] });
        let c = &self.coef;
        let state = (x, v, z[2], z[3]);
        let terms = c.effect_terms(effect);
        let dz = match c.load_flags() {
            0 => c.rates::<0>(state, x_r, effect.locked, terms),
            _ => c.rates::<{ load::ALL }>(state, x_r, effect.locked, terms),
        };
        FullState::from(dz)
    }

    fn pressure(&self, z: &FullState) -> Option<f64> {
        Some(z[2])
    }

    fn half_stroke(&self) -> f64 {
        0.5 * self.params.l
    }

    #[inline(always)]
    fn stiction(&self, z: &FullState) -> f64 {
        // As the lanes compute it.
        self.coef.bound::<{ load::ALL }>(z[0])
    }
}

/// The reduced closed loop `M x'' + c x' + k x = k x_r - F_aero + f` of paper eq. 18: fast
/// hydraulic and motor dynamics neglected. It is also the detectors' design model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedPlant {
    pub params: Params,
    pub load: AeroLoad,
    /// Closed-loop damping `c`, N s/m (from `params`).
    pub c: f64,
    /// Closed-loop stiffness `k`, N/m (from `params`).
    pub k: f64,
}

impl ReducedPlant {
    pub fn new(params: Params, load: AeroLoad) -> Self {
        let red = params.reduced();
        Self {
            params,
            load,
            c: red.c,
            k: red.k,
        }
    }

    /// The derivative's coefficients, from the plant's fields as they are now.
    #[inline(always)]
    pub fn coefficients(&self) -> ReducedCoefficients {
        ReducedCoefficients {
            k: self.k,
            c: self.c,
            f_v: self.params.f_v,
            inv_m: 1.0 / self.params.m,
        }
    }
}

/// The reduced loop's derivative, one kernel for the scalar plant ([`ReducedPlant`]) and its
/// lanes ([`crate::ReducedLanes`]):
/// `v' = (k (x_r - x) - c' v - F_aero(x, v) - F_x) / M`, with the fault's damping
/// `c' = c + (m_F - 1) F_V` and extra load `F_x` ([`ReducedCoefficients::effect_terms`]), and
/// the load from [`AeroLoad::force`] (its one definition). Branches only as selects (and the
/// load's own), so that a loop over lanes vectorises the very same arithmetic: a lane's
/// results are the scalar loop's, bit for bit. The force is multiplied by `1/M` rather than
/// divided by `M`: a division's latency on every RK4 stage bounded the lanes' loop, and the
/// product differs from the quotient by at most an ulp of `v'`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReducedCoefficients {
    /// Closed-loop stiffness `k`, N/m.
    pub k: f64,
    /// Closed-loop damping `c`, N s/m.
    pub c: f64,
    /// Viscous friction `F_V`, N s/m (what a friction fault multiplies).
    pub f_v: f64,
    /// `1 / M`, 1/kg.
    pub inv_m: f64,
}

impl ReducedCoefficients {
    /// The fault's terms of the derivative: the damping `c' = c + (m_F - 1) F_V` (N s/m) and
    /// the extra load `F_x` (N).
    #[inline(always)]
    pub fn effect_terms(&self, effect: &Effect) -> (f64, f64) {
        (self.c + (effect.friction - 1.0) * self.f_v, effect.load)
    }

    /// `(x', v')` at `(x, v)` and reference `x_r` under `load`, the fault entering as `locked`
    /// (then both are zero) and its [`ReducedCoefficients::effect_terms`].
    #[inline(always)]
    pub fn rates(
        &self,
        load: &AeroLoad,
        (x, v): (f64, f64),
        x_r: f64,
        locked: bool,
        (c, f_x): (f64, f64),
    ) -> [f64; 2] {
        let force = self.k * (x_r - x) - c * v - load.force(x, v) - f_x;
        let v_dot = force * self.inv_m;
        if locked { [0.0, 0.0] } else { [v, v_dot] }
    }

    /// A rod at rest at `x` with reference `x_r` stays at rest under `load` and the (not
    /// locked) fault's `terms`: the load's direction-dependent part over the mass
    /// ([`AeroLoad::stiction`]) outweighs the derivative's `v'` at `v = 0`
    /// ([`holds_at_rest`]).
    #[inline(always)]
    pub fn holds_at_rest(&self, load: &AeroLoad, x: f64, x_r: f64, terms: (f64, f64)) -> bool {
        let [_, net] = self.rates(load, (x, 0.0), x_r, false, terms);
        holds_at_rest(net, load.stiction(x) * self.inv_m)
    }
}

impl Plant<2> for ReducedPlant {
    // Always inlined: RK4 chains 16 calls per sample and a call per stage costs ~20 % of a
    // run (benches/README.md).
    #[inline(always)]
    fn derivative(&self, z: &ReducedState, x_r: f64, effect: &Effect) -> ReducedState {
        let c = self.coefficients();
        let terms = c.effect_terms(effect);
        ReducedState::from(c.rates(&self.load, (z[0], z[1]), x_r, effect.locked, terms))
    }

    fn half_stroke(&self) -> f64 {
        0.5 * self.params.l
    }

    #[inline(always)]
    fn stiction(&self, z: &ReducedState) -> f64 {
        self.load.stiction(z[0]) * self.coefficients().inv_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Complex, SMatrix};

    /// Jacobian by central differences at `z`: the plants are smooth without the load. Steps
    /// on each state's own scale (m, m/s, Pa, rad/s): a pressure step of 1e-9 Pa next to
    /// `w'` of 1e8 rad/s^2 would be all rounding.
    fn jacobian<const N: usize>(plant: &impl Plant<N>, z: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let scale = [1e-3, 1e-3, 1e4, 10.0];
        let mut jac = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            let h = 1e-6 * z[i].abs().max(scale[i]);
            let (mut hi, mut lo) = (*z, *z);
            hi[i] += h;
            lo[i] -= h;
            let col = (plant.derivative(&hi, 0.0, &Effect::NONE)
                - plant.derivative(&lo, 0.0, &Effect::NONE))
                / (2.0 * h);
            jac.set_column(i, &col);
        }
        jac
    }

    fn sorted_eigenvalues<const N: usize>(a: SMatrix<f64, N, N>) -> Vec<Complex<f64>> {
        let a = nalgebra::DMatrix::from_column_slice(N, N, a.as_slice());
        let mut ev: Vec<_> = a.complex_eigenvalues().iter().copied().collect();
        ev.sort_by(|a, b| b.re.total_cmp(&a.re).then(a.im.total_cmp(&b.im)));
        ev
    }

    #[test]
    fn reduced_poles_match_the_spec() {
        let plant = ReducedPlant::new(Params::default(), AeroLoad::NONE);
        let ev = sorted_eigenvalues(jacobian(&plant, &ReducedState::zeros()));
        // Spec section 2: closed-loop poles near -10.3 and -259 rad/s; cross-check with the
        // characteristic polynomial M s^2 + c s + k.
        let (m, c, k) = (plant.params.m, plant.c, plant.k);
        let disc = (c * c - 4.0 * m * k).sqrt();
        let (slow, fast) = ((-c + disc) / (2.0 * m), (-c - disc) / (2.0 * m));
        assert!((ev[0].re - slow).abs() < 1e-6 * slow.abs() && ev[0].im.abs() < 1e-9);
        assert!((ev[1].re - fast).abs() < 1e-6 * fast.abs() && ev[1].im.abs() < 1e-9);
        assert!((slow + 10.3).abs() < 0.05, "slow pole {slow}");
        assert!((fast + 259.0).abs() < 0.5, "fast pole {fast}");
    }

    #[test]
    fn full_plant_eigenvalues_at_mid_stroke_match_the_spec() {
        let plant = FullPlant::new(Params::default(), AeroLoad::NONE);
        let ev = sorted_eigenvalues(jacobian(&plant, &FullState::zeros()));
        // Spec section 4: -10.3, about -253, and a pair near -430 +- 3830j rad/s.
        assert!(
            (ev[0].re + 10.3).abs() < 0.05 && ev[0].im.abs() < 1e-6,
            "{ev:?}"
        );
        assert!(
            (ev[1].re + 253.0).abs() < 2.0 && ev[1].im.abs() < 1e-6,
            "{ev:?}"
        );
        for pair in &ev[2..] {
            assert!((pair.re + 430.0).abs() < 5.0, "{ev:?}");
            assert!((pair.im.abs() - 3830.0).abs() < 20.0, "{ev:?}");
        }
        assert!(ev[2].im * ev[3].im < 0.0, "a complex-conjugate pair");
    }

    #[test]
    fn fast_pair_speeds_up_towards_the_stroke_ends() {
        let plant = FullPlant::new(Params::default(), AeroLoad::NONE);
        let at = |x: f64| {
            let ev = sorted_eigenvalues(jacobian(&plant, &FullState::new(x, 0.0, 0.0, 0.0)));
            ev[3].norm()
        };
        // Spec section 4 gives 3.8e3 rad/s at mid-stroke rising towards the ends, 5.8e3 at
        // 0.2 m. Measured: 3.85e3 at 0, 4.68e3 at 0.15 m, 5.89e3 at the paper's 0.2 m, 9.2e3
        // at 0.24 m. (An earlier Jacobian with a 1e-9 Pa pressure step gave 7.61e3 at 0.2 m:
        // that step is below the rounding of `w'`, see `jacobian`.)
        let (mid, end) = (at(0.0), at(0.2));
        assert!(
            (mid - 3.85e3).abs() < 50.0,
            "|lambda| = {mid} at mid-stroke"
        );
        assert!((end - 5.89e3).abs() < 50.0, "|lambda| = {end} at 0.2 m");
        assert!(at(0.24) > 1.5 * end, "faster still near the end stop");
        assert!((at(-0.2) - end).abs() < 1e-6 * end, "symmetric");
    }
}
