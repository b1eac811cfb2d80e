//! The `sim` backend of hubod: our DRC-Hubo-class robot ([`hubo_model::Robot`]) as a rapier3d
//! reduced-coordinate multibody in a [`hubo_model::Scene`], driven by the thesis's servo model,
//! with FT sensors from the contact forces on the pads and an IMU in the pelvis.
//!
//! One control period (`Backend::read` with its `dt`) is several fixed physics steps
//! ([`SimConfig::dt`], default 1 ms). The same inputs give the same state, bit for bit: the
//! world is stepped on one thread with fixed steps and no wall-clock input.
//!
//! Limitations, for now: the neck (NKY, NK1, NK2) is not in the URDF and follows its command at
//! its velocity limit, as in the kinematic backend; self-collisions between robot links are off
//! (scene contacts only); the start pose is the home pose (a base pose may be given).

#![warn(missing_docs)]

pub mod servo;
mod world;

pub use servo::{Servo, ServoGains};
pub use world::{SimBackend, SimConfig, SimError};
