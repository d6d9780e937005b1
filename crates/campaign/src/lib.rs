//! Campaign files: what to run, how to randomise it, how to score it.
//!
//! A campaign file (`campaigns/*.toml`) is read with serde into a raw [`CampaignSpec`]
//! (unknown keys rejected), then validated into a [`Campaign`]: every error names the file,
//! the key and the allowed range. [`Campaign::scenario`] turns a run id into a fully resolved
//! [`eha_sim::Scenario`], from (campaign seed, run id) only. A `[stop]` table makes it a
//! campaign that runs until a question is answered ([`StopRule`]).
//!
//! ```
//! use std::path::Path;
//! use eha_campaign::Campaign;
//!
//! let text = r#"
//!     name = "demo"
//!     seed = 1
//!     runs = 10
//!     duration_s = 40.0
//!     [load]
//!     f_0 = { dist = "uniform", min = 0.0, max = 50.0 }
//!     [fault.mix]
//!     none = 1.0
//!     jam = 1.0
//! "#;
//! let campaign = Campaign::parse(text, Path::new("demo.toml"))?;
//! let a = campaign.scenario(3);
//! assert_eq!(a, campaign.scenario(3), "a run's scenario depends on (seed, run id) only");
//! assert!((0.0..=50.0).contains(&a.load.f_0));
//! # Ok::<(), eha_campaign::ConfigError>(())
//! ```

mod campaign;
mod detectors_spec;
mod dist;
mod engine;
mod error;
mod interval;
pub mod qmc;
mod shard;
mod spec;
mod stop;
mod summary;

pub use campaign::Campaign;
pub use dist::{Dist, Param, Tail};
pub use engine::{RunRecord, execute};
pub use error::ConfigError;
pub use interval::{
    PER_HOUR_ASSUMPTION, clopper_pearson, per_hour_from_per_run, per_run_from_per_hour,
    runs_to_show_zero, wilson95,
};
pub use shard::{Shard, ShardError, ShardSource};
pub use spec::{CampaignSpec, DetectorsSpec, Sampling, StopSpec, UserDetectorSpec};
pub use stop::{
    DEFAULT_FIRST_LOOK, Decision, Look, Outcome, Question, STOP_INTERVAL_METHOD, StopRule, Tally,
};
pub use summary::{
    INTERVAL_METHOD, PERCENTILE_METHOD, SOBOL_INTERVALS, ScoreFacts, Summary, SummaryRow,
    choose_threshold,
};
