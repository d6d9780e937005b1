//! The detectors a run scores, built once per campaign and cloned into each run. Each is a
//! [`LinearDetector`], the one kernel every detector is run through, per run and in the lanes.
//!
//! A detector is known by its [`DetectorName`], a free string checked once so that it can be
//! pasted into column names (`peak_ratio_NAME`, `f_hat_NAME`) of any dataframe library. The
//! built-in designs are rows of one table, [`BUILTINS`]: a new built-in is one row (its name,
//! its label in reports and its design call), and everything downstream (campaign files,
//! outputs, reports) takes it from there. A user's own detector ([`UserDetector`]) is a
//! state-space filter given in the campaign file.

use std::fmt;
use std::sync::Arc;

use eha_detect::{
    DMatrix, DVector, DesignModel, DesignNorms, DetectError, FirstOrder, FirstOrderSettings,
    FullOrder, FullOrderSettings, Hold, KalmanWeights, LinearDetector, PiObserver, RowDVector,
    SisoModel, StateSpace,
};
use eha_plant::Params;

/// Longest detector name: `fa_gamma_n<n_c>_NAME` stays a short column name.
pub const MAX_NAME_LEN: usize = 32;

/// A detector's name: `[a-z][a-z0-9_]*`, at most [`MAX_NAME_LEN`] characters, so that it is a
/// plain identifier inside any column name built from it. Cheap to clone (shared).
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DetectorName(Arc<str>);

impl DetectorName {
    /// The name, or why it is not one.
    pub fn new(name: &str) -> Result<Self, String> {
        let mut chars = name.chars();
        let first_ok = chars.next().is_some_and(|c| c.is_ascii_lowercase());
        let rest_ok = chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !first_ok || !rest_ok {
            return Err(format!(
                "`{name}` is not a detector name: a lower-case letter, then lower-case letters, \
                 digits or `_` (it becomes part of column names such as `f_hat_{name}`)"
            ));
        }
        if name.len() > MAX_NAME_LEN {
            return Err(format!(
                "`{name}` is {} characters long; a detector name has at most {MAX_NAME_LEN}",
                name.len()
            ));
        }
        Ok(Self(name.into()))
    }

    /// The name as written in results and on the command line.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The built-in design of this name, if it is one.
    pub fn builtin(&self) -> Option<&'static Builtin> {
        Builtin::find(self.as_str())
    }

    /// How reports call it: a built-in's label, or the name itself.
    pub fn label(&self) -> &str {
        self.builtin().map_or(self.as_str(), |b| b.label)
    }
}

impl fmt::Display for DetectorName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Debug for DetectorName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&*self.0, f)
    }
}

impl PartialEq<str> for DetectorName {
    fn eq(&self, other: &str) -> bool {
        &*self.0 == other
    }
}

impl PartialEq<&str> for DetectorName {
    fn eq(&self, other: &&str) -> bool {
        &*self.0 == *other
    }
}

/// A built-in detector: its name, its label in reports, and how it is designed on the
/// nominal parameters at a sample period.
pub struct Builtin {
    pub name: &'static str,
    pub label: &'static str,
    design: fn(&Params, &DetectorSettings, f64) -> Result<LinearDetector, DetectError>,
}

impl Builtin {
    /// The built-in of a name.
    pub fn find(name: &str) -> Option<&'static Builtin> {
        BUILTINS.iter().find(|b| b.name == name)
    }

    /// Its name as a [`DetectorName`].
    pub fn detector_name(&self) -> DetectorName {
        DetectorName::new(self.name).expect("built-in names are valid")
    }

    /// Design it on the nominal parameters `nominal` at sample period `t_s`.
    pub fn design(
        &self,
        nominal: &Params,
        settings: &DetectorSettings,
        t_s: f64,
    ) -> Result<LinearDetector, DetectError> {
        (self.design)(nominal, settings, t_s)
    }
}

impl PartialEq for Builtin {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl fmt::Debug for Builtin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name)
    }
}

/// Every built-in detector. A campaign scores [`DEFAULT_BUILTINS`] unless it lists others.
pub const BUILTINS: &[Builtin] = &[
    Builtin {
        name: "pi",
        label: "PI observer",
        design: |p, s, t_s| PiObserver::new(design_model(p), s.pi, t_s)?.detector_held(s.hold),
    },
    Builtin {
        name: "fo",
        label: "first-order (eq. 11)",
        design: |p, s, t_s| {
            FirstOrder::new(design_model(p), s.first_order, t_s)?.detector_held(s.hold)
        },
    },
    Builtin {
        name: "eq10_reduced",
        label: "eq. 10, reduced model",
        design: |p, s, t_s| full_order(p, s, t_s, &design_model(p).siso(), s.rho_reduced),
    },
    Builtin {
        name: "eq10_full",
        label: "eq. 10, full linearisation",
        design: |p, s, t_s| full_order(p, s, t_s, &full_linearisation(p), s.rho_full),
    },
];

/// The built-ins a campaign scores when `[detectors]` does not list them: the paper's two,
/// the PI observer and the first-order generator, as every campaign scored before the
/// full-order generators were built in (so that an older campaign file, or an output folder
/// being resumed, keeps its detectors and its outputs).
pub const DEFAULT_BUILTINS: &[&str] = &["pi", "fo"];

/// The built-ins of [`DEFAULT_BUILTINS`].
pub fn default_builtins() -> Vec<&'static Builtin> {
    DEFAULT_BUILTINS
        .iter()
        .map(|name| Builtin::find(name).expect("defaults are built-ins"))
        .collect()
}

/// The nominal reduced model the built-ins are designed on (not each run's perturbed plant:
/// the detectors in the aircraft do not know the perturbation).
fn design_model(nominal: &Params) -> DesignModel {
    let red = nominal.reduced();
    DesignModel {
        mass: nominal.m,
        damping: red.c,
        stiffness: red.k,
    }
}

/// The nominal full plant's closed loop linearised at mid-stroke without load, from `x_r` to
/// `x` ([`Params::linearised_loop`]), as a design model.
pub fn full_linearisation(nominal: &Params) -> SisoModel {
    let (a, b, c) = nominal.linearised_loop();
    SisoModel::new(
        DMatrix::from_column_slice(4, 4, a.as_slice()),
        DVector::from_column_slice(b.as_slice()),
        RowDVector::from_row_slice(c.as_slice()),
        0.0,
    )
    .expect("the linearisation of finite parameters is finite")
}

/// The eq. 10 generator on `model` with `M(s)` of order `rho` (`None`: the model's relative
/// degree), with the design stiffness `k` of the reduced model (the same `F_hat = -k r` for
/// every design).
fn full_order(
    nominal: &Params,
    settings: &DetectorSettings,
    t_s: f64,
    model: &SisoModel,
    rho: Option<usize>,
) -> Result<LinearDetector, DetectError> {
    let k = design_model(nominal).stiffness;
    let m = FullOrderSettings {
        rho,
        ..settings.full_order
    };
    FullOrder::new(model, k, m, t_s, None)?.detector_held(t_s, settings.hold)
}

/// Whether a user filter's matrices are discrete at the campaign's `T_s` or continuous.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeBase {
    /// `xi_{k+1} = A xi_k + B w_k` at the campaign's sample period.
    Discrete,
    /// `xi' = A xi + B w`, discretised at the campaign's sample period by its hold
    /// ([`DetectorSettings::hold`]).
    Continuous,
}

/// A user's own detector: a filter from `(y, u)` (m, m) to the load estimate (N).
#[derive(Clone, Debug, PartialEq)]
pub struct UserDetector {
    pub name: DetectorName,
    pub time: TimeBase,
    pub filter: StateSpace,
}

impl UserDetector {
    /// The detector at sample period `t_s`: checked (shape, finite, stable) and, for a
    /// continuous filter, discretised first by `hold`.
    pub fn detector(&self, t_s: f64, hold: Hold) -> Result<LinearDetector, DetectError> {
        match self.time {
            TimeBase::Discrete => LinearDetector::new(&self.filter),
            TimeBase::Continuous => LinearDetector::held(&self.filter, t_s, hold),
        }
    }
}

/// Settings of the detectors, as a campaign file gives them: the built-ins' design settings,
/// which built-ins to score, and the user's detectors.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorSettings {
    pub first_order: FirstOrderSettings,
    pub pi: KalmanWeights,
    /// `M(s)` of the full-order generators (`w_f` = `K_f` unless a campaign sets it; its `rho`
    /// is set per design, below).
    pub full_order: FullOrderSettings,
    /// Order `rho` of `M(s)` of the generator on the reduced model (`eq10_reduced`) and of the
    /// one on the full linearisation (`eq10_full`); `None`: the model's relative degree.
    pub rho_reduced: Option<usize>,
    pub rho_full: Option<usize>,
    /// The built-ins scored, in this order (default: [`DEFAULT_BUILTINS`]).
    pub builtin: Vec<&'static Builtin>,
    /// User detectors, scored after the built-ins in this order.
    pub user: Vec<UserDetector>,
    /// How the continuous designs (every built-in, and a user's continuous filter) take
    /// `(y, u)` between samples: the zero-order hold (the spec's reference, the default) or
    /// the first-order hold, which removes the zero-order hold's half-sample lag on a
    /// command ramp (spec section 7).
    pub hold: Hold,
}

impl Default for DetectorSettings {
    fn default() -> Self {
        Self {
            first_order: FirstOrderSettings::default(),
            pi: KalmanWeights::default(),
            full_order: FullOrderSettings {
                w_f: FirstOrderSettings::default().k_f,
                rho: None,
            },
            builtin: default_builtins(),
            user: Vec::new(),
            hold: Hold::Zero,
            rho_reduced: None,
            rho_full: None,
        }
    }
}

/// The detectors of a campaign, in the order its outputs list them.
#[derive(Clone, Debug)]
pub struct Detectors {
    pub list: Vec<(DetectorName, LinearDetector)>,
}

impl Detectors {
    /// The built-ins of `settings`, designed on `nominal` at sample period `t_s`, then the
    /// user detectors at `t_s`.
    pub fn design(
        nominal: &Params,
        settings: &DetectorSettings,
        t_s: f64,
    ) -> Result<Self, DetectError> {
        let mut list = Vec::with_capacity(settings.builtin.len() + settings.user.len());
        for b in &settings.builtin {
            list.push((b.detector_name(), b.design(nominal, settings, t_s)?));
        }
        for u in &settings.user {
            list.push((u.name.clone(), u.detector(t_s, settings.hold)?));
        }
        Ok(Self { list })
    }

    /// The detector names in order.
    pub fn names(&self) -> Vec<DetectorName> {
        self.list.iter().map(|(name, _)| name.clone()).collect()
    }

    /// What a report says of each detector, designed on `nominal` at `t_s` with `settings`:
    /// order, spectral radius, white-noise gain and the paper's two norms against the eq. 10
    /// generator on the full linearisation (with `settings`' `w_f` and hold, and `M`'s order
    /// the linearisation's relative degree whatever `rho_full` is: a fixed reference), all on
    /// the discrete filters ([`eha_detect::discrete_norms`]), so that every detector, built-in
    /// or not, is measured the same way.
    pub fn facts(
        &self,
        nominal: &Params,
        settings: &DetectorSettings,
        t_s: f64,
    ) -> Result<Vec<DetectorFacts>, DetectError> {
        let reference = full_order(nominal, settings, t_s, &full_linearisation(nominal), None)?;
        let k = design_model(nominal).stiffness;
        self.list
            .iter()
            .map(|(name, detector)| {
                Ok(DetectorFacts {
                    name: name.clone(),
                    order: detector.order(),
                    spectral_radius: detector.state_space().spectral_radius()?,
                    noise_gain: detector.noise_gain(),
                    norms: eha_detect::discrete_norms(
                        detector,
                        &reference,
                        k,
                        settings.full_order.w_f,
                        t_s,
                    )?,
                })
            })
            .collect()
    }
}

/// A detector as a report describes it ([`Detectors::facts`]).
#[derive(Clone, Debug)]
pub struct DetectorFacts {
    pub name: DetectorName,
    /// State dimension.
    pub order: usize,
    /// Largest modulus of the discrete filter's poles: how slowly its memory fades.
    pub spectral_radius: f64,
    /// Standard deviation of `F_hat` per metre of white measurement noise (N/m,
    /// [`LinearDetector::noise_gain`]).
    pub noise_gain: f64,
    /// `sup |M - M_full|`, `sup |M G^dagger - M_full G_full^dagger|` over `w < w_f`.
    pub norms: DesignNorms,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_plain_identifiers() {
        for good in [
            "pi",
            "fo",
            "eq10_full",
            "m2",
            "a",
            &"x".repeat(MAX_NAME_LEN),
        ] {
            assert_eq!(DetectorName::new(good).unwrap().as_str(), good);
        }
        for bad in [
            "",
            "Pi",
            "2fo",
            "_x",
            "my-detector",
            "my detector",
            "é",
            &"x".repeat(MAX_NAME_LEN + 1),
        ] {
            assert!(DetectorName::new(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn builtins_have_valid_distinct_names_and_design() {
        let defaults = Detectors::design(&Params::default(), &DetectorSettings::default(), 1e-3)
            .unwrap()
            .names();
        assert_eq!(defaults, DEFAULT_BUILTINS);
        let settings = DetectorSettings {
            builtin: BUILTINS.iter().collect(),
            ..DetectorSettings::default()
        };
        let detectors = Detectors::design(&Params::default(), &settings, 1e-3).unwrap();
        let names: Vec<String> = detectors.names().iter().map(|n| n.to_string()).collect();
        let want: Vec<&str> = BUILTINS.iter().map(|b| b.name).collect();
        assert_eq!(names, want);
        let orders: Vec<usize> = detectors.list.iter().map(|(_, d)| d.order()).collect();
        assert_eq!(orders, [3, 1, 2, 4]);
        let mut sorted = names.clone();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
        assert_eq!(detectors.list[0].0.label(), "PI observer");
        assert_eq!(DetectorName::new("mine").unwrap().label(), "mine");
    }

    #[test]
    fn user_detectors_follow_the_builtins_in_order() {
        let fo = Builtin::find("fo").unwrap();
        let settings = DetectorSettings {
            builtin: vec![fo],
            user: vec![UserDetector {
                name: DetectorName::new("mine").unwrap(),
                time: TimeBase::Discrete,
                filter: fo
                    .design(&Params::default(), &DetectorSettings::default(), 1e-3)
                    .unwrap()
                    .state_space(),
            }],
            ..DetectorSettings::default()
        };
        let detectors = Detectors::design(&Params::default(), &settings, 1e-3).unwrap();
        assert_eq!(
            detectors.names(),
            ["fo", "mine"].map(|n| DetectorName::new(n).unwrap())
        );
        assert_eq!(detectors.list[0].1, detectors.list[1].1);
    }
    #[test]
    fn facts_measure_every_detector_against_the_full_design() {
        let settings = DetectorSettings {
            builtin: BUILTINS.iter().collect(),
            ..DetectorSettings::default()
        };
        let nominal = Params::default();
        let detectors = Detectors::design(&nominal, &settings, 1e-3).unwrap();
        let facts = detectors.facts(&nominal, &settings, 1e-3).unwrap();
        let by = |name: &str| facts.iter().find(|f| f.name == name).unwrap();
        // The reference against itself.
        let full = by("eq10_full");
        assert!(full.norms.m == 0.0 && full.norms.m_g_dagger == 0.0);
        // The first-order generator is the G(0) design: its discrete norms are within the
        // hold's w_f T_s of the continuous ones of eha-detect's full-order tests (1.039,
        // 0.711 for this design against the full one).
        let fo = by("fo");
        assert!((fo.norms.m / 1.0386 - 1.0).abs() < 0.03, "{:?}", fo.norms);
        assert!(
            (fo.norms.m_g_dagger / 0.7110 - 1.0).abs() < 0.03,
            "{:?}",
            fo.norms
        );
        for f in &facts {
            assert!(f.spectral_radius < 1.0 && f.noise_gain > 0.0, "{f:?}");
        }
    }
}
