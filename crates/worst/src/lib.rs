//! Worst-case search: the scenario of a campaign's box that maximises an objective, found by
//! an optimiser rather than hoped for by sampling (the industrial practice of validating a
//! jamming detector: the worst combination of parameters is where a threshold fails).
//!
//! - [`space`]: the box, each randomised quantity as a coordinate in `[0, 1]` over its support.
//! - [`Objective`]: what is maximised, for a batch of points of the unit box at once.
//! - [`search`]: particle swarm optimisation (argmin's) over the box, every evaluation
//!   recorded; [`random_search`], plain sampling of the same box, the yardstick.
//! - [`eha`]: the harness's objectives: a detector's fault-free peak ratio, or its detection
//!   latency for a fault kind, evaluated in the SIMD lanes.
//!
//! ```
//! use eha_worst::{Objective, Settings, search};
//!
//! /// A peak of height 1 at (0.8, 0.1, 0.3).
//! struct Peak;
//! impl Objective for Peak {
//!     type Facts = ();
//!     fn dim(&self) -> usize { 3 }
//!     fn evaluate(&self, points: &[Vec<f64>]) -> Vec<(f64, ())> {
//!         let at = [0.8, 0.1, 0.3];
//!         points.iter().map(|p| {
//!             let d2: f64 = p.iter().zip(at).map(|(x, a)| (x - a) * (x - a)).sum();
//!             (1.0 - d2, ())
//!         }).collect()
//!     }
//! }
//! let outcome = search(&Peak, &Settings { evaluations: 600, particles: 20, seed: 1 })?;
//! assert_eq!(outcome.history.len(), 600);
//! assert!(outcome.worst().value > 0.999);
//! # Ok::<(), eha_worst::WorstError>(())
//! ```

pub mod eha;
pub mod search;
pub mod space;

pub use search::{Evaluation, Outcome, Settings, random_search, search};

/// What a search maximises. `evaluate` takes a whole generation at once (the SIMD lanes run
/// many scenarios together) and returns one value per point, in order, with what else the
/// evaluation found out.
pub trait Objective: Sync {
    type Facts: Send;
    /// Coordinates of the unit box.
    fn dim(&self) -> usize;
    /// The value at each point (each of `dim()` coordinates in `[0, 1]`), in order.
    fn evaluate(&self, points: &[Vec<f64>]) -> Vec<(f64, Self::Facts)>;
}

#[derive(Debug, thiserror::Error)]
pub enum WorstError {
    /// An option or a campaign that cannot be searched; the message names it.
    #[error("{0}")]
    Settings(String),
    /// The optimiser failed (a bug rather than an input: its settings are checked first).
    #[error("the optimiser failed: {0}")]
    Optimiser(String),
}

#[cfg(test)]
mod tests {
    #[test]
    fn errors_cross_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<super::WorstError>();
    }
}
