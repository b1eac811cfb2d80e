//! The Hubo board protocol as values: every frame the PC sends ([`PcFrame`]) and every reply a
//! board sends ([`BoardFrame`]), each with `encode` and a `decode` that returns a typed error for
//! a wrong length, an unknown identifier or board, or an impossible value — never a panic.
//! Pure: no I/O, no allocation. Facts from `shared/reference/hubo-can-protocol.md` §1; the
//! virtual boards use the same code from the other side, so both directions round-trip.
//!
//! Values are the boards' raw integers (encoder counts, 12-bit neck positions, 10 mA finger
//! current steps, centi-N·m); [`crate::can::scale`] converts them to SI units.

use super::frame::{
    CanFrame, from_sign_magnitude_8, from_sign_magnitude_24, i16_at, i32_at, sign_magnitude_8,
    sign_magnitude_24, u16_at,
};

/// Generic board command (`data[0]` = board, `data[1]` = command code).
pub const ID_COMMAND: u16 = 0x01;
/// Sensor data request.
pub const ID_SENSOR_REQUEST: u16 = 0x02;
/// Position references: `0x10 + board`.
pub const ID_REF_BASE: u16 = 0x10;
/// FT replies: `0x40 + sensor`.
pub const ID_FT_BASE: u16 = 0x40;
/// Tilt / IMU replies: `0x50 + sensor`.
pub const ID_IMU_BASE: u16 = 0x50;
/// Encoder replies: `0x60 + board`.
pub const ID_ENCODER_BASE: u16 = 0x60;
/// Status replies: `0x150 + board`.
pub const ID_STATUS_BASE: u16 = 0x150;
/// Current / temperature replies: `0x1C0 + board`.
pub const ID_CURRENT_BASE: u16 = 0x1C0;
/// The power board's number; its V/I/P reply is `0x60 + 0x0E`.
pub const POWER_BOARD: u8 = 0x0E;
/// Sensor boards take `0x01` commands at `sensor + 0x2F`.
pub const SENSOR_BOARD_OFFSET: u8 = 0x2F;
/// Highest board number (Hubo-ACH's `HUBO_JMC_COUNT` is 0x36).
pub const MAX_BOARD: u8 = 0x35;
/// The IMU's sensor number (0x50 + 3 carries rates; 0x50 + 1, 2 are the foot tilt sensors).
pub const IMU_SENSOR: u8 = 3;
/// Home flag of a homed joint in a status reply (Hubo-ACH's `HUBO_HOME_OK`; wrists report 2).
pub const HOME_OK: u8 = 6;
/// The largest high-resolution PWM duty, 0.1 % (100 %).
pub const PWM_MAX: i16 = 1000;
/// The alarm "sound" that silences it (Hubo-ACH's `ALARM_OFF`; 0-3 are its four sounds).
pub const ALARM_OFF: u8 = 4;
/// DRC finger current saturation, in 10 mA steps (Hubo-ACH's `HUBO_FINGER_SAT_VALUE`).
pub const FINGER_CURRENT_MAX: i16 = 10;

/// Command codes on [`ID_COMMAND`].
pub mod code {
    /// Status request.
    pub const GET_STATUS: u8 = 0x02;
    /// Encoder request.
    pub const GET_ENCODER: u8 = 0x03;
    /// Current request.
    pub const GET_CURRENT: u8 = 0x04;
    /// Zero the encoder (and reset faults).
    pub const SET_ENC_ZERO: u8 = 0x06;
    /// Position gains, set 0 (0x08: set 1).
    pub const SET_POS_GAIN_0: u8 = 0x07;
    /// Current gains, set 0 (0x0A: set 1).
    pub const SET_CUR_GAIN_0: u8 = 0x09;
    /// Motor driver (FET) on/off.
    pub const SWITCH_DRIVER: u8 = 0x0B;
    /// Open-loop PWM (Hubo+ fingers).
    pub const OPENLOOP_PWM: u8 = 0x0D;
    /// Position control on.
    pub const CTRL_ON: u8 = 0x0E;
    /// Position control off.
    pub const CTRL_OFF: u8 = 0x0F;
    /// Go home.
    pub const HOME: u8 = 0x11;
    /// Home search limit, direction and offset: `0x30 + channel`.
    pub const SET_HOME_PARAM: u8 = 0x30;
    /// Max acceleration and velocity: `0x40 + channel`.
    pub const SET_MAX_ACC_VEL: u8 = 0x40;
    /// Lower position limit: `0x50 + channel`.
    pub const SET_LOW_POS_LIM: u8 = 0x50;
    /// Upper position limit: `0x56 + channel`.
    pub const SET_UPP_POS_LIM: u8 = 0x56;
    /// Null a sensor.
    pub const NULL_SENSOR: u8 = 0x81;
    /// Sound an alarm (sound 0-3, 4 = off).
    pub const ALARM: u8 = 0x82;
    /// Beep for a time, in 0.1 s.
    pub const BEEP: u8 = 0x83;
    /// Ask for a parameter frame (A–I, `params::ParamFrame`).
    pub const REQ_PARAMS: u8 = 0x24;
    /// Read the power board.
    pub const VC_READ: u8 = 0xE0;
    /// Initialise a board.
    pub const INIT_BOARD: u8 = 0xFA;
}

/// How a board packs its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardKind {
    /// A 1- or 2-channel JMC (legs, shoulders, elbows, waist; Hubo+ wrists): 24-bit references,
    /// 32-bit encoder counts.
    Jmc {
        /// 1 or 2.
        channels: u8,
    },
    /// The DRC neck board: three 12-bit absolute positions.
    DrcNeck,
    /// A DRC wrist-roll-and-two-fingers board: a 24-bit wrist reference, finger currents.
    DrcWristFingers,
    /// The Hubo+ five-finger board: open-loop duties.
    HuboPlusFingers,
    /// The power board (back-panel voltage, current, power).
    Power,
}

impl BoardKind {
    /// Number of joint channels.
    pub fn channels(self) -> u8 {
        match self {
            BoardKind::Jmc { channels } => channels,
            BoardKind::DrcNeck | BoardKind::DrcWristFingers => 3,
            BoardKind::HuboPlusFingers => 5,
            BoardKind::Power => 0,
        }
    }
}

/// A channel selector for zeroing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// One channel.
    One(u8),
    /// Every channel of the board (0xF on the wire).
    All,
}

/// What a sensor null acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NullKind {
    /// FT sensor offsets.
    Ft,
    /// Foot tilt accelerometer offsets.
    Acc,
    /// The IMU.
    Imu,
}

/// Every frame the PC sends. Fields: `board` = board number (BNO), `sensor` = sensor number,
/// `channel` = joint channel on the board, `counts` = encoder counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)] // the fields are the protocol's, named as above
pub enum PcFrame {
    /// References for a 1- or 2-channel JMC, encoder counts (a 1-channel board gets ch0 twice).
    RefJmc { board: u8, counts: [i32; 2] },
    /// DRC neck references, 12-bit (0 = −π, 4095 = +π).
    RefDrcNeck { board: u8, raw: [u16; 3] },
    /// DRC wrist roll (counts) and the two finger currents (10 mA steps, ±10).
    RefDrcWristFingers {
        board: u8,
        wrist_counts: i32,
        finger_current: [i16; 2],
    },
    /// Hubo+ finger duties, percent, ±100 (open-loop PWM).
    FingerDuty { board: u8, duty: [i8; 5] },
    /// Open-loop PWM of a 1- or 2-channel board in high resolution (compliance): duty per
    /// channel in 0.1 %, ±[`PWM_MAX`]; the board's convention: negative duty drives the joint
    /// toward positive counts (as Hubo-ACH's compliance formula has it).
    Pwm { board: u8, duty: [i16; 2] },
    /// Encoder request (`choice` 0; the Hubo+ finger board also gets 1 for fingers 3–4).
    GetEncoder { board: u8, choice: u8 },
    /// Status request.
    GetStatus { board: u8 },
    /// Current request.
    GetCurrent { board: u8 },
    /// Zero encoder(s), reset faults.
    ZeroEncoder { board: u8, channel: Channel },
    /// Motor driver on or off.
    Fet { board: u8, on: bool },
    /// Position control on.
    CtrlOn { board: u8 },
    /// Position control off.
    CtrlOff { board: u8 },
    /// Find the home switch of one channel.
    Home { board: u8, channel: u8 },
    /// Initialise a joint board.
    InitBoard { board: u8 },
    /// Initialise a sensor board (at `sensor + 0x2F`).
    InitSensor { sensor: u8 },
    /// Null a sensor (at `sensor + 0x2F`).
    NullSensor { sensor: u8, kind: NullKind },
    /// Position gains (`set` 0 or 1).
    PosGain {
        board: u8,
        set: u8,
        kp: u16,
        ki: u16,
        kd: u16,
    },
    /// Current gains (`set` 0 or 1).
    CurGain {
        board: u8,
        set: u8,
        kp: u16,
        ki: u16,
        kd: u16,
    },
    /// Sound alarm `sound` (0-3; [`ALARM_OFF`] silences it).
    Alarm { board: u8, sound: u8 },
    /// Beep for `tenths` × 0.1 s.
    Beep { board: u8, tenths: u8 },
    /// Ask for one parameter frame (`index`: [`super::params::ParamFrame::request_index`]); the
    /// board answers on `0x1C0 + board`.
    RequestParams { board: u8, index: u8 },
    /// A firmware position limit, counts.
    PosLimit {
        board: u8,
        channel: u8,
        upper: bool,
        enable: bool,
        update: bool,
        counts: i32,
    },
    /// The home search's limit and direction and the home offset (counts), as the firmware
    /// keeps them.
    HomeParam {
        board: u8,
        channel: u8,
        search_limit: u8,
        search_direction: u8,
        offset: i32,
    },
    /// Firmware acceleration and velocity limits (board units).
    MaxAccVel {
        board: u8,
        channel: u8,
        acc: u16,
        vel: u16,
    },
    /// Request FT data.
    RequestFt { sensor: u8 },
    /// Request foot tilt data.
    RequestTilt { sensor: u8 },
    /// Request IMU data.
    RequestImu { sensor: u8 },
    /// Read the power board.
    ReadPower,
}

/// A value that cannot go on the wire (caught before sending, never truncated).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A field outside what its packing holds.
    #[error("{field} = {value} does not fit the frame (limit ±{limit})")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Value.
        value: i64,
        /// Limit of its packing.
        limit: i64,
    },
}

/// A frame that does not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The length does not match the frame type.
    #[error("frame {id:#05x}: {len} data bytes, expected {expected}")]
    WrongLength {
        /// Identifier.
        id: u16,
        /// Length received.
        len: u8,
        /// Length expected.
        expected: u8,
    },
    /// No frame type has this identifier.
    #[error("frame {id:#05x}: unknown identifier")]
    UnknownId {
        /// Identifier.
        id: u16,
    },
    /// The identifier or payload names a board or sensor this robot does not have.
    #[error("frame {id:#05x}: no board {board:#04x} of that kind on this robot")]
    UnknownBoard {
        /// Identifier.
        id: u16,
        /// Board or sensor number.
        board: u8,
    },
    /// A value the protocol cannot produce.
    #[error("frame {id:#05x}: {field} = {value} is impossible")]
    Impossible {
        /// Identifier.
        id: u16,
        /// Field.
        field: &'static str,
        /// Value.
        value: i64,
    },
}

fn fit(field: &'static str, value: i64, limit: i64) -> Result<(), EncodeError> {
    if value.abs() <= limit {
        Ok(())
    } else {
        Err(EncodeError::OutOfRange {
            field,
            value,
            limit,
        })
    }
}

fn counts24(field: &'static str, x: i32) -> Result<[u8; 3], EncodeError> {
    sign_magnitude_24(x).ok_or(EncodeError::OutOfRange {
        field,
        value: i64::from(x),
        limit: i64::from(super::frame::MAX_SIGN_MAGNITUDE_24),
    })
}

fn board_id(base: u16, board: u8) -> u16 {
    base + u16::from(board)
}

impl PcFrame {
    /// The frame on the wire.
    pub fn encode(&self) -> Result<CanFrame, EncodeError> {
        use PcFrame::*;
        let cmd = |b: &[u8]| CanFrame::new(ID_COMMAND, b);
        let sensor_board = |sensor: u8| {
            sensor
                .checked_add(SENSOR_BOARD_OFFSET)
                .ok_or(EncodeError::OutOfRange {
                    field: "sensor",
                    value: i64::from(sensor),
                    limit: i64::from(u8::MAX - SENSOR_BOARD_OFFSET),
                })
        };
        Ok(match *self {
            RefJmc { board, counts } => {
                let (a, b) = (
                    counts24("reference counts ch0", counts[0])?,
                    counts24("reference counts ch1", counts[1])?,
                );
                CanFrame::new(
                    board_id(ID_REF_BASE, board),
                    &[a[0], a[1], a[2], b[0], b[1], b[2]],
                )
            }
            RefDrcNeck { board, raw } => {
                let mut d = [0u8; 6];
                for (i, r) in raw.iter().enumerate() {
                    fit("neck reference", i64::from(*r), 4095)?;
                    d[2 * i..2 * i + 2].copy_from_slice(&r.to_le_bytes());
                }
                CanFrame::new(board_id(ID_REF_BASE, board), &d)
            }
            RefDrcWristFingers {
                board,
                wrist_counts,
                finger_current,
            } => {
                let w = counts24("wrist reference counts", wrist_counts)?;
                let mut f = [0u8; 2];
                for (i, c) in finger_current.iter().enumerate() {
                    fit(
                        "finger current",
                        i64::from(*c),
                        i64::from(FINGER_CURRENT_MAX),
                    )?;
                    f[i] = sign_magnitude_8(*c).expect("checked above");
                }
                CanFrame::new(
                    board_id(ID_REF_BASE, board),
                    &[w[0], w[1], w[2], f[0], f[1]],
                )
            }
            FingerDuty { board, duty } => {
                let mut d = [board, code::OPENLOOP_PWM, 0x01, 0, 0, 0, 0, 0];
                for (i, x) in duty.iter().enumerate() {
                    fit("finger duty", i64::from(*x), 100)?;
                    d[3 + i] = sign_magnitude_8(i16::from(*x)).expect("checked above");
                }
                cmd(&d)
            }
            Pwm { board, duty } => {
                let mut d = [board, code::OPENLOOP_PWM, 0x03, 0, 0, 0, 0];
                for (i, x) in duty.iter().enumerate() {
                    fit("PWM duty", i64::from(*x), i64::from(PWM_MAX))?;
                    let (dir, m) = (u8::from(*x < 0), x.unsigned_abs());
                    d[3 + 2 * i] = ((m & 0xF00) >> 4) as u8 | dir;
                    d[4 + 2 * i] = (m & 0xFF) as u8;
                }
                cmd(&d)
            }
            GetEncoder { board, choice } => cmd(&[board, code::GET_ENCODER, choice]),
            GetStatus { board } => cmd(&[board, code::GET_STATUS, 0]),
            GetCurrent { board } => cmd(&[board, code::GET_CURRENT]),
            ZeroEncoder { board, channel } => cmd(&[
                board,
                code::SET_ENC_ZERO,
                match channel {
                    Channel::One(c) => {
                        fit("zero channel", i64::from(c), 4)?;
                        c
                    }
                    Channel::All => 0x0F,
                },
            ]),
            Fet { board, on } => cmd(&[board, code::SWITCH_DRIVER, u8::from(on)]),
            CtrlOn { board } => cmd(&[board, code::CTRL_ON]),
            CtrlOff { board } => cmd(&[board, code::CTRL_OFF]),
            Home { board, channel } => {
                fit("home channel", i64::from(channel), 4)?;
                cmd(&[board, code::HOME, ((channel + 1) << 4) | 2, 0, 0, 0, 0, 0])
            }
            InitBoard { board } => cmd(&[board, code::INIT_BOARD]),
            InitSensor { sensor } => cmd(&[sensor_board(sensor)?, code::INIT_BOARD, 0xAA]),
            NullSensor { sensor, kind } => match kind {
                NullKind::Ft => cmd(&[sensor_board(sensor)?, code::NULL_SENSOR, 0x00]),
                NullKind::Acc => cmd(&[sensor_board(sensor)?, code::NULL_SENSOR, 0x04]),
                NullKind::Imu => cmd(&[sensor_board(sensor)?, code::NULL_SENSOR]),
            },
            PosGain {
                board,
                set,
                kp,
                ki,
                kd,
            }
            | CurGain {
                board,
                set,
                kp,
                ki,
                kd,
            } => {
                fit("gain set", i64::from(set), 1)?;
                let base = if matches!(self, CurGain { .. }) {
                    code::SET_CUR_GAIN_0
                } else {
                    code::SET_POS_GAIN_0
                };
                let (p, i, d) = (kp.to_le_bytes(), ki.to_le_bytes(), kd.to_le_bytes());
                cmd(&[board, base + set, p[0], p[1], i[0], i[1], d[0], d[1]])
            }
            Alarm { board, sound } => {
                fit("alarm sound", i64::from(sound), i64::from(ALARM_OFF))?;
                cmd(&[board, code::ALARM, sound])
            }
            Beep { board, tenths } => cmd(&[board, code::BEEP, tenths]),
            RequestParams { board, index } => {
                if super::params::ParamFrame::from_request_index(index).is_none() {
                    return Err(EncodeError::OutOfRange {
                        field: "parameter frame index",
                        value: i64::from(index),
                        limit: 22,
                    });
                }
                cmd(&[board, code::REQ_PARAMS, index])
            }
            PosLimit {
                board,
                channel,
                upper,
                enable,
                update,
                counts,
            } => {
                fit("limit channel", i64::from(channel), 4)?;
                let c = counts.to_le_bytes();
                let base = if upper {
                    code::SET_UPP_POS_LIM
                } else {
                    code::SET_LOW_POS_LIM
                };
                cmd(&[
                    board,
                    base + channel,
                    (u8::from(update) << 1) | u8::from(enable),
                    c[0],
                    c[1],
                    c[2],
                    c[3],
                ])
            }
            HomeParam {
                board,
                channel,
                search_limit,
                search_direction,
                offset,
            } => {
                fit("home parameter channel", i64::from(channel), 4)?;
                let o = offset.to_le_bytes();
                cmd(&[
                    board,
                    code::SET_HOME_PARAM + channel,
                    search_limit,
                    search_direction,
                    o[0],
                    o[1],
                    o[2],
                    o[3],
                ])
            }
            MaxAccVel {
                board,
                channel,
                acc,
                vel,
            } => {
                fit("acc/vel channel", i64::from(channel), 4)?;
                let (a, v) = (acc.to_le_bytes(), vel.to_le_bytes());
                cmd(&[
                    board,
                    code::SET_MAX_ACC_VEL + channel,
                    a[0],
                    a[1],
                    v[0],
                    v[1],
                ])
            }
            RequestFt { sensor } => CanFrame::new(ID_SENSOR_REQUEST, &[sensor, 0x12]),
            RequestTilt { sensor } => CanFrame::new(ID_SENSOR_REQUEST, &[sensor, 0x22]),
            RequestImu { sensor } => CanFrame::new(ID_SENSOR_REQUEST, &[sensor, 0x00, 0x01]),
            ReadPower => cmd(&[POWER_BOARD, code::VC_READ]),
        })
    }

    /// Reads a frame the PC sent (what a board does), given each board's kind.
    pub fn decode(
        f: &CanFrame,
        kind_of: impl Fn(u8) -> Option<BoardKind>,
    ) -> Result<Self, DecodeError> {
        let d = f.bytes();
        let id = f.id;
        let len = |expected: u8| {
            if f.len == expected {
                Ok(())
            } else {
                Err(DecodeError::WrongLength {
                    id,
                    len: f.len,
                    expected,
                })
            }
        };
        let at_least = |n: u8| {
            if f.len >= n {
                Ok(())
            } else {
                Err(DecodeError::WrongLength {
                    id,
                    len: f.len,
                    expected: n,
                })
            }
        };
        match id {
            ID_COMMAND => {
                at_least(2)?;
                let (board, c) = (d[0], d[1]);
                // Sensor commands address board `sensor + 0x2F`; a lower board is no sensor.
                let sensor = || {
                    board
                        .checked_sub(SENSOR_BOARD_OFFSET)
                        .ok_or(DecodeError::Impossible {
                            id,
                            field: "sensor board",
                            value: i64::from(board),
                        })
                };
                Ok(match c {
                    code::GET_ENCODER => {
                        len(3)?;
                        PcFrame::GetEncoder {
                            board,
                            choice: d[2],
                        }
                    }
                    code::GET_STATUS => {
                        len(3)?;
                        PcFrame::GetStatus { board }
                    }
                    code::GET_CURRENT => {
                        len(2)?;
                        PcFrame::GetCurrent { board }
                    }
                    code::SET_ENC_ZERO => {
                        len(3)?;
                        let channel = match d[2] {
                            0x0F => Channel::All,
                            c @ 0..=4 => Channel::One(c),
                            c => {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "zero channel",
                                    value: i64::from(c),
                                });
                            }
                        };
                        PcFrame::ZeroEncoder { board, channel }
                    }
                    code::SWITCH_DRIVER => {
                        len(3)?;
                        match d[2] {
                            0 | 1 => PcFrame::Fet {
                                board,
                                on: d[2] == 1,
                            },
                            v => {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "FET switch",
                                    value: i64::from(v),
                                });
                            }
                        }
                    }
                    code::OPENLOOP_PWM if f.len == 7 && d[2] == 0x03 => {
                        let mut duty = [0i16; 2];
                        for (i, x) in duty.iter_mut().enumerate() {
                            let (hi, lo) = (d[3 + 2 * i], d[4 + 2 * i]);
                            let m = (i16::from(hi & 0xF0) << 4) | i16::from(lo);
                            if m > PWM_MAX || hi & 0x0E != 0 {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "PWM duty",
                                    value: i64::from(m),
                                });
                            }
                            *x = if hi & 1 == 1 { -m } else { m };
                        }
                        PcFrame::Pwm { board, duty }
                    }
                    code::OPENLOOP_PWM => {
                        len(8)?;
                        if d[2] != 0x01 {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "PWM mode",
                                value: i64::from(d[2]),
                            });
                        }
                        let mut duty = [0i8; 5];
                        for (i, x) in duty.iter_mut().enumerate() {
                            let v = from_sign_magnitude_8(d[3 + i]);
                            if v.abs() > 100 {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "finger duty",
                                    value: i64::from(v),
                                });
                            }
                            *x = v as i8;
                        }
                        PcFrame::FingerDuty { board, duty }
                    }
                    code::CTRL_ON => {
                        len(2)?;
                        PcFrame::CtrlOn { board }
                    }
                    code::CTRL_OFF => {
                        len(2)?;
                        PcFrame::CtrlOff { board }
                    }
                    code::HOME => {
                        len(8)?;
                        if d[2] & 0x0F != 2 || d[2] >> 4 == 0 {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "home mode byte",
                                value: i64::from(d[2]),
                            });
                        }
                        let channel = (d[2] >> 4) - 1;
                        if channel > 4 {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "home channel",
                                value: i64::from(channel),
                            });
                        }
                        PcFrame::Home { board, channel }
                    }
                    code::INIT_BOARD if f.len == 3 && d[2] == 0xAA => {
                        PcFrame::InitSensor { sensor: sensor()? }
                    }
                    code::INIT_BOARD => {
                        len(2)?;
                        PcFrame::InitBoard { board }
                    }
                    code::NULL_SENSOR => match (f.len, d.get(2)) {
                        (3, Some(0x00)) => PcFrame::NullSensor {
                            sensor: sensor()?,
                            kind: NullKind::Ft,
                        },
                        (3, Some(0x04)) => PcFrame::NullSensor {
                            sensor: sensor()?,
                            kind: NullKind::Acc,
                        },
                        (2, None) => PcFrame::NullSensor {
                            sensor: sensor()?,
                            kind: NullKind::Imu,
                        },
                        (3, Some(v)) => {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "sensor null kind",
                                value: i64::from(*v),
                            });
                        }
                        _ => {
                            return Err(DecodeError::WrongLength {
                                id,
                                len: f.len,
                                expected: 3,
                            });
                        }
                    },
                    c @ (code::SET_POS_GAIN_0 | 0x08) => {
                        len(8)?;
                        PcFrame::PosGain {
                            board,
                            set: c - code::SET_POS_GAIN_0,
                            kp: u16_at(d, 2),
                            ki: u16_at(d, 4),
                            kd: u16_at(d, 6),
                        }
                    }
                    c @ (code::SET_CUR_GAIN_0 | 0x0A) => {
                        len(8)?;
                        PcFrame::CurGain {
                            board,
                            set: c - code::SET_CUR_GAIN_0,
                            kp: u16_at(d, 2),
                            ki: u16_at(d, 4),
                            kd: u16_at(d, 6),
                        }
                    }
                    code::ALARM => {
                        len(3)?;
                        if d[2] > ALARM_OFF {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "alarm sound",
                                value: i64::from(d[2]),
                            });
                        }
                        PcFrame::Alarm { board, sound: d[2] }
                    }
                    code::REQ_PARAMS => {
                        len(3)?;
                        if super::params::ParamFrame::from_request_index(d[2]).is_none() {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "parameter frame index",
                                value: i64::from(d[2]),
                            });
                        }
                        PcFrame::RequestParams { board, index: d[2] }
                    }
                    code::BEEP => {
                        len(3)?;
                        PcFrame::Beep {
                            board,
                            tenths: d[2],
                        }
                    }
                    c @ 0x50..=0x5B => {
                        len(7)?;
                        let upper = c >= code::SET_UPP_POS_LIM;
                        let channel = c - if upper {
                            code::SET_UPP_POS_LIM
                        } else {
                            code::SET_LOW_POS_LIM
                        };
                        if channel > 4 {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "limit channel",
                                value: i64::from(channel),
                            });
                        }
                        PcFrame::PosLimit {
                            board,
                            channel,
                            upper,
                            enable: d[2] & 1 != 0,
                            update: d[2] & 2 != 0,
                            counts: i32_at(d, 3),
                        }
                    }
                    c @ 0x30..=0x34 => {
                        len(8)?;
                        PcFrame::HomeParam {
                            board,
                            channel: c - code::SET_HOME_PARAM,
                            search_limit: d[2],
                            search_direction: d[3],
                            offset: i32_at(d, 4),
                        }
                    }
                    c @ 0x40..=0x44 => {
                        len(6)?;
                        PcFrame::MaxAccVel {
                            board,
                            channel: c - code::SET_MAX_ACC_VEL,
                            acc: u16_at(d, 2),
                            vel: u16_at(d, 4),
                        }
                    }
                    code::VC_READ if board == POWER_BOARD => {
                        len(2)?;
                        PcFrame::ReadPower
                    }
                    other => {
                        return Err(DecodeError::Impossible {
                            id,
                            field: "command code",
                            value: i64::from(other),
                        });
                    }
                })
            }
            ID_SENSOR_REQUEST => {
                at_least(2)?;
                match (f.len, d[1], d.get(2)) {
                    (2, 0x12, _) => Ok(PcFrame::RequestFt { sensor: d[0] }),
                    (2, 0x22, _) => Ok(PcFrame::RequestTilt { sensor: d[0] }),
                    (3, 0x00, Some(0x01)) => Ok(PcFrame::RequestImu { sensor: d[0] }),
                    _ => Err(DecodeError::Impossible {
                        id,
                        field: "sensor request type",
                        value: i64::from(d[1]),
                    }),
                }
            }
            0x10..=0x4F => {
                let board = (id - ID_REF_BASE) as u8;
                match kind_of(board) {
                    Some(BoardKind::Jmc { .. }) => {
                        len(6)?;
                        Ok(PcFrame::RefJmc {
                            board,
                            counts: [
                                from_sign_magnitude_24([d[0], d[1], d[2]]),
                                from_sign_magnitude_24([d[3], d[4], d[5]]),
                            ],
                        })
                    }
                    Some(BoardKind::DrcNeck) => {
                        len(6)?;
                        let mut raw = [0u16; 3];
                        for (i, r) in raw.iter_mut().enumerate() {
                            *r = u16_at(d, 2 * i);
                            if *r > 4095 {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "neck reference",
                                    value: i64::from(*r),
                                });
                            }
                        }
                        Ok(PcFrame::RefDrcNeck { board, raw })
                    }
                    Some(BoardKind::DrcWristFingers) => {
                        len(5)?;
                        let mut finger_current = [0i16; 2];
                        for (i, c) in finger_current.iter_mut().enumerate() {
                            *c = from_sign_magnitude_8(d[3 + i]);
                            if c.abs() > FINGER_CURRENT_MAX {
                                return Err(DecodeError::Impossible {
                                    id,
                                    field: "finger current",
                                    value: i64::from(*c),
                                });
                            }
                        }
                        Ok(PcFrame::RefDrcWristFingers {
                            board,
                            wrist_counts: from_sign_magnitude_24([d[0], d[1], d[2]]),
                            finger_current,
                        })
                    }
                    _ => Err(DecodeError::UnknownBoard { id, board }),
                }
            }
            _ => Err(DecodeError::UnknownId { id }),
        }
    }
}

/// Status flags of one joint channel (Hubo-ACH's `hubo_status_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JointStatus {
    /// Motor driver (FET) on.
    pub driver_on: bool,
    /// Position control on.
    pub ctrl_on: bool,
    /// Control mode bit.
    pub mode: bool,
    /// Limit switch.
    pub limit_switch: bool,
    /// Home state, 0–15 (6 = homed; wrists of the 3-channel boards: 2).
    pub home_flag: u8,
    /// Jammed.
    pub jam: bool,
    /// PWM saturated.
    pub pwm_saturated: bool,
    /// Position error too big.
    pub big_error: bool,
    /// Encoder error.
    pub encoder_error: bool,
    /// Driver fault.
    pub driver_fault: bool,
    /// Motor 0 failure.
    pub motor_fail_0: bool,
    /// Motor 1 failure.
    pub motor_fail_1: bool,
    /// Below the lower position limit.
    pub position_min_error: bool,
    /// Above the upper position limit.
    pub position_max_error: bool,
    /// Velocity error.
    pub velocity_error: bool,
    /// Acceleration error.
    pub acceleration_error: bool,
    /// Temperature error.
    pub temperature_error: bool,
}

impl JointStatus {
    /// Any fault flag (Hubo-ACH's `isError()`).
    pub fn is_error(&self) -> bool {
        self.jam
            || self.pwm_saturated
            || self.big_error
            || self.encoder_error
            || self.driver_fault
            || self.position_min_error
            || self.position_max_error
            || self.velocity_error
            || self.acceleration_error
            || self.temperature_error
    }

    /// The 4-byte layout of 1–2 channel boards (the fourth byte is unused).
    fn to_jmc_bytes(self) -> [u8; 4] {
        let b = |x: bool, n: u8| u8::from(x) << n;
        [
            b(self.driver_on, 0)
                | b(self.ctrl_on, 1)
                | b(self.mode, 2)
                | b(self.limit_switch, 3)
                | (self.home_flag & 0x0F) << 4,
            b(self.jam, 0)
                | b(self.pwm_saturated, 1)
                | b(self.big_error, 2)
                | b(self.encoder_error, 3)
                | b(self.driver_fault, 4)
                | b(self.motor_fail_0, 5)
                | b(self.motor_fail_1, 6),
            b(self.position_min_error, 0)
                | b(self.position_max_error, 1)
                | b(self.velocity_error, 2)
                | b(self.acceleration_error, 3)
                | b(self.temperature_error, 4),
            0,
        ]
    }

    fn from_jmc_bytes(d: &[u8]) -> Self {
        let bit = |byte: u8, n: u8| byte >> n & 1 != 0;
        Self {
            driver_on: bit(d[0], 0),
            ctrl_on: bit(d[0], 1),
            mode: bit(d[0], 2),
            limit_switch: bit(d[0], 3),
            home_flag: d[0] >> 4,
            jam: bit(d[1], 0),
            pwm_saturated: bit(d[1], 1),
            big_error: bit(d[1], 2),
            encoder_error: bit(d[1], 3),
            driver_fault: bit(d[1], 4),
            motor_fail_0: bit(d[1], 5),
            motor_fail_1: bit(d[1], 6),
            position_min_error: bit(d[2], 0),
            position_max_error: bit(d[2], 1),
            velocity_error: bit(d[2], 2),
            acceleration_error: bit(d[2], 3),
            temperature_error: bit(d[2], 4),
        }
    }

    /// The 1-byte layout of boards with 3 or more channels: no home flag and no second error
    /// byte (those fields read as zero).
    fn to_multi_byte(self) -> u8 {
        let b = |x: bool, n: u8| u8::from(x) << n;
        b(self.driver_on, 0)
            | b(self.ctrl_on, 1)
            | b(self.mode, 2)
            | b(self.limit_switch, 3)
            | b(self.jam, 4)
            | b(self.pwm_saturated, 5)
            | b(self.big_error, 6)
            | b(self.encoder_error, 7)
    }

    fn from_multi_byte(x: u8) -> Self {
        let bit = |n: u8| x >> n & 1 != 0;
        Self {
            driver_on: bit(0),
            ctrl_on: bit(1),
            mode: bit(2),
            limit_switch: bit(3),
            jam: bit(4),
            pwm_saturated: bit(5),
            big_error: bit(6),
            encoder_error: bit(7),
            ..Self::default()
        }
    }
}

/// Every reply a board sends (fields as in [`PcFrame`]; `channels` = how many the board has).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)] // the fields are the protocol's
pub enum BoardFrame {
    /// Encoder counts of a 1- or 2-channel JMC (`channels` × i32).
    EncoderJmc {
        board: u8,
        channels: u8,
        counts: [i32; 2],
    },
    /// Three 16-bit encoder values (DRC neck: 12-bit absolute; DRC wrist/finger board: counts).
    Encoder3 { board: u8, raw: [i16; 3] },
    /// Hubo+ finger encoders: `part` 0 carries fingers 0–2, part 1 fingers 3–4.
    EncoderFingers { board: u8, part: u8, raw: [i16; 3] },
    /// Status flags, one per channel.
    Status {
        board: u8,
        channels: u8,
        flags: [JointStatus; 5],
    },
    /// Motor currents (1–2 channels: 10-bit, 0.01 A; 3 channels: 8-bit, 1/250 A; 5: 1/1000 A)
    /// and board temperature (°C, 1–3 channel boards).
    Current {
        board: u8,
        channels: u8,
        raw: [u16; 5],
        temperature: u8,
    },
    /// FT: Mx, My (0.01 N·m), Fz (0.1 N).
    Ft {
        sensor: u8,
        mx: i16,
        my: i16,
        fz: i16,
    },
    /// Foot tilt: ax, ay (0.01°), az (1/750 °).
    Tilt {
        sensor: u8,
        ax: i16,
        ay: i16,
        az: i16,
    },
    /// IMU: ax, ay (0.01°), wx, wy (0.01 °/s).
    Imu {
        sensor: u8,
        ax: i16,
        ay: i16,
        wx: i16,
        wy: i16,
    },
    /// Power board: volts and amps (0.01), watts (0.1).
    Power { volts: i16, amps: i16, watts: i16 },
}

impl BoardFrame {
    /// The frame on the wire.
    pub fn encode(&self) -> CanFrame {
        use BoardFrame::*;
        let i16s = |v: &[i16]| {
            let mut d = [0u8; 8];
            for (i, x) in v.iter().enumerate() {
                d[2 * i..2 * i + 2].copy_from_slice(&x.to_le_bytes());
            }
            d
        };
        match *self {
            EncoderJmc {
                board,
                channels,
                counts,
            } => {
                let mut d = [0u8; 8];
                for (i, c) in counts
                    .iter()
                    .enumerate()
                    .take(usize::from(channels.clamp(1, 2)))
                {
                    d[4 * i..4 * i + 4].copy_from_slice(&c.to_le_bytes());
                }
                CanFrame::new(
                    board_id(ID_ENCODER_BASE, board),
                    &d[..4 * usize::from(channels.clamp(1, 2))],
                )
            }
            Encoder3 { board, raw } => {
                CanFrame::new(board_id(ID_ENCODER_BASE, board), &i16s(&raw)[..6])
            }
            EncoderFingers { board, part, raw } => {
                let n = if part == 0 { 3 } else { 2 };
                CanFrame::new(board_id(ID_ENCODER_BASE, board), &i16s(&raw[..n])[..2 * n])
            }
            Status {
                board,
                channels,
                flags,
            } => {
                let mut d = [0u8; 8];
                let n = usize::from(channels.clamp(1, 5));
                if n <= 2 {
                    for (i, s) in flags.iter().take(n).enumerate() {
                        d[4 * i..4 * i + 4].copy_from_slice(&s.to_jmc_bytes());
                    }
                    CanFrame::new(board_id(ID_STATUS_BASE, board), &d[..4 * n])
                } else {
                    for (i, s) in flags.iter().take(n).enumerate() {
                        d[i] = s.to_multi_byte();
                    }
                    CanFrame::new(board_id(ID_STATUS_BASE, board), &d[..n])
                }
            }
            Current {
                board,
                channels,
                raw,
                temperature,
            } => {
                let id = board_id(ID_CURRENT_BASE, board);
                match channels {
                    1 | 2 => {
                        // 10-bit currents: the high 8 bits in d[i], the low 2 bits packed in d[3].
                        let (a, b) = (raw[0].min(1023), raw[1].min(1023));
                        CanFrame::new(
                            id,
                            &[
                                (a >> 2) as u8,
                                (b >> 2) as u8,
                                temperature,
                                ((a & 3) | (b & 3) << 2) as u8,
                            ],
                        )
                    }
                    3 => CanFrame::new(
                        id,
                        &[
                            raw[0].min(255) as u8,
                            raw[1].min(255) as u8,
                            temperature,
                            raw[2].min(255) as u8,
                        ],
                    ),
                    _ => {
                        let r = raw.map(|x| x.min(255) as u8);
                        CanFrame::new(id, &[r[0], r[1], r[2], 0, r[3], r[4]])
                    }
                }
            }
            Ft { sensor, mx, my, fz } => {
                CanFrame::new(board_id(ID_FT_BASE, sensor), &i16s(&[mx, my, fz])[..6])
            }
            Tilt { sensor, ax, ay, az } => {
                CanFrame::new(board_id(ID_IMU_BASE, sensor), &i16s(&[ax, ay, az])[..6])
            }
            Imu {
                sensor,
                ax,
                ay,
                wx,
                wy,
            } => CanFrame::new(board_id(ID_IMU_BASE, sensor), &i16s(&[ax, ay, wx, wy])),
            Power { volts, amps, watts } => CanFrame::new(
                board_id(ID_ENCODER_BASE, POWER_BOARD),
                &i16s(&[volts, amps, watts])[..6],
            ),
        }
    }

    /// Reads a reply, given each board's kind and which sensor numbers exist.
    pub fn decode(
        f: &CanFrame,
        kind_of: impl Fn(u8) -> Option<BoardKind>,
        sensor_exists: impl Fn(u8) -> bool,
    ) -> Result<Self, DecodeError> {
        let (id, d) = (f.id, f.bytes());
        let len = |expected: u8| {
            if f.len == expected {
                Ok(())
            } else {
                Err(DecodeError::WrongLength {
                    id,
                    len: f.len,
                    expected,
                })
            }
        };
        let board_of = |base: u16| (id - base) as u8;
        match id {
            0x40..=0x5F => {
                let (base, sensor) = if id < ID_IMU_BASE {
                    (ID_FT_BASE, board_of(ID_FT_BASE))
                } else {
                    (ID_IMU_BASE, board_of(ID_IMU_BASE))
                };
                if !sensor_exists(sensor) {
                    return Err(DecodeError::UnknownBoard { id, board: sensor });
                }
                if base == ID_FT_BASE {
                    len(6)?;
                    Ok(BoardFrame::Ft {
                        sensor,
                        mx: i16_at(d, 0),
                        my: i16_at(d, 2),
                        fz: i16_at(d, 4),
                    })
                } else if sensor == IMU_SENSOR {
                    len(8)?;
                    Ok(BoardFrame::Imu {
                        sensor,
                        ax: i16_at(d, 0),
                        ay: i16_at(d, 2),
                        wx: i16_at(d, 4),
                        wy: i16_at(d, 6),
                    })
                } else {
                    len(6)?;
                    Ok(BoardFrame::Tilt {
                        sensor,
                        ax: i16_at(d, 0),
                        ay: i16_at(d, 2),
                        az: i16_at(d, 4),
                    })
                }
            }
            0x60..=0x95 => {
                let board = board_of(ID_ENCODER_BASE);
                match kind_of(board) {
                    Some(BoardKind::Power) => {
                        len(6)?;
                        Ok(BoardFrame::Power {
                            volts: i16_at(d, 0),
                            amps: i16_at(d, 2),
                            watts: i16_at(d, 4),
                        })
                    }
                    Some(BoardKind::Jmc { channels }) => {
                        len(4 * channels)?;
                        let mut counts = [0i32; 2];
                        for (i, c) in counts.iter_mut().enumerate().take(usize::from(channels)) {
                            *c = i32_at(d, 4 * i);
                        }
                        Ok(BoardFrame::EncoderJmc {
                            board,
                            channels,
                            counts,
                        })
                    }
                    Some(BoardKind::DrcNeck) => {
                        len(6)?;
                        let raw = [i16_at(d, 0), i16_at(d, 2), i16_at(d, 4)];
                        if let Some(bad) = raw.iter().find(|r| !(0..=4095).contains(*r)) {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "neck encoder",
                                value: i64::from(*bad),
                            });
                        }
                        Ok(BoardFrame::Encoder3 { board, raw })
                    }
                    Some(BoardKind::DrcWristFingers) => {
                        len(6)?;
                        Ok(BoardFrame::Encoder3 {
                            board,
                            raw: [i16_at(d, 0), i16_at(d, 2), i16_at(d, 4)],
                        })
                    }
                    Some(BoardKind::HuboPlusFingers) => match f.len {
                        6 => Ok(BoardFrame::EncoderFingers {
                            board,
                            part: 0,
                            raw: [i16_at(d, 0), i16_at(d, 2), i16_at(d, 4)],
                        }),
                        4 => Ok(BoardFrame::EncoderFingers {
                            board,
                            part: 1,
                            raw: [i16_at(d, 0), i16_at(d, 2), 0],
                        }),
                        _ => Err(DecodeError::WrongLength {
                            id,
                            len: f.len,
                            expected: 6,
                        }),
                    },
                    None => Err(DecodeError::UnknownBoard { id, board }),
                }
            }
            0x150..=0x185 => {
                let board = board_of(ID_STATUS_BASE);
                let channels = match kind_of(board) {
                    Some(BoardKind::Power) | None => {
                        return Err(DecodeError::UnknownBoard { id, board });
                    }
                    Some(k) => k.channels(),
                };
                let mut flags = [JointStatus::default(); 5];
                if channels <= 2 {
                    len(4 * channels)?;
                    for (i, s) in flags.iter_mut().enumerate().take(usize::from(channels)) {
                        let b = &d[4 * i..4 * i + 4];
                        if b[1] & 0x80 != 0 || b[2] & 0xE0 != 0 || b[3] != 0 {
                            return Err(DecodeError::Impossible {
                                id,
                                field: "status reserved bits",
                                value: i64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                            });
                        }
                        *s = JointStatus::from_jmc_bytes(b);
                    }
                } else {
                    len(channels)?;
                    for (i, s) in flags.iter_mut().enumerate().take(usize::from(channels)) {
                        *s = JointStatus::from_multi_byte(d[i]);
                    }
                }
                Ok(BoardFrame::Status {
                    board,
                    channels,
                    flags,
                })
            }
            0x1C0..=0x1F5 => {
                let board = board_of(ID_CURRENT_BASE);
                let channels = match kind_of(board) {
                    Some(BoardKind::Power) | None => {
                        return Err(DecodeError::UnknownBoard { id, board });
                    }
                    Some(k) => k.channels(),
                };
                let mut raw = [0u16; 5];
                let temperature = match channels {
                    1 | 2 => {
                        len(4)?;
                        raw[0] = u16::from(d[0]) << 2 | u16::from(d[3] & 3);
                        raw[1] = u16::from(d[1]) << 2 | u16::from(d[3] >> 2 & 3);
                        d[2]
                    }
                    3 => {
                        len(4)?;
                        raw[0] = u16::from(d[0]);
                        raw[1] = u16::from(d[1]);
                        raw[2] = u16::from(d[3]);
                        d[2]
                    }
                    _ => {
                        len(6)?;
                        for (i, k) in [0, 1, 2, 4, 5].into_iter().enumerate() {
                            raw[i] = u16::from(d[k]);
                        }
                        0
                    }
                };
                Ok(BoardFrame::Current {
                    board,
                    channels,
                    raw,
                    temperature,
                })
            }
            _ => Err(DecodeError::UnknownId { id }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A board map with one board of each kind (numbers as on the DRC-Hubo).
    fn kind_of(board: u8) -> Option<BoardKind> {
        match board {
            0x00 | 0x03 | 0x08 => Some(BoardKind::Jmc { channels: 2 }),
            0x01 | 0x02 => Some(BoardKind::Jmc { channels: 1 }),
            0x22 => Some(BoardKind::DrcNeck),
            0x24 | 0x25 => Some(BoardKind::DrcWristFingers),
            0x26 => Some(BoardKind::HuboPlusFingers),
            POWER_BOARD => Some(BoardKind::Power),
            _ => None,
        }
    }

    fn sensor_exists(s: u8) -> bool {
        (1..=7).contains(&s)
    }

    /// Found by fuzz/can_decode (seeds/can_decode keeps the inputs). First: a sensor command to a board below 0x2F wrapped to a huge sensor
    /// number, which then overflowed when encoded again.
    #[test]
    fn frames_the_fuzzer_found_are_refused_both_ways() {
        let null_imu = CanFrame::new(ID_COMMAND, &[0x2A, code::NULL_SENSOR]);
        assert!(matches!(
            PcFrame::decode(&null_imu, kind_of),
            Err(DecodeError::Impossible {
                field: "sensor board",
                value: 0x2A,
                ..
            })
        ));
        let init = CanFrame::new(ID_COMMAND, &[0x05, code::INIT_BOARD, 0xAA]);
        assert!(matches!(
            PcFrame::decode(&init, kind_of),
            Err(DecodeError::Impossible {
                field: "sensor board",
                ..
            })
        ));
        // Found next: an encoder-zero for channel 0x7F decoded, then did not encode.
        let zero = CanFrame::new(ID_COMMAND, &[0x00, code::SET_ENC_ZERO, 0x7F]);
        assert!(matches!(
            PcFrame::decode(&zero, kind_of),
            Err(DecodeError::Impossible {
                field: "zero channel",
                value: 0x7F,
                ..
            })
        ));
        // And a position limit for channel 5 (codes 0x55 / 0x5B; boards have channels 0-4).
        let limit = CanFrame::new(
            ID_COMMAND,
            &[0x00, code::SET_LOW_POS_LIM + 5, 0, 0, 0, 0, 0],
        );
        assert!(matches!(
            PcFrame::decode(&limit, kind_of),
            Err(DecodeError::Impossible {
                field: "limit channel",
                value: 5,
                ..
            })
        ));
        // And homing channel 12 (the mode byte's high nibble is channel + 1, channels 0-4).
        let home = CanFrame::new(ID_COMMAND, &[0x00, code::HOME, 0xD2, 0, 0, 0, 0, 0]);
        assert!(matches!(
            PcFrame::decode(&home, kind_of),
            Err(DecodeError::Impossible {
                field: "home channel",
                value: 12,
                ..
            })
        ));
        let far = PcFrame::NullSensor {
            sensor: 250,
            kind: NullKind::Imu,
        };
        assert!(matches!(
            far.encode(),
            Err(EncodeError::OutOfRange {
                field: "sensor",
                value: 250,
                ..
            })
        ));
    }

    fn counts() -> impl Strategy<Value = i32> {
        -super::super::frame::MAX_SIGN_MAGNITUDE_24..=super::super::frame::MAX_SIGN_MAGNITUDE_24
    }

    fn pc_frames() -> impl Strategy<Value = PcFrame> {
        let jmc = prop::sample::select(vec![0x00u8, 0x03, 0x08]);
        let any_board = prop::sample::select(vec![0x00u8, 0x01, 0x08, 0x22, 0x24, 0x26]);
        let sensor = 1u8..=7;
        prop_oneof![
            (jmc.clone(), counts(), counts()).prop_map(|(board, a, b)| PcFrame::RefJmc {
                board,
                counts: [a, b]
            }),
            (prop::array::uniform3(0u16..=4095))
                .prop_map(|raw| PcFrame::RefDrcNeck { board: 0x22, raw }),
            (counts(), -10i16..=10, -10i16..=10).prop_map(|(w, a, b)| {
                PcFrame::RefDrcWristFingers {
                    board: 0x24,
                    wrist_counts: w,
                    finger_current: [a, b],
                }
            }),
            prop::array::uniform5(-100i8..=100)
                .prop_map(|duty| PcFrame::FingerDuty { board: 0x26, duty }),
            (any_board.clone(), 0u8..=1)
                .prop_map(|(board, choice)| PcFrame::GetEncoder { board, choice }),
            any_board
                .clone()
                .prop_map(|board| PcFrame::GetStatus { board }),
            any_board
                .clone()
                .prop_map(|board| PcFrame::GetCurrent { board }),
            (
                any_board.clone(),
                prop_oneof![(0u8..=4).prop_map(Channel::One), Just(Channel::All)]
            )
                .prop_map(|(board, channel)| PcFrame::ZeroEncoder { board, channel }),
            (any_board.clone(), any::<bool>()).prop_map(|(board, on)| PcFrame::Fet { board, on }),
            any_board
                .clone()
                .prop_map(|board| PcFrame::CtrlOn { board }),
            any_board
                .clone()
                .prop_map(|board| PcFrame::CtrlOff { board }),
            (any_board.clone(), 0u8..=4)
                .prop_map(|(board, channel)| PcFrame::Home { board, channel }),
            any_board
                .clone()
                .prop_map(|board| PcFrame::InitBoard { board }),
            sensor
                .clone()
                .prop_map(|sensor| PcFrame::InitSensor { sensor }),
            (
                sensor.clone(),
                prop::sample::select(vec![NullKind::Ft, NullKind::Acc, NullKind::Imu])
            )
                .prop_map(|(sensor, kind)| PcFrame::NullSensor { sensor, kind }),
            (
                any_board.clone(),
                0u8..=1,
                any::<u16>(),
                any::<u16>(),
                any::<u16>()
            )
                .prop_map(|(board, set, kp, ki, kd)| PcFrame::PosGain {
                    board,
                    set,
                    kp,
                    ki,
                    kd
                }),
            (
                any_board.clone(),
                0u8..=1,
                any::<u16>(),
                any::<u16>(),
                any::<u16>()
            )
                .prop_map(|(board, set, kp, ki, kd)| PcFrame::CurGain {
                    board,
                    set,
                    kp,
                    ki,
                    kd
                }),
            (any_board.clone(), [-PWM_MAX..=PWM_MAX, -PWM_MAX..=PWM_MAX])
                .prop_map(|(board, duty)| PcFrame::Pwm { board, duty }),
            (any_board.clone(), 0u8..=ALARM_OFF)
                .prop_map(|(board, sound)| PcFrame::Alarm { board, sound }),
            (any_board.clone(), any::<u8>())
                .prop_map(|(board, tenths)| PcFrame::Beep { board, tenths }),
            (
                any_board.clone(),
                prop::sample::select(super::super::params::ParamFrame::ALL.to_vec()),
                0u8..5
            )
                .prop_map(|(board, f, ch)| PcFrame::RequestParams {
                    board,
                    index: f.request_index(ch)
                }),
            (
                any_board.clone(),
                0u8..=4,
                any::<bool>(),
                any::<bool>(),
                any::<bool>(),
                any::<i32>()
            )
                .prop_map(|(board, channel, upper, enable, update, counts)| {
                    PcFrame::PosLimit {
                        board,
                        channel,
                        upper,
                        enable,
                        update,
                        counts,
                    }
                }),
            (
                any_board.clone(),
                0u8..=4,
                any::<u8>(),
                any::<u8>(),
                any::<i32>()
            )
                .prop_map(
                    |(board, channel, search_limit, search_direction, offset)| {
                        PcFrame::HomeParam {
                            board,
                            channel,
                            search_limit,
                            search_direction,
                            offset,
                        }
                    }
                ),
            (any_board, 0u8..=4, any::<u16>(), any::<u16>()).prop_map(
                |(board, channel, acc, vel)| PcFrame::MaxAccVel {
                    board,
                    channel,
                    acc,
                    vel
                }
            ),
            sensor
                .clone()
                .prop_map(|sensor| PcFrame::RequestFt { sensor }),
            sensor
                .clone()
                .prop_map(|sensor| PcFrame::RequestTilt { sensor }),
            sensor.prop_map(|sensor| PcFrame::RequestImu { sensor }),
            Just(PcFrame::ReadPower),
        ]
    }

    fn statuses(channels: u8) -> impl Strategy<Value = [JointStatus; 5]> {
        prop::array::uniform5((any::<[bool; 16]>(), 0u8..16)).prop_map(move |v| {
            v.map(|(b, home)| {
                let mut s = JointStatus {
                    driver_on: b[0],
                    ctrl_on: b[1],
                    mode: b[2],
                    limit_switch: b[3],
                    jam: b[4],
                    pwm_saturated: b[5],
                    big_error: b[6],
                    encoder_error: b[7],
                    ..JointStatus::default()
                };
                if channels <= 2 {
                    s.home_flag = home;
                    s.driver_fault = b[8];
                    s.motor_fail_0 = b[9];
                    s.motor_fail_1 = b[10];
                    s.position_min_error = b[11];
                    s.position_max_error = b[12];
                    s.velocity_error = b[13];
                    s.acceleration_error = b[14];
                    s.temperature_error = b[15];
                }
                s
            })
        })
    }

    fn board_frames() -> impl Strategy<Value = BoardFrame> {
        let jmc = prop::sample::select(vec![(0x00u8, 2u8), (0x01, 1)]);
        prop_oneof![
            (jmc.clone(), any::<i32>(), any::<i32>()).prop_map(|((board, channels), a, b)| {
                BoardFrame::EncoderJmc {
                    board,
                    channels,
                    counts: [a, if channels == 2 { b } else { 0 }],
                }
            }),
            prop::array::uniform3(0i16..=4095)
                .prop_map(|raw| BoardFrame::Encoder3 { board: 0x22, raw }),
            any::<[i16; 3]>().prop_map(|raw| BoardFrame::Encoder3 { board: 0x24, raw }),
            (0u8..=1, any::<[i16; 3]>()).prop_map(|(part, raw)| BoardFrame::EncoderFingers {
                board: 0x26,
                part,
                raw: if part == 0 { raw } else { [raw[0], raw[1], 0] }
            }),
            jmc.clone()
                .prop_flat_map(|(board, channels)| statuses(channels).prop_map(
                    move |mut flags| {
                        flags[usize::from(channels)..].fill(JointStatus::default());
                        BoardFrame::Status {
                            board,
                            channels,
                            flags,
                        }
                    }
                )),
            statuses(3).prop_map(|mut flags| {
                flags[3..].fill(JointStatus::default());
                BoardFrame::Status {
                    board: 0x24,
                    channels: 3,
                    flags,
                }
            }),
            (jmc, 0u16..1024, 0u16..1024, any::<u8>()).prop_map(
                |((board, channels), a, b, temperature)| BoardFrame::Current {
                    board,
                    channels,
                    raw: [a, if channels == 2 { b } else { 0 }, 0, 0, 0],
                    temperature
                }
            ),
            (prop::array::uniform3(0u16..256), any::<u8>()).prop_map(|(r, temperature)| {
                BoardFrame::Current {
                    board: 0x24,
                    channels: 3,
                    raw: [r[0], r[1], r[2], 0, 0],
                    temperature,
                }
            }),
            prop::array::uniform5(0u16..256).prop_map(|raw| BoardFrame::Current {
                board: 0x26,
                channels: 5,
                raw,
                temperature: 0
            }),
            (prop::sample::select(vec![1u8, 2, 6, 7]), any::<[i16; 3]>()).prop_map(
                |(sensor, v)| BoardFrame::Ft {
                    sensor,
                    mx: v[0],
                    my: v[1],
                    fz: v[2]
                }
            ),
            (1u8..=2, any::<[i16; 3]>()).prop_map(|(sensor, v)| BoardFrame::Tilt {
                sensor,
                ax: v[0],
                ay: v[1],
                az: v[2]
            }),
            any::<[i16; 4]>().prop_map(|v| BoardFrame::Imu {
                sensor: IMU_SENSOR,
                ax: v[0],
                ay: v[1],
                wx: v[2],
                wy: v[3]
            }),
            any::<[i16; 3]>().prop_map(|v| BoardFrame::Power {
                volts: v[0],
                amps: v[1],
                watts: v[2]
            }),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn every_pc_frame_round_trips(f in pc_frames()) {
            let wire = f.encode().unwrap();
            prop_assert_eq!(PcFrame::decode(&wire, kind_of), Ok(f));
        }

        #[test]
        fn every_board_frame_round_trips(f in board_frames()) {
            prop_assert_eq!(BoardFrame::decode(&f.encode(), kind_of, sensor_exists), Ok(f));
        }

        #[test]
        fn random_frames_never_panic(id in 0u16..0x800, len in 0u8..=8, data in any::<[u8; 8]>()) {
            let mut f = CanFrame { id, len, data };
            f.data[usize::from(len)..].fill(0);
            let _ = PcFrame::decode(&f, kind_of);
            let _ = BoardFrame::decode(&f, kind_of, sensor_exists);
        }

        #[test]
        fn a_wrong_length_is_a_typed_error(f in board_frames(), cut in 1u8..=2) {
            let mut wire = f.encode();
            wire.len -= cut.min(wire.len);
            let cut_frame = CanFrame { data: { let mut d = wire.data; d[usize::from(wire.len)..].fill(0); d }, ..wire };
            let is_length_error = matches!(BoardFrame::decode(&cut_frame, kind_of, sensor_exists), Err(DecodeError::WrongLength { .. }));
            // The one exception: a Hubo+ finger reply of 6 bytes cut to 4 is the other part's length.
            let finger_part = matches!(f, BoardFrame::EncoderFingers { part: 0, .. }) && cut_frame.len == 4;
            prop_assert!(is_length_error || finger_part);
        }
    }

    #[test]
    fn frames_match_the_protocol_reference_byte_for_byte() {
        // §1.5: 2-channel reference, ch0 = 1000 counts, ch1 = -1 (sign bit in the third byte).
        let f = PcFrame::RefJmc {
            board: 3,
            counts: [1000, -1],
        }
        .encode()
        .unwrap();
        assert_eq!(
            (f.id, f.bytes()),
            (0x13, &[0xE8, 0x03, 0x00, 0x01, 0x00, 0x80][..])
        );
        // §1.4: home channel 1 → ((1+1)<<4)|2 = 0x22, then five zeros.
        let f = PcFrame::Home {
            board: 8,
            channel: 1,
        }
        .encode()
        .unwrap();
        assert_eq!(
            (f.id, f.bytes()),
            (0x01, &[0x08, 0x11, 0x22, 0, 0, 0, 0, 0][..])
        );
        let f = PcFrame::NullSensor {
            sensor: 1,
            kind: NullKind::Ft,
        }
        .encode()
        .unwrap();
        assert_eq!(f.bytes(), &[0x30, 0x81, 0x00]);
        let f = PcFrame::RequestImu { sensor: 3 }.encode().unwrap();
        assert_eq!((f.id, f.bytes()), (0x02, &[3, 0, 1][..]));
        let f = PcFrame::ReadPower.encode().unwrap();
        assert_eq!(f.bytes(), &[0x0E, 0xE0]);
        // §1.6: a 10-bit current of 0x3FF on ch0 and 1 on ch1.
        let f = BoardFrame::Current {
            board: 0,
            channels: 2,
            raw: [0x3FF, 1, 0, 0, 0],
            temperature: 40,
        }
        .encode();
        assert_eq!((f.id, f.bytes()), (0x1C0, &[0xFF, 0x00, 40, 0b0111][..]));
    }

    #[test]
    fn values_that_do_not_fit_are_refused_not_truncated() {
        let e = PcFrame::RefJmc {
            board: 0,
            counts: [0x80_0000, 0],
        }
        .encode()
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "reference counts ch0 = 8388608 does not fit the frame (limit ±8388607)"
        );
        assert!(
            PcFrame::RefDrcNeck {
                board: 0x22,
                raw: [4096, 0, 0]
            }
            .encode()
            .is_err()
        );
        assert!(
            PcFrame::RefDrcWristFingers {
                board: 0x24,
                wrist_counts: 0,
                finger_current: [11, 0]
            }
            .encode()
            .is_err()
        );
        assert!(
            PcFrame::FingerDuty {
                board: 0x26,
                duty: [101, 0, 0, 0, 0]
            }
            .encode()
            .is_err()
        );
        assert!(
            PcFrame::Home {
                board: 0,
                channel: 5
            }
            .encode()
            .is_err()
        );
    }

    #[test]
    fn malformed_replies_are_typed_errors() {
        let enc = |id, b: &[u8]| BoardFrame::decode(&CanFrame::new(id, b), kind_of, sensor_exists);
        assert_eq!(
            enc(0x60, &[0; 7]),
            Err(DecodeError::WrongLength {
                id: 0x60,
                len: 7,
                expected: 8
            })
        );
        assert_eq!(
            enc(0x6F, &[0; 8]),
            Err(DecodeError::UnknownBoard {
                id: 0x6F,
                board: 0x0F
            })
        );
        assert_eq!(
            enc(0x48, &[0; 6]),
            Err(DecodeError::UnknownBoard { id: 0x48, board: 8 })
        );
        assert_eq!(enc(0x7FF, &[]), Err(DecodeError::UnknownId { id: 0x7FF }));
        assert!(matches!(
            enc(0x82, &[0x00, 0x10, 0, 0, 0, 0]),
            Err(DecodeError::Impossible {
                field: "neck encoder",
                ..
            })
        ));
        assert!(matches!(
            enc(0x150, &[0, 0x80, 0, 0, 0, 0, 0, 0]),
            Err(DecodeError::Impossible {
                field: "status reserved bits",
                ..
            })
        ));
        let pc = |id, b: &[u8]| PcFrame::decode(&CanFrame::new(id, b), kind_of);
        assert!(matches!(
            pc(0x01, &[0, 0x0B, 7]),
            Err(DecodeError::Impossible {
                field: "FET switch",
                ..
            })
        ));
        assert!(matches!(
            pc(0x01, &[0, 0x99]),
            Err(DecodeError::Impossible {
                field: "command code",
                ..
            })
        ));
        assert_eq!(
            pc(0x15, &[0; 6]),
            Err(DecodeError::UnknownBoard { id: 0x15, board: 5 })
        );
    }
}
