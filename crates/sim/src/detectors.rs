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
    DesignModel, DetectError, FirstOrder, FirstOrderSettings, KalmanWeights, LinearDetector,
    PiObserver, StateSpace,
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

/// Every built-in detector, in the order a campaign scores them by default.
pub const BUILTINS: &[Builtin] = &[
    Builtin {
        name: "pi",
        label: "PI observer",
        design: |p, s, t_s| PiObserver::new(design_model(p), s.pi, t_s)?.detector(),
    },
    Builtin {
        name: "fo",
        label: "first-order (eq. 11)",
        design: |p, s, t_s| FirstOrder::new(design_model(p), s.first_order, t_s)?.detector(),
    },
];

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

/// Whether a user filter's matrices are discrete at the campaign's `T_s` or continuous.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeBase {
    /// `xi_{k+1} = A xi_k + B w_k` at the campaign's sample period.
    Discrete,
    /// `xi' = A xi + B w`, discretised by zero-order hold at the campaign's sample period.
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
    /// continuous filter, discretised first.
    pub fn detector(&self, t_s: f64) -> Result<LinearDetector, DetectError> {
        match self.time {
            TimeBase::Discrete => LinearDetector::new(&self.filter),
            TimeBase::Continuous => LinearDetector::continuous(&self.filter, t_s),
        }
    }
}

/// Settings of the detectors, as a campaign file gives them: the built-ins' design settings,
/// which built-ins to score, and the user's detectors.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorSettings {
    pub first_order: FirstOrderSettings,
    pub pi: KalmanWeights,
    /// The built-ins scored, in this order (default: all of [`BUILTINS`]).
    pub builtin: Vec<&'static Builtin>,
    /// User detectors, scored after the built-ins in this order.
    pub user: Vec<UserDetector>,
}

impl Default for DetectorSettings {
    fn default() -> Self {
        Self {
            first_order: FirstOrderSettings::default(),
            pi: KalmanWeights::default(),
            builtin: BUILTINS.iter().collect(),
            user: Vec::new(),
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
            list.push((u.name.clone(), u.detector(t_s)?));
        }
        Ok(Self { list })
    }

    /// The detector names in order.
    pub fn names(&self) -> Vec<DetectorName> {
        self.list.iter().map(|(name, _)| name.clone()).collect()
    }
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
        let settings = DetectorSettings::default();
        let detectors = Detectors::design(&Params::default(), &settings, 1e-3).unwrap();
        let names: Vec<String> = detectors.names().iter().map(|n| n.to_string()).collect();
        let want: Vec<&str> = BUILTINS.iter().map(|b| b.name).collect();
        assert_eq!(names, want);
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
}
