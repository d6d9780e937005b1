//! The detectors a run scores, built once per campaign and cloned into each run. Each is a
//! [`LinearDetector`], the one kernel every detector is run through, per run and in the lanes.

use eha_detect::{
    DesignModel, DetectError, FirstOrder, FirstOrderSettings, KalmanWeights, LinearDetector,
    PiObserver,
};
use eha_plant::Params;

/// Which detector: `pi` is the PI observer, `fo` the first-order residual generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DetectorId {
    Pi,
    Fo,
}

impl DetectorId {
    /// The name used in results and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            DetectorId::Pi => "pi",
            DetectorId::Fo => "fo",
        }
    }

    /// Every detector, in the order runs report them.
    pub const ALL: [DetectorId; 2] = [DetectorId::Pi, DetectorId::Fo];

    /// The detector of a name as [`DetectorId::name`] writes it.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|id| id.name() == name)
    }
}

/// Settings of both detectors, as a campaign file gives them.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DetectorSettings {
    pub first_order: FirstOrderSettings,
    pub pi: KalmanWeights,
}

/// The detectors of a campaign, designed on the nominal reduced model (not on each run's
/// perturbed plant: the detectors in the aircraft do not know the perturbation).
#[derive(Clone, Debug)]
pub struct Detectors {
    pub list: Vec<(DetectorId, LinearDetector)>,
}

impl Detectors {
    /// Design both detectors on the reduced model of `nominal` at sample period `t_s`.
    pub fn design(
        nominal: &Params,
        settings: &DetectorSettings,
        t_s: f64,
    ) -> Result<Self, DetectError> {
        let red = nominal.reduced();
        let design = DesignModel {
            mass: nominal.m,
            damping: red.c,
            stiffness: red.k,
        };
        Ok(Self {
            list: vec![
                (
                    DetectorId::Pi,
                    PiObserver::new(design, settings.pi, t_s)?.detector()?,
                ),
                (
                    DetectorId::Fo,
                    FirstOrder::new(design, settings.first_order, t_s)?.detector()?,
                ),
            ],
        })
    }

    /// The detector ids in order.
    pub fn ids(&self) -> Vec<DetectorId> {
        self.list.iter().map(|(id, _)| *id).collect()
    }
}
