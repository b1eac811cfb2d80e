//! `Pose`: OpenHubo's `pose['REP'] = -pi/2; pose.send()` in Rust.

use core::ops::{Index, IndexMut};

use crate::channels::{Endpoint, Instance, IpcError, RefSender};
use crate::slots::{UnknownJoint, joint_slot};
use crate::wire::{RefFrame, RefKind, RefMode};

/// A set of joint goals that is sent as one masked reference frame. Only the joints set here are
/// sent; other clients' joints are left alone.
pub struct Pose {
    // Keeps the node alive as long as the sender.
    _endpoint: Endpoint,
    sender: RefSender,
    frame: RefFrame,
    mode: RefMode,
}

impl Pose {
    /// Connects to the hubod of `instance` as a set-point client (goals are held until replaced).
    pub fn connect(instance: &Instance) -> Result<Self, IpcError> {
        Self::connect_as(instance, RefKind::Setpoint)
    }

    /// Connects with a chosen [`RefKind`]: a [`RefKind::Stream`] client must send at least every
    /// `ref_timeout_s` of hubod's config or its joints are held.
    pub fn connect_as(instance: &Instance, kind: RefKind) -> Result<Self, IpcError> {
        let endpoint = Endpoint::new(instance, &format!("pose-{}", std::process::id()))?;
        let sender = endpoint.ref_sender()?;
        Ok(Self {
            _endpoint: endpoint,
            sender,
            frame: RefFrame::empty(kind),
            mode: RefMode::Filter,
        })
    }

    /// Mode for joints set from now on (default: filter).
    pub fn set_mode(&mut self, mode: RefMode) {
        self.mode = mode;
    }

    /// Sets one joint's goal by name or alias; unknown names are an error that suggests names.
    pub fn set(&mut self, joint: &str, value: f64) -> Result<(), UnknownJoint> {
        let slot = joint_slot(joint)?;
        self.frame.set(slot, value, self.mode);
        Ok(())
    }

    /// Forgets every goal set so far.
    pub fn clear(&mut self) {
        self.frame.mask = 0;
    }

    /// The frame as it would be sent.
    pub fn frame(&self) -> &RefFrame {
        &self.frame
    }

    /// Sends the goals set so far.
    pub fn send(&mut self) -> Result<(), IpcError> {
        self.sender.send(&self.frame)
    }
}

impl Index<&str> for Pose {
    type Output = f64;
    /// Panics on an unknown joint name (like a map index); use [`Pose::set`] to get an error.
    fn index(&self, joint: &str) -> &f64 {
        let slot = joint_slot(joint).unwrap_or_else(|e| panic!("{e}"));
        &self.frame.value[slot]
    }
}

impl IndexMut<&str> for Pose {
    /// Marks the joint as set, in the current mode. Panics on an unknown joint name.
    fn index_mut(&mut self, joint: &str) -> &mut f64 {
        let slot = joint_slot(joint).unwrap_or_else(|e| panic!("{e}"));
        self.frame.mask |= 1 << slot;
        self.frame.mode[slot] = self.mode as u8;
        &mut self.frame.value[slot]
    }
}
