//! The CAN cycle as pure logic: what the driver sends each cycle and what it concludes from the
//! replies. No sockets, no clock: frames go out through an [`Outbox`] of fixed capacity and come
//! in through [`Cycle::received`]; the backend (`backend.rs`) is the thin I/O shell that moves
//! them to and from the buses. So every fault rule — a board that misses `fault_after_cycles`
//! cycles in a row faults its joints and recovers when it answers, undecodable frames, error
//! frames and bus-offs counted, a failed bus closed and reopened every `reopen_every_cycles` —
//! is unit-tested here against the virtual boards, cycle by cycle, without a bus.
//!
//! One read cycle: [`Cycle::begin_read`] queues every board's encoder request, one board's status
//! and currents (in turn), the power board once a round and every sensor; replies go to
//! [`Cycle::received`] until [`Cycle::expecting`] is 0 or the shell's reply timeout passes;
//! [`Cycle::end_read`] updates the faults and fills the measurement. [`Cycle::command`] queues one
//! reference frame per board. Nothing here allocates after [`Cycle::new`].

use hubo_ipc::wire::{BusState, FtState, ImuState, NUM_SLOTS, PowerState};
use hubo_model::{JointLimits, JointPart, JointTable};

use super::CanSettings;
use super::bus::{ERROR_BUS_OFF, Received};
use super::codec::{BoardFrame, BoardKind, Channel, IMU_SENSOR, JointStatus, NullKind, PcFrame};
use super::params::{BoardParams, ParamFrame};
use crate::ComplyGains;

/// The sensor numbers of the foot FT boards that carry the tilt sensors, in the state's
/// `IMU_NAMES` order (TILT_R = RFFT 1, TILT_L = LFFT 2).
const FOOT_TILT_SENSORS: [u8; 2] = [1, 2];
use super::frame::CanFrame;
use super::scale;
use super::table::{CanJoint, CanTable, SensorKind};
use crate::{BackendError, BoardCommand, Command, Hold, HoldAt, Measured, Refusal};

/// Frames to send, in order, each with its bus: filled by the cycle, emptied by the shell.
/// Its capacity is fixed at construction to the most frames one step can queue.
#[derive(Debug, Clone)]
pub struct Outbox {
    frames: Vec<(u8, CanFrame)>,
    capacity: usize,
}

impl Outbox {
    fn with_capacity(capacity: usize) -> Self {
        Self {
            frames: Vec::with_capacity(capacity),
            capacity,
        }
    }

    fn push(&mut self, bus: u8, frame: CanFrame) {
        // Never full: the capacity is the most one step queues (see `Cycle::new`).
        debug_assert!(self.frames.len() < self.capacity, "CAN outbox full");
        if self.frames.len() < self.capacity {
            self.frames.push((bus, frame));
        }
    }

    /// The frames queued, oldest first.
    pub fn frames(&self) -> &[(u8, CanFrame)] {
        &self.frames
    }

    /// Empties it (keeps the capacity).
    pub fn clear(&mut self) {
        self.frames.clear();
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct BoardState {
    /// Has active joints: gets references and encoder requests.
    polled: bool,
    answered: bool,
    missed: u32,
    faulted: bool,
}

/// An encoder value as a board reports it.
#[derive(Clone, Copy)]
enum Raw {
    Counts(i32),
    Neck(u16),
}

/// Hubo-ACH's FT slots: sensor number → index in state (`R_HAND 0, L_HAND 1, R_FOOT 2, L_FOOT 3`).
fn ft_slot(sensor: u8) -> Option<usize> {
    match sensor {
        6 => Some(0),
        7 => Some(1),
        1 => Some(2),
        2 => Some(3),
        _ => None,
    }
}

/// The joints on board number `board`'s first `channels` channels.
fn joints_on(table: &CanTable, board: u8, channels: u8) -> impl Iterator<Item = &CanJoint> {
    let index = table.boards.iter().position(|x| x.number == board);
    table
        .joints
        .iter()
        .filter(move |j| Some(j.board) == index && j.channel < channels)
}

/// A reference the board's packing cannot hold.
fn not_encodable(slot: usize) -> BackendError {
    BackendError::InvalidCommand {
        slot: slot as u8,
        why: crate::CommandFault::NotEncodable,
    }
}

/// The active joints of the board at `board` (an index into the table's boards).
fn board_joints(table: &CanTable, board: usize) -> impl Iterator<Item = CanJoint> + '_ {
    table
        .joints
        .iter()
        .filter(move |j| j.board == board && j.active)
        .copied()
}

/// See the module docs.
pub struct Cycle {
    /// The joint table's limits: what `command` accepts.
    limits: [Option<JointLimits>; NUM_SLOTS],
    /// Wrist joints (the joint table's `part`): their boards report homed as 2.
    wrist: [bool; NUM_SLOTS],
    table: CanTable,
    fault_after_cycles: u32,
    reopen_every_cycles: u32,
    drc_finger_gain_a_per_rad: f64,
    huboplus_finger_gain_duty_per_rad: f64,
    outbox: Outbox,
    /// Replies still expected this cycle.
    expected: usize,
    /// Which buses the shell has open, and cycles until a closed one is tried again.
    open: [bool; 2],
    reopen_in: [u32; 2],
    boards: Vec<BoardState>,
    target: [f64; NUM_SLOTS],
    position: [f64; NUM_SLOTS],
    previous: [f64; NUM_SLOTS],
    ft: [FtState; 4],
    imu: [ImuState; 3],
    counters: BusState,
    /// Motor currents (A) and board temperatures (°C) per slot, and whether one came yet.
    current: [f64; NUM_SLOTS],
    temperature: [f32; NUM_SLOTS],
    current_seen: [bool; NUM_SLOTS],
    /// The power board's bus, if the table has one.
    power_bus: Option<u8>,
    power: PowerState,
    /// Status flags per slot, from the boards' status replies (one board polled per cycle).
    status: [JointStatus; NUM_SLOTS],
    status_next: usize,
    /// Per slot, the compliance PD it runs, if it complies.
    comply: [Option<ComplyGains>; NUM_SLOTS],
    /// Measured velocity per slot (Δposition/Δt), for the compliance PD and its entry rule.
    velocity: [f64; NUM_SLOTS],
    /// Per slot, the board's parameters as read at start, and which frames (bit per A–I) came.
    params: [BoardParams; NUM_SLOTS],
    params_got: [u16; NUM_SLOTS],
    /// Per slot, whether hubod wrote its limits or home parameters since the read.
    params_written: [bool; NUM_SLOTS],
    /// Whether the boards were asked for their parameters at start.
    params_asked: bool,
    /// 0 before the start ended, then +1 per change of `params` (see `Backend`).
    params_generation: u64,
}

/// A joint enters compliance only slower than this, rad/s: its PD starts from rest.
pub const COMPLY_ENTRY_SPEED: f64 = 0.2;

impl Cycle {
    /// The cycle for the boards of `table`, accepting commands inside the limits of `joints`;
    /// `settings` gives the fault, reopen and finger rules. Both buses start closed.
    pub fn new(joints: &JointTable, table: CanTable, settings: &CanSettings) -> Self {
        let mut boards = vec![BoardState::default(); table.boards.len()];
        for j in table.joints.iter().filter(|j| j.active) {
            boards[j.board].polled = true;
        }
        let power_bus = table
            .boards
            .iter()
            .find(|b| b.kind == BoardKind::Power)
            .map(|b| b.bus);
        // The most frames one step queues: a read (two encoder requests per board, status and
        // current of one, the power board, every sensor), a command (one per board), or a board
        // command (one per joint, board or sensor).
        let capacity = 2 * table.boards.len() + 3 + 2 * table.sensors.len() + table.joints.len();
        Self {
            limits: *joints.slots(),
            wrist: std::array::from_fn(|s| joints.part(s) == Some(JointPart::Wrist)),
            fault_after_cycles: settings.fault_after_cycles,
            reopen_every_cycles: settings.reopen_every_cycles,
            drc_finger_gain_a_per_rad: settings.drc_finger_gain_a_per_rad,
            huboplus_finger_gain_duty_per_rad: settings.huboplus_finger_gain_duty_per_rad,
            outbox: Outbox::with_capacity(capacity),
            expected: 0,
            open: [false; 2],
            reopen_in: [0; 2],
            table,
            boards,
            target: [0.0; NUM_SLOTS],
            position: [0.0; NUM_SLOTS],
            previous: [0.0; NUM_SLOTS],
            comply: [None; NUM_SLOTS],
            velocity: [0.0; NUM_SLOTS],
            params: [BoardParams::default(); NUM_SLOTS],
            params_got: [0; NUM_SLOTS],
            params_written: [false; NUM_SLOTS],
            params_asked: false,
            params_generation: 0,
            ft: [FtState::default(); 4],
            imu: [ImuState::default(); 3],
            counters: BusState {
                available: 1,
                ..BusState::default()
            },
            current: [0.0; NUM_SLOTS],
            temperature: [0.0; NUM_SLOTS],
            current_seen: [false; NUM_SLOTS],
            power_bus,
            power: PowerState::default(),
            status: [JointStatus::default(); NUM_SLOTS],
            status_next: 0,
        }
    }

    /// The bus counters so far.
    pub fn counters(&self) -> BusState {
        self.counters
    }

    /// What to send, with each frame's bus.
    pub fn outbox(&self) -> &Outbox {
        &self.outbox
    }

    /// The shell sent what was queued (or lost it with a failed bus): start empty.
    pub fn clear_outbox(&mut self) {
        self.outbox.clear();
    }

    /// Replies still expected this cycle.
    pub fn expecting(&self) -> usize {
        self.expected
    }

    /// The shell opened bus `bus` (at start, or a reopen).
    pub fn bus_opened(&mut self, bus: usize) {
        self.open[bus] = true;
    }

    /// The shell closed bus `bus` on purpose (stop).
    pub fn bus_closed(&mut self, bus: usize) {
        self.open[bus] = false;
    }

    /// How many boards the table has.
    pub fn board_count(&self) -> usize {
        self.boards.len()
    }

    /// A frame went out on a bus.
    pub fn sent(&mut self) {
        self.counters.frames_sent += 1;
    }

    /// Sending to or receiving from bus `bus` failed: the shell closes it; it is tried again in
    /// `reopen_every_cycles` cycles.
    pub fn bus_failed(&mut self, bus: usize) {
        self.counters.bus_failures += 1;
        self.open[bus] = false;
        self.reopen_in[bus] = self.reopen_every_cycles;
    }

    /// Called once per read cycle: the closed buses whose wait is over, which the shell should
    /// try to open now (a failed attempt needs no report: the bus stays closed and is tried again
    /// `reopen_every_cycles` later).
    pub fn reopen_due(&mut self) -> [bool; 2] {
        let mut due = [false; 2];
        for b in 0..2 {
            if !self.open[b] {
                if self.reopen_in[b] == 0 {
                    due[b] = true;
                    self.reopen_in[b] = self.reopen_every_cycles;
                } else {
                    self.reopen_in[b] -= 1;
                }
            }
        }
        due
    }

    fn send(&mut self, bus: u8, f: PcFrame) {
        // A frame that does not encode is a table bug caught at load; never sent half-made.
        if let Ok(frame) = f.encode() {
            self.outbox.push(bus, frame);
        }
    }

    /// Queues the requests of one read cycle.
    pub fn begin_read(&mut self) {
        self.expected = self.request();
    }

    /// One thing that came off bus `bus`.
    pub fn received(&mut self, r: Received) {
        match r {
            Received::Frame(f) => {
                self.counters.frames_received += 1;
                self.expected = self.expected.saturating_sub(1);
                self.decode(&f);
            }
            Received::Error(bits) => {
                self.counters.error_frames += 1;
                if bits & ERROR_BUS_OFF != 0 {
                    self.counters.bus_off += 1;
                }
            }
            Received::Foreign { .. } => self.counters.decode_errors += 1,
        }
    }

    /// Ends a read cycle `dt` after the previous one: faults from who answered, and the
    /// measurement.
    pub fn end_read(&mut self, dt: f64, out: &mut Measured) {
        self.fill(dt, out);
    }

    /// Whether every polled board answered in this cycle.
    pub fn all_answered(&self) -> bool {
        self.boards.iter().all(|b| !b.polled || b.answered)
    }

    /// Ends start-up: a board that never answered starts faulted; reference = measured position.
    pub fn end_start(&mut self, out: &mut Measured) {
        for b in &mut self.boards {
            if b.polled && !b.answered {
                b.missed = self.fault_after_cycles;
                b.faulted = true;
            }
        }
        self.target = self.position;
        self.previous = self.position;
        self.fill(0.0, out);
    }

    /// Queues one reference frame per board with active joints for `cmd`. A command that is
    /// refused (not finite, outside the limits, not encodable) queues nothing and changes nothing.
    pub fn command(&mut self, cmd: &Command) -> Result<(), BackendError> {
        let mut checked = self.target;
        cmd.store_into(&self.limits, &mut checked)?;
        let before = self.outbox.frames.len();
        if let Err(e) = self.queue_references(cmd) {
            self.outbox.frames.truncate(before);
            return Err(e);
        }
        self.target = checked;
        Ok(())
    }

    fn queue_references(&mut self, cmd: &Command) -> Result<(), BackendError> {
        // The fingers' position error in the board's direction: their current or duty closes it.
        let position = self.position;
        let finger_error = |j: &CanJoint| j.dir * (cmd.position[j.slot] - position[j.slot]);
        for b in 0..self.table.boards.len() {
            if !self.boards[b].polled {
                continue;
            }
            let (number, bus, kind) = (
                self.table.boards[b].number,
                self.table.boards[b].bus,
                self.table.boards[b].kind,
            );
            let mut counts = [0i32; 3];
            let mut neck = [0u16; 3];
            for j in self
                .table
                .joints
                .iter()
                .filter(|j| j.board == b && j.active && j.channel < 3)
            {
                let ch = usize::from(j.channel);
                let target = j.dir * cmd.position[j.slot];
                if kind == BoardKind::DrcNeck {
                    neck[ch] = scale::neck_to_raw(target).map_err(|_| not_encodable(j.slot))?;
                } else {
                    counts[ch] = j
                        .scale
                        .to_counts(target)
                        .map_err(|_| not_encodable(j.slot))?;
                }
            }
            let complying = self
                .table
                .joints
                .iter()
                .any(|j| j.board == b && j.active && self.comply[j.slot].is_some());
            let frame = match kind {
                BoardKind::Jmc { .. } if complying => {
                    // Hubo-ACH's DRC comply: duty = −(Kp·(ref − pos) − Kd·vel), in 0.1 %.
                    let mut duty = [0i16; 2];
                    for j in self
                        .table
                        .joints
                        .iter()
                        .filter(|j| j.board == b && j.active)
                    {
                        let Some(g) = self.comply[j.slot] else {
                            continue;
                        };
                        let u = g.kp * (cmd.position[j.slot] - self.position[j.slot])
                            - g.kd * self.velocity[j.slot];
                        let max = 10.0 * g.max_pwm;
                        duty[usize::from(j.channel).min(1)] =
                            (-10.0 * j.dir * u).clamp(-max, max).round() as i16;
                    }
                    PcFrame::Pwm {
                        board: number,
                        duty,
                    }
                }
                BoardKind::Jmc { channels } => PcFrame::RefJmc {
                    board: number,
                    counts: [counts[0], if channels == 2 { counts[1] } else { counts[0] }],
                },
                BoardKind::DrcNeck => PcFrame::RefDrcNeck {
                    board: number,
                    raw: neck,
                },
                BoardKind::DrcWristFingers => {
                    // The fingers take a current: a proportional position loop here closes it.
                    let mut finger_current = [0i16; 2];
                    for j in self
                        .table
                        .joints
                        .iter()
                        .filter(|j| j.board == b && j.active && (1..=2).contains(&j.channel))
                    {
                        let amps = self.drc_finger_gain_a_per_rad * finger_error(j);
                        finger_current[usize::from(j.channel) - 1] =
                            scale::finger_current_to_raw(amps)
                                .map_err(|_| not_encodable(j.slot))?;
                    }
                    PcFrame::RefDrcWristFingers {
                        board: number,
                        wrist_counts: counts[0],
                        finger_current,
                    }
                }
                BoardKind::HuboPlusFingers => {
                    // Open-loop duty: a proportional position loop here closes it, as for the
                    // DRC fingers' current.
                    let mut duty = [0i8; 5];
                    for j in self
                        .table
                        .joints
                        .iter()
                        .filter(|j| j.board == b && j.active && j.channel < 5)
                    {
                        let d = self.huboplus_finger_gain_duty_per_rad * finger_error(j);
                        duty[usize::from(j.channel)] =
                            scale::finger_duty_to_raw(d).map_err(|_| not_encodable(j.slot))?;
                    }
                    PcFrame::FingerDuty {
                        board: number,
                        duty,
                    }
                }
                BoardKind::Power => continue,
            };
            self.send(bus, frame);
        }
        Ok(())
    }

    /// Queues the requests of one cycle; returns how many replies to expect.
    fn request(&mut self) -> usize {
        let mut expected = 0;
        for i in 0..self.boards.len() {
            self.boards[i].answered = false;
            if !self.boards[i].polled {
                continue;
            }
            let (number, bus, kind) = (
                self.table.boards[i].number,
                self.table.boards[i].bus,
                self.table.boards[i].kind,
            );
            self.send(
                bus,
                PcFrame::GetEncoder {
                    board: number,
                    choice: 0,
                },
            );
            expected += 1;
            if kind == BoardKind::HuboPlusFingers {
                self.send(
                    bus,
                    PcFrame::GetEncoder {
                        board: number,
                        choice: 1,
                    },
                );
                expected += 1;
            }
        }
        // Status and currents: one board per cycle, in turn (Hubo-ACH polled the status of only
        // two joints, by a bug, and currents of 1/20 of the boards); the supply once a round.
        let n = self.boards.len();
        for k in 0..n {
            let i = (self.status_next + k) % n;
            if self.boards[i].polled {
                let (number, bus) = (self.table.boards[i].number, self.table.boards[i].bus);
                self.send(bus, PcFrame::GetStatus { board: number });
                self.send(bus, PcFrame::GetCurrent { board: number });
                expected += 2;
                if Some(i) == self.boards.iter().position(|b| b.polled) {
                    // A new round.
                    if let Some(bus) = self.power_bus {
                        self.send(bus, PcFrame::ReadPower);
                        expected += 1;
                    }
                }
                self.status_next = (i + 1) % n;
                break;
            }
        }
        for i in 0..self.table.sensors.len() {
            let s = &self.table.sensors[i];
            if !s.active {
                continue;
            }
            let (number, bus, kind) = (s.number, s.bus, s.kind);
            match kind {
                SensorKind::Ft => self.send(bus, PcFrame::RequestFt { sensor: number }),
                SensorKind::Imu => self.send(bus, PcFrame::RequestImu { sensor: number }),
            }
            expected += 1;
            if kind == SensorKind::Ft && FOOT_TILT_SENSORS.contains(&number) {
                // The feet's FT boards carry the tilt sensors, read every cycle as Hubo-ACH did.
                self.send(bus, PcFrame::RequestTilt { sensor: number });
                expected += 1;
            }
        }
        expected
    }

    fn decode(&mut self, frame: &CanFrame) {
        let table = &self.table;
        let decoded =
            BoardFrame::decode(frame, |b| table.board_kind(b), |s| table.sensor_exists(s));
        let Ok(reply) = decoded else {
            self.counters.decode_errors += 1;
            return;
        };
        match reply {
            BoardFrame::EncoderJmc {
                board,
                channels,
                counts,
            } => {
                for (ch, c) in counts.iter().enumerate().take(usize::from(channels)) {
                    self.set_position(board, ch, Raw::Counts(*c));
                }
            }
            BoardFrame::Encoder3 { board, raw } => {
                let neck = self.table.board_kind(board) == Some(BoardKind::DrcNeck);
                for (ch, r) in raw.iter().enumerate() {
                    self.set_position(
                        board,
                        ch,
                        if neck {
                            Raw::Neck(*r as u16)
                        } else {
                            Raw::Counts(i32::from(*r))
                        },
                    );
                }
            }
            BoardFrame::EncoderFingers { board, part, raw } => {
                let first = if part == 0 { 0 } else { 3 };
                for (k, r) in raw.iter().enumerate().take(if part == 0 { 3 } else { 2 }) {
                    self.set_position(board, first + k, Raw::Counts(i32::from(*r)));
                }
            }
            BoardFrame::Ft { sensor, mx, my, fz } => {
                if let Some(slot) = ft_slot(sensor) {
                    let [mx, my, fz] = scale::ft_si(mx, my, fz);
                    self.ft[slot] = FtState {
                        available: 1,
                        reserved: 0,
                        force: [0.0, 0.0, fz],
                        torque: [mx, my, 0.0],
                    };
                }
            }
            BoardFrame::Status {
                board,
                channels,
                flags,
            } => {
                for j in joints_on(&self.table, board, channels) {
                    self.status[j.slot] = flags[usize::from(j.channel)];
                }
            }
            BoardFrame::Current {
                board,
                channels,
                raw,
                temperature,
            } => {
                for j in joints_on(&self.table, board, channels) {
                    self.current[j.slot] = scale::current_si(channels, raw[usize::from(j.channel)]);
                    self.temperature[j.slot] = f32::from(temperature);
                    self.current_seen[j.slot] = true;
                }
            }
            BoardFrame::Power { volts, amps, watts } => {
                let [volts, amps, watts] = scale::power_si(volts, amps, watts);
                self.power = PowerState {
                    available: 1,
                    reserved: 0,
                    volts,
                    amps,
                    watts,
                };
            }
            BoardFrame::Tilt { sensor, ax, ay, az } => {
                if let Some(k) = FOOT_TILT_SENSORS.iter().position(|n| *n == sensor) {
                    // Angles, rad, in `accel` (Hubo-ACH's a_x, a_y, a_z), as for the IMU.
                    self.imu[k] = ImuState {
                        available: 1,
                        reserved: 0,
                        accel: scale::tilt_si(ax, ay, az),
                        gyro: [0.0; 3],
                    };
                }
            }
            BoardFrame::Imu {
                sensor,
                ax,
                ay,
                wx,
                wy,
            } if sensor == IMU_SENSOR => {
                let [ax, ay, wx, wy] = scale::imu_si(ax, ay, wx, wy);
                // Hubo's IMU reports tilt angles, not accelerations: kept in `accel` as Hubo-ACH did.
                self.imu[2] = ImuState {
                    available: 1,
                    reserved: 0,
                    accel: [ax, ay, 0.0],
                    gyro: [wx, wy, 0.0],
                };
            }
            _ => {}
        }
    }

    /// A board answered: the joint on `channel` is at `raw`.
    fn set_position(&mut self, board: u8, channel: usize, raw: Raw) {
        let Some(b) = self.table.boards.iter().position(|x| x.number == board) else {
            return;
        };
        self.boards[b].answered = true;
        if let Some(j) = self
            .table
            .joints
            .iter()
            .find(|j| j.board == b && usize::from(j.channel) == channel)
        {
            self.position[j.slot] = j.dir
                * match raw {
                    Raw::Counts(c) => j.scale.to_rad(c),
                    Raw::Neck(n) => scale::neck_to_rad(n),
                };
        }
    }

    fn update_faults(&mut self, out: &mut Measured) {
        for b in &mut self.boards {
            if !b.polled {
                continue;
            }
            if b.answered {
                b.missed = 0;
                b.faulted = false;
            } else {
                b.missed = b.missed.saturating_add(1);
                self.counters.missed_replies += 1;
                if b.missed >= self.fault_after_cycles {
                    b.faulted = true;
                }
            }
        }
        out.fault = [false; NUM_SLOTS];
        out.board_flags = [0; NUM_SLOTS];
        for j in &self.table.joints {
            let st = self.status[j.slot];
            // A joint is faulted when its board is silent or reports an error.
            out.fault[j.slot] = j.active && (self.boards[j.board].faulted || st.is_error());
            use hubo_ipc::wire::joint_flags as f;
            out.board_flags[j.slot] = if self.homed(j) { f::HOMED } else { 0 }
                | if st.ctrl_on { f::CTRL_ON } else { 0 }
                | if st.driver_on { f::DRIVER_ON } else { 0 }
                | if st.is_error() { f::BOARD_ERROR } else { 0 }
                | if self.current_seen[j.slot] {
                    f::CURRENT
                } else {
                    0
                }
                | if self.comply[j.slot].is_some() {
                    f::COMPLIANT
                } else {
                    0
                };
        }
    }

    /// Board commands (Hubo-ACH's console commands): their frames go into the outbox; returns
    /// which references hubod must hold, or why the command is refused (then nothing is queued).
    pub fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        let before = self.outbox.frames.len();
        let result = self.queue_board_command(cmd);
        if result.is_err() {
            self.outbox.frames.truncate(before);
        }
        result
    }

    fn queue_board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        let mut hold = [Hold::Keep; NUM_SLOTS];
        let selected = |slot: Option<usize>| -> Result<Option<usize>, Refusal> {
            match slot {
                Some(s) if !self.table.joints.iter().any(|j| j.slot == s && j.active) => {
                    Err(Refusal {
                        reason: "is not an active joint of this robot's CAN table",
                        slot: Some(s),
                    })
                }
                other => Ok(other),
            }
        };
        let picks =
            |slot: Option<usize>, j: &CanJoint| j.active && slot.is_none_or(|s| s == j.slot);
        match cmd {
            BoardCommand::Home { slot } => {
                let slot = selected(slot)?;
                for i in 0..self.table.joints.len() {
                    let j = self.table.joints[i];
                    if picks(slot, &j) {
                        let (number, bus) = self.address_of(&j);
                        self.send(
                            bus,
                            PcFrame::Home {
                                board: number,
                                channel: j.channel,
                            },
                        );
                        hold[j.slot] = Hold::At(0.0);
                    }
                }
            }
            BoardCommand::Ctrl { slot, on } => {
                let slot = selected(slot)?;
                if on {
                    // Hubo-ACH's rule: control on only for homed joints (wrists report 2).
                    if let Some(j) = self
                        .table
                        .joints
                        .iter()
                        .find(|j| picks(slot, j) && !self.homed(j))
                    {
                        return Err(Refusal {
                            reason: "is not homed: `hubo cmd home` it first",
                            slot: Some(j.slot),
                        });
                    }
                }
                self.send_per_board(slot, |board| {
                    if on {
                        PcFrame::CtrlOn { board }
                    } else {
                        PcFrame::CtrlOff { board }
                    }
                });
                for j in self.table.joints.iter().filter(|j| picks(slot, j)) {
                    hold[j.slot] = Hold::Measured;
                }
            }
            BoardCommand::ZeroEncoder { slot } => {
                selected(Some(slot))?;
                let j = *self.table.joint(slot).expect("selected");
                let name = hubo_ipc::JOINT_NAMES[slot];
                if !self.status[slot].is_error() && name != "RWP" && name != "LWP" {
                    return Err(Refusal {
                        reason: "has no fault to reset (zero acts on a faulted joint, or RWP/LWP)",
                        slot: Some(slot),
                    });
                }
                let (number, bus) = self.address_of(&j);
                self.send(
                    bus,
                    PcFrame::ZeroEncoder {
                        board: number,
                        channel: Channel::One(j.channel),
                    },
                );
                hold[slot] = Hold::At(0.0);
            }
            BoardCommand::NullFt { sensor } => {
                // State's FT order (RHFT, LHFT, RFFT, LFFT) to sensor numbers.
                for (i, number) in [6u8, 7, 1, 2].into_iter().enumerate() {
                    if sensor.is_none_or(|s| s == i) {
                        self.null_sensor(number, NullKind::Ft, sensor.is_some())
                            .map_err(|()| Refusal {
                                reason: "that FT sensor is not on this robot",
                                slot: None,
                            })?;
                    }
                }
            }
            BoardCommand::NullImu => {
                let Some(s) = self
                    .table
                    .sensors
                    .iter()
                    .find(|s| s.number == IMU_SENSOR && s.active)
                else {
                    return Err(Refusal {
                        reason: "this robot has no active IMU board",
                        slot: None,
                    });
                };
                let bus = s.bus;
                self.send(
                    bus,
                    PcFrame::NullSensor {
                        sensor: IMU_SENSOR,
                        kind: NullKind::Imu,
                    },
                );
            }
            BoardCommand::Push { .. } => return Err(crate::backend::NOT_A_SIMULATOR),
            BoardCommand::Beep { slot, tenths } => {
                let (number, bus) = self.board_of(selected(Some(slot))?)?;
                self.send(
                    bus,
                    PcFrame::Beep {
                        board: number,
                        tenths,
                    },
                );
            }
            BoardCommand::Alarm { slot, sound } => {
                let (number, bus) = self.board_of(selected(Some(slot))?)?;
                self.send(
                    bus,
                    PcFrame::Alarm {
                        board: number,
                        sound: sound.unwrap_or(super::codec::ALARM_OFF),
                    },
                );
            }
            BoardCommand::Gains {
                slot,
                current,
                kp,
                ki,
                kd,
            } => {
                selected(Some(slot))?;
                let j = *self.table.joint(slot).expect("selected");
                let board = &self.table.boards[j.board];
                // Position and current loops run on the JMCs and the DRC wrist channel; the
                // finger channels are driven open-loop from here and the DRC neck has no gains.
                let closed_loop = match board.kind {
                    BoardKind::Jmc { .. } => true,
                    BoardKind::DrcWristFingers => j.channel == 0,
                    _ => false,
                };
                if !closed_loop || j.channel > 1 {
                    return Err(Refusal {
                        reason: "its board has no gains to set (fingers and the DRC neck)",
                        slot: Some(slot),
                    });
                }
                let (board, set, bus) = (board.number, j.channel, board.bus);
                self.send(
                    bus,
                    if current {
                        PcFrame::CurGain {
                            board,
                            set,
                            kp,
                            ki,
                            kd,
                        }
                    } else {
                        PcFrame::PosGain {
                            board,
                            set,
                            kp,
                            ki,
                            kd,
                        }
                    },
                );
            }
            BoardCommand::SetLimits { slot, lower, upper } => {
                let j = self.firmware_joint(slot)?;
                let counts = |rad: f64| {
                    let c = (j.dir * rad * j.scale.counts_per_rad()).round();
                    (c.is_finite() && c.abs() <= f64::from(i32::MAX))
                        .then_some(c as i32)
                        .ok_or(Refusal {
                            reason: "that limit does not fit the board's 32-bit counts",
                            slot: Some(slot),
                        })
                };
                let (a, z) = (counts(lower)?, counts(upper)?);
                let position = self.position[slot];
                if !(lower..=upper).contains(&position) {
                    return Err(Refusal {
                        reason: "is outside the limits it would be given (its board would fault at once)",
                        slot: Some(slot),
                    });
                }
                // `dir` -1 turns the joint's lower limit into the board's upper one.
                let (lo, hi) = (a.min(z), a.max(z));
                let (number, bus) = self.address_of(&j);
                for (upper, counts) in [(false, lo), (true, hi)] {
                    self.send(
                        bus,
                        PcFrame::PosLimit {
                            board: number,
                            channel: j.channel,
                            upper,
                            enable: true,
                            update: true,
                            counts,
                        },
                    );
                }
                self.params[slot].lower_limit = lo;
                self.params[slot].upper_limit = hi;
                self.params_written[slot] = true;
                self.params_generation += 1;
            }
            BoardCommand::SetHome {
                slot,
                offset,
                search_direction,
                search_limit,
            } => {
                let j = self.firmware_joint(slot)?;
                if self.status[slot].ctrl_on {
                    return Err(Refusal {
                        reason: "is under position control: `hubo cmd ctrl J off` first (a new home offset moves its zero)",
                        slot: Some(slot),
                    });
                }
                let c = (j.dir * offset * j.scale.counts_per_rad()).round();
                if !(c.is_finite() && c.abs() <= f64::from(i32::MAX)) {
                    return Err(Refusal {
                        reason: "that home offset does not fit the board's 32-bit counts",
                        slot: Some(slot),
                    });
                }
                let (number, bus) = self.address_of(&j);
                self.send(
                    bus,
                    PcFrame::HomeParam {
                        board: number,
                        channel: j.channel,
                        search_limit,
                        search_direction,
                        offset: c as i32,
                    },
                );
                let p = &mut self.params[slot];
                p.home_offset = c as i32;
                p.search_direction = search_direction;
                p.search_limit = u16::from(search_limit);
                self.params_written[slot] = true;
                self.params_generation += 1;
            }
            BoardCommand::NullTilt { foot } => {
                // The feet's FT boards carry the tilt sensors: RFFT (1), LFFT (2).
                for (k, number) in FOOT_TILT_SENSORS.into_iter().enumerate() {
                    if foot.is_none_or(|f| f == k) {
                        self.null_sensor(number, NullKind::Acc, foot.is_some())
                            .map_err(|()| Refusal {
                                reason: "that foot's tilt sensor is not on this robot",
                                slot: None,
                            })?;
                    }
                }
            }
            BoardCommand::Comply { slot, on, gains } => {
                selected(Some(slot))?;
                let j = *self.table.joint(slot).expect("selected");
                if !matches!(self.table.boards[j.board].kind, BoardKind::Jmc { .. }) {
                    return Err(Refusal {
                        reason: "its board cannot comply (only 1- and 2-channel JMCs run open-loop PWM)",
                        slot: Some(slot),
                    });
                }
                // A board runs PWM for all its channels: its joints comply together.
                if on {
                    for m in board_joints(&self.table, j.board) {
                        if m.comply.is_none() {
                            return Err(Refusal {
                                reason: "has no compliance gains in the CAN table (comply = {...})",
                                slot: Some(m.slot),
                            });
                        }
                        if self.velocity[m.slot].abs() > COMPLY_ENTRY_SPEED {
                            return Err(Refusal {
                                reason: "is moving faster than 0.2 rad/s: compliance is entered at rest",
                                slot: Some(m.slot),
                            });
                        }
                    }
                    if let Some(g) = gains {
                        g.check().map_err(|_| Refusal {
                            reason: "compliance gains out of range (kp, kd 0-1000; max_pwm 0-100 %)",
                            slot: Some(slot),
                        })?;
                    }
                }
                for m in board_joints(&self.table, j.board) {
                    self.comply[m.slot] = match (on, m.slot == slot, gains) {
                        (false, ..) => None,
                        (true, true, Some(g)) => Some(g),
                        (true, ..) => m.comply,
                    };
                    // From where it is: no jump when it starts or stops complying.
                    hold[m.slot] = Hold::Measured;
                }
            }
            BoardCommand::InitBoard { slot } | BoardCommand::Fet { slot, .. } => {
                let slot = selected(slot)?;
                self.send_per_board(slot, |board| match cmd {
                    BoardCommand::Fet { on, .. } => PcFrame::Fet { board, on },
                    _ => PcFrame::InitBoard { board },
                });
            }
        }
        Ok(hold)
    }

    /// The number and bus of `j`'s board (what a frame to it is addressed with).
    fn address_of(&self, j: &CanJoint) -> (u8, u8) {
        let board = &self.table.boards[j.board];
        (board.number, board.bus)
    }

    /// The parameter requests of every active joint (start only): slot, bus, the frame it
    /// asks for, and the reply's CAN ID.
    pub fn param_requests(&self) -> Vec<(usize, u8, ParamFrame, PcFrame, u16)> {
        let mut out = Vec::new();
        for j in self.table.joints.iter().filter(|j| j.active) {
            let b = &self.table.boards[j.board];
            if b.kind == BoardKind::Power {
                continue;
            }
            for f in ParamFrame::ALL {
                let request = PcFrame::RequestParams {
                    board: b.number,
                    index: f.request_index(j.channel),
                };
                out.push((
                    j.slot,
                    b.bus,
                    f,
                    request,
                    super::codec::ID_CURRENT_BASE + u16::from(b.number),
                ));
            }
        }
        out
    }

    /// A parameter frame of `slot` came (start only).
    pub fn param_reply(&mut self, slot: usize, frame: ParamFrame, data: &[u8; 8]) {
        self.params[slot].apply(frame, data);
        self.params_got[slot] |= 1 << frame as u16;
    }

    /// The read of parameters at start is over (`asked`: it was made); they may be published.
    pub fn params_read(&mut self, asked: bool) {
        self.params_asked = asked;
        self.params_generation += 1;
    }

    /// See `Backend::board_params_generation`.
    pub fn params_generation(&self) -> u64 {
        self.params_generation
    }

    /// Every joint's parameters as the wire carries them (see `Backend::board_params`).
    pub fn fill_board_params(&self, out: &mut hubo_ipc::wire::BoardParamsFrame) {
        out.asked = u32::from(self.params_asked);
        for e in out.joints.iter_mut() {
            *e = hubo_ipc::wire::BoardParamsEntry::default();
        }
        for j in self.table.joints.iter().filter(|j| j.active) {
            let b = &self.table.boards[j.board];
            if b.kind == BoardKind::Power {
                continue;
            }
            let p = &self.params[j.slot];
            let rad = |c: i32| j.dir * j.scale.to_rad(c);
            let (a, z) = (rad(p.lower_limit), rad(p.upper_limit));
            let e = &mut out.joints[j.slot];
            e.present = 1;
            e.read = u32::from(self.params(j.slot).is_some());
            e.written = u32::from(self.params_written[j.slot]);
            e.board = u32::from(b.number);
            e.channel = u32::from(j.channel);
            e.lower_rad = a.min(z);
            e.upper_rad = a.max(z);
            e.home_offset_rad = rad(p.home_offset);
            e.values = p.values();
        }
    }

    /// The parameters of `slot`'s board, if every frame of them came.
    pub fn params(&self, slot: usize) -> Option<&BoardParams> {
        (self.params_got[slot] == (1 << ParamFrame::ALL.len()) - 1).then(|| &self.params[slot])
    }

    /// What the parameters read say against the tables: firmware limits wider than the joint
    /// table's (hubod's apply; the firmware's are the last line behind them), an encoder
    /// resolution other than the CAN table's, joints whose parameters did not all come.
    pub fn param_warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut missing = Vec::new();
        for j in self.table.joints.iter().filter(|j| j.active) {
            let name = hubo_ipc::JOINT_NAMES[j.slot];
            let Some(p) = self.params(j.slot) else {
                missing.push(name);
                continue;
            };
            if let Some(l) = self.limits[j.slot] {
                let rad = |c: i32| j.dir * j.scale.to_rad(c);
                let (a, b) = (rad(p.lower_limit), rad(p.upper_limit));
                let (lo, hi) = (a.min(b), a.max(b));
                if lo < l.lower - 1e-3 || hi > l.upper + 1e-3 {
                    out.push(format!(
                        "{name}: its board's firmware limits {lo:.3}…{hi:.3} rad are wider than hubod's {:.3}…{:.3} (hubod's apply)",
                        l.lower, l.upper
                    ));
                }
            }
            if f64::from(p.encoder_resolution) != j.scale.encoder {
                out.push(format!(
                    "{name}: its board counts {} per motor turn, the CAN table says {}",
                    p.encoder_resolution, j.scale.encoder
                ));
            }
        }
        if !missing.is_empty() {
            out.push(format!(
                "board parameters did not all come for {} joint(s): {}",
                missing.len(),
                missing.join(" ")
            ));
        }
        out
    }

    /// Queues a null of sensor `number` if the robot has it active; an error if it does not
    /// and it was `asked` for by name (for "all", a missing one is skipped).
    fn null_sensor(&mut self, number: u8, kind: NullKind, asked: bool) -> Result<(), ()> {
        match self
            .table
            .sensors
            .iter()
            .find(|s| s.number == number && s.active)
        {
            Some(s) => {
                let bus = s.bus;
                self.send(
                    bus,
                    PcFrame::NullSensor {
                        sensor: number,
                        kind,
                    },
                );
                Ok(())
            }
            None if asked => Err(()),
            None => Ok(()),
        }
    }

    /// The board number and bus of an active joint.
    /// The active joint `slot`, if its board keeps firmware limits and home parameters (a JMC).
    fn firmware_joint(&self, slot: usize) -> Result<CanJoint, Refusal> {
        let j = self
            .table
            .joint(slot)
            .filter(|j| j.active)
            .copied()
            .ok_or(Refusal {
                reason: "is not an active joint of this robot's CAN table",
                slot: Some(slot),
            })?;
        if !matches!(self.table.boards[j.board].kind, BoardKind::Jmc { .. }) {
            return Err(Refusal {
                reason: "its board keeps no firmware limits or home parameters (only 1- and 2-channel JMCs)",
                slot: Some(slot),
            });
        }
        Ok(j)
    }

    fn board_of(&self, slot: Option<usize>) -> Result<(u8, u8), Refusal> {
        let j = slot.and_then(|s| self.table.joint(s)).ok_or(Refusal {
            reason: "names no joint (one joint, not all)",
            slot,
        })?;
        Ok(self.address_of(j))
    }

    /// Queues one frame per board with a selected active joint (`slot` `None`: every one).
    fn send_per_board(&mut self, slot: Option<usize>, frame: impl Fn(u8) -> PcFrame) {
        for b in 0..self.table.boards.len() {
            let selected = self
                .table
                .joints
                .iter()
                .any(|j| j.board == b && j.active && slot.is_none_or(|s| s == j.slot));
            if selected {
                let (number, bus) = (self.table.boards[b].number, self.table.boards[b].bus);
                self.send(bus, frame(number));
            }
        }
    }

    /// Homed as the board reports it: home flag 6, or 2 for wrists; boards of 3 or more
    /// channels report no home flag, so their joints count as homed.
    fn homed(&self, j: &CanJoint) -> bool {
        let flag = self.status[j.slot].home_flag;
        flag == super::codec::HOME_OK
            || (flag == 2 && self.wrist[j.slot])
            || self.table.boards[j.board].kind.channels() >= 3
    }

    fn fill(&mut self, dt: f64, out: &mut Measured) {
        self.update_faults(out);
        for j in &self.table.joints {
            out.position[j.slot] = self.position[j.slot];
            out.velocity[j.slot] = if dt > 0.0 {
                (self.position[j.slot] - self.previous[j.slot]) / dt
            } else {
                0.0
            };
            self.velocity[j.slot] = out.velocity[j.slot];
        }
        self.previous = self.position;
        out.ft = self.ft;
        out.imu = self.imu;
        out.current = self.current;
        out.temperature = self.temperature;
        out.power = self.power;
        self.counters.open = u32::from(self.open[0]) | u32::from(self.open[1]) << 1;
        out.bus = self.counters;
    }
}

#[cfg(test)]
mod tests {
    //! The cycle against the virtual boards in-process: every fault kind of the vcan tests
    //! (`tests/tests/vcan.rs`), with its timing in cycles, and no bus.

    use super::*;
    use crate::can::vboards::{Fault, Reply, VirtualBoards};
    use hubo_ipc::slot_of;

    const DT: f64 = 0.01;
    /// Replies due later than this after the requests miss the cycle (the shell's timeout).
    const REPLY_TIMEOUT: f64 = 0.002;

    /// The cycle, the boards, and the buses between them as the shell would move frames.
    struct Rig {
        table: JointTable,
        cycle: Cycle,
        boards: VirtualBoards,
        now: f64,
        m: Measured,
        /// Replies on their way (late ones cross cycles).
        pending: Vec<Reply>,
        /// Buses that are down: sending fails (a cable pulled, the interface down).
        down: [bool; 2],
    }

    impl Rig {
        fn new() -> Self {
            Self::with(JointTable::drchubo(), CanTable::drchubo())
        }

        fn with(table: JointTable, can: CanTable) -> Self {
            let settings = CanSettings::default();
            let mut r = Self {
                cycle: Cycle::new(&table, can.clone(), &settings),
                boards: VirtualBoards::new(can, true),
                table,
                now: 0.0,
                m: Measured::default(),
                pending: vec![],
                down: [false; 2],
            };
            r.cycle.bus_opened(0);
            r.cycle.bus_opened(1);
            for _ in 0..3 + r.cycle.board_count() {
                r.exchange();
            }
            let mut m = Measured::default();
            r.cycle.end_start(&mut m);
            r.m = m;
            r
        }

        /// Sends the outbox as the shell does: a downed bus fails (and is closed).
        fn flush(&mut self) {
            let frames: Vec<(u8, CanFrame)> = self.cycle.outbox().frames().to_vec();
            self.cycle.clear_outbox();
            let mut closed = [false; 2];
            for (bus, f) in frames {
                let b = usize::from(bus);
                if closed[b] || !self.cycle.open[b] {
                    continue;
                }
                if self.down[b] {
                    closed[b] = true;
                    self.cycle.bus_failed(b);
                    continue;
                }
                self.cycle.sent();
                self.boards.handle(bus, &f, self.now, &mut self.pending);
            }
        }

        fn exchange(&mut self) {
            self.cycle.begin_read();
            self.flush();
            let due = self.now + REPLY_TIMEOUT;
            let (now, later): (Vec<Reply>, Vec<Reply>) =
                self.pending.drain(..).partition(|r| r.at <= due);
            self.pending = later;
            for r in now {
                if self.cycle.open[usize::from(r.bus)] {
                    self.cycle.received(Received::Frame(r.frame));
                }
            }
        }

        /// One loop cycle: read (reopening what is due), then write the command that holds.
        fn step(&mut self) -> &Measured {
            for (b, due) in self.cycle.reopen_due().into_iter().enumerate() {
                if due && !self.down[b] {
                    self.cycle.bus_opened(b);
                }
            }
            self.exchange();
            self.cycle.end_read(DT, &mut self.m);
            let hold = Command::for_table(&self.table, &self.cycle.target);
            self.cycle.command(&hold).unwrap();
            self.flush();
            self.boards.step(DT, self.now);
            self.now += DT;
            &self.m
        }

        /// `cycles` loop cycles commanding `cmd` (as hubod's write stage would, every cycle).
        fn drive(&mut self, cmd: &Command, cycles: usize) {
            for _ in 0..cycles {
                self.exchange();
                self.cycle.end_read(DT, &mut self.m);
                self.cycle.command(cmd).unwrap();
                self.flush();
                self.boards.step(DT, self.now);
                self.now += DT;
            }
        }

        fn faulted(&self, name: &str) -> bool {
            self.m.fault[slot_of(name).unwrap()]
        }
    }

    /// The board of a joint, by number.
    fn board_of(name: &str) -> u8 {
        let t = CanTable::drchubo();
        let j = t.joint(slot_of(name).unwrap()).unwrap();
        t.boards[j.board].number
    }

    /// Every active joint's `(slot, faulted)`.
    fn faults(m: &Measured) -> Vec<usize> {
        (0..NUM_SLOTS).filter(|s| m.fault[*s]).collect()
    }

    #[test]
    fn a_healthy_robot_has_no_faults_and_every_reply_comes() {
        let mut r = Rig::new();
        for _ in 0..20 {
            r.step();
        }
        assert!(faults(&r.m).is_empty(), "{:?}", faults(&r.m));
        let c = r.cycle.counters();
        assert_eq!(
            (c.missed_replies, c.decode_errors, c.bus_failures),
            (0, 0, 0)
        );
        assert_eq!(c.open, 0b11);
        assert!(c.frames_sent > 0 && c.frames_received > 0);
    }

    #[test]
    fn a_silent_board_faults_exactly_its_joints_after_fault_after_cycles_and_recovers() {
        let mut r = Rig::new();
        r.step();
        let board = board_of("RKN");
        r.boards.inject(Fault::Silent { board, on: true });
        // Cycles 1 and 2 of silence: missed, not yet faulted; cycle 3 (fault_after_cycles): faulted.
        for n in 1..=3 {
            r.step();
            assert_eq!(r.faulted("RKN"), n >= 3, "after {n} silent cycles");
        }
        let t = CanTable::drchubo();
        let on_board: Vec<usize> = t
            .joints
            .iter()
            .filter(|j| j.active && t.boards[j.board].number == board)
            .map(|j| j.slot)
            .collect();
        assert_eq!(faults(&r.m), on_board, "only the silent board's joints");
        assert_eq!(r.cycle.counters().missed_replies, 3);
        r.boards.inject(Fault::Silent { board, on: false });
        r.step();
        assert!(
            faults(&r.m).is_empty(),
            "recovers the first cycle it answers"
        );
    }

    #[test]
    fn replies_late_by_more_than_fault_after_cycles_fault_until_the_late_ones_arrive() {
        let mut r = Rig::new();
        r.step();
        let board = board_of("LSP");
        // Five cycles late: nothing from the board for five cycles (faulted at the third), then
        // the reply to the first request arrives with the sixth, and every cycle after: the
        // protocol has no sequence numbers, so steady late replies look timely (as on vcan).
        r.boards.inject(Fault::Late {
            board,
            delay_s: 5.0 * DT,
        });
        for n in 1..=7 {
            r.step();
            assert_eq!(r.faulted("LSP"), (3..=5).contains(&n), "cycle {n}");
            assert!(!r.faulted("RSP"), "cycle {n}: another board");
        }
    }

    #[test]
    fn wrong_length_replies_are_counted_and_fault_their_board() {
        let mut r = Rig::new();
        let board = board_of("REB");
        r.boards.inject(Fault::Garbage { board, on: true });
        for _ in 0..3 {
            r.step();
        }
        assert!(r.faulted("REB") && !r.faulted("LEB"));
        assert!(r.cycle.counters().decode_errors >= 3);
        r.boards.inject(Fault::Garbage { board, on: false });
        r.step();
        assert!(!r.faulted("REB"));
    }

    #[test]
    fn a_stuck_encoder_faults_its_joint_through_the_board_status() {
        let mut r = Rig::new();
        let rhp = slot_of("RHP").unwrap();
        r.boards.inject(Fault::Stuck {
            slot: rhp,
            on: true,
        });
        // Command the joint away: the stuck encoder shows as a big position error.
        let table = JointTable::drchubo();
        let mut cmd = Command::for_table(&table, &r.cycle.target);
        cmd.position[rhp] = -0.5;
        r.cycle.command(&cmd).unwrap();
        r.flush();
        // Status is polled one board per cycle: within one round it is seen.
        for _ in 0..=r.cycle.board_count() {
            r.boards.step(DT, r.now);
            r.exchange();
            r.cycle.end_read(DT, &mut r.m);
            r.cycle.command(&cmd).unwrap();
            r.flush();
            r.now += DT;
        }
        assert!(r.m.fault[rhp], "the stuck joint is faulted");
        assert_eq!(faults(&r.m), vec![rhp], "and only it");
        assert!(r.m.board_flags[rhp] & hubo_ipc::wire::joint_flags::BOARD_ERROR != 0);
    }

    #[test]
    fn a_bus_that_fails_is_closed_its_joints_fault_and_it_is_reopened_when_due() {
        let mut r = Rig::new();
        r.step();
        r.down[1] = true;
        r.step();
        let c = r.cycle.counters();
        assert_eq!(
            (c.bus_failures, c.open),
            (1, 0b01),
            "bus 1 closed at the first failure"
        );
        for _ in 0..3 {
            r.step();
        }
        assert!(r.faulted("REB") && !r.faulted("RKN"), "bus 1's joints only");
        // Reopened only when reopen_every_cycles (100) have passed, then its boards answer.
        r.down[1] = false;
        for _ in 0..50 {
            r.step();
        }
        assert_eq!(r.cycle.counters().open, 0b01, "not before it is due");
        for _ in 0..60 {
            r.step();
        }
        assert_eq!(r.cycle.counters().open, 0b11);
        assert!(faults(&r.m).is_empty());
        assert_eq!(r.cycle.counters().bus_failures, 1);
    }

    #[test]
    fn error_frames_and_bus_offs_are_counted_and_fault_nothing() {
        let mut r = Rig::new();
        r.cycle
            .received(Received::Error(crate::can::bus::ERROR_PROTOCOL));
        r.cycle.received(Received::Error(ERROR_BUS_OFF));
        r.cycle.received(Received::Foreign { id: 0x1234_5678 });
        r.step();
        let c = r.cycle.counters();
        assert_eq!((c.error_frames, c.bus_off, c.decode_errors), (2, 1, 1));
        assert!(faults(&r.m).is_empty());
    }

    #[test]
    fn status_and_currents_are_polled_one_board_per_cycle_and_the_power_board_once_a_round() {
        let mut r = Rig::new();
        let polled = r.cycle.boards.iter().filter(|b| b.polled).count();
        let count = |r: &Rig, f: fn(&PcFrame) -> bool| {
            r.cycle
                .outbox()
                .frames()
                .iter()
                .filter(|(_, fr)| {
                    PcFrame::decode(fr, |b| r.cycle.table.board_kind(b)).is_ok_and(|p| f(&p))
                })
                .count()
        };
        let mut power = 0;
        for _ in 0..polled {
            r.cycle.begin_read();
            assert_eq!(count(&r, |p| matches!(p, PcFrame::GetStatus { .. })), 1);
            assert_eq!(count(&r, |p| matches!(p, PcFrame::GetCurrent { .. })), 1);
            power += count(&r, |p| matches!(p, PcFrame::ReadPower));
            r.cycle.clear_outbox();
            r.cycle.end_read(DT, &mut r.m);
        }
        assert_eq!(
            power, 1,
            "the power board once per round of {polled} boards"
        );
    }

    /// A pose inside every active joint's limits, away from 0: a fifth of the way from the
    /// middle of its range toward the upper limit, plus its slot (so no two are alike).
    fn pose_inside(table: &JointTable) -> [f64; NUM_SLOTS] {
        let mut q = [0.0; NUM_SLOTS];
        for (slot, l) in table.slots().iter().enumerate() {
            if let Some(l) = l {
                let mid = 0.5 * (l.lower + l.upper);
                q[slot] = mid + (0.2 + 0.005 * slot as f64) * (l.upper - mid);
            }
        }
        q
    }

    #[test]
    fn every_active_joint_of_both_robots_reaches_a_pose_on_the_virtual_boards() {
        for (table, can) in [
            (JointTable::drchubo(), CanTable::drchubo()),
            (JointTable::huboplus(), CanTable::huboplus()),
        ] {
            let mut r = Rig::with(table.clone(), can);
            let goal = pose_inside(&table);
            let cmd = Command::for_table(&table, &goal);
            r.drive(&cmd, 400);
            for (slot, l) in table.slots().iter().enumerate() {
                if l.is_some() {
                    assert!(
                        (r.m.position[slot] - goal[slot]).abs() < 0.01,
                        "{}: {} at {:.4}, not {:.4}",
                        table.variant(),
                        hubo_ipc::JOINT_NAMES[slot],
                        r.m.position[slot],
                        goal[slot]
                    );
                }
            }
        }
    }

    #[test]
    fn dir_minus_one_turns_the_board_the_other_way_and_reads_it_back_the_same() {
        let flip = |text: &str, name: &str| {
            let at = text.find(&format!("name = \"{name}\"")).unwrap();
            let dir = at + text[at..].find("dir = 1").unwrap();
            format!("{}dir = -1{}", &text[..dir], &text[dir + "dir = 1".len()..])
        };
        let text = flip(
            &flip(include_str!("../../data/huboplus-can.toml"), "REB"),
            "RF3",
        );
        let can = CanTable::parse(&text, "huboplus-can.toml").unwrap();
        let table = JointTable::huboplus();
        let mut r = Rig::with(table.clone(), can.clone());
        let goal = pose_inside(&table);
        let cmd = Command::for_table(&table, &goal);
        r.drive(&cmd, 400);
        for name in ["REB", "RF3", "LEB", "LF3"] {
            let slot = slot_of(name).unwrap();
            let j = can.joint(slot).unwrap();
            let board = r.boards.counts(slot).unwrap() / j.scale.counts_per_rad();
            assert!(
                (r.m.position[slot] - goal[slot]).abs() < 0.01,
                "{name} reaches its goal"
            );
            assert!(
                (board - j.dir * goal[slot]).abs() < 0.01,
                "{name}: the board counts {board:.3} rad, dir {}",
                j.dir
            );
        }
    }

    #[test]
    fn beep_alarm_gains_and_tilt_reach_the_boards_and_the_tilt_comes_back_in_state() {
        let mut r = Rig::new();
        r.step();
        // The feet's tilt sensors: the boards' offset, in rad, in TILT_R and TILT_L.
        for (k, want) in crate::can::vboards::FOOT_TILT_OFFSET.iter().enumerate() {
            assert_eq!(r.m.imu[k].available, 1);
            for a in 0..2 {
                assert!((r.m.imu[k].accel[a] - want[a]).abs() < 2e-4, "tilt {k}.{a}");
            }
        }
        let (lsp, rkn) = (slot_of("LSP").unwrap(), slot_of("RKN").unwrap());
        for cmd in [
            BoardCommand::Beep {
                slot: lsp,
                tenths: 15,
            },
            BoardCommand::Alarm {
                slot: rkn,
                sound: Some(2),
            },
            BoardCommand::Gains {
                slot: slot_of("LSR").unwrap(),
                current: false,
                kp: 900,
                ki: 2,
                kd: 30,
            },
            BoardCommand::Gains {
                slot: rkn,
                current: true,
                kp: 40,
                ki: 0,
                kd: 1,
            },
            BoardCommand::NullTilt { foot: Some(1) },
        ] {
            r.cycle.board_command(cmd).unwrap();
            r.flush();
        }
        r.step();
        r.step();
        assert_eq!(r.boards.beeps, vec![(board_of("LSP"), 15)]);
        let rkn_board = r.cycle.table.joint(rkn).unwrap().board;
        assert_eq!(r.boards.alarm[rkn_board], Some(2));
        let index = |name: &str| {
            let slot = slot_of(name).unwrap();
            r.cycle
                .table
                .joints
                .iter()
                .position(|j| j.slot == slot)
                .unwrap()
        };
        assert_eq!(r.boards.gains[index("LSR")], [Some([900, 2, 30]), None]);
        assert_eq!(r.boards.gains[index("RKN")], [None, Some([40, 0, 1])]);
        assert_eq!(r.m.imu[1].accel, [0.0; 3], "the left foot nulled");
        assert!(r.m.imu[0].accel[0] != 0.0, "the right one not");
        // Silenced by name.
        r.cycle
            .board_command(BoardCommand::Alarm {
                slot: rkn,
                sound: None,
            })
            .unwrap();
        r.flush();
        assert_eq!(r.boards.alarm[rkn_board], None);
        // Boards without gains, joints the robot lacks: refused, nothing queued.
        for (cmd, why) in [
            (
                BoardCommand::Gains {
                    slot: slot_of("RF1").unwrap(),
                    current: false,
                    kp: 1,
                    ki: 1,
                    kd: 1,
                },
                "no gains",
            ),
            (
                BoardCommand::Beep {
                    slot: slot_of("RF3").unwrap(),
                    tenths: 1,
                },
                "not an active joint",
            ),
        ] {
            let e = r.cycle.board_command(cmd).unwrap_err();
            assert!(e.reason.contains(why), "{}", e.reason);
            assert!(r.cycle.outbox().frames().is_empty());
        }
    }

    #[test]
    fn a_compliant_arm_yields_to_a_push_and_holds_where_it_is_when_compliance_ends() {
        use crate::can::vboards::{Fault, PUSH_RAD_S_PER_NM, PWM_RAD_S_AT_FULL_DUTY};
        let mut r = Rig::new();
        let table = JointTable::drchubo();
        let (lsp, lsr) = (slot_of("LSP").unwrap(), slot_of("LSR").unwrap());
        // hubod's side: the references the loop commands, holds applied as it applies them.
        let mut refs = r.cycle.target;
        let run = |r: &mut Rig, refs: &[f64; NUM_SLOTS], cycles: usize| {
            r.drive(&Command::for_table(&table, refs), cycles);
        };
        let push = |r: &mut Rig, nm: f64| {
            r.boards.inject(Fault::Push {
                slot: lsp,
                torque_nm: nm,
            })
        };
        run(&mut r, &refs, 10);
        // Under position control a push moves nothing.
        push(&mut r, 10.0);
        run(&mut r, &refs, 100);
        let stiff = r.m.position[lsp];
        assert!(stiff.abs() < 1e-3, "a stiff joint yielded to {stiff}");
        // Compliance on LSP: its board-mate LSR complies with it; both flagged.
        let hold = r
            .cycle
            .board_command(BoardCommand::Comply {
                slot: lsp,
                on: true,
                gains: None,
            })
            .unwrap();
        for s in [lsp, lsr] {
            assert_eq!(hold[s], Hold::Measured);
            refs[s] = r.m.position[s];
        }
        run(&mut r, &refs, 300);
        use hubo_ipc::wire::joint_flags::COMPLIANT;
        assert!(r.m.board_flags[lsp] & COMPLIANT != 0 && r.m.board_flags[lsr] & COMPLIANT != 0);
        // It settles where the PD's duty balances the push (80 %/rad, well inside 8 %).
        let yielded = r.m.position[lsp];
        let balance = 10.0 * PUSH_RAD_S_PER_NM / (PWM_RAD_S_AT_FULL_DUTY * 0.80);
        assert!(
            (yielded - balance).abs() < 0.005,
            "pushed to {yielded:.4} rad, the balance is {balance:.4}"
        );
        // Let go, end compliance: the reference becomes where it is, and it stays there.
        push(&mut r, 0.0);
        run(&mut r, &refs, 1);
        let hold = r
            .cycle
            .board_command(BoardCommand::Comply {
                slot: lsr,
                on: false,
                gains: None,
            })
            .unwrap();
        let at = r.m.position[lsp];
        for s in [lsp, lsr] {
            assert_eq!(hold[s], Hold::Measured);
            refs[s] = r.m.position[s];
        }
        run(&mut r, &refs, 100);
        assert!(r.m.board_flags[lsp] & COMPLIANT == 0);
        assert!(
            (r.m.position[lsp] - at).abs() < 0.002,
            "jumped from {at:.4} to {:.4}",
            r.m.position[lsp]
        );
        // Refused: a board that cannot, a joint without gains, a joint on the move.
        for (slot, why) in [("RF1", "cannot comply"), ("LHY", "no compliance gains")] {
            let e = r
                .cycle
                .board_command(BoardCommand::Comply {
                    slot: slot_of(slot).unwrap(),
                    on: true,
                    gains: None,
                })
                .unwrap_err();
            assert!(e.reason.contains(why), "{slot}: {}", e.reason);
        }
        let rsy = slot_of("RSY").unwrap();
        refs[rsy] = 1.0;
        run(&mut r, &refs, 3);
        let e = r
            .cycle
            .board_command(BoardCommand::Comply {
                slot: rsy,
                on: true,
                gains: None,
            })
            .unwrap_err();
        assert!(e.reason.contains("moving"), "{}", e.reason);
        assert!(r.cycle.outbox().frames().is_empty());
    }

    #[test]
    fn board_parameters_are_read_and_firmware_limits_wider_than_hubods_are_named() {
        let mut r = Rig::new();
        let read = |r: &mut Rig| {
            for (slot, bus, frame, request, id) in r.cycle.param_requests() {
                let mut replies = Vec::new();
                r.boards
                    .handle(bus, &request.encode().unwrap(), r.now, &mut replies);
                if let Some(reply) = replies.iter().find(|x| x.frame.id == id) {
                    r.cycle.param_reply(slot, frame, &reply.frame.data);
                }
            }
        };
        read(&mut r);
        let lkn = slot_of("LKN").unwrap();
        let p = *r.cycle.params(lkn).expect("LKN's parameters");
        assert_eq!((p.encoder_resolution, p.kp), (4000, 100));
        assert!(
            r.cycle.param_warnings().is_empty(),
            "{:?}",
            r.cycle.param_warnings()
        );
        // A board whose firmware allows more than hubod does, and one that does not answer.
        let index = r
            .cycle
            .table
            .joints
            .iter()
            .position(|j| j.slot == lkn)
            .unwrap();
        let per_rad = r.cycle.table.joints[index].scale.counts_per_rad();
        r.boards.params[index].lower_limit = (-0.77 * per_rad) as i32;
        r.boards.inject(Fault::Silent {
            board: board_of("REB"),
            on: true,
        });
        let mut r2 = Rig::new();
        r2.boards = std::mem::replace(&mut r.boards, VirtualBoards::new(CanTable::drchubo(), true));
        read(&mut r2);
        let w = r2.cycle.param_warnings().join("\n");
        assert!(
            w.contains("LKN: its board's firmware limits -0.770…2.609 rad are wider than hubod's 0.000…2.609"),
            "{w}"
        );
        assert!(
            w.contains("did not all come for 2 joint(s): RSY REB"),
            "{w}"
        );
    }

    #[test]
    fn limits_and_home_written_reach_the_board_and_the_published_parameters() {
        let mut r = Rig::new();
        r.step();
        r.cycle.params_read(true);
        let g0 = r.cycle.params_generation();
        let lkn = slot_of("LKN").unwrap();
        let index = r
            .cycle
            .table
            .joints
            .iter()
            .position(|j| j.slot == lkn)
            .unwrap();
        let per_rad = r.cycle.table.joints[index].scale.counts_per_rad();
        r.cycle
            .board_command(BoardCommand::SetLimits {
                slot: lkn,
                lower: -0.5,
                upper: 2.6,
            })
            .unwrap();
        // The virtual boards start under control, as a robot after homing: off for a home.
        r.cycle.status[lkn].ctrl_on = false;
        r.cycle
            .board_command(BoardCommand::SetHome {
                slot: lkn,
                offset: 0.25,
                search_direction: 1,
                search_limit: 9,
            })
            .unwrap();
        r.flush();
        let p = r.boards.params[index];
        assert_eq!(
            (p.lower_limit, p.upper_limit),
            (
                (-0.5 * per_rad).round() as i32,
                (2.6 * per_rad).round() as i32
            )
        );
        assert_eq!(
            (p.home_offset, p.search_direction, p.search_limit),
            ((0.25 * per_rad).round() as i32, 1, 9)
        );
        assert_eq!(r.cycle.params_generation(), g0 + 2);
        let mut f = hubo_ipc::wire::BoardParamsFrame::zeroed();
        r.cycle.fill_board_params(&mut f);
        let e = &f.joints[lkn];
        assert_eq!((e.present, e.written, f.asked), (1, 1, 1));
        assert!((e.lower_rad + 0.5).abs() < 1e-4 && (e.upper_rad - 2.6).abs() < 1e-4);
        assert!((e.home_offset_rad - 0.25).abs() < 1e-4);

        // Refused, nothing queued, nothing changed.
        r.cycle.status[lkn].ctrl_on = true;
        for (cmd, why) in [
            (
                BoardCommand::SetLimits {
                    slot: lkn,
                    lower: 0.5,
                    upper: 2.6,
                },
                "outside the limits",
            ),
            (
                BoardCommand::SetLimits {
                    slot: slot_of("NKY").unwrap(),
                    lower: -1.0,
                    upper: 1.0,
                },
                "keeps no firmware limits",
            ),
            (
                BoardCommand::SetLimits {
                    slot: lkn,
                    lower: -1e12,
                    upper: 1.0,
                },
                "32-bit",
            ),
            (
                BoardCommand::SetHome {
                    slot: lkn,
                    offset: 0.0,
                    search_direction: 0,
                    search_limit: 0,
                },
                "under position control",
            ),
        ] {
            let e = r.cycle.board_command(cmd).unwrap_err();
            assert!(e.reason.contains(why), "{}", e.reason);
            assert!(r.cycle.outbox().frames().is_empty());
        }
        assert_eq!(r.cycle.params_generation(), g0 + 2);
    }

    #[test]
    fn a_refused_command_queues_nothing_and_changes_nothing() {
        let mut r = Rig::new();
        let table = JointTable::drchubo();
        let before = r.cycle.target;
        let mut cmd = Command::for_table(&table, &before);
        let reb = slot_of("REB").unwrap();
        cmd.position[reb] = f64::NAN;
        assert!(r.cycle.command(&cmd).is_err());
        assert!(r.cycle.outbox().frames().is_empty());
        assert_eq!(r.cycle.target, before);
        // A board command refused: nothing queued either.
        let lsp = slot_of("LSP").unwrap();
        assert!(
            r.cycle
                .board_command(BoardCommand::ZeroEncoder { slot: lsp })
                .is_err()
        );
        assert!(r.cycle.outbox().frames().is_empty());
    }
}
