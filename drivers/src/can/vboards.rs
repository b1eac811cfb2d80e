//! Virtual Hubo boards: what every JMC, FT, IMU and power board of a CAN table would answer, as a
//! pure state machine (`hubo-vboards` puts it on a real bus). Joints follow their references
//! through a first-order servo; homing takes time and sets the home flag; sensors return set
//! values; faults can be switched on and off: a silent board, late replies, a stuck encoder.

use super::codec::{BoardFrame, BoardKind, Channel, HOME_OK, JointStatus, PcFrame};
use super::frame::CanFrame;
use super::params::BoardParams;
use super::table::{CanTable, SensorKind};

/// Servo time constant of a virtual joint, s.
pub const SERVO_TAU_S: f64 = 0.05;
/// How long homing takes, s.
pub const HOMING_S: f64 = 1.0;
/// A DRC finger's speed per amp of its current command, rad/s/A (0.1 A, the board's
/// saturation, moves it at 1 rad/s).
pub const FINGER_RAD_S_PER_A: f64 = 10.0;
/// How fast an emulated Hubo+ finger closes at 100 % duty, rad/s, and the current it then draws, A.
pub const FINGER_RAD_S_AT_FULL_DUTY: f64 = 2.0;
/// See [`FINGER_RAD_S_AT_FULL_DUTY`].
pub const FINGER_A_AT_FULL_DUTY: f64 = 0.5;
/// The parameters an emulated board reports for joint `j`: its table's encoder and direction,
/// firmware limits those of the robot's shipped joint table (a well-set-up robot: none wider
/// than hubod's), round gains.
fn default_params(j: &super::table::CanJoint, table: &CanTable) -> BoardParams {
    let limits =
        hubo_model::JointTable::builtin(&table.variant).and_then(|t| t.limits(j.slot).copied());
    let counts = |rad: f64| (j.dir * rad * j.scale.counts_per_rad()).round() as i32;
    let (lower, upper) = limits.map_or((0, 0), |l| {
        let (a, b) = (counts(l.lower), counts(l.upper));
        (a.min(b), a.max(b))
    });
    BoardParams {
        kp: 100,
        kd: 10,
        encoder_resolution: (j.scale.encoder as u16) & 0x3FFF,
        motor_direction: j.dir < 0.0,
        lower_limit: lower,
        upper_limit: upper,
        max_pwm: 100,
        can_rate: 5,
        ..BoardParams::default()
    }
}

/// How fast an emulated JMC joint turns at 100 % open-loop duty, rad/s.
pub const PWM_RAD_S_AT_FULL_DUTY: f64 = 10.0;
/// How fast an external torque turns a joint in open-loop PWM, rad/s per N·m (a back-drivable
/// joint: a PD that answers with duty settles where the two balance).
pub const PUSH_RAD_S_PER_NM: f64 = 0.05;
/// The tilt the emulated feet report until nulled, rad (right, left; ax, ay, az).
pub const FOOT_TILT_OFFSET: [[f64; 3]; 2] = [[0.012, -0.008, 0.0], [-0.006, 0.010, 0.0]];
/// A motor's current at rest, A; the servo adds 1 A per 1000 counts of position error.
pub const IDLE_CURRENT_A: f64 = 0.2;
/// Board temperature reported, °C.
pub const BOARD_TEMPERATURE_C: u8 = 35;

#[derive(Debug, Clone, Copy, Default)]
struct Joint {
    counts: f64,
    target: f64,
    status: JointStatus,
    homing_until: Option<f64>,
    stuck: bool,
    /// DRC fingers: the current commanded, A (they move open-loop at a speed proportional to it).
    finger_current: Option<f64>,
    /// Hubo+ fingers: the duty commanded, −1…1 (they move open-loop at a speed proportional to it).
    finger_duty: Option<f64>,
    /// A JMC channel in open-loop PWM (compliance): its duty, −1…1; `None`: position control.
    pwm: Option<f64>,
    /// An external torque on the joint, N·m (a person pushing it): it moves a joint in PWM.
    push_nm: f64,
    /// Counts per radian (for the finger speed).
    counts_per_rad: f64,
}

/// A fault to switch on or off (`board` = board number, `slot` = Hubo-ACH joint slot).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)] // fields named as above
pub enum Fault {
    /// The board stops answering (`false`: answers again).
    Silent { board: u8, on: bool },
    /// The board answers `delay_s` late (0: on time).
    Late { board: u8, delay_s: f64 },
    /// The joint's encoder stops changing (`false`: moves again); the board then reports a
    /// big position error once its reference is more than 1000 counts away.
    Stuck { slot: usize, on: bool },
    /// The board answers encoder requests with frames one byte short (`false`: well-formed).
    Garbage { board: u8, on: bool },
    /// Bus `bus` is off (its controller left the bus after errors): no board on it answers
    /// (`false`: restarted).
    BusOff { bus: u8, on: bool },
    /// Not a fault: a person pushes the joint with `torque_nm` (0: lets go). A joint under
    /// position control does not yield; one in PWM (compliance) does.
    Push { slot: usize, torque_nm: f64 },
}

/// A reply to send: on which bus, what, and when (the simulation time it is due).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// Bus index.
    pub bus: u8,
    /// The frame.
    pub frame: CanFrame,
    /// When to send it.
    pub at: f64,
}

/// Every board of a table.
pub struct VirtualBoards {
    table: CanTable,
    joints: Vec<Joint>,
    silent: Vec<bool>,
    garbage: Vec<bool>,
    delay: Vec<f64>,
    bus_off: [bool; 2],
    /// FT values by sensor number: (Mx N·m, My N·m, Fz N).
    pub ft: [[f64; 3]; 8],
    /// IMU values: (ax, ay rad; wx, wy rad/s).
    pub imu: [f64; 4],
    /// Foot tilt angles (right, left; ax, ay, az rad): a sensor offset until nulled.
    pub tilt: [[f64; 3]; 2],
    /// Per board, the alarm sounding (0-3), if one is.
    pub alarm: Vec<Option<u8>>,
    /// Per joint (table order), the position and current gains last set (kp, ki, kd).
    pub gains: Vec<[Option<[u16; 3]>; 2]>,
    /// Beeps asked for: (board number, tenths of a second), oldest first.
    pub beeps: Vec<(u8, u8)>,
    /// Per joint (table order), the parameters its board reports (frames A–I).
    pub params: Vec<BoardParams>,
    /// Power: volts, amps, watts.
    pub power: [f64; 3],
    /// Frames that did not decode (garbage, wrong length, unknown ids).
    pub decode_errors: u64,
}

impl VirtualBoards {
    /// All boards of `table`, joints at 0; `homed`: homed with control on (a robot already
    /// started), else unhomed with control off (just powered).
    pub fn new(table: CanTable, homed: bool) -> Self {
        let status = if homed {
            JointStatus {
                driver_on: true,
                ctrl_on: true,
                home_flag: HOME_OK,
                ..JointStatus::default()
            }
        } else {
            JointStatus::default()
        };
        let mut joints = vec![
            Joint {
                status,
                ..Joint::default()
            };
            table.joints.len()
        ];
        for (j, cj) in joints.iter_mut().zip(&table.joints) {
            j.counts_per_rad = cj.scale.counts_per_rad();
            match table.boards[cj.board].kind {
                BoardKind::DrcWristFingers if cj.channel > 0 => j.finger_current = Some(0.0),
                BoardKind::HuboPlusFingers => j.finger_duty = Some(0.0),
                _ => {}
            }
            if table.boards[cj.board].kind == BoardKind::DrcNeck {
                // 12-bit absolute positions: 0 rad is mid-scale.
                j.counts = 2047.5;
                j.target = 2047.5;
            }
        }
        let (n, joint_count) = (table.boards.len(), table.joints.len());
        let params = table
            .joints
            .iter()
            .map(|j| default_params(j, &table))
            .collect();
        Self {
            table,
            joints,
            silent: vec![false; n],
            garbage: vec![false; n],
            delay: vec![0.0; n],
            bus_off: [false; 2],
            ft: [[0.0; 3]; 8],
            imu: [0.0; 4],
            tilt: FOOT_TILT_OFFSET,
            alarm: vec![None; n],
            gains: vec![[None; 2]; joint_count],
            beeps: Vec::new(),
            params,
            power: [48.0, 5.0, 240.0],
            decode_errors: 0,
        }
    }

    /// The table.
    pub fn table(&self) -> &CanTable {
        &self.table
    }

    /// Switches a fault on or off.
    pub fn inject(&mut self, fault: Fault) {
        match fault {
            Fault::Silent { board, on } => {
                if let Some(b) = self.board_index(board) {
                    self.silent[b] = on;
                }
            }
            Fault::Late { board, delay_s } => {
                if let Some(b) = self.board_index(board) {
                    self.delay[b] = delay_s.max(0.0);
                }
            }
            Fault::Stuck { slot, on } => {
                if let Some(j) = self.table.joints.iter().position(|j| j.slot == slot) {
                    self.joints[j].stuck = on;
                }
            }
            Fault::Garbage { board, on } => {
                if let Some(b) = self.board_index(board) {
                    self.garbage[b] = on;
                }
            }
            Fault::BusOff { bus, on } => {
                if let Some(b) = self.bus_off.get_mut(usize::from(bus)) {
                    *b = on;
                }
            }
            Fault::Push { slot, torque_nm } => {
                if let Some(j) = self.table.joints.iter().position(|j| j.slot == slot) {
                    self.joints[j].push_nm = if torque_nm.is_finite() {
                        torque_nm
                    } else {
                        0.0
                    };
                }
            }
        }
    }

    fn board_index(&self, number: u8) -> Option<usize> {
        self.table.boards.iter().position(|b| b.number == number)
    }

    /// Joints of board `b`, by channel.
    fn channel_joints(&self, b: usize) -> [Option<usize>; 5] {
        let mut out = [None; 5];
        for (i, j) in self.table.joints.iter().enumerate() {
            if j.board == b {
                out[usize::from(j.channel)] = Some(i);
            }
        }
        out
    }

    /// Joint `slot`'s position in encoder counts (for tests and the program's display).
    pub fn counts(&self, slot: usize) -> Option<f64> {
        self.table
            .joints
            .iter()
            .position(|j| j.slot == slot)
            .map(|j| self.joints[j].counts)
    }

    /// Joint `slot`'s status flags.
    pub fn status(&self, slot: usize) -> Option<JointStatus> {
        self.table
            .joints
            .iter()
            .position(|j| j.slot == slot)
            .map(|j| self.joints[j].status)
    }

    /// Advances the joints by `dt` at time `now`.
    pub fn step(&mut self, dt: f64, now: f64) {
        let k = 1.0 - (-dt / SERVO_TAU_S).exp();
        for j in &mut self.joints {
            if let Some(until) = j.homing_until {
                // Homing drives to the index position (0 counts).
                j.target = 0.0;
                if now >= until {
                    j.homing_until = None;
                    j.status.home_flag = HOME_OK;
                    j.counts = 0.0;
                }
            }
            let servoing =
                !j.stuck && j.status.driver_on && (j.status.ctrl_on || j.homing_until.is_some());
            if let Some(d) = j.pwm.filter(|_| servoing) {
                // The board's convention: negative duty turns toward positive counts.
                let rad_s = -d * PWM_RAD_S_AT_FULL_DUTY + j.push_nm * PUSH_RAD_S_PER_NM;
                j.counts += rad_s * j.counts_per_rad * dt;
                j.target = j.counts;
                continue;
            }
            let finger_speed = j
                .finger_current
                .map(|amps| amps * FINGER_RAD_S_PER_A)
                .or(j.finger_duty.map(|d| d * FINGER_RAD_S_AT_FULL_DUTY));
            match finger_speed {
                Some(rad_s) if servoing && j.homing_until.is_none() => {
                    j.counts += rad_s * j.counts_per_rad * dt
                }
                _ if servoing => j.counts += (j.target - j.counts) * k,
                _ => {}
            }
            // A stuck encoder shows as a big position error, as a JMC reports it.
            j.status.big_error = j.stuck && (j.target - j.counts).abs() > 1000.0;
        }
    }

    /// Handles one frame from bus `bus` at time `now`; returns the replies.
    pub fn handle(&mut self, bus: u8, f: &CanFrame, now: f64, replies: &mut Vec<Reply>) {
        let table = &self.table;
        let decoded = match PcFrame::decode(f, |b| table.board_kind(b)) {
            Ok(p) => p,
            Err(_) => {
                self.decode_errors += 1;
                return;
            }
        };
        // Sensor requests and sensor commands address sensor boards.
        let sensor_on_bus = |n: u8| {
            table
                .sensors
                .iter()
                .any(|s| s.number == n && s.bus == bus && s.active)
        };
        let reply = |frame: BoardFrame, delay: f64| Reply {
            bus,
            frame: frame.encode(),
            at: now + delay,
        };
        match decoded {
            PcFrame::RequestFt { sensor } if sensor_on_bus(sensor) => {
                let v = super::scale::ft_raw(
                    self.ft[usize::from(sensor)][0],
                    self.ft[usize::from(sensor)][1],
                    self.ft[usize::from(sensor)][2],
                );
                replies.push(reply(
                    BoardFrame::Ft {
                        sensor,
                        mx: v[0],
                        my: v[1],
                        fz: v[2],
                    },
                    0.0,
                ));
            }
            PcFrame::RequestImu { sensor }
                if sensor_on_bus(sensor)
                    && table
                        .sensors
                        .iter()
                        .any(|s| s.number == sensor && s.kind == SensorKind::Imu) =>
            {
                let v = super::scale::imu_raw(self.imu[0], self.imu[1], self.imu[2], self.imu[3]);
                replies.push(reply(
                    BoardFrame::Imu {
                        sensor,
                        ax: v[0],
                        ay: v[1],
                        wx: v[2],
                        wy: v[3],
                    },
                    0.0,
                ));
            }
            PcFrame::RequestTilt { sensor } if sensor_on_bus(sensor) => {
                let [ax, ay, az] = match sensor {
                    1 | 2 => {
                        let t = self.tilt[usize::from(sensor) - 1];
                        super::scale::tilt_raw(t[0], t[1], t[2])
                    }
                    _ => [0; 3],
                };
                replies.push(reply(BoardFrame::Tilt { sensor, ax, ay, az }, 0.0));
            }
            PcFrame::NullSensor {
                sensor: sensor @ (1 | 2),
                kind: super::codec::NullKind::Acc,
            } if sensor_on_bus(sensor) => self.tilt[usize::from(sensor) - 1] = [0.0; 3],
            PcFrame::RequestFt { .. }
            | PcFrame::RequestImu { .. }
            | PcFrame::RequestTilt { .. }
            | PcFrame::NullSensor { .. }
            | PcFrame::InitSensor { .. } => {}
            PcFrame::ReadPower => {
                if let Some(b) = self.board_index(super::codec::POWER_BOARD).filter(|b| {
                    table.boards[*b].bus == bus
                        && !self.silent[*b]
                        && !self.bus_off[usize::from(bus)]
                }) {
                    let p = self.power;
                    replies.push(reply(
                        BoardFrame::Power {
                            volts: (p[0] * 100.0) as i16,
                            amps: (p[1] * 100.0) as i16,
                            watts: (p[2] * 10.0) as i16,
                        },
                        self.delay[b],
                    ));
                }
            }
            other => self.handle_board(bus, other, now, replies),
        }
    }

    fn handle_board(&mut self, bus: u8, f: PcFrame, now: f64, replies: &mut Vec<Reply>) {
        use PcFrame::*;
        let number = match f {
            RefJmc { board, .. }
            | RefDrcNeck { board, .. }
            | RefDrcWristFingers { board, .. }
            | FingerDuty { board, .. }
            | Pwm { board, .. }
            | GetEncoder { board, .. }
            | GetStatus { board }
            | GetCurrent { board }
            | ZeroEncoder { board, .. }
            | Fet { board, .. }
            | CtrlOn { board }
            | CtrlOff { board }
            | Home { board, .. }
            | InitBoard { board }
            | PosGain { board, .. }
            | CurGain { board, .. }
            | Alarm { board, .. }
            | Beep { board, .. }
            | RequestParams { board, .. }
            | PosLimit { board, .. }
            | HomeParam { board, .. }
            | MaxAccVel { board, .. } => board,
            _ => return,
        };
        let Some(b) = self.board_index(number) else {
            return;
        };
        let board = &self.table.boards[b];
        if board.bus != bus || self.silent[b] || self.bus_off[usize::from(bus)] {
            return;
        }
        let (kind, delay, garbage) = (board.kind, self.delay[b], self.garbage[b]);
        let chans = self.channel_joints(b);
        let reply = |frame: BoardFrame| Reply {
            bus,
            frame: frame.encode(),
            at: now + delay,
        };
        let joint = |ch: usize| chans[ch];
        match f {
            RefJmc { counts, .. } => {
                for (ch, c) in counts.iter().enumerate() {
                    if let Some(j) = joint(ch) {
                        self.joints[j].target = f64::from(*c);
                        self.joints[j].pwm = None;
                    }
                }
            }
            Pwm { duty, .. } => {
                for (ch, d) in duty.iter().enumerate() {
                    if let Some(j) = joint(ch) {
                        self.joints[j].pwm = Some(f64::from(*d) / f64::from(super::codec::PWM_MAX));
                    }
                }
            }
            RefDrcWristFingers {
                wrist_counts,
                finger_current,
                ..
            } => {
                if let Some(j) = joint(0) {
                    self.joints[j].target = f64::from(wrist_counts);
                }
                for (k, raw) in finger_current.iter().enumerate() {
                    if let Some(j) = joint(k + 1) {
                        self.joints[j].finger_current =
                            Some(super::scale::finger_current_to_amps(*raw));
                    }
                }
            }
            PosGain {
                set, kp, ki, kd, ..
            }
            | CurGain {
                set, kp, ki, kd, ..
            } => {
                let current = usize::from(matches!(f, CurGain { .. }));
                if let Some(j) = joint(usize::from(set)) {
                    self.gains[j][current] = Some([kp, ki, kd]);
                }
            }
            Alarm { sound, .. } => {
                self.alarm[b] = (sound != super::codec::ALARM_OFF).then_some(sound);
            }
            Beep { tenths, .. } => self.beeps.push((number, tenths)),
            // The firmware keeps what it is sent (`update`: Hubo-ACH sets it to store the limit).
            PosLimit {
                channel,
                upper,
                counts,
                ..
            } => {
                if let Some(j) = joint(usize::from(channel)) {
                    if upper {
                        self.params[j].upper_limit = counts;
                    } else {
                        self.params[j].lower_limit = counts;
                    }
                }
            }
            HomeParam {
                channel,
                search_limit,
                search_direction,
                offset,
                ..
            } => {
                if let Some(j) = joint(usize::from(channel)) {
                    let p = &mut self.params[j];
                    p.search_limit = u16::from(search_limit);
                    p.search_direction = search_direction;
                    p.home_offset = offset;
                }
            }
            RequestParams { index, .. } => {
                // Frames G–I are the board's: any of its joints answers them.
                if let Some((frame, ch)) = super::params::ParamFrame::from_request_index(index)
                    && let Some(j) = joint(usize::from(ch))
                {
                    replies.push(Reply {
                        bus,
                        frame: CanFrame::new(
                            super::codec::ID_CURRENT_BASE + u16::from(number),
                            &self.params[j].encode(frame),
                        ),
                        at: now + delay,
                    });
                }
            }
            FingerDuty { duty, .. } => {
                for (ch, d) in duty.iter().enumerate() {
                    if let Some(j) = joint(ch) {
                        self.joints[j].finger_duty =
                            Some(super::scale::finger_duty_to_fraction(*d));
                    }
                }
            }
            RefDrcNeck { raw, .. } => {
                for (ch, r) in raw.iter().enumerate() {
                    if let Some(j) = joint(ch) {
                        self.joints[j].target = f64::from(*r);
                    }
                }
            }
            GetEncoder { choice, .. } => {
                let c = |ch: usize| joint(ch).map_or(0.0, |j| self.joints[j].counts);
                let frame = match kind {
                    BoardKind::Jmc { channels } => BoardFrame::EncoderJmc {
                        board: number,
                        channels,
                        counts: [
                            c(0).round() as i32,
                            if channels == 2 {
                                c(1).round() as i32
                            } else {
                                0
                            },
                        ],
                    },
                    BoardKind::DrcNeck => BoardFrame::Encoder3 {
                        board: number,
                        raw: [0, 1, 2].map(|ch| c(ch).round().clamp(0.0, 4095.0) as i16),
                    },
                    BoardKind::DrcWristFingers => BoardFrame::Encoder3 {
                        board: number,
                        raw: [0, 1, 2].map(|ch| c(ch).round().clamp(-32768.0, 32767.0) as i16),
                    },
                    BoardKind::HuboPlusFingers => {
                        let part = choice.min(1);
                        let raw = if part == 0 {
                            [0, 1, 2].map(|ch| c(ch).round() as i16)
                        } else {
                            [c(3).round() as i16, c(4).round() as i16, 0]
                        };
                        BoardFrame::EncoderFingers {
                            board: number,
                            part,
                            raw,
                        }
                    }
                    BoardKind::Power => return,
                };
                let mut r = reply(frame);
                if garbage {
                    r.frame.len -= 1; // a wrong length: the driver must count it, not use it
                    r.frame.data[usize::from(r.frame.len)] = 0;
                }
                replies.push(r);
            }
            GetStatus { .. } => {
                let channels = kind.channels();
                let mut flags = [JointStatus::default(); 5];
                for (ch, s) in flags.iter_mut().enumerate().take(usize::from(channels)) {
                    if let Some(j) = joint(ch) {
                        *s = self.joints[j].status;
                        if channels > 2 {
                            // The 1-byte layout carries no home flag or second error byte.
                            *s = JointStatus {
                                home_flag: 0,
                                driver_fault: false,
                                motor_fail_0: false,
                                motor_fail_1: false,
                                position_min_error: false,
                                position_max_error: false,
                                velocity_error: false,
                                acceleration_error: false,
                                temperature_error: false,
                                ..*s
                            };
                        }
                    }
                }
                replies.push(reply(BoardFrame::Status {
                    board: number,
                    channels,
                    flags,
                }));
            }
            GetCurrent { .. } => {
                // Idle current plus 1 A per 1000 counts of servo error (a finger: plus its
                // command), in the format's units.
                let channels = kind.channels();
                let (per_amp, max) = match channels {
                    1 | 2 => (100.0, 1023.0),
                    3 => (250.0, 255.0),
                    _ => (1000.0, 255.0),
                };
                let mut raw = [0u16; 5];
                for (ch, r) in raw.iter_mut().enumerate().take(usize::from(channels)) {
                    if let Some(j) = joint(ch) {
                        let j = &self.joints[j];
                        let amps = IDLE_CURRENT_A
                            + j.finger_current
                                .or(j.finger_duty.map(|d| d * FINGER_A_AT_FULL_DUTY))
                                .map_or((j.target - j.counts).abs() / 1000.0, f64::abs);
                        *r = (amps * per_amp).round().min(max) as u16;
                    }
                }
                replies.push(reply(BoardFrame::Current {
                    board: number,
                    channels,
                    raw,
                    temperature: if channels <= 3 {
                        BOARD_TEMPERATURE_C
                    } else {
                        0
                    },
                }));
            }
            ZeroEncoder { channel, .. } => {
                for ch in 0..5 {
                    if let (Some(j), true) = (
                        joint(ch),
                        channel == Channel::All || channel == Channel::One(ch as u8),
                    ) {
                        let s = &mut self.joints[j];
                        s.counts = 0.0;
                        s.target = 0.0;
                        s.status = JointStatus {
                            driver_on: s.status.driver_on,
                            ctrl_on: s.status.ctrl_on,
                            home_flag: s.status.home_flag,
                            ..JointStatus::default()
                        };
                    }
                }
            }
            Fet { on, .. } => {
                for j in chans.iter().flatten() {
                    self.joints[*j].status.driver_on = on;
                }
            }
            CtrlOn { .. } | CtrlOff { .. } => {
                let on = matches!(f, CtrlOn { .. });
                for j in chans.iter().flatten() {
                    let s = &mut self.joints[*j];
                    s.status.ctrl_on = on;
                    if on {
                        s.target = s.counts; // a board takes its current position as the reference
                    }
                }
            }
            Home { channel, .. } => {
                if let Some(j) = joint(usize::from(channel)) {
                    let s = &mut self.joints[j];
                    s.status.driver_on = true;
                    s.status.home_flag = 1; // searching
                    s.homing_until = Some(now + HOMING_S);
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::BoardFrame;

    fn boards() -> VirtualBoards {
        VirtualBoards::new(CanTable::drchubo(), true)
    }

    fn ask(v: &mut VirtualBoards, bus: u8, f: PcFrame, now: f64) -> Vec<Reply> {
        let mut out = Vec::new();
        v.handle(bus, &f.encode().unwrap(), now, &mut out);
        out
    }

    #[test]
    fn a_joint_follows_its_reference_and_reports_it() {
        let mut v = boards();
        // JMC3 on can0: RAP (ch0), RAR (ch1).
        assert!(
            ask(
                &mut v,
                0,
                PcFrame::RefJmc {
                    board: 3,
                    counts: [10_000, -500]
                },
                0.0
            )
            .is_empty()
        );
        for k in 1..=100 {
            v.step(0.01, f64::from(k) * 0.01);
        }
        let r = ask(
            &mut v,
            0,
            PcFrame::GetEncoder {
                board: 3,
                choice: 0,
            },
            1.0,
        );
        let t = CanTable::drchubo();
        assert_eq!(
            BoardFrame::decode(&r[0].frame, |b| t.board_kind(b), |s| t.sensor_exists(s)),
            Ok(BoardFrame::EncoderJmc {
                board: 3,
                channels: 2,
                counts: [10_000, -500]
            })
        );
        // The same board on the other bus does not exist.
        assert!(
            ask(
                &mut v,
                1,
                PcFrame::GetEncoder {
                    board: 3,
                    choice: 0
                },
                1.0
            )
            .is_empty()
        );
    }

    #[test]
    fn homing_takes_time_and_sets_the_home_flag() {
        let mut v = VirtualBoards::new(CanTable::drchubo(), false);
        let rkn = hubo_ipc::slot_of("RKN").unwrap();
        assert_eq!(v.status(rkn).unwrap().home_flag, 0);
        ask(
            &mut v,
            0,
            PcFrame::Home {
                board: 2,
                channel: 0,
            },
            0.0,
        );
        v.step(0.5, 0.5);
        assert_eq!(v.status(rkn).unwrap().home_flag, 1);
        v.step(0.6, 1.1);
        assert_eq!(v.status(rkn).unwrap().home_flag, HOME_OK);
    }

    #[test]
    fn faults_silence_a_board_delay_it_or_stick_an_encoder() {
        let mut v = boards();
        v.inject(Fault::Silent { board: 3, on: true });
        assert!(
            ask(
                &mut v,
                0,
                PcFrame::GetEncoder {
                    board: 3,
                    choice: 0
                },
                0.0
            )
            .is_empty()
        );
        assert_eq!(
            ask(
                &mut v,
                0,
                PcFrame::GetEncoder {
                    board: 2,
                    choice: 0
                },
                0.0
            )
            .len(),
            1,
            "other boards still answer"
        );
        v.inject(Fault::Silent {
            board: 3,
            on: false,
        });
        v.inject(Fault::Late {
            board: 3,
            delay_s: 0.02,
        });
        assert_eq!(
            ask(
                &mut v,
                0,
                PcFrame::GetEncoder {
                    board: 3,
                    choice: 0
                },
                1.0
            )[0]
            .at,
            1.02
        );
        let rap = hubo_ipc::slot_of("RAP").unwrap();
        v.inject(Fault::Stuck {
            slot: rap,
            on: true,
        });
        ask(
            &mut v,
            0,
            PcFrame::RefJmc {
                board: 3,
                counts: [5000, 0],
            },
            1.0,
        );
        v.step(1.0, 2.0);
        assert_eq!(v.counts(rap), Some(0.0));
        // A bus that is off: none of its boards answer, the other bus's do.
        v.inject(Fault::BusOff { bus: 0, on: true });
        assert!(
            ask(
                &mut v,
                0,
                PcFrame::GetEncoder {
                    board: 2,
                    choice: 0
                },
                2.0
            )
            .is_empty()
        );
        assert!(ask(&mut v, 0, PcFrame::ReadPower, 2.0).is_empty());
        assert_eq!(
            ask(
                &mut v,
                1,
                PcFrame::GetEncoder {
                    board: 0x20,
                    choice: 0
                },
                2.0
            )
            .len(),
            1
        );
        v.inject(Fault::BusOff { bus: 0, on: false });
        assert_eq!(
            ask(
                &mut v,
                0,
                PcFrame::GetEncoder {
                    board: 2,
                    choice: 0
                },
                2.0
            )
            .len(),
            1
        );
        // Garbage is counted, not answered.
        let mut out = Vec::new();
        v.handle(0, &CanFrame::new(0x01, &[3, 0x03]), 2.0, &mut out);
        assert!(out.is_empty() && v.decode_errors == 1);
    }

    #[test]
    fn currents_grow_with_servo_error_and_drc_fingers_move_with_their_current() {
        let mut v = boards();
        let t = CanTable::drchubo();
        let decode = |r: &Reply| {
            BoardFrame::decode(&r.frame, |b| t.board_kind(b), |s| t.sensor_exists(s)).unwrap()
        };
        // JMC3 at rest: idle current on both channels, 0.01 A units.
        let r = ask(&mut v, 0, PcFrame::GetCurrent { board: 3 }, 0.0);
        assert_eq!(
            decode(&r[0]),
            BoardFrame::Current {
                board: 3,
                channels: 2,
                raw: [20, 20, 0, 0, 0],
                temperature: BOARD_TEMPERATURE_C
            }
        );
        ask(
            &mut v,
            0,
            PcFrame::RefJmc {
                board: 3,
                counts: [3000, 0],
            },
            0.0,
        );
        let r = ask(&mut v, 0, PcFrame::GetCurrent { board: 3 }, 0.0);
        assert_eq!(
            decode(&r[0]),
            BoardFrame::Current {
                board: 3,
                channels: 2,
                raw: [320, 20, 0, 0, 0],
                temperature: BOARD_TEMPERATURE_C
            }
        );
        // EJMC4 (0x24): RWR on channel 0, RF1/RF2 on 1/2. +0.05 A opens RF1 at 0.5 rad/s.
        let rf1 = hubo_ipc::slot_of("RF1").unwrap();
        let j = t.joint(rf1).unwrap();
        ask(
            &mut v,
            1,
            PcFrame::RefDrcWristFingers {
                board: 0x24,
                wrist_counts: 0,
                finger_current: [5, 0],
            },
            0.0,
        );
        v.step(0.2, 0.2);
        let moved = v.counts(rf1).unwrap() / j.scale.counts_per_rad();
        assert!((moved - 0.1).abs() < 1e-9, "RF1 moved {moved} rad");
        let r = ask(&mut v, 1, PcFrame::GetCurrent { board: 0x24 }, 0.2);
        let BoardFrame::Current { raw, .. } = decode(&r[0]) else {
            panic!()
        };
        assert_eq!(raw[1], 63, "RF1: (0.2 + 0.05) A in 1/250 A"); // 62.5 rounds to 63
    }
}
