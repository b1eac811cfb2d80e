//! Board integers ↔ SI units: joint angles from pulley, harmonic-drive and encoder ratios, the
//! DRC neck's 12-bit positions, finger currents, and the sensors' fixed-point values (protocol
//! reference §1.5–1.6). Pure.

use std::f64::consts::{PI, TAU};

use super::codec::FINGER_CURRENT_MAX;
use super::frame::MAX_SIGN_MAGNITUDE_24;

/// A joint's drive train: encoder counts per joint radian = driven/drive · harmonic · encoder / 2π.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointScale {
    /// Drive pulley teeth.
    pub drive: f64,
    /// Driven pulley teeth.
    pub driven: f64,
    /// Harmonic drive ratio.
    pub harmonic: f64,
    /// Encoder counts per motor revolution.
    pub encoder: f64,
}

/// A value with no encoding on the wire.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{what} {value} is outside what the board takes ({lower} to {upper})")]
pub struct ScaleError {
    /// What was converted.
    pub what: &'static str,
    /// The value.
    pub value: f64,
    /// Lowest encodable value.
    pub lower: f64,
    /// Highest encodable value.
    pub upper: f64,
}

impl JointScale {
    /// Encoder counts per joint radian.
    pub fn counts_per_rad(&self) -> f64 {
        self.driven / self.drive * self.harmonic * self.encoder / TAU
    }

    /// A reference angle as the counts a board takes (24-bit sign-magnitude, so ±8388607), to
    /// the nearest count. Hubo-ACH truncated toward zero; rounding keeps round trips within half
    /// a count.
    pub fn to_counts(&self, rad: f64) -> Result<i32, ScaleError> {
        let c = (rad * self.counts_per_rad()).round();
        let max = f64::from(MAX_SIGN_MAGNITUDE_24);
        if c.is_finite() && c.abs() <= max {
            Ok(c as i32)
        } else {
            let limit = max / self.counts_per_rad();
            Err(ScaleError {
                what: "reference angle (rad)",
                value: rad,
                lower: -limit,
                upper: limit,
            })
        }
    }

    /// Counts as a joint angle, rad.
    pub fn to_rad(&self, counts: i32) -> f64 {
        f64::from(counts) / self.counts_per_rad()
    }
}

/// Steps of the DRC neck's 12-bit position over [−π, π].
const NECK_STEPS: f64 = 4095.0;

/// A DRC neck angle (−π…π) as its 12-bit reference.
pub fn neck_to_raw(rad: f64) -> Result<u16, ScaleError> {
    if rad.is_finite() && (-PI..=PI).contains(&rad) {
        Ok(((rad + PI) / TAU * NECK_STEPS).round() as u16)
    } else {
        Err(ScaleError {
            what: "neck angle (rad)",
            value: rad,
            lower: -PI,
            upper: PI,
        })
    }
}

/// A DRC neck 12-bit value as an angle. Hubo-ACH scaled references by 4095 and encoders by
/// 4096; one scale both ways is the evident intent (they differ by 0.02 %).
pub fn neck_to_rad(raw: u16) -> f64 {
    f64::from(raw) / NECK_STEPS * TAU - PI
}

/// A DRC finger current command, A, as the board's 10 mA steps, saturated at ±0.1 A as
/// Hubo-ACH's `HUBO_FINGER_SAT_VALUE` does (not finite: an error).
pub fn finger_current_to_raw(amps: f64) -> Result<i16, ScaleError> {
    let max = f64::from(FINGER_CURRENT_MAX);
    if !amps.is_finite() {
        return Err(ScaleError {
            what: "finger current (A)",
            value: amps,
            lower: -max * 0.01,
            upper: max * 0.01,
        });
    }
    Ok((amps / 0.01).round().clamp(-max, max) as i16)
}

/// A Hubo+ finger duty (−1…1 = full reverse…full forward) as the board's percent, saturated at
/// ±100 % as Hubo-ACH's `getFingerInt` clamps it (not finite: an error).
pub fn finger_duty_to_raw(duty: f64) -> Result<i8, ScaleError> {
    if !duty.is_finite() {
        return Err(ScaleError {
            what: "finger duty",
            value: duty,
            lower: -1.0,
            upper: 1.0,
        });
    }
    Ok((duty.clamp(-1.0, 1.0) * 100.0).round() as i8)
}

/// A Hubo+ finger duty in percent as a fraction (−1…1).
pub fn finger_duty_to_fraction(raw: i8) -> f64 {
    f64::from(raw) / 100.0
}

/// Finger current steps as amps.
pub fn finger_current_to_amps(raw: i16) -> f64 {
    f64::from(raw) * 0.01
}

/// An FT reply in SI: (Mx N·m, My N·m, Fz N).
pub fn ft_si(mx: i16, my: i16, fz: i16) -> [f64; 3] {
    [
        f64::from(mx) / 100.0,
        f64::from(my) / 100.0,
        f64::from(fz) / 10.0,
    ]
}

/// SI FT values as a reply's integers (for the virtual boards), saturating at the i16 range.
pub fn ft_raw(mx: f64, my: f64, fz: f64) -> [i16; 3] {
    [sat16(mx * 100.0), sat16(my * 100.0), sat16(fz * 10.0)]
}

/// A foot tilt reply in radians: (ax, ay, az).
pub fn tilt_si(ax: i16, ay: i16, az: i16) -> [f64; 3] {
    [
        (f64::from(ax) / 100.0).to_radians(),
        (f64::from(ay) / 100.0).to_radians(),
        (f64::from(az) / 750.0).to_radians(),
    ]
}

/// Foot tilt angles, rad, as a reply's integers (for the virtual boards).
pub fn tilt_raw(ax: f64, ay: f64, az: f64) -> [i16; 3] {
    [
        sat16(ax.to_degrees() * 100.0),
        sat16(ay.to_degrees() * 100.0),
        sat16(az.to_degrees() * 750.0),
    ]
}

/// An IMU reply: tilt angles ax, ay (rad) and rates wx, wy (rad/s).
pub fn imu_si(ax: i16, ay: i16, wx: i16, wy: i16) -> [f64; 4] {
    [ax, ay, wx, wy].map(|v| (f64::from(v) / 100.0).to_radians())
}

/// SI IMU values as a reply's integers (for the virtual boards).
pub fn imu_raw(ax: f64, ay: f64, wx: f64, wy: f64) -> [i16; 4] {
    [ax, ay, wx, wy].map(|v| sat16(v.to_degrees() * 100.0))
}

/// The power board's reply: volts, amps, watts.
pub fn power_si(volts: i16, amps: i16, watts: i16) -> [f64; 3] {
    [
        f64::from(volts) / 100.0,
        f64::from(amps) / 100.0,
        f64::from(watts) / 10.0,
    ]
}

/// A current reply's value as amps, by the board's channel count.
pub fn current_si(channels: u8, raw: u16) -> f64 {
    f64::from(raw)
        / match channels {
            1 | 2 => 100.0,
            3 => 250.0,
            _ => 1000.0,
        }
}

fn sat16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The DRC-Hubo's distinct drive trains (protocol reference §2).
    const TRAINS: [JointScale; 5] = [
        JointScale {
            drive: 10.0,
            driven: 25.0,
            harmonic: 100.0,
            encoder: 4000.0,
        }, // hip yaw, ankle pitch
        JointScale {
            drive: 324.0,
            driven: 1024.0,
            harmonic: 160.0,
            encoder: 4000.0,
        }, // hip roll
        JointScale {
            drive: 13.0,
            driven: 25.0,
            harmonic: 160.0,
            encoder: 4000.0,
        }, // DRC knee
        JointScale {
            drive: 1.0,
            driven: 1.0,
            harmonic: 100.0,
            encoder: 4000.0,
        }, // shoulder roll
        JointScale {
            drive: 1.0,
            driven: 2.0,
            harmonic: 100.0,
            encoder: 128.0,
        }, // DRC wrist roll
    ];

    #[test]
    fn counts_per_rad_match_the_published_table() {
        assert!((TRAINS[0].counts_per_rad() - 159154.9).abs() < 0.1);
        assert!((TRAINS[1].counts_per_rad() - 321925.3).abs() < 0.1);
        assert!((TRAINS[2].counts_per_rad() - 195883.0).abs() < 0.1);
        assert!((TRAINS[4].counts_per_rad() - 4074.4).abs() < 0.1);
    }

    #[test]
    fn angles_too_big_for_24_bits_or_not_finite_are_refused() {
        let s = TRAINS[1]; // 321925 counts/rad: ±26 rad fit
        assert!(s.to_counts(26.0).is_ok());
        let e = s.to_counts(27.0).unwrap_err();
        assert!((e.upper - 26.06).abs() < 0.01, "{e}");
        assert!(s.to_counts(f64::NAN).is_err() && s.to_counts(f64::INFINITY).is_err());
        assert!(neck_to_raw(3.2).is_err() && neck_to_raw(f64::NAN).is_err());
        assert!(finger_current_to_raw(f64::NAN).is_err());
        assert_eq!(finger_current_to_raw(5.0), Ok(10));
        assert_eq!(finger_current_to_raw(-0.034), Ok(-3));
        assert!(finger_duty_to_raw(f64::INFINITY).is_err());
        assert_eq!(finger_duty_to_raw(0.456), Ok(46));
        assert_eq!(finger_duty_to_raw(-3.0), Ok(-100));
        assert_eq!(finger_duty_to_fraction(-25), -0.25);
    }

    proptest! {
        #[test]
        fn joint_angles_round_trip_within_one_count(train in 0usize..5, rad in -3.5f64..3.5) {
            let s = TRAINS[train];
            let back = s.to_rad(s.to_counts(rad).unwrap());
            prop_assert!((back - rad).abs() <= 1.0 / s.counts_per_rad());
        }

        #[test]
        fn neck_angles_round_trip_within_one_step(rad in -PI..PI) {
            prop_assert!((neck_to_rad(neck_to_raw(rad).unwrap()) - rad).abs() <= TAU / NECK_STEPS);
        }

        #[test]
        fn imu_and_ft_values_round_trip_within_one_step(a in -80.0f64..80.0, b in -300.0f64..300.0) {
            let r = imu_raw(a.to_radians() / 10.0, -a.to_radians() / 10.0, b.to_radians(), -b.to_radians());
            let si = imu_si(r[0], r[1], r[2], r[3]);
            prop_assert!((si[0] - a.to_radians() / 10.0).abs() <= 0.01f64.to_radians());
            prop_assert!((si[2] - b.to_radians()).abs() <= 0.01f64.to_radians());
            let f = ft_raw(a, -a, b * 10.0);
            let si = ft_si(f[0], f[1], f[2]);
            prop_assert!((si[0] - a).abs() <= 0.01 && (si[2] - b * 10.0).abs() <= 0.1);
        }
    }
}
