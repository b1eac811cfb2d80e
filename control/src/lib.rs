//! Control at the loop's rate, pure logic: what hubod's cycle computes from the measured state
//! for the controllers that run inside it. No I/O; every buffer is allocated when a type is
//! built, so an update allocates nothing and its work is bounded.
//!
//! - [`filter`]: first-order low-pass filters by cut-off frequency.
//! - [`estimate`]: the [`Estimator`](estimate::Estimator): joint velocity, FT wrenches, pelvis
//!   attitude from the IMU, the feet's centres of pressure and ZMP, the support phase.
//! - [`climb`]: the [`Climber`](climb::Climber): a planned ladder climb played primitive by
//!   primitive, each change of stance gated by the exact stability method (beside the loop).
//! - [`controller`]: the interface of a controller in the cycle ([`LoopController`]).
//! - [`preview`]: ZMP preview control of the cart-table model (Kajita et al. 2003).
//! - [`walk`]: the [`Walker`](walk::Walker): footsteps generated ahead, the whole COM by preview
//!   control, the legs by closed-form IK.
//! - [`stabilizer`]: the walk's feedback: the measured DCM against the plan's, and each foot's
//!   ankle turned until its centre of pressure is where that wants it.

pub mod climb;
pub mod controller;
pub mod estimate;
pub mod filter;
pub mod preview;
pub mod stabilizer;
pub mod walk;

pub use controller::LoopController;

pub use estimate::{Estimate, EstimatorSettings, Support};
