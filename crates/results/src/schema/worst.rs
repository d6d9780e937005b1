//! `worst_history.parquet` (`eha-mc worst-case`): one row per evaluation of the objective, in
//! the order the search asked for them.

use super::{ColumnSpec, Kind::*, PerQuantity, col};

pub use super::runs::{DIVERGED, DIVERGED_REASON, NOISE_SEED};

pub const EVALUATION: ColumnSpec = col(
    "evaluation",
    U64,
    false,
    "0, 1, ...: the order of evaluation",
);
pub const GENERATION: ColumnSpec = col(
    "generation",
    U32,
    false,
    "the swarm's generation (0: its initial positions); 0 throughout a random search",
);
pub const VALUE: ColumnSpec = col(
    "value",
    F64,
    false,
    "the objective: the fault-free peak ratio, or the latency in s (a miss: the run's \
     duration; -inf when no fault engaged)",
);
pub const BEST_SO_FAR: ColumnSpec = col(
    "best_so_far",
    F64,
    false,
    "the largest value up to and including this evaluation",
);
pub const WORST: ColumnSpec = col(
    "worst",
    Bool,
    false,
    "this evaluation is the worst case (the first of the largest value), the one worst.toml replays",
);
pub const ENGAGED: ColumnSpec = col(
    "engaged",
    Bool,
    false,
    "a fault engaged (false throughout a fault-free objective)",
);
pub const DETECTED: ColumnSpec = col(
    "detected",
    Bool,
    true,
    "the fault was detected at the threshold; null when no fault engaged",
);
pub const U: PerQuantity = PerQuantity {
    prefix: "u_",
    kind: F64,
    nullable: false,
    doc: "the evaluation's coordinate of the quantity in the unit box, 0 to 1",
};
pub const X: PerQuantity = PerQuantity {
    prefix: "x_",
    kind: F64,
    nullable: false,
    doc: "the quantity's value (its unit as in the campaign file)",
};

/// The columns of `worst_history.parquet`, in file order, for the quantities of campaign keys
/// `quantities` (`truth.b`, `load.f_0`).
pub fn history_columns(quantities: &[&str]) -> Vec<ColumnSpec> {
    let mut columns = vec![EVALUATION, GENERATION, VALUE, BEST_SO_FAR, WORST];
    columns.extend(quantities.iter().map(|q| U.of(q)));
    columns.extend(quantities.iter().map(|q| X.of(q)));
    columns.extend([NOISE_SEED, DIVERGED, DIVERGED_REASON, ENGAGED, DETECTED]);
    columns
}
