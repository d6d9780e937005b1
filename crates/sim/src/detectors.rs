//! The detectors a run scores, built once per campaign and cloned into each run.

use eha_detect::{
    DesignModel, DetectError, Detector, FirstOrder, FirstOrderSettings, KalmanWeights, PiObserver,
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

/// Any of the detectors, dispatched statically (one match per sample, no allocation).
/// A new detector is a new variant here and in [`DetectorId`].
#[derive(Clone, Debug)]
#[allow(
    clippy::large_enum_variant,
    reason = "a bank holds one of each; boxing would add a pointer chase per sample"
)]
pub enum AnyDetector {
    Pi(PiObserver),
    Fo(FirstOrder),
}

impl Detector for AnyDetector {
    #[inline]
    fn update(&mut self, y: f64, u: f64) -> f64 {
        match self {
            AnyDetector::Pi(d) => d.update(y, u),
            AnyDetector::Fo(d) => d.update(y, u),
        }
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
    pub list: Vec<(DetectorId, AnyDetector)>,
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
                    AnyDetector::Pi(PiObserver::new(design, settings.pi, t_s)?),
                ),
                (
                    DetectorId::Fo,
                    AnyDetector::Fo(FirstOrder::new(design, settings.first_order, t_s)?),
                ),
            ],
        })
    }

    /// The detector ids in order.
    pub fn ids(&self) -> Vec<DetectorId> {
        self.list.iter().map(|(id, _)| *id).collect()
    }
}
