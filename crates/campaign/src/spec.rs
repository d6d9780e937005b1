//! The campaign file as written: serde reads it into these raw structs, rejecting unknown
//! keys; [`crate::resolve`] then validates it into a [`crate::Campaign`].

use serde::{Deserialize, Serialize};

use crate::dist::Param;

/// A whole campaign file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSpec {
    pub name: String,
    pub seed: u64,
    pub runs: u64,
    pub duration_s: f64,
    /// How the randomised quantities are drawn: `random` (independent draws, the default) or
    /// `sobol` (a scrambled Sobol sequence over them; `eha_campaign::qmc`).
    #[serde(default, skip_serializing_if = "Sampling::is_random")]
    pub sampling: Sampling,
    #[serde(default)]
    pub simulation: SimulationSpec,
    /// Nominal parameters (defaults: spec section 4). The detectors are designed on these.
    #[serde(default)]
    pub nominal: ParamsSpec,
    /// Distributions of the truth plant's parameters; an absent key is the nominal value.
    #[serde(default)]
    pub truth: TruthSpec,
    #[serde(default)]
    pub load: LoadSpec,
    #[serde(default)]
    pub command: CommandSpec,
    #[serde(default)]
    pub sensor: SensorSpec,
    #[serde(default)]
    pub fault: FaultSpec,
    #[serde(default)]
    pub detectors: DetectorsSpec,
    #[serde(default)]
    pub decision: DecisionSpec,
    /// A stopping rule: run until a question about one detector's false-alarm probability is
    /// answered, with `runs` the most (absent: a fixed run count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<StopSpec>,
}

/// How a campaign draws its randomised quantities (`sampling`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// Each quantity from its own generator, independently per run.
    #[default]
    Random,
    /// Run `i` is point `i` of an Owen-scrambled Sobol sequence, one coordinate per
    /// randomised quantity, mapped through the quantity's inverse distribution function.
    Sobol,
}

impl Sampling {
    pub fn is_random(&self) -> bool {
        *self == Sampling::Random
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// `full` (paper eq. 16) or `reduced` (eq. 18).
    pub plant: String,
    /// Sample period `T_s`, s.
    pub t_s: f64,
    /// `auto` (default), `lawson` or `rk4`. `lawson`: Lawson RK4, built for the full plant's
    /// stiff pair, for the full plant with any load but a smoothed sign too sharp for its
    /// step (`eha_plant::FullPlant::fits_lawson`). `rk4`: classical RK4, any plant and load. `auto`: `lawson` where it
    /// applies, `rk4` elsewhere. The resolved campaign records the choice.
    pub integrator: String,
    /// Steps per sample (with `lawson`: while the fast pair rings, one otherwise). Default 2
    /// with `lawson`, 16 with `rk4`: both accurate to 1e-8 m and
    /// 1e-4 of the peak pressure with margin 3.4 over the parameter box of
    /// `campaigns/bench.toml` (README, "Integrator and its accuracy").
    pub substeps: Option<u32>,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        Self {
            plant: "full".into(),
            t_s: 1e-3,
            integrator: "auto".into(),
            substeps: None,
        }
    }
}

/// Overrides of the nominal parameters, each optional.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ParamsSpec {
    pub r: Option<f64>,
    pub k_i: Option<f64>,
    pub k_emf: Option<f64>,
    pub d: Option<f64>,
    pub m: Option<f64>,
    pub s: Option<f64>,
    pub f_v: Option<f64>,
    pub k_dp: Option<f64>,
    pub k_p: Option<f64>,
    pub k_d: Option<f64>,
    pub l_m: Option<f64>,
    pub b: Option<f64>,
    pub v_0: Option<f64>,
    pub l: Option<f64>,
    pub j: Option<f64>,
    pub k_l: Option<f64>,
}

/// Plant uncertainty: distributions of the truth parameters.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TruthSpec {
    pub r: Option<Param>,
    pub k_i: Option<Param>,
    pub k_emf: Option<Param>,
    pub d: Option<Param>,
    pub m: Option<Param>,
    pub s: Option<Param>,
    pub f_v: Option<Param>,
    pub k_dp: Option<Param>,
    pub b: Option<Param>,
    pub v_0: Option<Param>,
    pub j: Option<Param>,
    pub k_l: Option<Param>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadSpec {
    /// `K_aero`, N/m^alpha.
    pub k_aero: Param,
    /// The exponent `alpha`.
    pub alpha: Param,
    /// `F_0`, N.
    pub f_0: Param,
    /// Sign smoothing velocity `v_s`, m/s (eq. 19 only): 0 is the exact sign.
    pub v_s: f64,
    /// `eq19` (default): the paper's eq. 19 as printed, `K_aero |x|^alpha sgn(x) sgn(v) + F_0`;
    /// `restoring`: the paper's prose, `K_aero |x|^alpha sgn(x) + F_0` (spec section 3).
    pub form: String,
}

impl Default for LoadSpec {
    fn default() -> Self {
        let l = eha_plant::AeroLoad::default();
        Self {
            k_aero: l.k_aero.into(),
            alpha: l.alpha.into(),
            f_0: l.f_0.into(),
            v_s: l.v_s,
            form: l.form.name().into(),
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandSpec {
    pub amplitude: Param,
    pub period: Param,
    pub tau_r: f64,
}

impl Default for CommandSpec {
    fn default() -> Self {
        let c = eha_plant::SquareWave::default();
        Self {
            amplitude: c.amplitude.into(),
            period: c.period.into(),
            tau_r: eha_plant::Prefilter::default().tau_r,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    pub sigma_y: Param,
}

impl Default for SensorSpec {
    fn default() -> Self {
        Self {
            sigma_y: 0.0.into(),
        }
    }
}

/// The fault mix and each kind's parameters.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// Relative weights of `none`, `jam`, `friction`, `force`.
    pub mix: MixSpec,
    pub onset_s: Param,
    pub duration_s: Param,
    pub jam: JamSpec,
    pub friction: FrictionSpec,
    pub force: ForceSpec,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            mix: MixSpec::default(),
            onset_s: 20.0.into(),
            duration_s: 10.0.into(),
            jam: JamSpec::default(),
            friction: FrictionSpec::default(),
            force: ForceSpec::default(),
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MixSpec {
    pub none: f64,
    pub jam: f64,
    pub friction: f64,
    pub force: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct JamSpec {
    /// Probability that the rod locks where it is at onset; otherwise at `position`.
    pub lock_at_onset: f64,
    /// Jam position `x_j`, m, for jams that lock at a position.
    pub position: Param,
    /// Vibration amplitude `a_v`, m.
    pub vibration: Param,
}

impl Default for JamSpec {
    fn default() -> Self {
        Self {
            lock_at_onset: 1.0,
            position: 0.0.into(),
            vibration: 0.015.into(),
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionSpec {
    /// Friction multiplier `m_F`.
    pub multiplier: Param,
}

impl Default for FrictionSpec {
    fn default() -> Self {
        Self {
            multiplier: 10.0.into(),
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceSpec {
    /// Extra load `F_x`, N (sign convention of `F_aero`).
    pub force: Param,
}

impl Default for ForceSpec {
    fn default() -> Self {
        Self {
            force: 500.0.into(),
        }
    }
}

/// `[detectors]`: the built-ins' design settings, which built-ins to score, and the user's
/// own detectors as sub-tables `[detectors.NAME]` (read and written by `detectors_spec`, since
/// serde's `flatten` would drop `deny_unknown_fields`).
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorsSpec {
    /// First-order residual generator bandwidth `K_f`, 1/s.
    pub k_f: f64,
    /// Bandwidth `w_f` of the full-order generators' `M(s)`, rad/s; `None`: `k_f`.
    pub w_f: Option<f64>,
    /// Order `rho` of `M(s)` of the generator on the reduced model and of the one on the full
    /// linearisation; `None`: the design model's relative degree (2 and 4).
    pub rho_reduced: Option<usize>,
    pub rho_full: Option<usize>,
    /// PI observer weights.
    pub q_x: f64,
    pub q_v: f64,
    pub q_d: f64,
    pub r_y: f64,
    /// The built-ins to score, in this order; `None`: `eha_sim::DEFAULT_BUILTINS`.
    pub builtin: Option<Vec<String>>,
    /// How the continuous designs take `(y, u)` between samples: `"zoh"` or `"foh"`;
    /// `None`: `"zoh"` (the spec's reference).
    pub hold: Option<String>,
    /// User detectors, in file order.
    pub user: Vec<(String, UserDetectorSpec)>,
}

impl Default for DetectorsSpec {
    fn default() -> Self {
        let fo = eha_detect::FirstOrderSettings::default();
        let w = eha_detect::KalmanWeights::default();
        Self {
            k_f: fo.k_f,
            w_f: None,
            rho_reduced: None,
            rho_full: None,
            q_x: w.q_x,
            q_v: w.q_v,
            q_d: w.q_d,
            r_y: w.r_y,
            builtin: None,
            hold: None,
            user: Vec::new(),
        }
    }
}

/// A user detector `[detectors.NAME]`: either `file` (a JSON or TOML file with the other
/// keys), or `time` and the four matrices as arrays of rows (`docs/detectors.md`).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct UserDetectorSpec {
    /// Path of a file holding `time`, `a`, `b`, `c`, `d`, relative to the campaign file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// `discrete` (at the campaign's `T_s`) or `continuous` (discretised by zero-order hold).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub c: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d: Option<Vec<Vec<f64>>>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionSpec {
    pub k_max: f64,
    pub f_0max: f64,
    pub gammas: Vec<f64>,
    pub confirmations: Vec<u32>,
    pub t_grace_s: f64,
}

impl Default for DecisionSpec {
    fn default() -> Self {
        let b = eha_sim::LoadBounds::default();
        Self {
            k_max: b.k_max,
            f_0max: b.f_0max,
            gammas: vec![1.0],
            confirmations: vec![1],
            t_grace_s: 1.0,
        }
    }
}

/// `[stop]`: the detector and threshold whose false-alarm probability is asked about, and
/// exactly one question; [`StopRule`](crate::StopRule) is its rule.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// A detector the campaign scores.
    pub detector: String,
    /// A `gamma` of `decision.gammas`.
    pub gamma: f64,
    /// An `n_c` of `decision.confirmations`.
    pub n_c: u32,
    /// Stop once P(false alarm) is shown to be at most this, or to be above it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub false_alarm_target: Option<f64>,
    /// Stop once the interval's width over the estimate is at most this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_width: Option<f64>,
    /// Run count of the first look; looks follow at twice, four times, ... and at `runs`.
    /// Default [`DEFAULT_FIRST_LOOK`](crate::DEFAULT_FIRST_LOOK) (the resolved campaign writes it
    /// out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_look: Option<u64>,
}
