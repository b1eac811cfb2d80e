//! Control at the loop's rate, pure logic: what hubod's cycle computes from the measured state
//! for the controllers that run inside it. No I/O; every buffer is allocated when a type is
//! built, so an update allocates nothing and its work is bounded.
//!
//! - [`filter`]: first-order low-pass filters by cut-off frequency.
//! - [`estimate`]: the [`Estimator`](estimate::Estimator): joint velocity, FT wrenches, pelvis
//!   attitude from the IMU, the feet's centres of pressure and ZMP, the support phase.

pub mod estimate;
pub mod filter;

pub use estimate::{Estimate, EstimatorSettings, Support};
