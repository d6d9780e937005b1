//! Physical parameters of the actuator and its load (spec sections 3-4).

/// Parameters of the electro-hydrostatic actuator and its PD position loop.
///
/// The table in `shared/spec/eha-model.md` section 4 reads straight off this struct:
/// every field documents its unit, default and source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Motor winding resistance `R`, ohm. Default 1.5 (paper).
    pub r: f64,
    /// Motor torque constant `K_i`, N m/A. Default 0.2 (paper).
    pub k_i: f64,
    /// Motor back-EMF constant `K_emf`, V s/rad. Default 4.2e-4 (paper; likely a unit slip
    /// since an ideal motor has `K_emf = K_i`, kept as printed).
    pub k_emf: f64,
    /// Pump displacement `D`, m^3/rad. Default 1.2e-6 / (2 pi) (paper).
    pub d: f64,
    /// Moving mass of rod and surface `M`, kg. Default 100 (paper).
    pub m: f64,
    /// Piston area `S`, m^2. Default 71e-4 (paper).
    pub s: f64,
    /// Viscous friction coefficient `F_V`, N s/m. Default 150 (paper).
    pub f_v: f64,
    /// Pressure-to-torque coefficient `K_dP`, m. Default 0.01 (paper).
    pub k_dp: f64,
    /// Proportional gain of the position loop `K_P`, V/m. Default 20 000 (paper).
    pub k_p: f64,
    /// Derivative gain of the position loop `K_D`, V s/m. Default 2 000 (paper).
    pub k_d: f64,
    /// Motor inductance `L_m`, H. Default 2.3e-3 (paper). Neglected by both plants, as in the
    /// paper: `L_m / R` is small next to the mechanical time constant.
    pub l_m: f64,
    /// Effective bulk modulus `B`, Pa. Default 1.0e9 (**assumed**: fluid with entrained air;
    /// published EHA sets span 0.2-1.7 GPa).
    pub b: f64,
    /// Dead volume of each chamber with its lines `V_0`, m^3. Default 1.0e-4 (**assumed**).
    pub v_0: f64,
    /// Stroke `L`, m; the rod moves in `[-L/2, L/2]` around neutral. Default 0.5 (**assumed**:
    /// the paper's command reaches 0.2 m from neutral).
    pub l: f64,
    /// Effective rotor inertia `J`, kg m^2. Default 1.0e-6 (**assumed**: with the paper's
    /// `K_dP` and PD gains a physically sized rotor makes eq. 16 unstable; see the spec).
    pub j: f64,
    /// Refeeding/leakage coefficient `K_L`, m^3/(s Pa). Default 1.0e-9 (**assumed**, see `j`).
    pub k_l: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            r: 1.5,
            k_i: 0.2,
            k_emf: 4.2e-4,
            d: 1.2e-6 / (2.0 * std::f64::consts::PI),
            m: 100.0,
            s: 71e-4,
            f_v: 150.0,
            k_dp: 0.01,
            k_p: 20_000.0,
            k_d: 2_000.0,
            l_m: 2.3e-3,
            b: 1.0e9,
            v_0: 1.0e-4,
            l: 0.5,
            j: 1.0e-6,
            k_l: 1.0e-9,
        }
    }
}

/// Coefficients of the reduced closed loop `M x'' + c x' + k x = k x_r - F_aero + f`
/// (paper eq. 17-18, with `K_i` where the paper prints `K_f` inside `K_SDP`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reduced {
    /// `g = K_i / (R K_SDP)`, N/V.
    pub g: f64,
    /// `K_SDP = K_dP + K_i K_emf K_L / (R S D)`, m.
    pub k_sdp: f64,
    /// Closed-loop damping `c = F_V + (K_D + K_emf S / D) g`, N s/m.
    pub c: f64,
    /// Closed-loop stiffness `k = K_P g`, N/m.
    pub k: f64,
}

impl Params {
    /// The reduced closed-loop coefficients these parameters give.
    pub fn reduced(&self) -> Reduced {
        let k_sdp = self.k_dp + self.k_i * self.k_emf * self.k_l / (self.r * self.s * self.d);
        let g = self.k_i / (self.r * k_sdp);
        Reduced {
            g,
            k_sdp,
            c: self.f_v + (self.k_d + self.k_emf * self.s / self.d) * g,
            k: self.k_p * g,
        }
    }

    /// Hydraulic capacity `C_H(x)` of the two chambers in series, m^3/Pa, with `x` measured
    /// from mid-stroke (**assumed** origin, see the spec section 1).
    pub fn inverse_capacity(&self, x: f64) -> f64 {
        let half = 0.5 * self.l * self.s;
        self.b / (self.v_0 + half + self.s * x) + self.b / (self.v_0 + half - self.s * x)
    }
}

/// Which formula of the aerodynamic load a campaign simulates (spec section 3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum LoadForm {
    /// The paper's eq. 19 as printed, `K_aero |x|^alpha sgn(x) sgn(v) + F_0`: brakes the rod
    /// both ways where `x > 0` (it can stick there) and helps it both ways where `x < 0`.
    #[default]
    Eq19,
    /// The paper's prose, a load that pulls the surface back to neutral,
    /// `K_aero |x|^alpha sgn(x) + F_0`: no dependence on `v`, so no sticking.
    Restoring,
}

impl LoadForm {
    /// The name campaign files use: `eq19` or `restoring`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Eq19 => "eq19",
            Self::Restoring => "restoring",
        }
    }

    /// The form a campaign file names, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "eq19" => Some(Self::Eq19),
            "restoring" => Some(Self::Restoring),
            _ => None,
        }
    }
}

/// Aerodynamic hinge load on the rod (spec section 3), of the form `form`:
/// `F_aero = K_aero |x|^alpha sgn(x) sgn(v) + F_0` (paper eq. 19, braking motion away from
/// neutral where `x > 0`) or `K_aero |x|^alpha sgn(x) + F_0` (restoring).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AeroLoad {
    /// Load gradient `K_aero`, N/m^alpha. Default 4 (paper simulation value).
    pub k_aero: f64,
    /// Exponent `alpha`, dimensionless. Default 1 (paper simulation value).
    pub alpha: f64,
    /// Constant load `F_0`, N. Default 25 (paper simulation value).
    pub f_0: f64,
    /// Sign smoothing velocity `v_s`, m/s: when positive, `sgn(v)` becomes `tanh(v / v_s)`.
    /// Default 0, the exact sign (spec section 3). The restoring form has no `sgn(v)`.
    pub v_s: f64,
    /// The load's formula. Default [`LoadForm::Eq19`] (the paper's run).
    pub form: LoadForm,
}

impl Default for AeroLoad {
    fn default() -> Self {
        Self {
            k_aero: 4.0,
            alpha: 1.0,
            f_0: 25.0,
            v_s: 0.0,
            form: LoadForm::Eq19,
        }
    }
}

impl AeroLoad {
    /// No load at all: for linearisation and static-gain checks.
    pub const NONE: Self = Self {
        k_aero: 0.0,
        alpha: 1.0,
        f_0: 0.0,
        v_s: 0.0,
        form: LoadForm::Eq19,
    };

    /// The load jumps with the sign of `v`: eq. 19 with the exact sign (`v_s` not above
    /// zero, NaN included), the only load under which a rod can stick.
    #[inline(always)]
    pub fn exact_sign(&self) -> bool {
        self.form == LoadForm::Eq19 && (self.v_s <= 0.0 || self.v_s.is_nan())
    }

    /// `|x|^alpha`: exactly `|x|` for `alpha = 1`, else [`eha_simd::math::pow`] (within 2 ulp
    /// of `powf`, and vectorisable: the lanes compute it with the same function).
    #[inline(always)]
    pub fn magnitude(&self, x: f64) -> f64 {
        if self.alpha == 1.0 {
            x.abs()
        } else {
            eha_simd::math::pow(x.abs(), self.alpha)
        }
    }

    /// The load force in N at rod position `x` (m) and velocity `v` (m/s).
    // Always inlined: the reduced lanes call it per lane and stage, and a call there stops
    // the loop from vectorising (and from folding the paper's form into constants).
    #[inline(always)]
    pub fn force(&self, x: f64, v: f64) -> f64 {
        if self.k_aero == 0.0 {
            return self.f_0;
        }
        let direction = match self.form {
            LoadForm::Restoring => 1.0,
            LoadForm::Eq19 if self.v_s > 0.0 => eha_simd::math::tanh(v / self.v_s),
            LoadForm::Eq19 => sgn(v),
        };
        // `K_aero |x| sgn(x)` is `K_aero x` (rounding is symmetric, and the product by
        // `sgn(x) = +-1` exact): two tests and a select less per stage where `alpha = 1`.
        // Only a zero's sign differs (`x = -0`), which the sum with `F_0` drops but for
        // `F_0 = -0`.
        let signed = if self.alpha == 1.0 {
            x
        } else {
            self.magnitude(x) * sgn(x)
        };
        self.k_aero * signed * direction + self.f_0
    }

    /// The part of the load that flips with the rod's direction, `K_aero |x|^alpha sgn(x)`
    /// (N), taken as opposing the motion: where it is positive (`x > 0`) it brakes the rod
    /// either way like dry friction, and a rod at rest whose other forces it outweighs stays
    /// at rest (the sliding mode of the exact sign; spec section 3, `docs/accuracy.md`, "Rest
    /// under the load"). Zero with a smoothed sign, which has no jump at `v = 0`, and for the
    /// restoring form, which does not depend on `v`.
    #[inline(always)]
    pub fn stiction(&self, x: f64) -> f64 {
        if !self.exact_sign() || self.k_aero == 0.0 {
            return 0.0;
        }
        self.k_aero * self.magnitude(x) * sgn(x)
    }
}

/// A rod at rest stays at rest: the load's direction-dependent part `bound` (an acceleration
/// opposing the motion, [`AeroLoad::stiction`] over the mass) is positive and at least the
/// acceleration `net` of every other force. Then either direction of motion is braked back
/// to rest at once, and the solution of the exact sign's discontinuous equation (in
/// Filippov's sense, the limit of every integrator as its step shrinks) keeps `v = 0`.
#[inline(always)]
pub fn holds_at_rest(net: f64, bound: f64) -> bool {
    (bound > 0.0) & (net.abs() <= bound)
}

/// `sgn` with `sgn(0) = 0`, as the spec requires (`f64::signum(0.0)` is 1).
#[inline(always)]
pub fn sgn(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduced_coefficients_match_the_spec() {
        let red = Params::default().reduced();
        // Spec section 2: k = 265 570 N/m, c = 26 914 N s/m (printed to 5 figures).
        assert!((red.k - 265_570.0).abs() < 1.0, "k = {}", red.k);
        assert!((red.c - 26_914.0).abs() < 1.0, "c = {}", red.c);
    }

    #[test]
    fn aero_load_brakes_motion_away_from_neutral() {
        let load = AeroLoad {
            f_0: 0.0,
            ..AeroLoad::default()
        };
        assert!(load.force(0.1, 0.5) > 0.0, "moving out at x > 0 is braked");
        assert!(load.force(0.1, -0.5) < 0.0, "moving in at x > 0 is helped");
        assert!(
            load.force(-0.1, -0.5) > 0.0,
            "moving out at x < 0 is braked"
        );
        assert!((load.force(0.1, 0.5) - 0.4).abs() < 1e-15);
        assert_eq!(load.force(0.1, 0.0), 0.0, "sgn(0) = 0");
        let smooth = AeroLoad { v_s: 0.01, ..load };
        assert!((smooth.force(0.1, 0.01) - 0.4 * 1.0f64.tanh()).abs() < 1e-15);
    }

    #[test]
    fn restoring_load_pulls_back_to_neutral_whatever_the_motion() {
        let load = AeroLoad {
            f_0: 10.0,
            alpha: 1.1,
            form: LoadForm::Restoring,
            ..AeroLoad::default()
        };
        let push = 4.0 * 0.1f64.powf(1.1);
        for v in [-0.5, 0.0, 0.5] {
            assert!(
                (load.force(0.1, v) - (push + 10.0)).abs() < 1e-13,
                "v = {v}"
            );
            assert!(
                (load.force(-0.1, v) - (10.0 - push)).abs() < 1e-13,
                "v = {v}"
            );
        }
        assert_eq!(load.stiction(0.1), 0.0, "nothing to stick on");
        assert!(!load.exact_sign());
        // eq. 19 at the same point flips with v.
        let eq19 = AeroLoad {
            form: LoadForm::Eq19,
            ..load
        };
        assert!((eq19.force(0.1, -0.5) - (10.0 - push)).abs() < 1e-13);
        assert!((eq19.stiction(0.1) - push).abs() < 1e-13);
        for form in [LoadForm::Eq19, LoadForm::Restoring] {
            assert_eq!(LoadForm::from_name(form.name()), Some(form));
        }
        assert_eq!(LoadForm::from_name("prose"), None);
    }

    #[test]
    fn capacity_is_symmetric_and_stiffens_towards_the_ends() {
        let p = Params::default();
        assert!((p.inverse_capacity(0.1) - p.inverse_capacity(-0.1)).abs() < 1e-3);
        assert!(p.inverse_capacity(0.2) > p.inverse_capacity(0.0));
    }
}
