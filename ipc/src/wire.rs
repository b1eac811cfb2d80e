//! Wire types: what crosses shared memory between hubod and its peers.
//!
//! Contract for every type here: `#[repr(C)]`, plain old data (no pointers, no heap), fixed size,
//! the same layout in every process built from the same source. Each frame starts with a
//! [`Header`] whose `magic` and `version` a receiver checks before trusting anything else; bump
//! [`WIRE_VERSION`] on any change to a type in this file. Every type is `Pod`: any bit pattern is
//! a value (the compiler checks there is no padding), so a receiver may copy one out of memory a
//! peer can scribble on and then validate it.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

pub use crate::slots::NUM_SLOTS;

/// `"HUBO"` in ASCII; a frame without it was not written by a hubo-rs peer.
pub const WIRE_MAGIC: u32 = 0x4855_424F;
/// Version of the types in this file. Peers with another version are refused.
pub const WIRE_VERSION: u32 = 12;

/// Start of every frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
pub struct Header {
    /// Always [`WIRE_MAGIC`].
    pub magic: u32,
    /// The sender's [`WIRE_VERSION`].
    pub version: u32,
    /// Sender's sequence number, +1 per frame.
    pub seq: u64,
    /// Sender's CLOCK_MONOTONIC when the frame was written, ns.
    pub stamp_ns: u64,
}

impl Header {
    /// A header of this build's version.
    pub fn new(seq: u64, stamp_ns: u64) -> Self {
        Self {
            magic: WIRE_MAGIC,
            version: WIRE_VERSION,
            seq,
            stamp_ns,
        }
    }

    /// Whether the frame was written by a peer with this build's wire format.
    pub fn check(&self) -> Result<(), WireMismatch> {
        if self.magic != WIRE_MAGIC || self.version != WIRE_VERSION {
            return Err(WireMismatch {
                magic: self.magic,
                version: self.version,
            });
        }
        Ok(())
    }
}

/// A frame from a peer with another wire format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "peer speaks wire version {version} (magic {magic:#010x}), this program speaks version {WIRE_VERSION}: \
     rebuild hubod and its clients from the same source"
)]
pub struct WireMismatch {
    /// The magic the frame carried.
    pub magic: u32,
    /// The version the frame carried.
    pub version: u32,
}

// ---------------------------------------------------------------------------------------------
// References: clients -> hubod
// ---------------------------------------------------------------------------------------------

/// How hubod turns a joint's goal into the command it sends.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RefMode {
    /// Hubo-ACH's first-order reference filter (time constant in hubod's config, default 0.2 s).
    #[default]
    Filter = 0,
    /// The goal is the command (still clamped and slew-limited by the safety layer).
    Direct = 1,
}

impl RefMode {
    /// The mode of a wire byte, `None` if it is not one.
    pub fn from_wire(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Filter),
            1 => Some(Self::Direct),
            _ => None,
        }
    }

    /// Lower-case name, as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Filter => "filter",
            Self::Direct => "direct",
        }
    }
}

/// Whether a reference is held until replaced or must be refreshed.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RefKind {
    /// A set-point: hubod moves to it and holds it until another reference replaces it
    /// (`hubo pose`, Hubo-ACH's behaviour).
    #[default]
    Setpoint = 0,
    /// Part of a stream: if the sender sends nothing for longer than hubod's `ref_timeout_s`, hubod
    /// holds the joints it drove at their last safe command and flags them stale.
    Stream = 1,
}

/// A joint reference from one client. Only the slots whose bit is set in `mask` are read; the
/// others belong to other clients and are left as they are.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct RefFrame {
    /// Version check and sequence.
    pub header: Header,
    /// Bit `i` set: slot `i` carries a reference. Bits 42..63 must be zero.
    pub mask: u64,
    /// [`RefKind`] as u32.
    pub kind: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// [`RefMode`] per slot, as u8.
    pub mode: [u8; NUM_SLOTS],
    /// Padding to 8-byte alignment, zero.
    pub pad: [u8; 6],
    /// Goal per slot: rad for revolute joints.
    pub value: [f64; NUM_SLOTS],
    /// A lock-step client's token (see [`CommandCode::Lockstep`]); 0 for every other sender.
    pub lockstep_token: u64,
    /// With a token: the state (its `seq`) this frame answers. hubod's next cycle waits for it.
    pub answers_seq: u64,
}

impl RefFrame {
    /// An empty frame (no slot set) of this build's version.
    pub fn empty(kind: RefKind) -> Self {
        Self {
            header: Header::new(0, 0),
            mask: 0,
            kind: kind as u32,
            reserved: 0,
            mode: [RefMode::Filter as u8; NUM_SLOTS],
            pad: [0; 6],
            value: [0.0; NUM_SLOTS],
            lockstep_token: 0,
            answers_seq: 0,
        }
    }

    /// Sets one slot's goal and mode.
    pub fn set(&mut self, slot: usize, value: f64, mode: RefMode) {
        assert!(slot < NUM_SLOTS, "slot {slot} out of range 0..{NUM_SLOTS}");
        self.mask |= 1 << slot;
        self.value[slot] = value;
        self.mode[slot] = mode as u8;
    }
}

// ---------------------------------------------------------------------------------------------
// State: hubod -> everyone
// ---------------------------------------------------------------------------------------------

/// Bits of [`JointState::flags`].
pub mod joint_flags {
    /// The joint exists on this robot variant and is driven.
    pub const ACTIVE: u32 = 1 << 0;
    /// The last accepted reference was outside the position limits and was clamped.
    pub const CLAMPED: u32 = 1 << 1;
    /// This cycle's command was limited to the joint's velocity limit.
    pub const SLEW_LIMITED: u32 = 1 << 2;
    /// The stream that drove this joint went silent: holding the last safe command.
    pub const STALE_HOLD: u32 = 1 << 3;
    /// E-stop: holding the position measured when it was pressed.
    pub const ESTOP_HOLD: u32 = 1 << 4;
    /// The backend reports a fault on this joint.
    pub const FAULT: u32 = 1 << 5;
    /// Mode of the last accepted reference is direct (clear: filter).
    pub const DIRECT: u32 = 1 << 6;
    /// The joint's board reports it homed (CAN backend).
    pub const HOMED: u32 = 1 << 7;
    /// The joint's board has position control on (CAN backend).
    pub const CTRL_ON: u32 = 1 << 8;
    /// The joint's motor driver (FET) is on (CAN backend).
    pub const DRIVER_ON: u32 = 1 << 9;
    /// The joint's board reports an error flag (jam, big error, encoder, limits, temperature...).
    pub const BOARD_ERROR: u32 = 1 << 10;
    /// `current` and `temperature` were measured (by the joint's board).
    pub const CURRENT: u32 = 1 << 11;
    /// The joint complies: its board runs open-loop PWM from a PD on the PC (CAN backend,
    /// `hubo cmd comply`), so a person can push it.
    pub const COMPLIANT: u32 = 1 << 12;
    /// The flags a backend reports (the rest are hubod's).
    pub const FROM_BACKEND: u32 = HOMED | CTRL_ON | DRIVER_ON | BOARD_ERROR | CURRENT | COMPLIANT;
}

/// One joint in a state frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct JointState {
    /// The goal: the last accepted (and clamped) reference, rad.
    pub goal: f64,
    /// The command sent to the backend this cycle, rad.
    pub command: f64,
    /// Measured position, rad.
    pub position: f64,
    /// Measured velocity, rad/s.
    pub velocity: f64,
    /// Lower position limit hubod enforces, rad.
    pub lower: f64,
    /// Upper position limit hubod enforces, rad.
    pub upper: f64,
    /// Velocity limit hubod enforces, rad/s.
    pub max_velocity: f64,
    /// Motor current, A, as the board measured it (valid with [`joint_flags::CURRENT`]).
    pub current: f64,
    /// [`joint_flags`] bits.
    pub flags: u32,
    /// The driver board's temperature, °C (valid with [`joint_flags::CURRENT`]).
    pub temperature: f32,
}

/// Why hubod refused (part of) an input; indexes [`StateFrame::rejections`].
#[repr(usize)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A reference value was NaN.
    NotANumber = 0,
    /// A reference value was +Inf or -Inf.
    Infinite,
    /// A reference was outside the position limits (it was clamped, not dropped).
    OutsideLimits,
    /// A frame's mask named a slot >= 42 (the whole frame was dropped).
    BadSlot,
    /// A frame named an unknown mode (that joint was dropped).
    BadMode,
    /// A frame had another wire version or magic (the whole frame was dropped).
    WrongVersion,
    /// A reference named a joint this robot variant does not have (dropped).
    InactiveJoint,
    /// A reference arrived during e-stop (dropped).
    EStopActive,
    /// A stream went silent; its joints were held.
    StaleSource,
    /// More reference sources than hubod tracks at once (the frame was dropped).
    TooManySources,
    /// A frame had an unknown kind (the whole frame was dropped).
    BadKind,
    /// A command request was malformed or refused.
    BadCommand,
}

impl Rejection {
    /// Every reason, in index order.
    pub const ALL: [Rejection; 12] = [
        Self::NotANumber,
        Self::Infinite,
        Self::OutsideLimits,
        Self::BadSlot,
        Self::BadMode,
        Self::WrongVersion,
        Self::InactiveJoint,
        Self::EStopActive,
        Self::StaleSource,
        Self::TooManySources,
        Self::BadKind,
        Self::BadCommand,
    ];

    /// snake_case name, as `--json` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::NotANumber => "not_a_number",
            Self::Infinite => "infinite",
            Self::OutsideLimits => "outside_limits",
            Self::BadSlot => "bad_slot",
            Self::BadMode => "bad_mode",
            Self::WrongVersion => "wrong_version",
            Self::InactiveJoint => "inactive_joint",
            Self::EStopActive => "estop_active",
            Self::StaleSource => "stale_source",
            Self::TooManySources => "too_many_sources",
            Self::BadKind => "bad_kind",
            Self::BadCommand => "bad_command",
        }
    }
}

/// Number of rejection counters in a state frame (room to grow without a version bump).
pub const NUM_REJECTION_COUNTERS: usize = 16;

/// Bits of [`StateFrame::daemon_flags`].
pub mod daemon_flags {
    /// The loop is running.
    pub const RUNNING: u32 = 1 << 0;
    /// The daemon is stopping: this is its last frame.
    pub const STOPPING: u32 = 1 << 1;
    /// E-stop is engaged.
    pub const ESTOP: u32 = 1 << 2;
    /// The loop thread runs under SCHED_FIFO.
    pub const SCHED_FIFO: u32 = 1 << 3;
    /// Memory is locked (mlockall).
    pub const MEMORY_LOCKED: u32 = 1 << 4;
    /// /dev/cpu_dma_latency is held at 0.
    pub const DMA_LATENCY: u32 = 1 << 5;
    /// The backend reported an error this cycle.
    pub const BACKEND_ERROR: u32 = 1 << 6;
    /// Lock-step clock: robot time advances one period per cycle, without sleeping (and, with
    /// lock-step clients, only when each answered the last state).
    pub const LOCKSTEP: u32 = 1 << 7;
    /// Lock-step, fallen back to real time: a lock-step client did not answer in time (or none
    /// joined), so the loop sleeps to its deadlines and silent streams hold, until one joins.
    pub const LOCKSTEP_HELD: u32 = 1 << 8;
}

/// What the loop measured about itself in one cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
pub struct LoopTiming {
    /// Configured period, ns.
    pub period_ns: u64,
    /// Wake-up time minus the deadline it slept to, ns (negative only with lock-step clock, 0).
    pub wake_latency_ns: i64,
    /// Time in `backend.read`, ns.
    pub read_ns: u64,
    /// Time merging refs, safety and filter, ns.
    pub update_ns: u64,
    /// Time in `backend.write`, ns.
    pub write_ns: u64,
    /// Time estimating the state (filters, attitude, ZMP, support phase), ns.
    pub estimate_ns: u64,
    /// Time in the controllers' updates (the walker), ns: a part of `update_ns`.
    pub control_ns: u64,
    /// Time from this cycle's wake-up to the previous one's, ns (0 on the first cycle).
    pub cycle_period_ns: u64,
    /// Cycles whose work ended after the next deadline, since start.
    pub overruns: u64,
    /// Deadlines skipped because of overruns, since start.
    pub missed_deadlines: u64,
    /// Log records dropped because the log queue was full, since start.
    pub log_dropped: u64,
    /// State frames replaced before hubod's channel process published them, since start.
    pub state_dropped: u64,
    /// Times hubod's channel process (every iceoryx2 port of hubod) was restarted after it
    /// crashed or hung, since start.
    pub channel_restarts: u64,
    /// Lock-step: time this cycle waited for its clients' answers before it began, ns.
    pub lockstep_wait_ns: u64,
    /// Lock-step: clients dropped because they did not answer in time, since start.
    pub lockstep_timeouts: u64,
}

/// A force/torque sensor reading (6 axes, sensor frame). Hubo's boards give Mx, My, Fz only.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct FtState {
    /// 1 if the backend measures this sensor; 0 means the values are meaningless (zero).
    pub available: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Force x, y, z, N.
    pub force: [f64; 3],
    /// Torque x, y, z, N·m.
    pub torque: [f64; 3],
}

/// An IMU or tilt-sensor reading (sensor frame).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct ImuState {
    /// 1 if the backend measures this sensor; 0 means the values are meaningless (zero).
    pub available: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Proper acceleration, m/s².
    pub accel: [f64; 3],
    /// Angular rate, rad/s.
    pub gyro: [f64; 3],
}

/// The floating base (pelvis) in the world: known in simulation, not on hardware.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct BaseState {
    /// 1 if the backend knows the base pose (the simulator); 0 on hardware.
    pub available: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Pelvis position in the world, m.
    pub position: [f64; 3],
    /// Pelvis orientation as a unit quaternion (x, y, z, w).
    pub orientation: [f64; 4],
    /// Linear velocity in the world, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity in the world, rad/s.
    pub angular_velocity: [f64; 3],
}

/// The CAN buses' health, where the backend has buses (the `can` backend); counts since start.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
pub struct BusState {
    /// 1 if the backend drives CAN buses; 0 otherwise.
    pub available: u32,
    /// Bitmask of buses that are open (bit 0 = bus 0).
    pub open: u32,
    /// Frames that did not decode (garbage, wrong length, unknown identifier, impossible value).
    pub decode_errors: u64,
    /// Error frames from the CAN controllers.
    pub error_frames: u64,
    /// Replies a board did not give within its cycle.
    pub missed_replies: u64,
    /// Send/receive failures (the bus is then reopened).
    pub bus_failures: u64,
    /// Bus-off events among the error frames (the controller left the bus).
    pub bus_off: u64,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames received.
    pub frames_received: u64,
}

/// The power board: the robot's supply (the `can` backend; Hubo-ACH's `hubo_state.power`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct PowerState {
    /// 1 if measured; 0 otherwise.
    pub available: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Supply voltage, V.
    pub volts: f64,
    /// Supply current, A.
    pub amps: f64,
    /// Power, W.
    pub watts: f64,
}

/// Most contact points reported per pad.
pub const MAX_PAD_CONTACTS: usize = 16;

/// One point of contact on a pad, like one cell of a touch-sensor array (thesis §6.7.3).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct ContactPoint {
    /// Where, in the pad's frame (its centre; x forward, z out of the sole for feet), m.
    pub position: [f64; 3],
    /// Contact normal pointing into the pad (the direction the surface pushes), pad frame.
    pub normal: [f64; 3],
    /// Normal force, N.
    pub force: f64,
    /// Which part touches: 0 the pad itself; on a hand, 1 + an index into [`FINGER_PARTS`].
    pub part: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// The phalanges of a hand whose contacts a palm pad also reports (`ContactPoint::part` − 1).
pub const FINGER_PARTS: [&str; 6] = [
    "finger_a_proximal",
    "finger_a_distal",
    "finger_b_proximal",
    "finger_b_distal",
    "thumb_proximal",
    "thumb_distal",
];

/// The active contact points of one pad.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct PadContacts {
    /// 1 if the backend senses contacts on this pad (the simulator); 0 on hardware.
    pub available: u32,
    /// Valid entries in `points` (the strongest ones when there are more).
    pub count: u32,
    /// The points.
    pub points: [ContactPoint; MAX_PAD_CONTACTS],
}

/// Contact pads, in the order of [`StateFrame::contacts`] (the same as the FT sensors').
pub const PAD_NAMES: [&str; 4] = ["r_palm_pad", "l_palm_pad", "r_foot_pad", "l_foot_pad"];

/// FT sensor slots, in Hubo-ACH's order.
pub const FT_NAMES: [&str; 4] = ["RHFT", "LHFT", "RFFT", "LFFT"];
/// IMU slots, in Hubo-ACH's order (two foot tilt sensors, then the body IMU).
pub const IMU_NAMES: [&str; 3] = ["TILT_R", "TILT_L", "IMU"];

/// Backend kinds, as [`StateFrame::backend`] carries them.
pub mod backend_kind {
    /// No physics: joints follow commands at their velocity limits.
    pub const KINEMATIC: u32 = 1;
    /// Physics simulator.
    pub const SIM: u32 = 2;
    /// Hubo boards on CAN.
    pub const CAN: u32 = 3;

    /// Name of a kind.
    pub fn name(kind: u32) -> &'static str {
        match kind {
            KINEMATIC => "kinematic",
            SIM => "sim",
            CAN => "can",
            _ => "unknown",
        }
    }
}

/// Progress of the trajectory hubod runs (or ran last), in every state frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct TrajState {
    /// The trajectory's id (its request's id); 0 = none yet.
    pub id: u64,
    /// [`traj_status`].
    pub status: u32,
    /// Waypoints passed.
    pub point: u32,
    /// Time since it started, s.
    pub time_s: f64,
    /// Its duration, s.
    pub duration_s: f64,
    /// When aborted: the joint (slot) whose tolerance broke, else −1.
    pub error_slot: i32,
    /// Reserved, zero.
    pub reserved: u32,
    /// When aborted: |measured − desired| of that joint, rad.
    pub error: f64,
}

/// Values of [`TrajState::status`].
pub mod traj_status {
    /// No trajectory yet.
    pub const NONE: u32 = 0;
    /// Running.
    pub const RUNNING: u32 = 1;
    /// Done: every joint within its goal tolerance.
    pub const SUCCEEDED: u32 = 2;
    /// A path or goal tolerance broke; the joints hold where they are.
    pub const ABORTED: u32 = 3;
    /// Cancelled; the joints hold where they are.
    pub const CANCELLED: u32 = 4;
    /// A newer trajectory took over.
    pub const REPLACED: u32 = 5;
    /// Names by value.
    pub const NAMES: [&str; 6] = [
        "none",
        "running",
        "succeeded",
        "aborted",
        "cancelled",
        "replaced",
    ];
}

/// Most trajectories running at once (on disjoint joints).
pub const MAX_TRAJS: usize = 4;

/// Most waypoints of one trajectory.
pub const MAX_TRAJ_POINTS: usize = 512;

/// What a [`TrajRequest`] asks.
pub mod traj_op {
    /// Validate and run (replacing running ones that share a joint with it).
    pub const RUN: u32 = 1;
    /// Cancel every running one (their joints hold where they are).
    pub const CANCEL: u32 = 2;
    /// Validate only, against hubod's limits and current position.
    pub const CHECK: u32 = 3;
}

/// A trajectory for hubod to run (`<instance>/traj`; the reply is a [`CommandReply`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct TrajRequest {
    /// Version check.
    pub header: Header,
    /// Client-chosen id, echoed in the reply and in [`TrajState::id`].
    pub id: u64,
    /// [`traj_op`].
    pub op: u32,
    /// 0 linear, 1 cubic, 2 quintic.
    pub interpolation: u32,
    /// Waypoints used (≤ [`MAX_TRAJ_POINTS`]).
    pub points: u32,
    /// Joints used (≤ `NUM_SLOTS`): columns of `positions`.
    pub joints: u32,
    /// Slot of each column.
    pub slots: [u32; NUM_SLOTS],
    /// Waypoint times, s.
    pub times: [f64; MAX_TRAJ_POINTS],
    /// Positions per waypoint, by column, rad.
    pub positions: [[f64; NUM_SLOTS]; MAX_TRAJ_POINTS],
    /// Velocities per waypoint, by column, rad/s.
    pub velocities: [[f64; NUM_SLOTS]; MAX_TRAJ_POINTS],
    /// Path tolerance per column, rad.
    pub path_tolerance: [f64; NUM_SLOTS],
    /// Goal tolerance per column, rad.
    pub goal_tolerance: [f64; NUM_SLOTS],
    /// How long after its end the goal may still be reached, s.
    pub goal_time_tolerance: f64,
}

impl TrajRequest {
    /// An all-zero request of this build's version asking `op` (boxed: it is large).
    pub fn boxed(op: u32) -> Box<Self> {
        let mut r: Box<Self> = bytemuck::zeroed_box();
        r.header = Header::new(0, 0);
        r.op = op;
        r
    }
}

/// The whole robot and loop, once per cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct StateFrame {
    /// Version check, cycle number (`seq`), CLOCK_MONOTONIC at publish (`stamp_ns`).
    pub header: Header,
    /// Robot time, ns: how far the backend has been advanced. Equal to elapsed monotonic time
    /// while the loop keeps up (hardware, real-time simulation); a late cycle advances it by at
    /// most two periods; in lock-step it is simulated time.
    pub robot_time_ns: u64,
    /// [`daemon_flags`] bits.
    pub daemon_flags: u32,
    /// [`backend_kind`] of the backend.
    pub backend: u32,
    /// CLOCK_MONOTONIC when this hubod started, ns: a restarted daemon has another, so a client
    /// knows a restart from a stall even when the new `seq` passes the old one.
    pub started_ns: u64,
    /// Loop figures of this cycle.
    pub timing: LoopTiming,
    /// Counts of refused input since start, by [`Rejection`] index.
    pub rejections: [u64; NUM_REJECTION_COUNTERS],
    /// Reference filter time constant in use, s.
    pub filter_tau_s: f64,
    /// Per slot, in [`crate::slots::JOINT_NAMES`] order.
    pub joints: [JointState; NUM_SLOTS],
    /// FT sensors, in [`FT_NAMES`] order.
    pub ft: [FtState; 4],
    /// IMUs, in [`IMU_NAMES`] order.
    pub imu: [ImuState; 3],
    /// The floating base, where the backend knows it (simulation).
    pub base: BaseState,
    /// Contact points per pad, in [`PAD_NAMES`] order, where the backend senses them.
    pub contacts: [PadContacts; 4],
    /// CAN bus health, where the backend has buses.
    pub bus: BusState,
    /// The supply, where the backend measures it.
    pub power: PowerState,
    /// Trajectories hubod runs (or ran last), one per slot: up to [`MAX_TRAJS`] on disjoint joints.
    pub traj: [TrajState; MAX_TRAJS],
    /// What the loop estimated from this cycle's measurement (what its controllers read).
    pub estimate: EstimateState,
    /// The controller hubod runs in its cycle (or ran last): a walk's progress.
    pub controller: ControllerState,
}

/// [`ControllerState::kind`]: which controller.
pub mod controller_kind {
    /// None has run.
    pub const NONE: u32 = 0;
    /// The walker (`hubo walk`).
    pub const WALK: u32 = 1;
}

/// [`ControllerState::status`].
pub mod controller_status {
    /// Not running.
    pub const IDLE: u32 = 0;
    /// Driving its joints.
    pub const RUNNING: u32 = 1;
    /// Finished what it was asked.
    pub const DONE: u32 = 2;
    /// Gave up (`ControllerState::failure` says why).
    pub const FAILED: u32 = 3;
}

/// Capacity of [`ControllerState::failure`], bytes of UTF-8.
pub const FAILURE_LEN: usize = 64;

/// Progress of the controller hubod runs in its cycle, in every state frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct ControllerState {
    /// [`controller_kind`].
    pub kind: u32,
    /// [`controller_status`].
    pub status: u32,
    /// Counts up with every start (a client tells its walk from an earlier one).
    pub run: u32,
    /// Steps landed.
    pub landed: u32,
    /// Steps in the walk (lowered by a stop).
    pub steps: u32,
    /// 1 while a stop was asked and is being carried out.
    pub stopping: u32,
    /// Time since the start, s.
    pub time_s: f64,
    /// The pelvis's planned travel so far, m.
    pub distance_m: f64,
    /// The measured ZMP's distance from the reference, m (NaN while the feet measure none).
    pub zmp_error_m: f64,
    /// Why it failed (UTF-8, zero-padded), when `status` is FAILED.
    pub failure: [u8; FAILURE_LEN],
}

impl Default for ControllerState {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl ControllerState {
    /// The failure text.
    pub fn failure(&self) -> &str {
        let n = self
            .failure
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(FAILURE_LEN);
        core::str::from_utf8(&self.failure[..n]).unwrap_or("")
    }

    /// Sets the failure text (cut at a character boundary to fit).
    pub fn set_failure(&mut self, why: &str) {
        self.failure = [0; FAILURE_LEN];
        let mut n = why.len().min(FAILURE_LEN);
        while !why.is_char_boundary(n) {
            n -= 1;
        }
        self.failure[..n].copy_from_slice(&why.as_bytes()[..n]);
    }
}

/// Support phases, as [`EstimateState::support`] carries them.
pub mod support {
    /// Neither foot carries load (lifted, fallen, or no foot FT).
    pub const NONE: u32 = 0;
    /// The right foot alone.
    pub const RIGHT: u32 = 1;
    /// The left foot alone.
    pub const LEFT: u32 = 2;
    /// Both feet.
    pub const DOUBLE: u32 = 3;
}

/// The loop's state estimate (hubo-control's `Estimator`). The *level frame*: origin at the
/// pelvis, the world's orientation as far as the IMU can tell (z along gravity, yaw the gyro's
/// integral).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct EstimateState {
    /// 1 once the IMU has reported: `attitude` means something.
    pub attitude_known: u32,
    /// [`support`] phase.
    pub support: u32,
    /// The pelvis's orientation in the level frame, quaternion x, y, z, w.
    pub attitude: [f64; 4],
    /// Vertical load per foot (right, left), N.
    pub foot_load: [f64; 2],
    /// Bit 0 right, bit 1 left: that foot's `foot_cop` is valid (it carries load).
    pub cop_valid: u32,
    /// 1 if `zmp` is valid (a foot carries load).
    pub zmp_valid: u32,
    /// Per foot (right, left), its centre of pressure in the level frame, m.
    pub foot_cop: [[f64; 3]; 2],
    /// The feet's ZMP (their CoPs weighted by load) in the level frame, m.
    pub zmp: [f64; 3],
    /// Joint velocity per slot from filtered position differences, rad/s (`JointState::velocity`
    /// is the backend's own).
    pub velocity: [f64; NUM_SLOTS],
    /// Low-passed FT wrenches, in [`FT_NAMES`] order (`StateFrame::ft` is the raw one).
    pub ft: [FtState; 4],
    /// Low-passed IMUs, in [`IMU_NAMES`] order (`StateFrame::imu` is the raw one).
    pub imu: [ImuState; 3],
}

impl Default for EstimateState {
    /// Nothing estimated yet: all zero.
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl StateFrame {
    /// An all-zero frame of this build's version.
    pub fn zeroed() -> Self {
        Self {
            header: Header::new(0, 0),
            robot_time_ns: 0,
            started_ns: 0,
            daemon_flags: 0,
            backend: 0,
            timing: LoopTiming::default(),
            rejections: [0; NUM_REJECTION_COUNTERS],
            filter_tau_s: 0.0,
            joints: [JointState::default(); NUM_SLOTS],
            ft: [FtState::default(); 4],
            imu: [ImuState::default(); 3],
            base: BaseState::default(),
            contacts: [PadContacts::default(); 4],
            bus: BusState::default(),
            power: PowerState::default(),
            traj: [TrajState::default(); MAX_TRAJS],
            estimate: EstimateState::default(),
            controller: ControllerState::default(),
        }
    }

    /// The rejection counter of one reason.
    pub fn rejected(&self, why: Rejection) -> u64 {
        self.rejections[why as usize]
    }
}

// ---------------------------------------------------------------------------------------------
// Stability: hubo-stability -> many, latest value
// ---------------------------------------------------------------------------------------------

/// The stability methods, indexes of [`StabilityFrame::methods`].
pub mod stability_method {
    /// The exact force-limited LP; `scale` is s*, `margin` the largest push along the
    /// configured direction, N.
    pub const EXACT: usize = 0;
    /// The thesis's linear combination hull; `margin` the distance to the nearest facet.
    pub const LINEAR: usize = 1;
    /// The thesis's partial Minkowski sum of the configured depth; `margin` as linear.
    pub const MINKOWSKI: usize = 2;
    /// ZMP in the support polygon (flat ground only); `margin` the distance to its edge, m.
    pub const ZMP: usize = 3;
    /// Names, by index.
    pub const NAMES: [&str; 4] = ["exact", "linear", "minkowski", "zmp"];
}

/// One method's verdict on one state.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct MethodResult {
    /// 1 if this method ran on this state.
    pub ran: u32,
    /// 1 if it judged the pose stable.
    pub stable: u32,
    /// The method's margin (see [`stability_method`]); > 0 when stable. NaN when it has none.
    pub margin: f64,
    /// Exact only: the smallest force-limit scale that keeps the pose stable (stable ⇔ ≤ 1);
    /// infinite when no scale does. NaN for the others.
    pub scale: f64,
    /// CPU time the method took, ns (the process's thread CPU clock).
    pub compute_ns: u64,
}

/// The stability of the robot in one state frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct StabilityFrame {
    /// Version check; `seq` counts results, `stamp_ns` is when this one was published.
    pub header: Header,
    /// The state frame it evaluated (its `seq` and `stamp_ns`).
    pub state_seq: u64,
    /// See `state_seq`.
    pub state_stamp_ns: u64,
    /// State frames skipped since start because the process fell behind (it takes the newest).
    pub skipped: u64,
    /// Contact points used.
    pub contacts: u32,
    /// Bodies in contact.
    pub bodies: u32,
    /// 1 if the ZMP (and its support polygon) exist: contacts coplanar and horizontal.
    pub zmp_available: u32,
    /// 1 if the centre of pressure from the foot FT sensors exists.
    pub cop_available: u32,
    /// ZMP of the required contact wrench on the support plane, hip frame x, y, m.
    pub zmp: [f64; 2],
    /// Centre of pressure of both feet from their FT sensors, hip frame x, y, m.
    pub cop: [f64; 2],
    /// The wrench the contacts must supply, hip frame, N and N·m.
    pub required: [f64; 6],
    /// Per method, by [`stability_method`] index.
    pub methods: [MethodResult; 4],
}

impl StabilityFrame {
    /// An all-zero frame of this build's version.
    pub fn zeroed() -> Self {
        Self {
            header: Header::new(0, 0),
            state_seq: 0,
            state_stamp_ns: 0,
            skipped: 0,
            contacts: 0,
            bodies: 0,
            zmp_available: 0,
            cop_available: 0,
            zmp: [0.0; 2],
            cop: [0.0; 2],
            required: [0.0; 6],
            methods: [MethodResult::default(); 4],
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Scene: hubod -> many, latest value, published once at start
// ---------------------------------------------------------------------------------------------

/// Most bytes of a scene's TOML text in a [`SceneFrame`] (a hubod whose scene is longer refuses
/// to start, naming this limit).
pub const MAX_SCENE_TEXT: usize = 16 * 1024;
/// Most bytes of a scene's file name in a [`SceneFrame`].
pub const MAX_SCENE_FILE: usize = 256;

/// The scene hubod runs (the simulator's world, or the one its config describes for the other
/// backends), so that clients draw the ladder the robot stands on instead of guessing.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct SceneFrame {
    /// Version check; `seq` 1, `stamp_ns` when hubod started (its state frames' `started_ns`).
    pub header: Header,
    /// [`backend_kind`] of the daemon.
    pub backend: u32,
    /// Bytes of `text` in use.
    pub text_len: u32,
    /// Bytes of `file` in use (0: no scene file, the default floor).
    pub file_len: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The scene as TOML (hubo-model's `Scene`), UTF-8.
    pub text: [u8; MAX_SCENE_TEXT],
    /// The scene file it came from, UTF-8.
    pub file: [u8; MAX_SCENE_FILE],
}

/// A scene that does not fit a [`SceneFrame`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "scene text: {len} bytes of TOML, more than the scene channel carries ({MAX_SCENE_TEXT} bytes)"
)]
pub struct SceneTooLong {
    /// Its length.
    pub len: usize,
}

impl SceneFrame {
    /// The frame of a scene's TOML text from `file` ("" for none), stamped `stamp_ns`; a file
    /// name longer than [`MAX_SCENE_FILE`] is cut at a character boundary (it only labels).
    pub fn new(backend: u32, text: &str, file: &str, stamp_ns: u64) -> Result<Self, SceneTooLong> {
        if text.len() > MAX_SCENE_TEXT {
            return Err(SceneTooLong { len: text.len() });
        }
        let mut f = Self::zeroed();
        f.header = Header::new(1, stamp_ns);
        f.backend = backend;
        f.text[..text.len()].copy_from_slice(text.as_bytes());
        f.text_len = text.len() as u32;
        let mut n = file.len().min(MAX_SCENE_FILE);
        while !file.is_char_boundary(n) {
            n -= 1;
        }
        f.file[..n].copy_from_slice(&file.as_bytes()[..n]);
        f.file_len = n as u32;
        Ok(f)
    }

    /// An all-zero frame of this build's version.
    pub fn zeroed() -> Self {
        let mut f: Self = Zeroable::zeroed();
        f.header = Header::new(0, 0);
        f
    }

    /// The TOML text; `None` when the lengths or the bytes are not valid (a damaged frame).
    pub fn text(&self) -> Option<&str> {
        let n = self.text_len as usize;
        (n <= MAX_SCENE_TEXT)
            .then(|| core::str::from_utf8(&self.text[..n]).ok())
            .flatten()
    }

    /// The scene file's name ("" for none); `None` when damaged.
    pub fn file(&self) -> Option<&str> {
        let n = self.file_len as usize;
        (n <= MAX_SCENE_FILE)
            .then(|| core::str::from_utf8(&self.file[..n]).ok())
            .flatten()
    }
}

// ---------------------------------------------------------------------------------------------
// Board parameters: hubod -> many, latest value, published after the CAN backend read them
// ---------------------------------------------------------------------------------------------

/// The names of a [`BoardParamsEntry`]'s `values`, in order: the JMC firmware's parameters as
/// its frames A–I carry them (Hubo-ACH's `hubo_board_joint_param_t`), in the board's units.
pub const BOARD_PARAM_NAMES: [&str; 32] = [
    "kp",
    "ki",
    "kd",
    "encoder_resolution",
    "auto_scale",
    "motor_direction",
    "dead_zone",
    "search_direction",
    "search_mode",
    "search_limit",
    "home_offset",
    "lower_limit",
    "upper_limit",
    "max_acc",
    "max_vel",
    "max_pwm",
    "max_current",
    "kpt",
    "kdt",
    "kft",
    "can_rate",
    "board_type",
    "max_home_acc",
    "home_limit_vel",
    "home_offset_vel",
    "jam_time",
    "pwm_saturation_time",
    "pwm_duty_limit",
    "pwm_duty_jam",
    "max_input_difference",
    "max_error",
    "max_encoder_error",
];

/// Indices into [`BoardParamsEntry::values`] that programs use by name.
pub mod board_param {
    /// Home search direction (the firmware's byte).
    pub const SEARCH_DIRECTION: usize = 7;
    /// Home search limit.
    pub const SEARCH_LIMIT: usize = 9;
    /// Home offset, counts.
    pub const HOME_OFFSET: usize = 10;
    /// Lower firmware limit, counts.
    pub const LOWER_LIMIT: usize = 11;
    /// Upper firmware limit, counts.
    pub const UPPER_LIMIT: usize = 12;
}

/// One joint's board parameters.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct BoardParamsEntry {
    /// 1 if the robot has this joint (its CAN table marks it active).
    pub present: u32,
    /// 1 if every frame A–I of it came: `values` are the board's.
    pub read: u32,
    /// 1 if hubod wrote its limits or home parameters since: those values are what it sent, not
    /// read back (they are read again at hubod's next start).
    pub written: u32,
    /// Its board's number.
    pub board: u32,
    /// Its channel on that board.
    pub channel: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The firmware's lower and upper limits and home offset in the joint's frame, rad (the CAN
    /// table's scale and `dir` applied; lower ≤ upper).
    pub lower_rad: f64,
    /// See `lower_rad`.
    pub upper_rad: f64,
    /// See `lower_rad`.
    pub home_offset_rad: f64,
    /// The parameters, named by [`BOARD_PARAM_NAMES`] (counts and board units; flags 0/1).
    pub values: [i32; 32],
}

/// The board parameters hubod's CAN backend read at start (Hubo-ACH's start-up read), one entry
/// per joint slot. Published again when hubod writes firmware limits or home parameters.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct BoardParamsFrame {
    /// Version check; `seq` +1 per publication, `stamp_ns` hubod's start (its state's `started_ns`).
    pub header: Header,
    /// 1 if hubod asked the boards for them (0: started with `--skip-board-params`).
    pub asked: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// By joint slot.
    pub joints: [BoardParamsEntry; NUM_SLOTS],
}

impl BoardParamsFrame {
    /// An all-zero frame of this build's version.
    pub fn zeroed() -> Self {
        let mut f: Self = Zeroable::zeroed();
        f.header = Header::new(0, 0);
        f
    }
}

// ---------------------------------------------------------------------------------------------
// Commands: clients -> hubod, one reply each
// ---------------------------------------------------------------------------------------------

/// Command codes of [`CommandRequest::code`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandCode {
    /// Hold the measured position; refuse references until release.
    EStop = 1,
    /// Leave e-stop; joints keep holding until a new reference arrives.
    Release = 2,
    /// Board command: find the home switch of `joint` (or all); its reference becomes 0.
    Home = 3,
    /// Board command: position control on for `joint` (or all); only for homed joints.
    CtrlOn = 4,
    /// Board command: position control off for `joint` (or all).
    CtrlOff = 5,
    /// Board command: zero `joint`'s encoder and reset its faults (only when it has a fault).
    ZeroEncoder = 6,
    /// Board command: null FT sensor `joint` (an index into `FT_NAMES`) or all.
    NullFt = 7,
    /// Board command: null the IMU.
    NullImu = 8,
    /// Board command: initialise `joint`'s board (or all boards).
    InitBoard = 9,
    /// Board command: motor driver of `joint`'s board on (`args[0]` = 1) or off (0).
    Fet = 10,
    /// Start a walk ([`walk_args`]); the walker drives the legs until it is done.
    Walk = 11,
    /// Stop the walk: finish the step in the air, then stand on both feet.
    WalkStop = 12,
    /// Push the simulated robot's torso: `args[0..3]` an impulse, world frame, N·s (the sim
    /// backend only; the others refuse).
    Push = 13,
    /// Board command: beep `joint`'s board for `args[0]` s (0.1-25.5, in 0.1 s steps).
    Beep = 14,
    /// Board command: sound alarm `args[0]` (1-4) on `joint`'s board, or silence it (0).
    Alarm = 15,
    /// Board command: set `joint`'s gains to `args[0..3]` = kp, ki, kd (the board's integers,
    /// 0-65535); its current loop's instead if `args[3]` = 1. Refused in e-stop.
    Gains = 16,
    /// Board command: null foot tilt sensor `joint` (0 = TILT_R, 1 = TILT_L) or all.
    NullTilt = 17,
    /// Board command: compliance of `joint` (and its board-mates) on (`args[0]` = 1) or off (0);
    /// with `args[4]` = 1, `args[1..4]` = kp (%/rad), kd (%/(rad/s)), max PWM (%) instead of the
    /// CAN table's. Entering it is refused in e-stop.
    Comply = 18,
    /// Board command: write `joint`'s firmware position limits, `args[0]` lower and `args[1]`
    /// upper, rad. Refused in e-stop and when the joint is outside them.
    SetLimits = 19,
    /// Board command: write `joint`'s home parameters: offset `args[0]` rad, search direction
    /// `args[1]` (0/1, the firmware's byte), search limit `args[2]` (0-255). Refused in e-stop
    /// and while the joint is under position control (its zero would move).
    SetHome = 20,
    /// Lock-step client: join (`args[0]` = 1) or leave (0) with token `args[1]` (a whole number
    /// 1…2⁵³ the client chose). While joined, hubod (`--clock lockstep`) begins a cycle only when
    /// the client's reference frame answering the last state (`RefFrame::answers_seq`) came.
    Lockstep = 21,
}

impl CommandCode {
    /// The code of a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        Some(match v {
            1 => Self::EStop,
            2 => Self::Release,
            3 => Self::Home,
            4 => Self::CtrlOn,
            5 => Self::CtrlOff,
            6 => Self::ZeroEncoder,
            7 => Self::NullFt,
            8 => Self::NullImu,
            9 => Self::InitBoard,
            10 => Self::Fet,
            11 => Self::Walk,
            12 => Self::WalkStop,
            13 => Self::Push,
            14 => Self::Beep,
            15 => Self::Alarm,
            16 => Self::Gains,
            17 => Self::NullTilt,
            18 => Self::Comply,
            19 => Self::SetLimits,
            20 => Self::SetHome,
            21 => Self::Lockstep,
            _ => return None,
        })
    }
}

/// Most lock-step clients hubod waits for at once.
pub const MAX_LOCKSTEP_CLIENTS: usize = 8;

/// Joint index meaning "all joints" in a command.
pub const ALL_JOINTS: i32 = -1;

/// A command to hubod.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct CommandRequest {
    /// Version check.
    pub header: Header,
    /// Client-chosen id, echoed in the reply.
    pub id: u64,
    /// [`CommandCode`] as u32.
    pub code: u32,
    /// Slot the command is about, or [`ALL_JOINTS`].
    pub joint: i32,
    /// Command-specific arguments (a walk's: [`walk_args`]).
    pub args: [f64; 8],
}

/// The arguments of [`CommandCode::Walk`], by index into `CommandRequest::args`.
pub mod walk_args {
    /// Footsteps.
    pub const STEPS: usize = 0;
    /// Forward travel per step, m.
    pub const LENGTH: usize = 1;
    /// Sideways travel per step, m (left positive).
    pub const SIDE: usize = 2;
    /// Turn per step, rad (left positive).
    pub const TURN: usize = 3;
    /// Time per step, s.
    pub const PERIOD: usize = 4;
    /// Swing-foot lift, m.
    pub const LIFT: usize = 5;
    /// Height gained per step, m (stairs).
    pub const RISE: usize = 6;
    /// The gait: 0 each step passes the other foot, 1 both feet on every tread (stairs).
    pub const GAIT: usize = 7;
}

impl CommandRequest {
    /// A request of this build's version.
    pub fn new(id: u64, code: CommandCode, joint: i32) -> Self {
        Self {
            header: Header::new(id, 0),
            id,
            code: code as u32,
            joint,
            args: [0.0; 8],
        }
    }
}

/// Outcome of a command.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandStatus {
    /// Done.
    Ok = 0,
    /// Understood, but refused now; the message says why.
    Refused = 1,
    /// Malformed request (unknown code, bad joint, wrong version); the message says what.
    Invalid = 2,
}

/// Capacity of a reply message, bytes of UTF-8.
pub const REPLY_MESSAGE_LEN: usize = 256;

/// hubod's answer to one [`CommandRequest`].
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
pub struct CommandReply {
    /// Version check.
    pub header: Header,
    /// The request's id.
    pub id: u64,
    /// [`CommandStatus`] as u32.
    pub status: u32,
    /// Length of `message` in bytes.
    pub message_len: u32,
    /// Why (UTF-8, not NUL-terminated).
    pub message: [u8; REPLY_MESSAGE_LEN],
}

impl CommandReply {
    /// A reply; `message` is cut to [`REPLY_MESSAGE_LEN`] bytes at a character boundary.
    pub fn new(id: u64, status: CommandStatus, message: &str) -> Self {
        let mut buf = [0u8; REPLY_MESSAGE_LEN];
        let mut len = message.len().min(REPLY_MESSAGE_LEN);
        while !message.is_char_boundary(len) {
            len -= 1;
        }
        buf[..len].copy_from_slice(&message.as_bytes()[..len]);
        Self {
            header: Header::new(id, 0),
            id,
            status: status as u32,
            message_len: len as u32,
            message: buf,
        }
    }

    /// The message text (empty if it is not valid UTF-8).
    pub fn message(&self) -> &str {
        let len = (self.message_len as usize).min(REPLY_MESSAGE_LEN);
        core::str::from_utf8(&self.message[..len]).unwrap_or("")
    }

    /// The status, `None` if the value is unknown.
    pub fn status(&self) -> Option<CommandStatus> {
        match self.status {
            0 => Some(CommandStatus::Ok),
            1 => Some(CommandStatus::Refused),
            2 => Some(CommandStatus::Invalid),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_fixed_and_aligned() {
        assert_eq!(core::mem::size_of::<Header>(), 24);
        assert_eq!(core::mem::size_of::<RefFrame>() % 8, 0);
        assert_eq!(core::mem::size_of::<StateFrame>() % 8, 0);
        assert_eq!(core::mem::size_of::<StabilityFrame>() % 8, 0);
        assert_eq!(core::mem::size_of::<JointState>(), 72);
        assert_eq!(core::mem::offset_of!(RefFrame, value) % 8, 0);
    }

    #[test]
    fn header_check_refuses_other_versions() {
        assert!(Header::new(1, 2).check().is_ok());
        let mut h = Header::new(1, 2);
        h.version = WIRE_VERSION + 1;
        let e = h.check().unwrap_err();
        assert!(
            e.to_string()
                .contains(&format!("wire version {}", WIRE_VERSION + 1)),
            "{e}"
        );
        h = Header::new(1, 2);
        h.magic = 0;
        assert!(h.check().is_err());
    }

    #[test]
    fn reply_message_is_cut_at_char_boundary() {
        let long = "é".repeat(100);
        let r = CommandReply::new(7, CommandStatus::Refused, &long);
        assert!(r.message().len() <= REPLY_MESSAGE_LEN);
        assert!(r.message().chars().all(|c| c == 'é'));
        assert_eq!(r.status(), Some(CommandStatus::Refused));
    }

    #[test]
    fn ref_frame_set_marks_mask() {
        let mut f = RefFrame::empty(RefKind::Setpoint);
        f.set(14, -1.5, RefMode::Direct);
        assert_eq!(f.mask, 1 << 14);
        assert_eq!(f.mode[14], RefMode::Direct as u8);
        assert_eq!(f.value[14], -1.5);
    }
}
