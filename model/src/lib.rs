//! hubo-rs robot model.
//!
//! For now: the joint table of a robot variant — which of Hubo-ACH's 42 slots it drives and each
//! joint's position, velocity and torque limits, loaded from a data file (`data/drchubo.toml`).
//! Slot order and names are the wire contract and live in [`hubo_ipc::slots`].

#![warn(missing_docs)]

mod joint_table;

pub use joint_table::{JointLimits, JointTable, ModelError};
