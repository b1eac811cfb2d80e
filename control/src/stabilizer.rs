//! The walk's stabilizer, pure: from the measured centre of mass (the model's FK of the measured
//! joints, turned by the IMU's tilt, anchored at the standing foot) its divergent component of
//! motion (DCM, ξ = c + ċ/ω: the point the linear inverted pendulum falls away from), against the
//! plan's; a desired ZMP moved by that error (`p_d = p_ref + k·(ξ − ξ_ref)`, the DCM feedback of
//! Englsberger and of Kajita et al. 2010); and each loaded foot's ankle turned until its centre of
//! pressure (from its FT sensor, in the sole's own frame) is where `p_d` wants it — the foot
//! damping control of Kajita et al. 2010, for position-controlled joints. The ankle offsets
//! return to zero by themselves, and fast while a foot is in the air (it lands flat). With both
//! feet down, the feet's heights move until their loads split as the desired ZMP needs (their
//! foot force difference control): without it the load moved late and then all at once, and the
//! simulated robot rolled off a sole's edge within a few steps.

use serde::{Deserialize, Serialize};

use crate::filter::LowPass;

/// How far from the sole's middle a desired centre of pressure may be, m (inside its edges).
pub const SOLE_REACH: (f64, f64) = (0.08, 0.04);

/// The stabilizer's settings (`[walk.stabilizer]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilizerSettings {
    /// Feedback on at all (off: the pattern alone, open loop).
    pub enabled: bool,
    /// ZMP shift per metre of DCM error (k in `p_d = p_ref + k·(ξ − ξ_ref)`).
    pub dcm_gain: f64,
    /// Largest ZMP shift, m.
    pub dcm_limit: f64,
    /// Cut-off of the measured COM velocity's low-pass, Hz.
    pub velocity_cutoff_hz: f64,
    /// Ankle rate per metre of centre-of-pressure error, rad/s/m.
    pub ankle_gain: f64,
    /// Time constant of an ankle offset's return to zero, s.
    pub ankle_return_s: f64,
    /// Largest ankle offset, rad.
    pub ankle_limit: f64,
    /// Stance hip roll per radian of measured pelvis roll (the hip's sag under the body's
    /// weight rolls the pelvis toward the swing side; this turns it back). 0 by default: alone
    /// it kept the simulated walks up no better than open loop (issue 16's note).
    pub hip_roll_gain: f64,
    /// Its integral gain, 1/s.
    pub hip_roll_integral: f64,
    /// Largest hip roll offset, rad.
    pub hip_roll_limit: f64,
    /// Foot force difference control in double support: the feet's height difference changes by
    /// this per newton of error in the difference of their loads, m/s/N (Kajita et al. 2010).
    pub force_gain: f64,
    /// Its return to zero, s.
    pub force_return_s: f64,
    /// Largest height difference, m.
    pub force_limit: f64,
    /// Each standing foot's heading as measured (the IMU's heading and the measured legs)
    /// replaces the plan's in the legs' IK with this time constant, s: a foot that slipped round
    /// is left where it is, and the pelvis and the next footstep keep the plan's heading.
    pub foot_yaw_s: f64,
}

impl Default for StabilizerSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            dcm_gain: 2.0,
            dcm_limit: 0.05,
            velocity_cutoff_hz: 5.0,
            ankle_gain: 8.0,
            ankle_return_s: 0.5,
            ankle_limit: 0.15,
            hip_roll_gain: 0.0,
            hip_roll_integral: 0.0,
            hip_roll_limit: 0.1,
            force_gain: 0.0005,
            force_return_s: 0.5,
            force_limit: 0.02,
            foot_yaw_s: 0.05,
        }
    }
}

impl StabilizerSettings {
    /// Checks the settings; the error names the key.
    pub fn validate(&self) -> Result<(), hubo_model::SettingError> {
        let check = hubo_model::SettingError::check_range;
        check(
            "walk.stabilizer.dcm_gain",
            self.dcm_gain,
            0.0,
            10.0,
            "must be 0-10",
        )?;
        check(
            "walk.stabilizer.dcm_limit",
            self.dcm_limit,
            0.0,
            0.1,
            "must be 0-0.1 m",
        )?;
        check(
            "walk.stabilizer.velocity_cutoff_hz",
            self.velocity_cutoff_hz,
            0.5,
            50.0,
            "must be 0.5-50 Hz",
        )?;
        check(
            "walk.stabilizer.ankle_gain",
            self.ankle_gain,
            0.0,
            100.0,
            "must be 0-100 rad/s/m",
        )?;
        check(
            "walk.stabilizer.ankle_return_s",
            self.ankle_return_s,
            0.05,
            100.0,
            "must be 0.05-100 s",
        )?;
        check(
            "walk.stabilizer.ankle_limit",
            self.ankle_limit,
            0.0,
            0.3,
            "must be 0-0.3 rad",
        )?;
        check(
            "walk.stabilizer.hip_roll_gain",
            self.hip_roll_gain,
            0.0,
            10.0,
            "must be 0-10",
        )?;
        check(
            "walk.stabilizer.hip_roll_integral",
            self.hip_roll_integral,
            0.0,
            50.0,
            "must be 0-50 1/s",
        )?;
        check(
            "walk.stabilizer.hip_roll_limit",
            self.hip_roll_limit,
            0.0,
            0.3,
            "must be 0-0.3 rad",
        )?;
        check(
            "walk.stabilizer.force_gain",
            self.force_gain,
            0.0,
            0.01,
            "must be 0-0.01 m/s/N",
        )?;
        check(
            "walk.stabilizer.force_return_s",
            self.force_return_s,
            0.05,
            100.0,
            "must be 0.05-100 s",
        )?;
        check(
            "walk.stabilizer.force_limit",
            self.force_limit,
            0.0,
            0.05,
            "must be 0-0.05 m",
        )?;
        check(
            "walk.stabilizer.foot_yaw_s",
            self.foot_yaw_s,
            0.01,
            10.0,
            "must be 0.01-10 s",
        )
    }
}

/// A foot as the stabilizer sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Foot {
    /// Its planned sole centre in the walk frame (x, y), m, and heading, rad.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub yaw: f64,
    /// Its centre of pressure in its sole's frame (x, y), m, if it carries load.
    pub cop: Option<[f64; 2]>,
    /// In the air by the plan.
    pub swinging: bool,
    /// Stands alone by the plan.
    pub alone: bool,
}

/// One cycle's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time since the last sample, s.
    pub dt: f64,
    /// The pendulum's ω = √(g/h), 1/s.
    pub omega: f64,
    /// The pelvis's measured roll, rad, if known.
    pub roll: Option<f64>,
    /// The plan's ZMP and DCM now (walk frame x, y), m.
    pub zmp_ref: [f64; 2],
    /// See `zmp_ref`.
    pub dcm_ref: [f64; 2],
    /// The measured COM (walk frame x, y), m, if known; `anchor_changed` when it is measured
    /// from another foot than last cycle (its velocity is not differenced across the change).
    pub com: Option<[f64; 2]>,
    /// See `com`.
    pub anchor_changed: bool,
    /// Right, left.
    pub feet: [Foot; 2],
    /// The feet's measured vertical loads (right, left), N.
    pub loads: [f64; 2],
}

/// What the stabilizer did this cycle (for the state frame and traces).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Report {
    /// The DCM error (walk frame x, y), m.
    pub dcm_error: [f64; 2],
    /// The desired ZMP (walk frame x, y), m.
    pub zmp_desired: [f64; 2],
    /// The measured COM and its filtered velocity (walk frame x, y), m and m/s.
    pub com: [f64; 2],
    /// See `com`.
    pub com_velocity: [f64; 2],
}

/// See the module docs.
#[derive(Debug, Clone)]
pub struct Stabilizer {
    settings: StabilizerSettings,
    velocity: LowPass<2>,
    last_com: Option<[f64; 2]>,
    /// Per foot (right, left), the ankle's (roll, pitch) offset, rad.
    ankle: [[f64; 2]; 2],
    /// Per leg, the hip roll's integral part, rad.
    hip_integral: [f64; 2],
    /// Per leg, the hip roll offset, rad.
    hip: [f64; 2],
    /// The right foot's height above the left's, beyond the plan, m (each gets half).
    height_difference: f64,
    report: Report,
}

impl Stabilizer {
    /// At rest, no offsets.
    pub fn new(settings: StabilizerSettings) -> Self {
        Self {
            settings,
            velocity: LowPass::new(settings.velocity_cutoff_hz),
            last_com: None,
            ankle: [[0.0; 2]; 2],
            hip_integral: [0.0; 2],
            hip: [0.0; 2],
            height_difference: 0.0,
            report: Report::default(),
        }
    }

    /// Each leg's (right, left) hip roll offset, rad, from the last update.
    pub fn hip_roll(&self) -> [f64; 2] {
        self.hip
    }

    /// Each foot's (right, left) height offset, m, from the last update.
    pub fn foot_height(&self) -> [f64; 2] {
        [self.height_difference / 2.0, -self.height_difference / 2.0]
    }

    /// Back to rest (a new walk).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    /// What it did last.
    pub fn report(&self) -> &Report {
        &self.report
    }

    /// One cycle: returns each foot's (right, left) ankle (roll, pitch) offset, rad, to add to
    /// the IK's.
    pub fn update(&mut self, s: &Sample) -> [[f64; 2]; 2] {
        let st = self.settings;
        let dt = if s.dt.is_finite() && s.dt > 0.0 {
            s.dt
        } else {
            return self.ankle;
        };
        // The measured DCM against the plan's: a desired ZMP that pushes it back.
        let mut shift = [0.0; 2];
        if let Some(c) = s.com {
            let raw = match self.last_com {
                Some(l) if !s.anchor_changed => [(c[0] - l[0]) / dt, (c[1] - l[1]) / dt],
                _ => [f64::NAN; 2], // held by the filter
            };
            let v = *self.velocity.update(&raw, dt);
            self.last_com = Some(c);
            self.report.com = c;
            self.report.com_velocity = v;
            for k in 0..2 {
                let e = c[k] + v[k] / s.omega - s.dcm_ref[k];
                self.report.dcm_error[k] = e;
                shift[k] = (st.dcm_gain * e).clamp(-st.dcm_limit, st.dcm_limit);
            }
        } else {
            self.last_com = None;
        }
        let want = [s.zmp_ref[0] + shift[0], s.zmp_ref[1] + shift[1]];
        self.report.zmp_desired = want;
        for (foot, a) in s.feet.iter().zip(self.ankle.iter_mut()) {
            // Where this sole's centre of pressure should be, in its own frame: the desired ZMP
            // when it stands alone; its middle moved by the correction when both feet share.
            let (dx, dy) = if foot.alone {
                (want[0] - foot.x, want[1] - foot.y)
            } else {
                (shift[0], shift[1])
            };
            let (sn, cs) = foot.yaw.sin_cos();
            let d = [
                (cs * dx + sn * dy).clamp(-SOLE_REACH.0, SOLE_REACH.0),
                (-sn * dx + cs * dy).clamp(-SOLE_REACH.1, SOLE_REACH.1),
            ];
            // Roll lifts the sole's left edge, pitch lowers its toe (the joints' senses): a
            // centre of pressure left of where it should be turns the roll up until the sole
            // presses less there.
            let (rate, back) = match (foot.cop, foot.swinging) {
                (Some(c), false) => (
                    [
                        st.ankle_gain * (c[1] - d[1]),
                        -st.ankle_gain * (c[0] - d[0]),
                    ],
                    st.ankle_return_s,
                ),
                // In the air, or unloaded: back to the IK's angles, fast, to land flat.
                _ => ([0.0; 2], 0.1),
            };
            for k in 0..2 {
                a[k] += (rate[k] - a[k] / back) * dt;
                a[k] = a[k].clamp(-st.ankle_limit, st.ankle_limit);
            }
        }
        // Both feet down: the load split the desired ZMP needs (where it falls between the soles),
        // and the feet's heights moved until their loads split so.
        let both =
            !s.feet[0].alone && !s.feet[1].alone && !s.feet[0].swinging && !s.feet[1].swinging;
        let total = s.loads[0] + s.loads[1];
        let rate = if both && total > 100.0 {
            let (r, l) = (&s.feet[0], &s.feet[1]);
            let (ax, ay) = (r.x - l.x, r.y - l.y);
            let share = (((want[0] - l.x) * ax + (want[1] - l.y) * ay) / (ax * ax + ay * ay))
                .clamp(0.0, 1.0);
            let wanted = (2.0 * share - 1.0) * total;
            st.force_gain * ((s.loads[0] - s.loads[1]) - wanted)
        } else {
            0.0
        };
        self.height_difference += (rate - self.height_difference / st.force_return_s) * dt;
        self.height_difference = self
            .height_difference
            .clamp(-st.force_limit, st.force_limit);
        // The standing leg's hip roll against the pelvis's roll (PI); a leg in the air or sharing
        // the load lets its offset go.
        for (k, foot) in s.feet.iter().enumerate() {
            match (foot.alone, s.roll) {
                (true, Some(roll)) => {
                    let lim = st.hip_roll_limit;
                    self.hip_integral[k] =
                        (self.hip_integral[k] + st.hip_roll_integral * roll * dt).clamp(-lim, lim);
                    self.hip[k] = (st.hip_roll_gain * roll + self.hip_integral[k]).clamp(-lim, lim);
                }
                _ => {
                    let decay = (-dt / 0.2).exp();
                    self.hip_integral[k] *= decay;
                    self.hip[k] *= decay;
                }
            }
        }
        self.ankle
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing(cop: [f64; 2]) -> Sample {
        let foot = |y: f64, cop| Foot {
            x: 0.0,
            y,
            yaw: 0.0,
            cop: Some(cop),
            swinging: false,
            alone: false,
        };
        Sample {
            dt: 0.01,
            omega: 3.5,
            roll: Some(0.0),
            zmp_ref: [0.0; 2],
            dcm_ref: [0.0; 2],
            com: Some([0.0; 2]),
            anchor_changed: false,
            feet: [foot(-0.09, cop), foot(0.09, cop)],
            loads: [400.0, 400.0],
        }
    }

    #[test]
    fn a_sole_pressed_at_its_toe_lifts_it_and_the_offset_stays_bounded() {
        let mut s = Stabilizer::new(StabilizerSettings::default());
        let mut a = [[0.0; 2]; 2];
        for _ in 0..1000 {
            a = s.update(&standing([0.03, -0.01]));
        }
        // Toe: pitch offset negative (toe up); right edge (−y): roll offset negative.
        assert!(a[0][1] < 0.0 && a[0][0] < 0.0, "{a:?}");
        // Settled where return balances rate: gain·error·return.
        let settled = -8.0 * 0.03 * 0.5;
        assert!((a[0][1] - settled).abs() < 1e-3, "{a:?}");
    }

    #[test]
    fn a_dcm_ahead_of_the_plan_moves_the_desired_zmp_ahead() {
        let mut s = Stabilizer::new(StabilizerSettings::default());
        let mut sample = standing([0.0, 0.0]);
        sample.com = Some([0.01, 0.0]);
        for _ in 0..100 {
            s.update(&sample);
        }
        let r = s.report();
        assert!((r.dcm_error[0] - 0.01).abs() < 1e-9, "{r:?}");
        assert!((r.zmp_desired[0] - 0.02).abs() < 1e-9, "{r:?}");
        // Both feet share: each sole's CoP is wanted 2 cm ahead of its middle; at their middle the
        // ankles turn the toes down (pitch up) to press there.
        let a = s.update(&sample);
        assert!(a[0][1] > 0.0 && a[1][1] > 0.0, "{a:?}");
    }

    #[test]
    fn a_foot_in_the_air_returns_to_the_ik_fast() {
        let mut s = Stabilizer::new(StabilizerSettings::default());
        for _ in 0..200 {
            s.update(&standing([0.03, 0.0]));
        }
        let mut air = standing([0.03, 0.0]);
        air.feet[0].swinging = true;
        air.feet[0].cop = None;
        let mut a = [[0.0; 2]; 2];
        for _ in 0..50 {
            a = s.update(&air);
        }
        assert!(a[0][1].abs() < 0.01 * 0.12, "{a:?}");
        assert!(a[1][1] < -0.05, "the standing foot keeps its offset: {a:?}");
    }
}
