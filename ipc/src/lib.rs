//! hubo-rs inter-process channels.
//!
//! hubod publishes the robot's state and takes references and commands over iceoryx2 shared
//! memory; this crate holds the service names, the wire types and typed ends for both sides, so
//! that a client program is a few lines:
//!
//! ```no_run
//! use hubo_ipc::{Instance, Pose};
//! let mut pose = Pose::connect(&Instance::resolve(None)?)?;
//! pose["REP"] = -std::f64::consts::FRAC_PI_2; // OpenHubo's name for the right elbow
//! pose["LEB"] = -1.0;
//! pose.send()?;
//! # Ok::<(), hubo_ipc::IpcError>(())
//! ```
//!
//! What every wire type promises is written once, at the top of [`wire`].

#![warn(missing_docs)]

pub mod access;
pub mod channels;
pub mod estop;
pub mod owner_writable;
pub mod slots;
pub mod wire;

pub mod pose;

pub use channels::{
    BoardParamsPublisher, BoardParamsReader, CommandClient, CommandServer, Endpoint, Framed,
    Instance, IpcError, LatestPublisher, LatestReader, Leftovers, RefReceiver, RefSender, Request,
    RequestClient, RequestServer, ScenePublisher, SceneReader, SendFailed, SourceId,
    StabilityPublisher, StabilityReader, StatePublisher, StateReader, TrajClient, TrajServer,
    monotonic_ns,
};
pub use pose::Pose;
pub use slots::{JOINT_NAMES, NUM_SLOTS, UnknownJoint, joint_slot, slot_of};
