//! What every bench shares: the two measurement profiles.
//!
//! `EHA_MC_BENCH_PROFILE=short` (for CI) takes 10 samples after 100 ms of warm-up within a
//! 300 ms target per bench; unset or `full`, criterion's defaults (100 samples, 3 s warm-up,
//! 5 s target). Command-line flags (`--quick`, `--sample-size`, ...) apply on top of either.

use std::time::Duration;

use criterion::Criterion;

/// The environment variable that selects the profile.
const VAR: &str = "EHA_MC_BENCH_PROFILE";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    Full,
    Short,
}

impl Profile {
    /// The profile `EHA_MC_BENCH_PROFILE` asks for. Anything but `short`, `full` or unset is
    /// refused, so that a typo in CI does not silently run the full profile.
    pub fn current() -> Self {
        match std::env::var(VAR).as_deref() {
            Ok("short") => Profile::Short,
            Ok("full") | Ok("") | Err(std::env::VarError::NotPresent) => Profile::Full,
            Ok(other) => panic!("{VAR}={other:?}: expected `short` or `full`"),
            Err(e) => panic!("{VAR}: {e}"),
        }
    }
}

/// The criterion configuration of the current profile.
pub fn config() -> Criterion {
    match Profile::current() {
        Profile::Full => Criterion::default(),
        Profile::Short => Criterion::default()
            .sample_size(10)
            .warm_up_time(Duration::from_millis(100))
            .measurement_time(Duration::from_millis(300)),
    }
}
