//! A JMC's parameters as its nine parameter frames carry them (Hubo-ACH's `H_REQ_PARAMS` and
//! frames A–I): what is asked for, and how each 8-byte reply maps to the fields. Pure; the
//! values are the board's own integers (counts, board units), as the firmware keeps them.
//!
//! The PC asks with `[BNO, 0x24, index]` (see [`ParamFrame::request_index`]); the board answers
//! on `0x1C0 + BNO`, the ID of its current replies, so a reply is read as a parameter frame only
//! while a read of parameters waits for it. Frames A–F are per channel, G–I per board.

/// One of the nine parameter frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamFrame {
    /// Position gains, encoder resolution, auto-scale, motor direction.
    A,
    /// Dead zone, home search direction, mode and limit, home offset (low half).
    B,
    /// Home offset (high half), lower limit, upper limit (low half).
    C,
    /// Upper limit (high half), max acceleration, velocity and PWM.
    D,
    /// Max current, torque gains Kpt, Kdt.
    E,
    /// Force gain Kft.
    F,
    /// CAN rate, board type, max home acceleration.
    G,
    /// Home search velocities, jam time, PWM saturation time.
    H,
    /// PWM duty limits, max input difference, max error, max encoder error.
    I,
}

impl ParamFrame {
    /// Every frame, in the order Hubo-ACH reads them.
    pub const ALL: [ParamFrame; 9] = [
        ParamFrame::A,
        ParamFrame::B,
        ParamFrame::C,
        ParamFrame::D,
        ParamFrame::E,
        ParamFrame::F,
        ParamFrame::G,
        ParamFrame::H,
        ParamFrame::I,
    ];

    /// The request's third byte for `channel`: A–F are `channel · 6 + 1…6`, plus 5 from channel
    /// 3 on (Hubo-ACH's offset); G, H, I are 20, 21, 22 whatever the channel.
    pub fn request_index(self, channel: u8) -> u8 {
        let k = match self {
            ParamFrame::A => 1,
            ParamFrame::B => 2,
            ParamFrame::C => 3,
            ParamFrame::D => 4,
            ParamFrame::E => 5,
            ParamFrame::F => 6,
            ParamFrame::G => return 20,
            ParamFrame::H => return 21,
            ParamFrame::I => return 22,
        };
        channel * 6 + k + if channel >= 3 { 5 } else { 0 }
    }

    /// The frame and channel a request index asks for, `None` for an index no frame has.
    pub fn from_request_index(index: u8) -> Option<(ParamFrame, u8)> {
        match index {
            20 => Some((ParamFrame::G, 0)),
            21 => Some((ParamFrame::H, 0)),
            22 => Some((ParamFrame::I, 0)),
            _ => (0..5u8).find_map(|ch| {
                ParamFrame::ALL[..6]
                    .iter()
                    .find(|f| f.request_index(ch) == index)
                    .map(|f| (*f, ch))
            }),
        }
    }
}

/// One channel's parameters (board units), as frames A–I carry them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[allow(missing_docs)] // the firmware's names
pub struct BoardParams {
    pub kp: u16,
    pub ki: u16,
    pub kd: u16,
    /// Encoder counts per motor revolution (14 bits).
    pub encoder_resolution: u16,
    pub auto_scale: bool,
    /// The firmware's motor direction bit (the CAN table's `dir` should agree with it).
    pub motor_direction: bool,
    pub dead_zone: u16,
    pub search_direction: u8,
    pub search_mode: u8,
    pub search_limit: u16,
    /// Home offset, counts.
    pub home_offset: i32,
    /// Firmware position limits, counts.
    pub lower_limit: i32,
    pub upper_limit: i32,
    pub max_acc: u16,
    pub max_vel: u16,
    pub max_pwm: u16,
    pub max_current: u16,
    pub kpt: u16,
    pub kdt: u16,
    pub kft: u16,
    pub can_rate: u16,
    pub board_type: u8,
    pub max_home_acc: u16,
    pub home_limit_vel: u16,
    pub home_offset_vel: u16,
    /// 0.1 s units.
    pub jam_time: u16,
    /// 0.1 s units.
    pub pwm_saturation_time: u16,
    pub pwm_duty_limit: u8,
    pub pwm_duty_jam: u8,
    pub max_input_difference: u16,
    pub max_error: u16,
    pub max_encoder_error: u16,
}

fn u16_at(d: &[u8; 8], i: usize) -> u16 {
    u16::from_le_bytes([d[i], d[i + 1]])
}

fn put16(d: &mut [u8; 8], i: usize, v: u16) {
    d[i..i + 2].copy_from_slice(&v.to_le_bytes());
}

/// A 32-bit value split over two frames: its low half, its high half.
fn halves(v: i32) -> (u16, u16) {
    let b = v.to_le_bytes();
    (
        u16::from_le_bytes([b[0], b[1]]),
        u16::from_le_bytes([b[2], b[3]]),
    )
}

fn with_low(v: i32, low: u16) -> i32 {
    (v & !0xFFFF) | i32::from(low)
}

fn with_high(v: i32, high: u16) -> i32 {
    (v & 0xFFFF) | (i32::from(high as i16) << 16)
}

impl BoardParams {
    /// Takes the fields `frame` carries from its 8 data bytes.
    pub fn apply(&mut self, frame: ParamFrame, d: &[u8; 8]) {
        match frame {
            ParamFrame::A => {
                self.kp = u16_at(d, 0);
                self.ki = u16_at(d, 2);
                self.kd = u16_at(d, 4);
                self.encoder_resolution = u16::from(d[6]) | (u16::from(d[7] & 0x3F) << 8);
                self.auto_scale = d[7] & 0x40 != 0;
                self.motor_direction = d[7] & 0x80 != 0;
            }
            ParamFrame::B => {
                self.dead_zone = u16_at(d, 0);
                self.search_direction = d[2];
                self.search_mode = d[3];
                self.search_limit = u16_at(d, 4);
                self.home_offset = with_low(self.home_offset, u16_at(d, 6));
            }
            ParamFrame::C => {
                self.home_offset = with_high(self.home_offset, u16_at(d, 0));
                self.lower_limit = i32::from_le_bytes([d[2], d[3], d[4], d[5]]);
                self.upper_limit = with_low(self.upper_limit, u16_at(d, 6));
            }
            ParamFrame::D => {
                self.upper_limit = with_high(self.upper_limit, u16_at(d, 0));
                self.max_acc = u16_at(d, 2);
                self.max_vel = u16_at(d, 4);
                self.max_pwm = u16_at(d, 6);
            }
            ParamFrame::E => {
                self.max_current = u16_at(d, 0);
                self.kpt = u16_at(d, 4);
                self.kdt = u16_at(d, 6);
            }
            ParamFrame::F => self.kft = u16_at(d, 0),
            ParamFrame::G => {
                self.can_rate = u16_at(d, 2);
                self.board_type = d[4];
                self.max_home_acc = u16_at(d, 6);
            }
            ParamFrame::H => {
                self.home_limit_vel = u16_at(d, 0);
                self.home_offset_vel = u16_at(d, 2);
                self.jam_time = u16_at(d, 4);
                self.pwm_saturation_time = u16_at(d, 6);
            }
            ParamFrame::I => {
                self.pwm_duty_limit = d[0];
                self.pwm_duty_jam = d[1];
                self.max_input_difference = u16_at(d, 2);
                self.max_error = u16_at(d, 4);
                self.max_encoder_error = u16_at(d, 6);
            }
        }
    }

    /// The values in the order of [`hubo_ipc::wire::BOARD_PARAM_NAMES`].
    pub fn values(&self) -> [i32; 32] {
        let u = i32::from;
        [
            u(self.kp),
            u(self.ki),
            u(self.kd),
            u(self.encoder_resolution),
            i32::from(self.auto_scale),
            i32::from(self.motor_direction),
            u(self.dead_zone),
            i32::from(self.search_direction),
            i32::from(self.search_mode),
            u(self.search_limit),
            self.home_offset,
            self.lower_limit,
            self.upper_limit,
            u(self.max_acc),
            u(self.max_vel),
            u(self.max_pwm),
            u(self.max_current),
            u(self.kpt),
            u(self.kdt),
            u(self.kft),
            u(self.can_rate),
            i32::from(self.board_type),
            u(self.max_home_acc),
            u(self.home_limit_vel),
            u(self.home_offset_vel),
            u(self.jam_time),
            u(self.pwm_saturation_time),
            i32::from(self.pwm_duty_limit),
            i32::from(self.pwm_duty_jam),
            u(self.max_input_difference),
            u(self.max_error),
            u(self.max_encoder_error),
        ]
    }

    /// The 8 data bytes of `frame` as a board sends them (the virtual boards' answer). The
    /// encoder resolution keeps its 14 bits.
    pub fn encode(&self, frame: ParamFrame) -> [u8; 8] {
        let mut d = [0u8; 8];
        let (home_low, home_high) = halves(self.home_offset);
        let (upper_low, upper_high) = halves(self.upper_limit);
        match frame {
            ParamFrame::A => {
                put16(&mut d, 0, self.kp);
                put16(&mut d, 2, self.ki);
                put16(&mut d, 4, self.kd);
                d[6] = (self.encoder_resolution & 0xFF) as u8;
                d[7] = ((self.encoder_resolution >> 8) & 0x3F) as u8
                    | u8::from(self.auto_scale) << 6
                    | u8::from(self.motor_direction) << 7;
            }
            ParamFrame::B => {
                put16(&mut d, 0, self.dead_zone);
                d[2] = self.search_direction;
                d[3] = self.search_mode;
                put16(&mut d, 4, self.search_limit);
                put16(&mut d, 6, home_low);
            }
            ParamFrame::C => {
                put16(&mut d, 0, home_high);
                d[2..6].copy_from_slice(&self.lower_limit.to_le_bytes());
                put16(&mut d, 6, upper_low);
            }
            ParamFrame::D => {
                put16(&mut d, 0, upper_high);
                put16(&mut d, 2, self.max_acc);
                put16(&mut d, 4, self.max_vel);
                put16(&mut d, 6, self.max_pwm);
            }
            ParamFrame::E => {
                put16(&mut d, 0, self.max_current);
                put16(&mut d, 4, self.kpt);
                put16(&mut d, 6, self.kdt);
            }
            ParamFrame::F => put16(&mut d, 0, self.kft),
            ParamFrame::G => {
                put16(&mut d, 2, self.can_rate);
                d[4] = self.board_type;
                put16(&mut d, 6, self.max_home_acc);
            }
            ParamFrame::H => {
                put16(&mut d, 0, self.home_limit_vel);
                put16(&mut d, 2, self.home_offset_vel);
                put16(&mut d, 4, self.jam_time);
                put16(&mut d, 6, self.pwm_saturation_time);
            }
            ParamFrame::I => {
                d[0] = self.pwm_duty_limit;
                d[1] = self.pwm_duty_jam;
                put16(&mut d, 2, self.max_input_difference);
                put16(&mut d, 4, self.max_error);
                put16(&mut d, 6, self.max_encoder_error);
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn request_indices_are_hubo_achs_and_name_their_frame_back() {
        assert_eq!(ParamFrame::A.request_index(0), 1);
        assert_eq!(ParamFrame::F.request_index(1), 12);
        assert_eq!(
            ParamFrame::A.request_index(3),
            24,
            "the offset of 5 from channel 3"
        );
        assert_eq!(ParamFrame::I.request_index(4), 22);
        for ch in 0..5u8 {
            for f in ParamFrame::ALL {
                let (back, c) = ParamFrame::from_request_index(f.request_index(ch)).unwrap();
                assert_eq!(back, f);
                if !matches!(f, ParamFrame::G | ParamFrame::H | ParamFrame::I) {
                    assert_eq!(c, ch);
                }
            }
        }
        assert_eq!(ParamFrame::from_request_index(0), None);
        assert_eq!(ParamFrame::from_request_index(19), None);
    }

    #[test]
    fn a_limit_split_over_two_frames_is_put_together_with_its_sign() {
        // DRC-Hubo beta-1's LEB: -337999 / 45001 counts.
        let p = BoardParams {
            lower_limit: -337_999,
            upper_limit: 45_001,
            home_offset: -70_000,
            ..BoardParams::default()
        };
        let mut back = BoardParams::default();
        for f in ParamFrame::ALL {
            back.apply(f, &p.encode(f));
        }
        assert_eq!(
            (back.lower_limit, back.upper_limit, back.home_offset),
            (-337_999, 45_001, -70_000)
        );
    }

    #[test]
    fn values_are_in_the_order_of_their_names() {
        use hubo_ipc::wire::{BOARD_PARAM_NAMES, board_param};
        let p = BoardParams {
            kp: 1,
            encoder_resolution: 4000,
            search_direction: 1,
            search_limit: 7,
            home_offset: -5,
            lower_limit: -100,
            upper_limit: 200,
            max_pwm: 90,
            max_encoder_error: 33,
            ..BoardParams::default()
        };
        let v = p.values();
        let at = |name: &str| v[BOARD_PARAM_NAMES.iter().position(|n| *n == name).unwrap()];
        assert_eq!(
            (at("kp"), at("encoder_resolution"), at("max_pwm")),
            (1, 4000, 90)
        );
        assert_eq!(at("max_encoder_error"), 33);
        assert_eq!(v[board_param::SEARCH_DIRECTION], 1);
        assert_eq!(v[board_param::SEARCH_LIMIT], 7);
        assert_eq!(v[board_param::HOME_OFFSET], -5);
        assert_eq!(v[board_param::LOWER_LIMIT], -100);
        assert_eq!(v[board_param::UPPER_LIMIT], 200);
    }

    proptest! {
        #[test]
        fn every_field_survives_its_frames(
            g in any::<[u16; 12]>(),
            b in any::<[u8; 5]>(),
            flags in any::<(bool, bool)>(),
            wide in any::<[i32; 3]>(),
            more in any::<[u16; 9]>(),
        ) {
            let p = BoardParams {
                kp: g[0], ki: g[1], kd: g[2], encoder_resolution: g[3] & 0x3FFF,
                auto_scale: flags.0, motor_direction: flags.1, dead_zone: g[4],
                search_direction: b[0], search_mode: b[1], search_limit: g[5],
                home_offset: wide[0], lower_limit: wide[1], upper_limit: wide[2],
                max_acc: g[6], max_vel: g[7], max_pwm: g[8], max_current: g[9], kpt: g[10],
                kdt: g[11], kft: more[0], can_rate: more[1], board_type: b[2],
                max_home_acc: more[2], home_limit_vel: more[3], home_offset_vel: more[4],
                jam_time: more[5], pwm_saturation_time: more[6], pwm_duty_limit: b[3],
                pwm_duty_jam: b[4], max_input_difference: more[7], max_error: more[8],
                max_encoder_error: g[0] ^ g[1],
            };
            // In any order: the halves of a 32-bit value may come in either.
            let mut back = BoardParams::default();
            for f in ParamFrame::ALL.iter().rev() {
                back.apply(*f, &p.encode(*f));
            }
            prop_assert_eq!(back, p);
        }
    }
}
