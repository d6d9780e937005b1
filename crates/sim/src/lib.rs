//! One run of the harness: truth plant, measurement, detectors, decision and scoring.
//!
//! A [`Scenario`] fixes everything about a run (plant, parameters, load, command, fault,
//! noise seed); [`run`] is a pure function of it, the campaign's [`Detectors`] and the
//! threshold [`Grid`], so runs can be sampled, sharded, replayed and searched independently.
//! [`run_batch`] runs many scenarios at once, their full plants in SIMD lanes, with the same
//! outcomes bit for bit.
//!
//! ```
//! use eha_sim::{run, DetectorSettings, Detectors, Grid, PlantKind, Scenario};
//!
//! let scenario = Scenario { duration: 22.0, ..Scenario::paper(PlantKind::Reduced) };
//! let detectors = Detectors::design(&scenario.params, &DetectorSettings::default(), scenario.t_s)?;
//! let outcome = run(&scenario, &detectors, &Grid::default(), None);
//! let pi = &outcome.detectors[0];
//! assert_eq!(pi.id, "pi");
//! assert_eq!(pi.scores[0].detected, Some(true), "the PI observer sees the jam");
//! # Ok::<(), eha_detect::DetectError>(())
//! ```

mod decision;
mod detectors;
mod lanes;
mod noise;
mod run;
mod scenario;
mod score;
mod trace;

pub use decision::{Decision, Grid, LoadBounds};
pub use detectors::{
    BUILTINS, Builtin, DEFAULT_BUILTINS, DetectorFacts, DetectorName, DetectorSettings, Detectors,
    MAX_NAME_LEN, TimeBase, UserDetector, default_builtins, full_linearisation,
};
pub use lanes::{BATCH, run_batch};
pub use run::{DetectorOutcome, Outcome, run};
pub use scenario::{PlantKind, Scenario};
pub use score::{Region, Score, Scorer};
pub use trace::{Sample, Trace};
