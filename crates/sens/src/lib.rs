//! Variance-based sensitivity of a campaign's objectives: which randomised quantities, alone
//! and with their interactions, make a detector's fault-free peak ratio or its detection
//! latency vary (first-order and total Sobol indices).
//!
//! - [`saltelli`]: the Saltelli design on a scrambled Sobol sequence and the Saltelli 2010 /
//!   Jansen estimators with bootstrap intervals, for any function of the unit cube (tested on
//!   the Ishigami function's closed-form indices).
//! - [`eha`]: the harness's objectives over a campaign's quantities, drawn by their
//!   distributions, evaluated in the SIMD lanes (`eha_worst`'s box and objectives).
//!
//! Where the Spearman ranking of a campaign report (`drivers.svg`) sees monotone effects of one
//! quantity at a time, the total index also counts a quantity's interactions, and the gap
//! `ST_i - S_i` is their share.

pub mod eha;
pub mod saltelli;

pub use saltelli::{Design, Estimate, FactorIndices, Indices, Matrix, Point};

#[derive(Debug, thiserror::Error)]
pub enum SensError {
    /// An option or a campaign that cannot be studied; the message names it.
    #[error("{0}")]
    Settings(String),
}
