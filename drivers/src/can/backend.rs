//! The `can` backend: hubod's cycle on the Hubo boards' CAN buses. Each cycle `write` sends one
//! reference frame per board with active joints; `read` requests every board's encoders and the
//! sensors, all at once, then collects replies until each has answered or the reply timeout has
//! passed (bounded). A board that misses `fault_after` cycles in a row marks its joints faulted;
//! it recovers when it answers again. Error frames and undecodable frames are counted; a bus
//! that fails is reopened. No allocation after `start`.

use std::time::{Duration, Instant};

use hubo_ipc::wire::{BusState, FtState, ImuState, NUM_SLOTS, PowerState, backend_kind};

use super::bus::{CanBus, Received};
use super::codec::{BoardFrame, BoardKind, Channel, IMU_SENSOR, JointStatus, NullKind, PcFrame};
use super::scale;
use super::table::{CanTable, SensorKind};
use crate::{Backend, BackendError, BoardCommand, Command, Hold, HoldAt, Measured, Refusal};
use hubo_model::{JointLimits, JointPart, JointTable};

/// Settings of the `can` backend (the `[can]` table of hubod's config).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanSettings {
    /// Interfaces of bus 0 (legs, waist, foot sensors, IMU) and bus 1 (arms, neck, hands).
    pub buses: [String; 2],
    /// How long `read` waits for all replies, s [0.002]. Hubo-ACH waited 180 µs per reply.
    pub reply_timeout_s: f64,
    /// A board that misses this many cycles in a row is faulted [3].
    pub fault_after_cycles: u32,
    /// Cycles between attempts to reopen a failed bus [100].
    pub reopen_every_cycles: u32,
    /// DRC fingers take a current, not a position: hubod still commands their positions, and the
    /// driver sends `gain · (reference − position)`, A/rad [1.0] (saturated at the board's 0.1 A).
    pub drc_finger_gain_a_per_rad: f64,
}

impl Default for CanSettings {
    fn default() -> Self {
        Self {
            buses: ["can0".into(), "can1".into()],
            reply_timeout_s: 0.002,
            fault_after_cycles: 3,
            reopen_every_cycles: 100,
            drc_finger_gain_a_per_rad: 1.0,
        }
    }
}

impl CanSettings {
    /// Checks every value; the error names the key, the value and the limit.
    pub fn validate(&self) -> Result<(), SettingError> {
        let bad = |key, value: String, limit| Err(SettingError { key, value, limit });
        if !(self.reply_timeout_s.is_finite() && (0.0001..=0.5).contains(&self.reply_timeout_s)) {
            return bad(
                "can.reply_timeout_s",
                self.reply_timeout_s.to_string(),
                "must be between 0.0001 and 0.5 s",
            );
        }
        if !(1..=1000).contains(&self.fault_after_cycles) {
            return bad(
                "can.fault_after_cycles",
                self.fault_after_cycles.to_string(),
                "must be 1-1000",
            );
        }
        if !(1..=100_000).contains(&self.reopen_every_cycles) {
            return bad(
                "can.reopen_every_cycles",
                self.reopen_every_cycles.to_string(),
                "must be 1-100000",
            );
        }
        if !(self.drc_finger_gain_a_per_rad.is_finite()
            && (0.0..=100.0).contains(&self.drc_finger_gain_a_per_rad))
        {
            return bad(
                "can.drc_finger_gain_a_per_rad",
                self.drc_finger_gain_a_per_rad.to_string(),
                "must be between 0 and 100 A/rad",
            );
        }
        if let Some(b) = self.buses.iter().find(|b| b.is_empty() || b.len() > 15) {
            return bad(
                "can.buses",
                format!("'{b}'"),
                "must be interface names of 1-15 characters",
            );
        }
        Ok(())
    }
}

/// A `[can]` setting out of range.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SettingError {
    /// Dotted key.
    pub key: &'static str,
    /// The value given.
    pub value: String,
    /// The limit it breaks.
    pub limit: &'static str,
}

#[derive(Debug, Clone, Copy, Default)]
struct BoardState {
    /// Has active joints: gets references and encoder requests.
    polled: bool,
    answered: bool,
    missed: u32,
    faulted: bool,
}

/// See the module docs.
pub struct CanBackend {
    /// The joint table's limits: what `write` accepts.
    limits: [Option<JointLimits>; NUM_SLOTS],
    /// Wrist joints (the joint table's `part`): their boards report homed as 2.
    wrist: [bool; NUM_SLOTS],
    table: CanTable,
    settings: CanSettings,
    buses: [Option<CanBus>; 2],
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
    started: bool,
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

impl CanBackend {
    /// A backend for the boards of `table` on the buses of `settings` (opened by `start`),
    /// accepting commands inside the limits of `joints`.
    pub fn new(joints: &JointTable, table: CanTable, settings: CanSettings) -> Self {
        let mut boards = vec![BoardState::default(); table.boards.len()];
        for j in table.joints.iter().filter(|j| j.active) {
            boards[j.board].polled = true;
        }
        let power_bus = table
            .boards
            .iter()
            .find(|b| b.kind == BoardKind::Power)
            .map(|b| b.bus);
        let wrist = std::array::from_fn(|s| joints.part(s) == Some(JointPart::Wrist));
        Self {
            limits: *joints.slots(),
            wrist,
            table,
            settings,
            buses: [None, None],
            reopen_in: [0; 2],
            boards,
            target: [0.0; NUM_SLOTS],
            position: [0.0; NUM_SLOTS],
            previous: [0.0; NUM_SLOTS],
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
            started: false,
        }
    }

    /// The bus counters so far.
    pub fn counters(&self) -> BusState {
        self.counters
    }

    fn send(&mut self, bus: u8, f: PcFrame) {
        let Ok(frame) = f.encode() else { return };
        let b = usize::from(bus);
        if let Some(handle) = &self.buses[b] {
            if handle.send(&frame).is_ok() {
                self.counters.frames_sent += 1;
            } else {
                self.counters.bus_failures += 1;
                self.buses[b] = None;
                self.reopen_in[b] = self.settings.reopen_every_cycles;
            }
        }
    }

    fn reopen(&mut self) {
        for b in 0..2 {
            if self.buses[b].is_none() {
                if self.reopen_in[b] == 0 {
                    // Not real-time, but only while a bus is down (the robot is faulted then).
                    self.buses[b] = CanBus::open(&self.settings.buses[b]).ok();
                    self.reopen_in[b] = self.settings.reopen_every_cycles;
                } else {
                    self.reopen_in[b] -= 1;
                }
            }
        }
    }

    /// Sends the requests of one cycle; returns how many replies to expect.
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
        }
        expected
    }

    fn decode(&mut self, frame: &super::frame::CanFrame) {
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
                if let Some(b) = self.table.boards.iter().position(|x| x.number == board) {
                    for j in self
                        .table
                        .joints
                        .iter()
                        .filter(|j| j.board == b && j.channel < channels)
                    {
                        self.status[j.slot] = flags[usize::from(j.channel)];
                    }
                }
            }
            BoardFrame::Current {
                board,
                channels,
                raw,
                temperature,
            } => {
                if let Some(b) = self.table.boards.iter().position(|x| x.number == board) {
                    for j in self
                        .table
                        .joints
                        .iter()
                        .filter(|j| j.board == b && j.channel < channels)
                    {
                        self.current[j.slot] =
                            scale::current_si(channels, raw[usize::from(j.channel)]);
                        self.temperature[j.slot] = f32::from(temperature);
                        self.current_seen[j.slot] = true;
                    }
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
            self.position[j.slot] = match raw {
                Raw::Counts(c) => j.scale.to_rad(c),
                Raw::Neck(n) => scale::neck_to_rad(n),
            };
        }
    }

    /// Waits for replies until `expected` have come or the timeout passes, sleeping in the
    /// kernel (`ppoll` on both buses) between frames.
    fn collect(&mut self, mut expected: usize) {
        let deadline = Instant::now() + Duration::from_secs_f64(self.settings.reply_timeout_s);
        while expected > 0 && self.buses.iter().any(Option::is_some) {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            // On an error, let the reads find out which bus failed.
            let ready = super::bus::wait_readable(
                [self.buses[0].as_ref(), self.buses[1].as_ref()],
                deadline - now,
            )
            .unwrap_or([true; 2]);
            for (b, _) in ready.iter().enumerate().filter(|(_, r)| **r) {
                // Drain what is queued: replies of both buses arrive together.
                while let Some(bus) = &self.buses[b] {
                    match bus.try_recv() {
                        Ok(Some(Received::Frame(f))) => {
                            self.counters.frames_received += 1;
                            expected = expected.saturating_sub(1);
                            self.decode(&f);
                        }
                        Ok(Some(Received::Error(bits))) => {
                            self.counters.error_frames += 1;
                            if bits & super::bus::ERROR_BUS_OFF != 0 {
                                self.counters.bus_off += 1;
                            }
                        }
                        Ok(Some(Received::Foreign { .. })) => self.counters.decode_errors += 1,
                        Ok(None) => break,
                        Err(_) => {
                            self.counters.bus_failures += 1;
                            self.buses[b] = None;
                            self.reopen_in[b] = self.settings.reopen_every_cycles;
                        }
                    }
                }
            }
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
                if b.missed >= self.settings.fault_after_cycles {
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
                };
        }
    }
}

impl Backend for CanBackend {
    fn kind(&self) -> u32 {
        backend_kind::CAN
    }

    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
        for b in 0..2 {
            self.buses[b] = Some(CanBus::open(&self.settings.buses[b]).map_err(|_| {
                BackendError::DeviceUnavailable(if b == 0 { "CAN bus 0" } else { "CAN bus 1" })
            })?);
        }
        self.started = true;
        // The hardware's start-up order: read every encoder (patiently), take ref = position.
        let patient = self.settings.reply_timeout_s.max(0.05);
        let normal = std::mem::replace(&mut self.settings.reply_timeout_s, patient);
        for _ in 0..3 {
            let expected = self.request();
            self.collect(expected);
            if self.boards.iter().all(|b| !b.polled || b.answered) {
                break;
            }
        }
        for _ in 0..self.boards.len() {
            // The rest of the boards' status, one request each, so that ctrl's rule (homed
            // joints only) holds from the first cycle.
            let expected = self.request();
            self.collect(expected);
        }
        self.settings.reply_timeout_s = normal;
        for b in &mut self.boards {
            if b.polled && !b.answered {
                b.missed = self.settings.fault_after_cycles;
                b.faulted = true;
            }
        }
        self.target = self.position;
        self.previous = self.position;
        self.fill(0.0, out);
        Ok(())
    }

    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        self.reopen();
        let expected = self.request();
        self.collect(expected);
        self.fill(dt, out);
        Ok(())
    }

    fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        cmd.store_into(&self.limits, &mut self.target)?;
        // One reference frame per board with active joints.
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
                let target = self.target[j.slot];
                if kind == BoardKind::DrcNeck {
                    neck[ch] =
                        scale::neck_to_raw(target).map_err(|_| BackendError::InvalidCommand {
                            slot: j.slot as u8,
                            why: crate::CommandFault::NotEncodable,
                        })?;
                } else {
                    counts[ch] =
                        j.scale
                            .to_counts(target)
                            .map_err(|_| BackendError::InvalidCommand {
                                slot: j.slot as u8,
                                why: crate::CommandFault::NotEncodable,
                            })?;
                }
            }
            let frame = match kind {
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
                        let amps = self.settings.drc_finger_gain_a_per_rad
                            * (self.target[j.slot] - self.position[j.slot]);
                        finger_current[usize::from(j.channel) - 1] =
                            scale::finger_current_to_raw(amps).map_err(|_| {
                                BackendError::InvalidCommand {
                                    slot: j.slot as u8,
                                    why: crate::CommandFault::NotEncodable,
                                }
                            })?;
                    }
                    PcFrame::RefDrcWristFingers {
                        board: number,
                        wrist_counts: counts[0],
                        finger_current,
                    }
                }
                BoardKind::HuboPlusFingers => PcFrame::FingerDuty {
                    board: number,
                    duty: [0; 5],
                },
                BoardKind::Power => continue,
            };
            self.send(bus, frame);
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        self.started = false;
        self.buses = [None, None];
        Ok(())
    }

    fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        if !self.started {
            return Err(Refusal {
                reason: "the CAN backend is not started",
                slot: None,
            });
        }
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
        let picks = |slot: Option<usize>, j: &super::table::CanJoint| {
            j.active && slot.is_none_or(|s| s == j.slot)
        };
        match cmd {
            BoardCommand::Home { slot } => {
                let slot = selected(slot)?;
                for i in 0..self.table.joints.len() {
                    let j = self.table.joints[i];
                    if picks(slot, &j) {
                        let (number, bus) = (
                            self.table.boards[j.board].number,
                            self.table.boards[j.board].bus,
                        );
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
                for b in 0..self.table.boards.len() {
                    if !self
                        .table
                        .joints
                        .iter()
                        .any(|j| j.board == b && picks(slot, j))
                    {
                        continue;
                    }
                    let (number, bus) = (self.table.boards[b].number, self.table.boards[b].bus);
                    self.send(
                        bus,
                        if on {
                            PcFrame::CtrlOn { board: number }
                        } else {
                            PcFrame::CtrlOff { board: number }
                        },
                    );
                }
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
                let (number, bus) = (
                    self.table.boards[j.board].number,
                    self.table.boards[j.board].bus,
                );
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
                let numbers = [6u8, 7, 1, 2];
                for (i, number) in numbers.iter().enumerate() {
                    if sensor.is_some_and(|s| s != i) {
                        continue;
                    }
                    match self
                        .table
                        .sensors
                        .iter()
                        .find(|s| s.number == *number && s.active)
                    {
                        Some(s) => {
                            let bus = s.bus;
                            self.send(
                                bus,
                                PcFrame::NullSensor {
                                    sensor: *number,
                                    kind: NullKind::Ft,
                                },
                            );
                        }
                        None if sensor.is_some() => {
                            return Err(Refusal {
                                reason: "that FT sensor is not on this robot",
                                slot: None,
                            });
                        }
                        None => {}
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
            BoardCommand::InitBoard { slot } | BoardCommand::Fet { slot, .. } => {
                let slot = selected(slot)?;
                for b in 0..self.table.boards.len() {
                    if !self
                        .table
                        .joints
                        .iter()
                        .any(|j| j.board == b && picks(slot, j))
                    {
                        continue;
                    }
                    let (number, bus) = (self.table.boards[b].number, self.table.boards[b].bus);
                    let frame = match cmd {
                        BoardCommand::Fet { on, .. } => PcFrame::Fet { board: number, on },
                        _ => PcFrame::InitBoard { board: number },
                    };
                    self.send(bus, frame);
                }
            }
        }
        Ok(hold)
    }
}

impl CanBackend {
    /// Homed as the board reports it: home flag 6, or 2 for wrists; boards of 3 or more
    /// channels report no home flag, so their joints count as homed.
    fn homed(&self, j: &super::table::CanJoint) -> bool {
        let flag = self.status[j.slot].home_flag;
        flag == super::codec::HOME_OK
            || (flag == 2 && self.wrist[j.slot])
            || self.table.boards[j.board].kind.channels() >= 3
    }
}

impl CanBackend {
    fn fill(&mut self, dt: f64, out: &mut Measured) {
        self.update_faults(out);
        for j in &self.table.joints {
            out.position[j.slot] = self.position[j.slot];
            out.velocity[j.slot] = if dt > 0.0 {
                (self.position[j.slot] - self.previous[j.slot]) / dt
            } else {
                0.0
            };
        }
        self.previous = self.position;
        out.ft = self.ft;
        out.imu = self.imu;
        out.current = self.current;
        out.temperature = self.temperature;
        out.power = self.power;
        self.counters.open =
            u32::from(self.buses[0].is_some()) | u32::from(self.buses[1].is_some()) << 1;
        out.bus = self.counters;
    }
}
