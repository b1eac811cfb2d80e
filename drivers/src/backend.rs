use hubo_ipc::JOINT_NAMES;
use hubo_ipc::wire::{BaseState, BusState, FtState, ImuState, NUM_SLOTS, PadContacts, PowerState};
use hubo_model::JointLimits;

/// What a backend measured, filled in place each cycle (preallocated by hubod).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Joint positions, rad.
    pub position: [f64; NUM_SLOTS],
    /// Joint velocities, rad/s.
    pub velocity: [f64; NUM_SLOTS],
    /// Per joint: the backend reports a fault (no reply, board error, ...).
    pub fault: [bool; NUM_SLOTS],
    /// FT sensors; `available == 0` for sensors the backend cannot measure.
    pub ft: [FtState; 4],
    /// IMUs; `available == 0` for sensors the backend cannot measure.
    pub imu: [ImuState; 3],
    /// The floating base; `available == 0` unless the backend knows it (simulation).
    pub base: BaseState,
    /// Contact points per pad; `available == 0` unless the backend senses them (simulation).
    pub contacts: [PadContacts; 4],
    /// CAN bus health; `available == 0` unless the backend drives buses.
    pub bus: BusState,
    /// Per joint, the board's own flags (`joint_flags::FROM_BACKEND` bits: homed, ctrl on, ...).
    pub board_flags: [u32; NUM_SLOTS],
    /// Motor currents, A, and board temperatures, °C (valid where `board_flags` has `CURRENT`).
    pub current: [f64; NUM_SLOTS],
    /// See `current`.
    pub temperature: [f32; NUM_SLOTS],
    /// The supply; `available == 0` unless the backend measures it (the power board).
    pub power: PowerState,
}

impl Default for Measured {
    fn default() -> Self {
        Self {
            position: [0.0; NUM_SLOTS],
            velocity: [0.0; NUM_SLOTS],
            fault: [false; NUM_SLOTS],
            ft: [FtState::default(); 4],
            imu: [ImuState::default(); 3],
            base: BaseState::default(),
            contacts: [PadContacts::default(); 4],
            bus: BusState::default(),
            board_flags: [0; NUM_SLOTS],
            current: [0.0; NUM_SLOTS],
            temperature: [0.0; NUM_SLOTS],
            power: PowerState::default(),
        }
    }
}

/// What hubod sends to the backend each cycle. Every `position` of an `active` slot is finite,
/// inside the joint's limits and at most one velocity-limit step from the previous command:
/// the safety layer guarantees it before `write` is called.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Commanded joint positions, rad.
    pub position: [f64; NUM_SLOTS],
    /// Slots the backend should drive.
    pub active: [bool; NUM_SLOTS],
}

impl Default for Command {
    fn default() -> Self {
        Self {
            position: [0.0; NUM_SLOTS],
            active: [false; NUM_SLOTS],
        }
    }
}

impl Command {
    /// A command for every joint of `table`, at `position`.
    pub fn for_table(table: &hubo_model::JointTable, position: &[f64; NUM_SLOTS]) -> Self {
        let mut active = [false; NUM_SLOTS];
        for (slot, lim) in table.slots().iter().enumerate() {
            active[slot] = lim.is_some();
        }
        Self {
            position: *position,
            active,
        }
    }

    /// Checks the command against the robot's joints and copies the active slots' positions into
    /// `target` (defence in depth behind hubod's safety layer). Every backend calls it first in
    /// `write`, so all refuse a bad command the same way, and a refused command changes nothing.
    pub fn store_into(
        &self,
        limits: &[Option<JointLimits>; NUM_SLOTS],
        target: &mut [f64; NUM_SLOTS],
    ) -> Result<(), BackendError> {
        for slot in (0..NUM_SLOTS).filter(|s| self.active[*s]) {
            let v = self.position[slot];
            let why = match &limits[slot] {
                None => CommandFault::NotAJoint,
                Some(_) if !v.is_finite() => CommandFault::NotFinite,
                Some(l) if !l.contains(v) => CommandFault::OutOfLimits,
                Some(_) => continue,
            };
            return Err(BackendError::InvalidCommand {
                slot: slot as u8,
                why,
            });
        }
        for slot in (0..NUM_SLOTS).filter(|s| self.active[*s]) {
            target[slot] = self.position[slot];
        }
        Ok(())
    }
}

/// An ideal joint: moves `position` toward `target` by at most `max_velocity · dt` and returns
/// the velocity it moved at.
pub fn follow(position: &mut f64, target: f64, max_velocity: f64, dt: f64) -> f64 {
    let step = max_velocity * dt;
    let before = *position;
    *position = before + (target - before).clamp(-step, step);
    if dt > 0.0 {
        (*position - before) / dt
    } else {
        0.0
    }
}

/// A backend failure. `Copy` and allocation-free, because it is made inside the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BackendError {
    /// `read`/`write` before `start`, or after `stop`.
    #[error("backend is not started")]
    NotStarted,
    /// A CAN bus could not be opened: which one, its interface and the OS's reason.
    #[error("CAN bus {bus}: {error}")]
    Bus {
        /// Bus index (0: legs, waist, foot sensors, IMU; 1: arms, neck, hands).
        bus: u8,
        /// The interface and the errno.
        error: crate::can::bus::BusError,
    },
    /// Configured gains a joint's board cannot take.
    #[error("can.{}.{}: {reason}", if *current { "current_gains" } else { "gains" }, JOINT_NAMES[usize::from(*slot)])]
    Gains {
        /// The joint.
        slot: u8,
        /// Its current loop's (else its position loop's).
        current: bool,
        /// Why.
        reason: &'static str,
    },
    /// A command reached the backend that the safety layer should have stopped.
    #[error("refused the command for {} (slot {slot}): {why}", JOINT_NAMES[usize::from(*slot)])]
    InvalidCommand {
        /// The slot.
        slot: u8,
        /// What is wrong with it.
        why: CommandFault,
    },
}

/// What is wrong with a refused command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CommandFault {
    /// NaN or infinite.
    #[error("not a finite number")]
    NotFinite,
    /// Outside the joint's position limits.
    #[error("outside the joint's limits")]
    OutOfLimits,
    /// Marked active, but the robot has no such joint.
    #[error("not a joint of this robot")]
    NotAJoint,
    /// Inside the limits, but not representable in the board's frame (CAN).
    #[error("does not fit the board's reference frame")]
    NotEncodable,
}

/// A compliant joint's PD on the PC, as Hubo-ACH's DRC `comply`: duty (%) = Kp·(ref − pos) −
/// Kd·vel, clamped to ±`max_pwm`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ComplyGains {
    /// %/rad.
    pub kp: f64,
    /// %/(rad/s).
    pub kd: f64,
    /// The largest duty, % (≤ 100).
    pub max_pwm: f64,
}

impl ComplyGains {
    /// Checks the ranges; the error names the field, the value and the limit.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        for (field, v, max) in [("kp", self.kp, 1000.0), ("kd", self.kd, 1000.0)] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err((field, format!("{v} must be 0-{max}")));
            }
        }
        if !(self.max_pwm.is_finite() && self.max_pwm > 0.0 && self.max_pwm <= 100.0) {
            return Err((
                "max_pwm",
                format!("{} must be above 0 and at most 100 %", self.max_pwm),
            ));
        }
        Ok(())
    }
}

/// A command to the robot's boards (Hubo-ACH's console commands), or to the simulator (a push).
/// `slot` `None` = all.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)] // `slot` = Hubo-ACH joint slot, `on` = switch on
pub enum BoardCommand {
    /// Find the home switch.
    Home { slot: Option<usize> },
    /// Position control on or off.
    Ctrl { slot: Option<usize>, on: bool },
    /// Zero the encoder, reset faults.
    ZeroEncoder { slot: usize },
    /// Null an FT sensor (index into `FT_NAMES`), or all.
    NullFt { sensor: Option<usize> },
    /// Null the IMU.
    NullImu,
    /// Initialise the joint's board, or all boards.
    InitBoard { slot: Option<usize> },
    /// Motor driver on or off.
    Fet { slot: Option<usize>, on: bool },
    /// Push the simulated robot's torso: an impulse, world frame, N·s (finite, checked by the
    /// caller). Only the simulator can.
    Push { impulse: [f64; 3] },
    /// Beep the joint's board for `tenths` × 0.1 s.
    Beep { slot: usize, tenths: u8 },
    /// Sound alarm `sound` (0-3) on the joint's board, or silence it (`None`).
    Alarm { slot: usize, sound: Option<u8> },
    /// Set the joint's position gains (or its current gains), the board's own integers.
    Gains {
        slot: usize,
        current: bool,
        kp: u16,
        ki: u16,
        kd: u16,
    },
    /// Null a foot's tilt sensor (0 = right, 1 = left, in `IMU_NAMES` order), or both.
    NullTilt { foot: Option<usize> },
    /// Compliance on (the board's PWM from a PD on the PC, so a person can push the joint) or
    /// off (position control again, from where it is). `gains` overrides the table's.
    Comply {
        slot: usize,
        on: bool,
        gains: Option<ComplyGains>,
    },
    /// Write the joint's firmware position limits, rad (finite, `lower < upper`, checked by
    /// the caller). The board keeps them; they are the last line behind hubod's.
    SetLimits { slot: usize, lower: f64, upper: f64 },
    /// Write the joint's home parameters: offset (rad, finite), search direction and limit (the
    /// firmware's bytes).
    SetHome {
        slot: usize,
        offset: f64,
        search_direction: u8,
        search_limit: u8,
    },
}

/// The refusal of a board command by a backend without boards.
pub const NO_BOARDS: Refusal = Refusal {
    reason: "this backend has no boards: home, ctrl, zero, null, init, fet, beep, alarm, gains, comply and the board limits and home are for the can backend",
    slot: None,
};

/// The refusal of a push by a backend that is not a simulator.
pub const NOT_A_SIMULATOR: Refusal = Refusal {
    reason: "only the simulated robot can be pushed (the sim backend)",
    slot: None,
};

/// Why a board command was refused: a fixed reason and the joint it is about (no allocation:
/// commands are handled inside the loop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refusal {
    /// Why, in words.
    pub reason: &'static str,
    /// The joint concerned, if one.
    pub slot: Option<usize>,
}

/// A robot, real or simulated, as hubod drives it.
pub trait Backend: Send {
    /// Which kind of backend this is (`hubo_ipc::wire::backend_kind`).
    fn kind(&self) -> u32;

    /// Not real-time. Opens devices and fills `out` with the first measurement, so that hubod can
    /// start with command = measured position (the hardware's start-up order).
    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError>;

    /// Real-time: no allocation, no blocking beyond bounded device timeouts. Measures the robot
    /// `dt` seconds of robot time after the previous read.
    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError>;

    /// Real-time: no allocation, no blocking beyond bounded device timeouts.
    fn write(&mut self, cmd: &Command) -> Result<(), BackendError>;

    /// Not real-time. Leaves the robot safe and closes devices.
    fn stop(&mut self) -> Result<(), BackendError>;

    /// Not real-time. What `start` found worth a warning (e.g. firmware limits wider than the
    /// joint table's), one line each, for hubod to log.
    fn start_warnings(&self) -> Vec<String> {
        Vec::new()
    }

    /// Real-time: queue a board command (no waiting for the board). Backends without boards
    /// refuse. On success, returns the joints whose reference must now be held at a position
    /// (`Some(value)`: that value; `None`: the measured position) — e.g. 0 after homing.
    fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        Err(match cmd {
            BoardCommand::Push { .. } => NOT_A_SIMULATOR,
            _ => NO_BOARDS,
        })
    }

    /// How often the boards' parameters changed: 0 for a backend without boards, then +1 when
    /// they were read at start and at every write of limits or home parameters. hubod
    /// publishes [`Self::board_params`] when it changes. Real-time.
    fn board_params_generation(&self) -> u64 {
        0
    }

    /// The boards' parameters, per joint slot (see [`Self::board_params_generation`]).
    /// Real-time: fills `out` in place.
    fn board_params(&self, out: &mut hubo_ipc::wire::BoardParamsFrame) {
        let _ = out;
    }
}

/// After a board command: per slot, hold the reference at `Some(value)`, at the measured position
/// (`Measured`), or leave it (`Keep`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// Leave the reference as it is.
    Keep,
    /// Hold at the measured position.
    Measured,
    /// Hold at this value, rad.
    At(f64),
}

/// [`Hold`] for every slot.
pub type HoldAt = [Hold; NUM_SLOTS];
