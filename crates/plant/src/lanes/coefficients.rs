//! The lanes' plants: their coefficients field by field ([`Coefficients`]), and one lane's
//! derivative ([`LaneRates`]) and dynamics ([`LaneModel`]) for the scalar kernels.

use crate::events::Dynamics;
use crate::fault::Effect;
use crate::model::{FullCoefficients, FullPlant, Plant, load};
use crate::rk4::Rates;

/// One lane's derivative under its fault effect, with the load's version `LOAD` (as in
/// [`FullCoefficients::aero`]).
pub(super) struct LaneRates<const LOAD: u8> {
    pub(super) coef: FullCoefficients,
    pub(super) locked: bool,
    pub(super) terms: (f64, f64),
}

impl<const LOAD: u8> Rates<4> for LaneRates<LOAD> {
    #[inline(always)]
    fn at(&self, z: [f64; 4], x_r: f64) -> [f64; 4] {
        self.coef
            .rates::<LOAD>((z[0], z[1], z[2], z[3]), x_r, self.locked, self.terms)
    }

    #[inline(always)]
    fn rests(&self, z: [f64; 4], _x_r: f64) -> bool {
        self.coef.holds_at_rest::<LOAD>(z[0], z[2], self.terms.1)
    }
}

/// One lane's plant as the [`Dynamics`] of [`eventful_substep`].
pub(super) struct LaneModel(pub(super) FullCoefficients);

impl Dynamics<4> for LaneModel {
    #[inline(always)]
    fn under<'a>(&'a self, effect: &'a Effect) -> impl Rates<4> + 'a {
        // The general form: out of the hot loops, and the same bits for the paper's load.
        LaneRates::<{ load::ALL }> {
            coef: self.0,
            locked: effect.locked,
            terms: self.0.effect_terms(effect),
        }
    }
}

/// The coefficients of `L` plants, field by field.
#[derive(Clone, Copy, Debug)]
pub(super) struct Coefficients<const L: usize> {
    pub(super) w_xr: [f64; L],
    pub(super) w_v: [f64; L],
    pub(super) w_w: [f64; L],
    pub(super) w_p: [f64; L],
    pub(super) s_over_m: [f64; L],
    pub(super) inv_m: [f64; L],
    pub(super) k_aero_over_m: [f64; L],
    pub(super) alpha: [f64; L],
    pub(super) inv_v_s: [f64; L],
    pub(super) restoring: [bool; L],
    pub(super) f_0: [f64; L],
    pub(super) f_v: [f64; L],
    pub(super) s: [f64; L],
    pub(super) d: [f64; L],
    pub(super) k_l: [f64; L],
    pub(super) a_sq: [f64; L],
    pub(super) two_a_b: [f64; L],
    pub(super) half_stroke: [f64; L],
    /// The Lawson tables carry eq. 19's tangent ([`FullPlant::lawson_tangent`]).
    pub(super) tangent: [bool; L],
}

impl<const L: usize> Coefficients<L> {
    pub(super) fn splat(plant: &FullPlant) -> Self {
        let c = plant.coefficients();
        Self {
            w_xr: [c.w_xr; L],
            w_v: [c.w_v; L],
            w_w: [c.w_w; L],
            w_p: [c.w_p; L],
            s_over_m: [c.s_over_m; L],
            inv_m: [c.inv_m; L],
            k_aero_over_m: [c.k_aero_over_m; L],
            alpha: [c.alpha; L],
            inv_v_s: [c.inv_v_s; L],
            restoring: [c.restoring; L],
            f_0: [c.f_0; L],
            f_v: [c.f_v; L],
            s: [c.s; L],
            d: [c.d; L],
            k_l: [c.k_l; L],
            a_sq: [c.a_sq; L],
            two_a_b: [c.two_a_b; L],
            half_stroke: [plant.half_stroke(); L],
            tangent: [plant.lawson_tangent(); L],
        }
    }

    pub(super) fn set(&mut self, i: usize, plant: &FullPlant) {
        let c = plant.coefficients();
        self.w_xr[i] = c.w_xr;
        self.w_v[i] = c.w_v;
        self.w_w[i] = c.w_w;
        self.w_p[i] = c.w_p;
        self.s_over_m[i] = c.s_over_m;
        self.inv_m[i] = c.inv_m;
        self.k_aero_over_m[i] = c.k_aero_over_m;
        self.alpha[i] = c.alpha;
        self.inv_v_s[i] = c.inv_v_s;
        self.restoring[i] = c.restoring;
        self.f_0[i] = c.f_0;
        self.f_v[i] = c.f_v;
        self.s[i] = c.s;
        self.d[i] = c.d;
        self.k_l[i] = c.k_l;
        self.a_sq[i] = c.a_sq;
        self.two_a_b[i] = c.two_a_b;
        self.half_stroke[i] = plant.half_stroke();
        self.tangent[i] = plant.lawson_tangent();
    }

    #[inline(always)]
    pub(super) fn get(&self, i: usize) -> FullCoefficients {
        FullCoefficients {
            w_xr: self.w_xr[i],
            w_v: self.w_v[i],
            w_w: self.w_w[i],
            w_p: self.w_p[i],
            s_over_m: self.s_over_m[i],
            inv_m: self.inv_m[i],
            k_aero_over_m: self.k_aero_over_m[i],
            alpha: self.alpha[i],
            inv_v_s: self.inv_v_s[i],
            restoring: self.restoring[i],
            f_0: self.f_0[i],
            f_v: self.f_v[i],
            s: self.s[i],
            d: self.d[i],
            k_l: self.k_l[i],
            a_sq: self.a_sq[i],
            two_a_b: self.two_a_b[i],
        }
    }
}
