//! A scenario: everything one run needs, fully resolved. A run is a pure function of its
//! scenario (and the campaign's detectors and grid): sampling scenarios is the campaign's
//! job, running them is this crate's.

use eha_plant::{AeroLoad, Fault, Integrator, Params, Prefilter, SquareWave};

use crate::decision::LoadBounds;

/// Which truth plant a run integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlantKind {
    /// Paper eq. 16: hydraulics and motor, stiff.
    Full,
    /// Paper eq. 18: the detectors' own design model (no model mismatch).
    Reduced,
}

impl PlantKind {
    pub fn name(&self) -> &'static str {
        match self {
            PlantKind::Full => "full",
            PlantKind::Reduced => "reduced",
        }
    }
}

/// One run, fully resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scenario {
    pub plant: PlantKind,
    /// The truth plant's parameters (possibly perturbed from the detectors' nominal ones).
    pub params: Params,
    pub load: AeroLoad,
    pub command: SquareWave,
    pub prefilter: Prefilter,
    pub fault: Option<Fault>,
    /// Standard deviation of the Gaussian position-sensor noise `sigma_y`, m. Paper: 0.
    pub sigma_y: f64,
    /// Simulated time, s: samples at `k T_s` for `k T_s < duration`.
    pub duration: f64,
    /// Sample period of measurement, detectors and decision `T_s`, s. Default 1e-3
    /// (**assumed**).
    pub t_s: f64,
    /// How the truth plant is integrated between samples. Lawson RK4 takes only the full
    /// plant with the paper's load form (`FullPlant::fits_lanes`); `run` panics on
    /// another (campaigns refuse such files).
    pub integrator: Integrator,
    /// Seed of this run's measurement noise and jam vibration (ChaCha8, two streams).
    pub noise_seed: u64,
    pub bounds: LoadBounds,
    /// Time after a release during which alarms are neither false nor detections `t_grace`,
    /// s. Default 1 (spec).
    pub t_grace: f64,
}

impl Scenario {
    /// The paper's run (spec section 10) on the given plant: 40 s, jam at 20 s at the rod's
    /// position, released at 30 s, vibration 1.5 cm, no sensor noise.
    pub fn paper(plant: PlantKind) -> Self {
        use eha_plant::FaultKind;
        Self {
            plant,
            params: Params::default(),
            load: AeroLoad::default(),
            command: SquareWave::default(),
            prefilter: Prefilter::default(),
            fault: Some(Fault {
                kind: FaultKind::Jam {
                    position: None,
                    vibration: 0.015,
                },
                onset: 20.0,
                duration: 10.0,
            }),
            sigma_y: 0.0,
            duration: 40.0,
            t_s: 1e-3,
            // Both meet the accuracy requirement over the campaigns' parameter box with a
            // margin of 3.4 on pressure (README, "Integrator and its accuracy"); Lawson RK4
            // is the full plant's, at an eighth of the steps.
            integrator: match plant {
                PlantKind::Full => Integrator::LAWSON,
                PlantKind::Reduced => Integrator::RK4,
            },
            noise_seed: 0,
            bounds: LoadBounds::default(),
            t_grace: 1.0,
        }
    }

    /// Number of samples of the run.
    pub fn samples(&self) -> u64 {
        let n = self.duration / self.t_s;
        // A duration on the sample grid (up to rounding) gives exactly that many samples.
        let n = if (n - n.round()).abs() < 1e-6 {
            n.round()
        } else {
            n.ceil()
        };
        n.max(0.0) as u64
    }
}
