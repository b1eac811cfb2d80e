//! The interface of a controller that runs inside hubod's cycle (ros2_control's
//! `update(state, period) → commands`): each cycle, after the estimate and before the safety
//! layer, hubod hands every running controller the cycle's [`Input`] and takes the positions it
//! writes into [`Output`] for the joints it names there. The safety layer still clamps and
//! slew-limits them, and e-stop [`LoopController::abort`]s every controller before it holds.
//!
//! Rules a controller keeps: `update` allocates nothing, blocks on nothing and does bounded work
//! (hubod times it: `LoopTiming::control_ns`); everything is allocated when it is built. It runs
//! the same in real time and in lock-step: its clock is `Input::dt`, never the wall clock.

use hubo_ipc::wire::NUM_SLOTS;

use crate::estimate::Estimate;

/// What a controller reads in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// Time the backend advanced by this cycle, s (one period; two after a stall).
    pub dt: f64,
    /// Measured joint positions, rad.
    pub position: &'a [f64; NUM_SLOTS],
    /// The previous cycle's commands (after the safety layer), rad.
    pub command: &'a [f64; NUM_SLOTS],
    /// The state estimate of this cycle.
    pub estimate: &'a Estimate,
}

/// What a controller writes in one cycle: a position for each joint in `mask`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Bit `s` set: slot `s` is driven to `position[s]` this cycle.
    pub mask: u64,
    /// Positions, rad.
    pub position: [f64; NUM_SLOTS],
}

impl Default for Output {
    fn default() -> Self {
        Self {
            mask: 0,
            position: [0.0; NUM_SLOTS],
        }
    }
}

impl Output {
    /// Drives `slot` to `position` this cycle.
    pub fn set(&mut self, slot: usize, position: f64) {
        self.mask |= 1 << slot;
        self.position[slot] = position;
    }
}

/// Where a controller is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Not started, or done: it drives nothing.
    Idle,
    /// Driving its joints.
    Running,
    /// Finished what it was asked (it drives nothing from the next cycle).
    Done,
    /// Gave up; the reason is in its own state (it drives nothing from the next cycle).
    Failed,
}

/// A refusal to start: which parameter, its value, and the rule it broke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refusal {
    /// The parameter (as the CLI names it).
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub rule: &'static str,
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.rule)
    }
}

/// A controller in hubod's cycle. See the module docs.
pub trait LoopController: Send {
    /// One cycle: read `input`, write `out` (cleared by the caller). Allocation-free, bounded.
    fn update(&mut self, input: &Input<'_>, out: &mut Output) -> Status;
    /// Asked to stop: finish gracefully (a walk ends its step and stands on both feet).
    fn stop(&mut self);
    /// E-stop or a fault: stop driving at once (the safety layer holds the joints).
    fn abort(&mut self);
    /// The joints it drives while running (a mask of slots).
    fn joints(&self) -> u64;
}
