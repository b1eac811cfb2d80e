//! hubod, the hubo-rs daemon: one 100 Hz loop between a backend (kinematic, simulator or CAN)
//! and the iceoryx2 channels that clients use.
//!
//! - [`control`]: pure control core (reference merge, safety, filter); [`update`]: the cycle's
//!   update stage around it
//! - [`daemon`]: the loop; [`commands`]: the command channel and its answers
//! - [`host`]: the channel process (every iceoryx2 port), [`supervisor`]: keeps one running,
//!   [`link`]: the rings between it and the loop
//! - [`config`]: the TOML configuration
//! - [`traj`]: trajectories, validated off the loop and run inside it
//! - [`timing`], [`rt`], [`logq`]: deadlines, real-time set-up, logging off the loop

#![warn(missing_docs)]

pub mod commands;
pub mod config;
pub mod control;
pub mod daemon;
pub mod estop;
pub mod host;
pub mod link;
pub mod lockstep;
pub mod logq;
pub mod notify;
pub mod publish;
pub mod rt;
pub mod stall;
pub mod supervisor;
pub mod timing;
pub mod traj;
pub mod update;
pub mod worker;

pub use config::Config;
pub use daemon::Daemon;
