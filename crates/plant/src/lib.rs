//! Physics of an electro-hydrostatic actuator (EHA) moving an aircraft control surface.
//!
//! Two truth plants under PD position control (spec `shared/spec/eha-model.md` sections 1-5):
//! the full nonlinear model of paper eq. 16 ([`FullPlant`], stiff: a hydraulic-motor pair
//! near 3.8e3 rad/s) and the reduced closed loop of eq. 18 ([`ReducedPlant`]), both behind
//! the one-method [`Plant`] trait. [`ClosedLoop`] adds the square-wave command, its prefilter,
//! a fault and the fixed-step integrator, and advances one sample period at a time;
//! [`FullLanes`] and [`ReducedLanes`] advance many loops of either plant at once in SIMD
//! lanes, with the same results bit for bit. [`reference_runs`] holds the runs the tests and examples check them on.
//! [`Params::linearised_loop`] is the full loop linearised at mid-stroke, the design model of the
//! full-order residual generator on the full plant.
//!
//! ```
//! use eha_plant::{AeroLoad, ClosedLoop, FullPlant, Params, Prefilter, SquareWave};
//!
//! let plant = FullPlant::new(Params::default(), AeroLoad::default());
//! let mut sim = ClosedLoop::new(plant, SquareWave::default(), Prefilter::default(), None, 1e-3, 4);
//! for _ in 0..2000 {
//!     sim.advance().expect("the paper's plant is stable");
//! }
//! // Two seconds after the 0.2 m step the rod has settled near the command.
//! assert!((sim.position() - 0.2).abs() < 0.005);
//! ```

mod closed_loop;
mod command;
mod events;
mod fault;
mod lanes;
mod lawson;
mod linear;
mod model;
mod params;
pub mod reference_runs;
mod rk4;

pub use closed_loop::{ClosedLoop, Divergence, DivergenceReason};
pub use command::{Prefilter, SquareWave};
pub use fault::{Effect, Fault, FaultKind, Phase};
pub use lanes::{FaultLanes, FullLanes, LaneRun, ReducedLanes, ReducedRun};
pub use lawson::{Integrator, TABLE_POINTS};
pub use model::{
    FullCoefficients, FullPlant, FullState, LAWSON_REMAINDER_FORCE, LAWSON_SMOOTH_STIFFNESS, Plant,
    ReducedCoefficients, ReducedPlant, ReducedState,
};
pub use params::{AeroLoad, LoadForm, Params, Reduced, holds_at_rest, sgn};
