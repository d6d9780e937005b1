//! Every column of every output file, defined once: its name, kind, nullability and what it
//! means in which unit. Writers build their columns through these definitions, readers look
//! columns up by them, and the chunk checks of a resume compare a file's columns against the
//! ordered lists ([`runs_columns`], [`scores_columns`], ...), so a name is written in one
//! place and a file that lacks a column is caught by the same list that wrote it.
//!
//! Per-detector columns (`peak_ratio_<name>`, `f_hat_<name>`, `alarm_<name>`) take the
//! detector's name as a plain `&str`: nothing here depends on which detectors exist; those
//! per detector and confirmation count (`fa_gamma_n<n_c>_<name>`) its name and the count.

use std::borrow::Cow;

use eha_store::{Column, ColumnData};

/// What a column's values are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    F64,
    Bool,
    U32,
    U64,
    Str,
}

/// One column of an output file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ColumnSpec {
    pub name: Cow<'static, str>,
    pub kind: Kind,
    /// Holds real nulls where the value does not apply (e.g. `latency_s` of a missed fault).
    pub nullable: bool,
    /// Meaning and unit, as a user reads them.
    pub doc: &'static str,
}

const fn col(name: &'static str, kind: Kind, nullable: bool, doc: &'static str) -> ColumnSpec {
    ColumnSpec {
        name: Cow::Borrowed(name),
        kind,
        nullable,
        doc,
    }
}

impl ColumnSpec {
    /// The column's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The store's kind for this column, as its data must be.
    pub fn data_kind(&self) -> &'static str {
        match (self.kind, self.nullable) {
            (Kind::F64, false) => "f64",
            (Kind::F64, true) => "Option<f64>",
            (Kind::Bool, false) => "bool",
            (Kind::Bool, true) => "Option<bool>",
            (Kind::U32, _) => "u32",
            (Kind::U64, _) => "u64",
            (Kind::Str, false) => "String",
            (Kind::Str, true) => "Option<String>",
        }
    }

    /// A column of this name holding `data`, which must be of this column's kind (a
    /// programming error otherwise: the writers and the schema disagree).
    pub fn column(&self, data: impl Into<ColumnData>) -> Column {
        let data = data.into();
        assert_eq!(
            data.type_name(),
            self.data_kind(),
            "column `{}` is written with the wrong kind",
            self.name
        );
        Column::new(self.name.clone().into_owned(), data)
    }

    /// Whether `column` is this column: same name and kind.
    pub fn matches(&self, column: &Column) -> bool {
        column.name == self.name && column.data.type_name() == self.data_kind()
    }
}

/// A column of which each detector has its own, named `<prefix><detector>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PerDetector {
    pub prefix: &'static str,
    pub kind: Kind,
    pub nullable: bool,
    pub doc: &'static str,
}

impl PerDetector {
    /// The column of `detector` (its name as the results write it, e.g. `pi`).
    pub fn of(&self, detector: &str) -> ColumnSpec {
        ColumnSpec {
            name: Cow::Owned(format!("{}{detector}", self.prefix)),
            kind: self.kind,
            nullable: self.nullable,
            doc: self.doc,
        }
    }
}

/// A column of which each detector has one per confirmation count, named
/// `<prefix><n_c>_<detector>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PerDetectorAndCount {
    pub prefix: &'static str,
    pub kind: Kind,
    pub nullable: bool,
    pub doc: &'static str,
}

impl PerDetectorAndCount {
    /// The column of `detector` (its name as the results write it) at `n_c`.
    pub fn of(&self, detector: &str, n_c: u32) -> ColumnSpec {
        ColumnSpec {
            name: Cow::Owned(format!("{}{n_c}_{detector}", self.prefix)),
            kind: self.kind,
            nullable: self.nullable,
            doc: self.doc,
        }
    }
}

/// `runs.parquet`: one row per run, every sampled value under the spec's symbol.
pub mod runs {
    use super::{ColumnSpec, Kind::*, PerDetector, PerDetectorAndCount, col};

    pub const RUN_ID: ColumnSpec = col("run_id", U64, false, "run id, 0 to runs - 1");
    pub const PLANT: ColumnSpec = col("plant", Str, false, "truth plant: `full` or `reduced`");
    pub const K_AERO: ColumnSpec =
        col("K_aero", F64, false, "aerodynamic load gradient, N/m^alpha");
    pub const ALPHA: ColumnSpec = col("alpha", F64, false, "load exponent, dimensionless");
    pub const F_0: ColumnSpec = col("F_0", F64, false, "constant load, N");
    pub const SIGMA_Y: ColumnSpec = col("sigma_y", F64, false, "position noise sd, m");
    pub const A: ColumnSpec = col("A", F64, false, "command amplitude, m");
    pub const P_C: ColumnSpec = col("P_c", F64, false, "command period, s");
    pub const R: ColumnSpec = col("R", F64, false, "motor winding resistance, ohm");
    pub const K_I: ColumnSpec = col("K_i", F64, false, "motor torque constant, N m/A");
    pub const K_EMF: ColumnSpec = col("K_emf", F64, false, "back-EMF constant, V s/rad");
    pub const D: ColumnSpec = col("D", F64, false, "pump displacement, m^3/rad");
    pub const M: ColumnSpec = col("M", F64, false, "moving mass, kg");
    pub const S: ColumnSpec = col("S", F64, false, "piston area, m^2");
    pub const F_V: ColumnSpec = col("F_V", F64, false, "viscous friction, N s/m");
    pub const K_DP: ColumnSpec = col("K_dP", F64, false, "pressure-to-torque coefficient, m");
    pub const B: ColumnSpec = col("B", F64, false, "bulk modulus, Pa");
    pub const V_0: ColumnSpec = col("V_0", F64, false, "dead volume of each chamber, m^3");
    pub const J: ColumnSpec = col("J", F64, false, "effective rotor inertia, kg m^2");
    pub const K_L: ColumnSpec = col(
        "K_L",
        F64,
        false,
        "refeeding/leakage coefficient, m^3/(s Pa)",
    );
    pub const FAULT_KIND: ColumnSpec = col(
        "fault_kind",
        Str,
        false,
        "`none`, `jam`, `friction` or `force`",
    );
    pub const ONSET_S: ColumnSpec = col("onset_s", F64, true, "fault onset, s");
    pub const DURATION_S: ColumnSpec = col("duration_s", F64, true, "fault duration, s");
    pub const JAM_LOCK: ColumnSpec = col(
        "jam_lock",
        Str,
        true,
        "where a jam locks: `onset` or `position`",
    );
    pub const X_J: ColumnSpec = col("x_j", F64, true, "jam position, m");
    pub const A_V: ColumnSpec = col("a_v", F64, true, "jam vibration amplitude, m");
    pub const M_F: ColumnSpec = col("m_F", F64, true, "friction multiplier");
    pub const F_X: ColumnSpec = col("F_x", F64, true, "extra load of a force fault, N");
    pub const ENGAGED_S: ColumnSpec = col("engaged_s", F64, true, "when the fault engaged, s");
    pub const RELEASED_S: ColumnSpec = col("released_s", F64, true, "when it released, s");
    pub const DIVERGED: ColumnSpec = col("diverged", Bool, false, "the run diverged");
    pub const DIVERGED_REASON: ColumnSpec = col("diverged_reason", Str, true, "why it diverged");
    pub const DIVERGED_AT_S: ColumnSpec = col("diverged_at_s", F64, true, "when it diverged, s");
    pub const SAMPLES: ColumnSpec = col("samples", U64, false, "samples simulated");
    pub const HEALTHY_TIME_S: ColumnSpec = col(
        "healthy_time_s",
        F64,
        false,
        "fault-free time, where an alarm is false, s",
    );
    pub const NOISE_SEED: ColumnSpec = col("noise_seed", U64, false, "seed of the run's noise");
    pub const PEAK_RATIO: PerDetector = PerDetector {
        prefix: "peak_ratio_",
        kind: F64,
        nullable: true,
        doc: "fault-free peak |F_hat| / bound: the smallest gamma free of false alarms at n_c = 1",
    };
    pub const FA_GAMMA: PerDetectorAndCount = PerDetectorAndCount {
        prefix: "fa_gamma_n",
        kind: F64,
        nullable: true,
        doc: "largest gamma with a false alarm at this n_c (one at every gamma up to it, none \
              above), within the grid: its highest gamma for that or above, null below its lowest",
    };

    /// The sampled quantities, in file order (the report ranks their influence).
    pub const SAMPLED: [ColumnSpec; 18] = [
        K_AERO, ALPHA, F_0, SIGMA_Y, A, P_C, R, K_I, K_EMF, D, M, S, F_V, K_DP, B, V_0, J, K_L,
    ];
}

/// `scores.parquet`: one row per (run, detector, gamma, n_c); `summary.parquet` shares the
/// threshold's columns.
pub mod scores {
    use super::{ColumnSpec, Kind::*, col};

    pub use super::runs::RUN_ID;
    pub const DETECTOR: ColumnSpec = col("detector", Str, false, "detector name, e.g. `pi`");
    pub const GAMMA: ColumnSpec = col("gamma", F64, false, "threshold, multiple of the bound");
    pub const N_C: ColumnSpec = col("n_c", U32, false, "confirmations, samples");
    pub const FALSE_ALARM: ColumnSpec = col("false_alarm", Bool, false, "any false alarm");
    pub const FA_EPISODES: ColumnSpec = col("fa_episodes", U32, false, "false-alarm episodes");
    pub const FA_TIME_S: ColumnSpec = col("fa_time_s", F64, false, "time in false alarm, s");
    pub const DETECTED: ColumnSpec = col(
        "detected",
        Bool,
        true,
        "the fault was detected (null without an engaged fault)",
    );
    pub const LATENCY_S: ColumnSpec = col("latency_s", F64, true, "detection latency, s");
    pub const FALL_S: ColumnSpec = col("fall_s", F64, true, "alarm falls back for good at, s");
    pub const OFF_AFTER_RELEASE_S: ColumnSpec = col(
        "off_after_release_s",
        F64,
        true,
        "alarm off after the release, s",
    );
}

/// `summary.parquet`: one row per (detector, gamma, n_c).
pub mod summary {
    use super::{ColumnSpec, Kind::*, col};

    pub use super::scores::{DETECTOR, GAMMA, N_C};
    pub const RUNS: ColumnSpec = col("runs", U64, false, "runs counted (not diverged)");
    pub const FAULT_RUNS: ColumnSpec = col("fault_runs", U64, false, "counted runs with a fault");
    pub const DIVERGED: ColumnSpec = col("diverged", U64, false, "runs diverged, counted apart");
    pub const FA_RUNS: ColumnSpec = col("fa_runs", U64, false, "runs with a false alarm");
    pub const FA_PROB: ColumnSpec = col("fa_prob", F64, true, "P(false alarm) per run");
    pub const FA_LO: ColumnSpec = col("fa_lo", F64, true, "its 95 % interval, low end");
    pub const FA_HI: ColumnSpec = col("fa_hi", F64, true, "its 95 % interval, high end");
    pub const MISSED: ColumnSpec = col("missed", U64, false, "fault runs not detected");
    pub const MD_PROB: ColumnSpec = col("md_prob", F64, true, "P(missed detection)");
    pub const MD_LO: ColumnSpec = col("md_lo", F64, true, "its 95 % interval, low end");
    pub const MD_HI: ColumnSpec = col("md_hi", F64, true, "its 95 % interval, high end");
    pub const LAT_P50: ColumnSpec = col("lat_p50", F64, true, "latency median, s");
    pub const LAT_P95: ColumnSpec = col("lat_p95", F64, true, "latency 95th percentile, s");
    pub const LAT_P99: ColumnSpec = col("lat_p99", F64, true, "latency 99th percentile, s");
    pub const LAT_MAX: ColumnSpec = col("lat_max", F64, true, "latency maximum, s");
    pub const FA_EPISODES: ColumnSpec = col(
        "fa_episodes",
        U64,
        false,
        "false-alarm episodes over all counted runs",
    );
    pub const HEALTHY_HOURS: ColumnSpec = col("healthy_hours", F64, false, "fault-free time, h");
    pub const FA_PER_HOUR: ColumnSpec = col(
        "fa_per_hour",
        F64,
        true,
        "false-alarm episodes per fault-free hour",
    );
}

/// `trace.parquet`: one row per sample of one run.
pub mod trace {
    use super::{ColumnSpec, Kind::*, PerDetector, col};

    pub const T: ColumnSpec = col("t", F64, false, "time, s");
    pub const X_C: ColumnSpec = col("x_c", F64, false, "command, m");
    pub const X_R: ColumnSpec = col("x_r", F64, false, "prefiltered reference, m");
    pub const X: ColumnSpec = col("x", F64, false, "true rod position, m");
    pub const V: ColumnSpec = col("v", F64, false, "true rod velocity, m/s");
    pub const P: ColumnSpec = col(
        "p",
        F64,
        true,
        "chamber pressure difference, Pa (null on the reduced plant)",
    );
    pub const Y: ColumnSpec = col("y", F64, false, "measured position, m");
    pub const F_AERO: ColumnSpec = col("f_aero", F64, false, "aerodynamic load, N");
    pub const F_HAT: PerDetector = PerDetector {
        prefix: "f_hat_",
        kind: F64,
        nullable: false,
        doc: "the detector's load estimate, N",
    };
    pub const BOUND: ColumnSpec = col("bound", F64, false, "bound K_MAX |y| + F_0MAX, N");
    pub const ALARM: PerDetector = PerDetector {
        prefix: "alarm_",
        kind: Bool,
        nullable: false,
        doc: "the detector's decision at the grid's first threshold",
    };
    pub const JAMMED: ColumnSpec = col("jammed", Bool, false, "the rod is locked");
    pub const FAULT_ACTIVE: ColumnSpec = col("fault_active", Bool, false, "a fault is engaged");
}

/// A column of which each randomised quantity of a rare-event estimate has its own, named
/// `<prefix><quantity>` with the quantity's campaign key, dots as underscores
/// (`z_truth_b`, `x_load_f_0`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PerQuantity {
    pub prefix: &'static str,
    pub kind: Kind,
    pub nullable: bool,
    pub doc: &'static str,
}

impl PerQuantity {
    /// The column of the quantity of campaign key `key` (e.g. `truth.b`).
    pub fn of(&self, key: &str) -> ColumnSpec {
        ColumnSpec {
            name: Cow::Owned(format!("{}{}", self.prefix, key.replace('.', "_"))),
            kind: self.kind,
            nullable: self.nullable,
            doc: self.doc,
        }
    }
}

pub mod sobol;
pub mod worst;

/// The files of `eha-mc rare`: `rare_runs.parquet` (one row per run), `rare_levels.parquet`
/// (one row per stage, with the proposal its runs were drawn from) and `rare_summary.parquet`
/// (one row: the estimate).
pub mod rare {
    use super::{ColumnSpec, Kind::*, PerQuantity, col};

    pub use super::runs::{DIVERGED_REASON, HEALTHY_TIME_S, NOISE_SEED, RUN_ID};
    pub const STAGE: ColumnSpec = col(
        "stage",
        U32,
        false,
        "0, 1, ...: the adaptive levels; the last stage is the final importance sampling",
    );
    pub const FINAL: ColumnSpec = col(
        "final",
        Bool,
        false,
        "the run is of the final stage, the only one the estimate is from",
    );
    pub const LOG_WEIGHT: ColumnSpec = col(
        "log_weight",
        F64,
        false,
        "ln(nominal density / proposal density) at the run's z",
    );
    pub const WEIGHT: ColumnSpec = col("weight", F64, false, "likelihood ratio, exp(log_weight)");
    pub const SCORE: ColumnSpec = col(
        "score",
        F64,
        true,
        "the run's fa_gamma at n_c for the detector (largest gamma with a false alarm), \
         capped at gamma; null below the score floor",
    );
    pub const FALSE_ALARM: ColumnSpec = col(
        "false_alarm",
        Bool,
        false,
        "the run false-alarms at (detector, gamma, n_c): score >= gamma",
    );
    pub const DIVERGED: ColumnSpec = col("diverged", Bool, false, "the run diverged");
    pub const Z: PerQuantity = PerQuantity {
        prefix: "z_",
        kind: F64,
        nullable: false,
        doc: "the run's standard-normal coordinate of a tilted quantity",
    };
    pub const X: PerQuantity = PerQuantity {
        prefix: "x_",
        kind: F64,
        nullable: false,
        doc: "the quantity's value in the run (its unit as in the campaign file)",
    };

    pub const THRESHOLD: ColumnSpec = col(
        "threshold",
        F64,
        false,
        "the stage's level: its (1 - rho) score quantile, capped at gamma (gamma for the final stage)",
    );
    pub const RUNS: ColumnSpec = col("runs", U64, false, "runs of the stage");
    pub const CHAIN: ColumnSpec = col(
        "chain",
        U32,
        false,
        "the chain of adaptive levels (0: from the nominal distribution; k: from the k-th --start); on a final-stage row, the chain whose proposal the component is, or the number of chains for the defensive component (the nominal distribution itself)",
    );
    pub const SHARE: ColumnSpec = col(
        "share",
        F64,
        true,
        "on a final-stage row, the component's share of the final mixture (its runs over the final runs); null on an adaptive level",
    );
    pub const CHAINS: ColumnSpec = col(
        "chains",
        U32,
        false,
        "chains of adaptive levels whose proposals make up the final mixture (1 + the --start folders)",
    );
    pub const DEFENSIVE: ColumnSpec = col(
        "defensive",
        F64,
        false,
        "the nominal distribution's share of the final mixture (defensive importance sampling; every weight is at most its inverse); 0: none",
    );
    pub const ELITE: ColumnSpec = col(
        "elite",
        U64,
        false,
        "runs at or above the threshold (those the next proposal is fitted on; the hits of the final stage)",
    );
    pub const MEAN: PerQuantity = PerQuantity {
        prefix: "mean_",
        kind: F64,
        nullable: false,
        doc: "the proposal's mean in the quantity's standard-normal coordinate",
    };
    pub const SD: PerQuantity = PerQuantity {
        prefix: "sd_",
        kind: F64,
        nullable: false,
        doc: "the proposal's standard deviation in that coordinate",
    };

    pub use super::scores::{DETECTOR, GAMMA, N_C};
    pub const METHOD: ColumnSpec = col("method", Str, false, "the estimator and its assumptions");
    pub const INTERVAL_METHOD: ColumnSpec = col("interval_method", Str, false, "the interval");
    pub const P: ColumnSpec = col(
        "p_false_alarm",
        F64,
        false,
        "P(false alarm) per fault-free run of the campaign's box",
    );
    pub const STD_ERROR: ColumnSpec = col("std_error", F64, false, "its standard error");
    pub const LO: ColumnSpec = col(
        "lo",
        F64,
        true,
        "its 95 % interval, low end; null without a hit",
    );
    pub const HI: ColumnSpec = col(
        "hi",
        F64,
        true,
        "its 95 % interval, high end; null without a hit",
    );
    pub const HITS: ColumnSpec = col("hits", U64, false, "final-stage runs with a false alarm");
    pub const FINAL_RUNS: ColumnSpec = col("final_runs", U64, false, "runs of the final stage");
    pub const TOTAL_RUNS: ColumnSpec = col("total_runs", U64, false, "runs simulated in all");
    pub const LEVELS: ColumnSpec = col("levels", U32, false, "adaptive levels");
    pub const REACHED: ColumnSpec = col(
        "reached",
        Bool,
        false,
        "the levels reached gamma (else they stalled and the final proposal is fitted to a lower level: see hit_ess)",
    );
    pub const ESS: ColumnSpec = col(
        "ess",
        F64,
        false,
        "Kish effective sample size of the final stage's weights",
    );
    pub const HIT_ESS: ColumnSpec = col(
        "hit_ess",
        F64,
        false,
        "Kish effective sample size of the hits' weights (trust the interval when in the tens or more)",
    );
    pub const DIVERGED_RUNS: ColumnSpec = col(
        "diverged_runs",
        U64,
        false,
        "final-stage runs that diverged",
    );
    pub const SCORE_FLOOR: ColumnSpec = col("score_floor", F64, false, "lowest score resolved");
    pub const SEED: ColumnSpec = col("seed", U64, false, "seed of the draws and the noise");
    pub const RHO: ColumnSpec = col(
        "rho",
        F64,
        false,
        "share of a level's runs kept (the first level's, in the summary; the final stage's hits share in its levels row)",
    );
    pub const RUNS_PER_LEVEL: ColumnSpec =
        col("runs_per_level", U64, false, "runs per adaptive level");
    pub const ADAPT_SCALE: ColumnSpec = col(
        "adapt_scale",
        Bool,
        false,
        "the proposal's scales were adapted (else only its mean)",
    );
}

/// The columns of `rare_runs.parquet`, in file order, for the quantities of campaign keys
/// `quantities`, of which `tilted` have standard-normal coordinates.
pub fn rare_runs_columns(quantities: &[&str], tilted: &[&str]) -> Vec<ColumnSpec> {
    use rare::*;
    let mut columns = vec![RUN_ID, STAGE, FINAL, LOG_WEIGHT, WEIGHT, SCORE, FALSE_ALARM];
    columns.extend(tilted.iter().map(|q| Z.of(q)));
    columns.extend(quantities.iter().map(|q| X.of(q)));
    columns.extend([NOISE_SEED, DIVERGED, DIVERGED_REASON, HEALTHY_TIME_S]);
    columns
}

/// The columns of `rare_levels.parquet`, in file order.
pub fn rare_levels_columns(tilted: &[&str]) -> Vec<ColumnSpec> {
    use rare::*;
    let mut columns = vec![STAGE, CHAIN, SHARE, THRESHOLD, RUNS, ELITE, RHO];
    columns.extend(tilted.iter().map(|q| MEAN.of(q)));
    columns.extend(tilted.iter().map(|q| SD.of(q)));
    columns
}

/// The columns of `rare_summary.parquet`, in file order: the estimate, then the first chain's
/// final proposal (mean and standard deviation per tilted quantity, as in
/// `rare_levels.parquet`, whose final-stage rows hold every component of the mixture).
pub fn rare_summary_columns(tilted: &[&str]) -> Vec<ColumnSpec> {
    use rare::*;
    let mut columns = vec![
        DETECTOR,
        GAMMA,
        N_C,
        P,
        STD_ERROR,
        LO,
        HI,
        HITS,
        FINAL_RUNS,
        TOTAL_RUNS,
        LEVELS,
        REACHED,
        ESS,
        HIT_ESS,
        DIVERGED_RUNS,
        SCORE_FLOOR,
        SEED,
        RHO,
        RUNS_PER_LEVEL,
        ADAPT_SCALE,
        CHAINS,
        DEFENSIVE,
        METHOD,
        INTERVAL_METHOD,
    ];
    columns.extend(tilted.iter().map(|q| MEAN.of(q)));
    columns.extend(tilted.iter().map(|q| SD.of(q)));
    columns
}

/// The columns of `runs.parquet`, in file order, for runs scored by `detectors` at the
/// confirmation counts `confirmations` (the grid's, in its order).
pub fn runs_columns(detectors: &[&str], confirmations: &[u32]) -> Vec<ColumnSpec> {
    use runs::*;
    let mut columns = vec![RUN_ID, PLANT];
    columns.extend(SAMPLED);
    columns.extend([
        FAULT_KIND,
        ONSET_S,
        DURATION_S,
        JAM_LOCK,
        X_J,
        A_V,
        M_F,
        F_X,
        ENGAGED_S,
        RELEASED_S,
        DIVERGED,
        DIVERGED_REASON,
        DIVERGED_AT_S,
        SAMPLES,
        HEALTHY_TIME_S,
        NOISE_SEED,
    ]);
    columns.extend(detectors.iter().map(|d| PEAK_RATIO.of(d)));
    for d in detectors {
        columns.extend(confirmations.iter().map(|&n_c| FA_GAMMA.of(d, n_c)));
    }
    columns
}

/// The columns of `scores.parquet`, in file order.
pub fn scores_columns() -> Vec<ColumnSpec> {
    use scores::*;
    vec![
        RUN_ID,
        DETECTOR,
        GAMMA,
        N_C,
        FALSE_ALARM,
        FA_EPISODES,
        FA_TIME_S,
        DETECTED,
        LATENCY_S,
        FALL_S,
        OFF_AFTER_RELEASE_S,
    ]
}

/// The columns of `summary.parquet`, in file order.
pub fn summary_columns() -> Vec<ColumnSpec> {
    use summary::*;
    vec![
        DETECTOR,
        GAMMA,
        N_C,
        RUNS,
        FAULT_RUNS,
        DIVERGED,
        FA_RUNS,
        FA_PROB,
        FA_LO,
        FA_HI,
        MISSED,
        MD_PROB,
        MD_LO,
        MD_HI,
        LAT_P50,
        LAT_P95,
        LAT_P99,
        LAT_MAX,
        FA_EPISODES,
        HEALTHY_HOURS,
        FA_PER_HOUR,
    ]
}

/// The columns of `trace.parquet`, in file order, for a run with `detectors`.
pub fn trace_columns(detectors: &[&str]) -> Vec<ColumnSpec> {
    use trace::*;
    let mut columns = vec![T, X_C, X_R, X, V, P, Y, F_AERO];
    columns.extend(detectors.iter().map(|d| F_HAT.of(d)));
    columns.push(BOUND);
    columns.extend(detectors.iter().map(|d| ALARM.of(d)));
    columns.extend([JAMMED, FAULT_ACTIVE]);
    columns
}

/// The first column of `table` that is not `expected` in kind or place, as a reason for a
/// message; `None` when the table has exactly these columns in this order.
pub fn mismatch(expected: &[ColumnSpec], table: &eha_store::Table) -> Option<String> {
    for (i, spec) in expected.iter().enumerate() {
        match table.columns.get(i) {
            Some(c) if spec.matches(c) => {}
            Some(c) if c.name == spec.name => {
                return Some(format!(
                    "column `{}` holds {}, not {}",
                    spec.name,
                    c.data.type_name(),
                    spec.data_kind()
                ));
            }
            _ => return Some(format!("column `{}` is missing", spec.name)),
        }
    }
    table
        .columns
        .get(expected.len())
        .map(|extra| format!("column `{}` is not one of this file's", extra.name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_in_each_file() {
        for list in [
            runs_columns(&["pi", "fo"], &[1, 5, 20]),
            scores_columns(),
            summary_columns(),
            trace_columns(&["pi", "fo"]),
            rare_runs_columns(
                &["truth.b", "load.f_0", "command.period"],
                &["truth.b", "load.f_0"],
            ),
            rare_levels_columns(&["truth.b", "load.f_0"]),
            rare_summary_columns(&["truth.b", "load.f_0"]),
            worst::history_columns(&["truth.b", "load.f_0", "fault.jam.lock"]),
            sobol::indices_columns(),
            sobol::runs_columns(&["truth.b", "load.f_0"], &["pi", "fo"]),
        ] {
            let mut names: Vec<&str> = list.iter().map(ColumnSpec::name).collect();
            let n = names.len();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), n, "{names:?}");
        }
    }

    #[test]
    fn per_detector_columns_take_any_name() {
        assert_eq!(
            runs::PEAK_RATIO.of("kalman_2").name(),
            "peak_ratio_kalman_2"
        );
        assert_eq!(trace::ALARM.of("pi").name(), "alarm_pi");
        assert_eq!(runs::FA_GAMMA.of("fo", 20).name(), "fa_gamma_n20_fo");
        assert_eq!(trace::F_HAT.of("fo").data_kind(), "f64");
    }

    #[test]
    #[should_panic(expected = "wrong kind")]
    fn a_column_of_the_wrong_kind_is_a_bug() {
        let _ = runs::RUN_ID.column(vec![1.0]);
    }

    #[test]
    fn a_mismatch_names_the_column() {
        let table = eha_store::Table::from_columns(vec![
            scores::RUN_ID.column(vec![0u64]),
            Column::u64("detector", vec![1]),
        ])
        .unwrap();
        let why = mismatch(&scores_columns()[..2], &table).unwrap();
        assert!(why.contains("`detector` holds u64, not String"), "{why}");
        let both = eha_store::Table::from_columns(vec![
            scores::RUN_ID.column(vec![0u64]),
            scores::DETECTOR.column(vec!["pi".to_owned()]),
        ])
        .unwrap();
        let why = mismatch(&scores_columns()[..3], &both).unwrap();
        assert_eq!(why, "column `gamma` is missing");
        let why = mismatch(&scores_columns()[..1], &table).unwrap();
        assert!(why.contains("`detector` is not one"), "{why}");
        assert_eq!(
            mismatch(&scores_columns()[..2], &eha_store::Table::new()).as_deref(),
            Some("column `run_id` is missing")
        );
    }
}
