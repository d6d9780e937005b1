//! The files of `eha-mc sensitivity`: `sobol_indices.parquet` (one row per detector and
//! factor: the first-order and total indices with their bootstrap intervals) and
//! `sobol_runs.parquet` (one row per evaluation of the Saltelli design).

use super::{ColumnSpec, Kind::*, PerDetector, PerQuantity, col};

pub use super::runs::{DIVERGED, DIVERGED_REASON, NOISE_SEED};

pub const DETECTOR: ColumnSpec = col("detector", Str, false, "the detector, by name");
pub const FACTOR: ColumnSpec = col(
    "factor",
    Str,
    false,
    "the factor: a quantity's campaign key (truth.b, load.f_0), or sensor.noise for the \
     sensor-noise realisation",
);
pub const FIRST: ColumnSpec = col(
    "first",
    F64,
    false,
    "first-order index S_i (Saltelli et al. 2010): the share of the objective's variance the \
     factor explains alone",
);
pub const FIRST_LO: ColumnSpec = col("first_lo", F64, false, "bootstrap 2.5 % percentile of S_i");
pub const FIRST_HI: ColumnSpec = col("first_hi", F64, false, "bootstrap 97.5 % percentile of S_i");
pub const TOTAL: ColumnSpec = col(
    "total",
    F64,
    false,
    "total index ST_i (Jansen 1999): the share the factor explains with all its interactions",
);
pub const TOTAL_LO: ColumnSpec = col("total_lo", F64, false, "bootstrap 2.5 % percentile of ST_i");
pub const TOTAL_HI: ColumnSpec = col(
    "total_hi",
    F64,
    false,
    "bootstrap 97.5 % percentile of ST_i",
);
pub const MEAN: ColumnSpec = col(
    "mean",
    F64,
    false,
    "the objective's mean over the design's A and B rows",
);
pub const VARIANCE: ColumnSpec = col(
    "variance",
    F64,
    false,
    "the objective's variance over the design's A and B rows, which the indices split",
);
pub const ROWS: ColumnSpec = col(
    "rows",
    U64,
    false,
    "base rows in the estimate (those whose every evaluation has a value)",
);

pub const EVALUATION: ColumnSpec = col("evaluation", U64, false, "0, 1, ...: evaluation order");
pub const MATRIX: ColumnSpec = col(
    "matrix",
    Str,
    false,
    "A, B, or AB (A with the column of `swapped` from B)",
);
pub const ROW: ColumnSpec = col("row", U64, false, "the base row j, 0 to n - 1");
pub const SWAPPED: ColumnSpec = col(
    "swapped",
    Str,
    true,
    "for an AB row, the factor whose column comes from B; null for A and B",
);
pub const U: PerQuantity = PerQuantity {
    prefix: "u_",
    kind: F64,
    nullable: false,
    doc: "the point's coordinate of the quantity in the unit cube, 0 to 1",
};
pub const X: PerQuantity = PerQuantity {
    prefix: "x_",
    kind: F64,
    nullable: false,
    doc: "the quantity's value: its inverse distribution function at u (unit as in the \
          campaign file)",
};
pub const VALUE: PerDetector = PerDetector {
    prefix: "value_",
    kind: F64,
    nullable: false,
    doc: "the objective for the detector: the fault-free peak ratio, or the latency in s (a \
          miss: the run's duration; -inf when no fault engaged)",
};

/// The columns of `sobol_indices.parquet`.
pub fn indices_columns() -> Vec<ColumnSpec> {
    vec![
        DETECTOR, FACTOR, FIRST, FIRST_LO, FIRST_HI, TOTAL, TOTAL_LO, TOTAL_HI, MEAN, VARIANCE,
        ROWS,
    ]
}

/// The columns of `sobol_runs.parquet` for the quantities of campaign keys `quantities` and
/// the detectors `detectors`.
pub fn runs_columns(quantities: &[&str], detectors: &[&str]) -> Vec<ColumnSpec> {
    let mut columns = vec![EVALUATION, MATRIX, ROW, SWAPPED];
    columns.extend(quantities.iter().map(|q| U.of(q)));
    columns.extend(quantities.iter().map(|q| X.of(q)));
    columns.extend([NOISE_SEED, DIVERGED, DIVERGED_REASON]);
    columns.extend(detectors.iter().map(|d| VALUE.of(d)));
    columns
}
