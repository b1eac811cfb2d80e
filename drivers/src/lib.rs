//! hubo-rs backends: what hubod drives.
//!
//! hubod owns exactly one [`Backend`], chosen at start; it does not know which one it drives.
//! Like ros2_control's hardware interface, [`Backend::read`] and [`Backend::write`] are called
//! from the real-time loop once per cycle and must not allocate or block; [`Backend::start`] and
//! [`Backend::stop`] are not real-time.

#![warn(missing_docs)]

mod backend;
pub mod can;
pub mod kinematic;

pub use backend::{
    Backend, BackendError, BoardCommand, Command, CommandFault, ComplyGains, Hold, HoldAt,
    Measured, NO_BOARDS, Refusal, follow,
};
pub use kinematic::KinematicBackend;
