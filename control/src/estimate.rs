//! What the controllers read instead of the raw measurement: joint velocity from filtered
//! position differences, low-passed FT wrenches, the pelvis attitude from the IMU (a
//! complementary filter: the gyro's rate at high frequency, the accelerometer's gravity at low),
//! each foot's centre of pressure and the ZMP of the feet from their FT sensors, and the support
//! phase (which feet carry load, with hysteresis).
//!
//! Frames: the *level frame* has its origin at the pelvis and the orientation of the world as far
//! as the IMU can tell (z up along gravity; its yaw is the gyro's integral, so it drifts). Foot
//! centres of pressure and the ZMP are in it, z included (the soles' height below the pelvis).
//! The simulator's true base pose is never read here: it is for tests, not for control.

use hubo_ipc::wire::{EstimateState, FtState, ImuState, NUM_SLOTS};
use hubo_model::{Robot, SettingError};
use hubo_stability::zmp::cop_from_ft;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::filter::LowPass;

/// FT slots of the feet (right, left), in `hubo_ipc::wire::FT_NAMES` order.
const FOOT_FT: [usize; 2] = [2, 3];
/// The model links that are the feet's FT sensor frames (right, left).
const FOOT_SENSOR_LINKS: [&str; 2] = ["r_ankle_ft", "l_ankle_ft"];
/// The feet's sole pads (right, left).
const FOOT_PADS: [&str; 2] = ["r_foot_pad", "l_foot_pad"];
/// The sole below a foot's FT sensor, m (DRC-Hubo and Hubo2+: thesis Table 6.6).
const SOLE_BELOW_SENSOR: f64 = 0.14;
/// The pelvis IMU's slot in the state's `imu` array.
pub const PELVIS_IMU: usize = 2;

/// A centre of pressure (sensor frame, x forward) moved onto the sole of half extents `half`, if
/// known.
pub fn on_sole(c: Vector3<f64>, half: Option<[f64; 2]>) -> Vector3<f64> {
    match half {
        Some([hx, hy]) => Vector3::new(c.x.clamp(-hx, hx), c.y.clamp(-hy, hy), c.z),
        None => c,
    }
}

/// What the pelvis IMU's `accel` field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuKind {
    /// Proper acceleration, m/s² (the simulator; an accelerometer).
    Accelerometer,
    /// Roll and pitch angles, rad, in `accel[0..2]` (Hubo's IMU board, as the CAN driver keeps it).
    Tilt,
}

/// The estimator's settings (hubod's config `[estimate]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Joint velocity: cut-off of the low-pass on Δposition/Δt, Hz.
    pub velocity_cutoff_hz: f64,
    /// FT forces and torques: cut-off, Hz.
    pub ft_cutoff_hz: f64,
    /// IMU accelerations and rates (the pelvis IMU and the foot tilt sensors): cut-off, Hz. The
    /// attitude filter reads the raw IMU (its gyro integral needs no low-pass).
    pub imu_cutoff_hz: f64,
    /// Attitude: below this frequency the accelerometer's gravity corrects the gyro's integral,
    /// Hz (the complementary filter's crossover). 0.1: a walk's sway (about 1 m/s² sideways at
    /// 0.5 Hz) tilts the measured gravity by 0.1 rad; walking, the roll estimate was off by 0.034
    /// rad on average at 0.5 Hz and by 0.009 at 0.1 Hz (issue 16's note).
    pub attitude_crossover_hz: f64,
    /// The accelerometer corrects only while its magnitude is within this fraction of g (not
    /// during an impact or a push).
    pub accel_tolerance: f64,
    /// A foot enters contact above this vertical load, N.
    pub contact_on_n: f64,
    /// ... and leaves it below this one, N (hysteresis: no chatter at touch-down).
    pub contact_off_n: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            velocity_cutoff_hz: 20.0,
            ft_cutoff_hz: 15.0,
            imu_cutoff_hz: 20.0,
            attitude_crossover_hz: 0.1,
            accel_tolerance: 0.1,
            contact_on_n: 40.0,
            contact_off_n: 20.0,
        }
    }
}

impl EstimatorSettings {
    /// Every field in its range; the error names the key (`estimate.<field>`), value and limit.
    pub fn validate(&self) -> Result<(), SettingError> {
        let rates = [
            ("estimate.velocity_cutoff_hz", self.velocity_cutoff_hz),
            ("estimate.ft_cutoff_hz", self.ft_cutoff_hz),
            ("estimate.imu_cutoff_hz", self.imu_cutoff_hz),
            ("estimate.attitude_crossover_hz", self.attitude_crossover_hz),
        ];
        for (key, v) in rates {
            if !(v > 0.0 && v <= 1000.0) {
                return Err(SettingError::new(
                    key,
                    v,
                    "must be above 0 and at most 1000 Hz",
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.accel_tolerance) {
            return Err(SettingError::new(
                "estimate.accel_tolerance",
                self.accel_tolerance,
                "must be between 0 and 1 (a fraction of g)",
            ));
        }
        if !(self.contact_off_n >= 0.0 && self.contact_off_n.is_finite()) {
            return Err(SettingError::new(
                "estimate.contact_off_n",
                self.contact_off_n,
                "must be a load of 0 N or more",
            ));
        }
        if !(self.contact_on_n > self.contact_off_n && self.contact_on_n.is_finite()) {
            return Err(SettingError::new(
                "estimate.contact_on_n",
                self.contact_on_n,
                "must be above estimate.contact_off_n (the hysteresis)",
            ));
        }
        Ok(())
    }
}

/// Which feet carry the robot (as `hubo_ipc::wire::support` numbers them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Support {
    /// Neither (lifted, fallen, or no foot FT).
    #[default]
    None = hubo_ipc::wire::support::NONE,
    /// The right foot alone.
    Right = hubo_ipc::wire::support::RIGHT,
    /// The left foot alone.
    Left = hubo_ipc::wire::support::LEFT,
    /// Both.
    Double = hubo_ipc::wire::support::DOUBLE,
}

/// One cycle's estimate. See the module docs for the frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Joint velocities, rad/s.
    pub velocity: [f64; NUM_SLOTS],
    /// Low-passed FT wrenches in their sensors' frames (`available` as measured).
    pub ft: [FtState; 4],
    /// Low-passed IMUs (`available` as measured), in the state frame's order.
    pub imu: [ImuState; 3],
    /// The pelvis in the level frame's orientation; identity while `attitude_known` is false.
    pub attitude: UnitQuaternion<f64>,
    /// The IMU has reported: `attitude` means something.
    pub attitude_known: bool,
    /// Vertical load per foot (right, left), N.
    pub foot_load: [f64; 2],
    /// Per foot (right, left), its centre of pressure in the level frame, while it carries load.
    pub foot_cop: [Option<Vector3<f64>>; 2],
    /// The ZMP of the feet in the level frame (their CoPs weighted by load), while one does.
    pub zmp: Option<Vector3<f64>>,
    /// Which feet carry the robot.
    pub support: Support,
}

impl Estimate {
    /// As the state frame carries it.
    pub fn to_wire(&self) -> EstimateState {
        let q = self.attitude.quaternion();
        let mut w = EstimateState {
            attitude_known: u32::from(self.attitude_known),
            support: self.support as u32,
            attitude: [q.i, q.j, q.k, q.w],
            foot_load: self.foot_load,
            velocity: self.velocity,
            ft: self.ft,
            imu: self.imu,
            ..EstimateState::default()
        };
        for (k, c) in self.foot_cop.iter().enumerate() {
            if let Some(c) = c {
                w.cop_valid |= 1 << k;
                w.foot_cop[k] = (*c).into();
            }
        }
        if let Some(z) = self.zmp {
            w.zmp_valid = 1;
            w.zmp = z.into();
        }
        w
    }
}

impl Default for Estimate {
    fn default() -> Self {
        Self {
            velocity: [0.0; NUM_SLOTS],
            ft: [FtState::default(); 4],
            imu: [ImuState::default(); 3],
            attitude: UnitQuaternion::identity(),
            attitude_known: false,
            foot_load: [0.0; 2],
            foot_cop: [None; 2],
            zmp: None,
            support: Support::None,
        }
    }
}

/// A sensor's two 3-vectors (force and torque, acceleration and rate) low-passed together; a
/// sensor that is not there restarts its filter and reads zero.
fn low_pass_pair(
    filter: &mut LowPass<6>,
    available: u32,
    a: [f64; 3],
    b: [f64; 3],
    dt: f64,
) -> ([f64; 3], [f64; 3]) {
    if available == 0 {
        filter.reset();
        return ([0.0; 3], [0.0; 3]);
    }
    let y = filter.update(&[a[0], a[1], a[2], b[0], b[1], b[2]], dt);
    ([y[0], y[1], y[2]], [y[3], y[4], y[5]])
}

/// The state estimator. Built once (it allocates the FK's buffer then); [`Estimator::update`]
/// allocates nothing.
pub struct Estimator {
    robot: Robot,
    settings: EstimatorSettings,
    imu_kind: ImuKind,
    /// The feet's FT sensor links, if the model has them.
    foot_sensors: [Option<usize>; 2],
    /// Each sole pad's half length and width, m, if the model has them.
    soles: [Option<[f64; 2]>; 2],
    poses: Vec<Isometry3<f64>>,
    last_position: Option<[f64; NUM_SLOTS]>,
    velocity: LowPass<NUM_SLOTS>,
    ft: [LowPass<6>; 4],
    imu: [LowPass<6>; 3],
    estimate: Estimate,
}

impl Estimator {
    /// An estimator for `robot` (its FK places the feet), reading an IMU of `imu_kind`.
    pub fn new(
        robot: &Robot,
        settings: EstimatorSettings,
        imu_kind: ImuKind,
    ) -> Result<Self, SettingError> {
        settings.validate()?;
        Ok(Self {
            foot_sensors: FOOT_SENSOR_LINKS.map(|l| robot.link(l)),
            soles: FOOT_PADS.map(|l| robot.box_half_extents(l)),
            poses: vec![Isometry3::identity(); robot.links.len()],
            robot: robot.clone(),
            settings,
            imu_kind,
            last_position: None,
            velocity: LowPass::new(settings.velocity_cutoff_hz),
            ft: [LowPass::new(settings.ft_cutoff_hz); 4],
            imu: [LowPass::new(settings.imu_cutoff_hz); 3],
            estimate: Estimate::default(),
        })
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// One cycle: the measured joint positions, FT sensors and IMUs (the state frame's order:
    /// the pelvis IMU is [`PELVIS_IMU`]), `dt` s after the previous call. Allocation-free;
    /// non-finite inputs are skipped (the estimate holds).
    pub fn update(
        &mut self,
        position: &[f64; NUM_SLOTS],
        ft: &[FtState; 4],
        imus: &[ImuState; 3],
        dt: f64,
    ) -> &Estimate {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 1e-3 };
        self.joint_velocity(position, dt);
        for (k, (raw, filter)) in ft.iter().zip(self.ft.iter_mut()).enumerate() {
            let out = &mut self.estimate.ft[k];
            out.available = raw.available;
            (out.force, out.torque) =
                low_pass_pair(filter, raw.available, raw.force, raw.torque, dt);
        }
        for (k, (raw, filter)) in imus.iter().zip(self.imu.iter_mut()).enumerate() {
            let out = &mut self.estimate.imu[k];
            out.available = raw.available;
            (out.accel, out.gyro) = low_pass_pair(filter, raw.available, raw.accel, raw.gyro, dt);
        }
        self.attitude(&imus[PELVIS_IMU], dt);
        self.feet(position);
        &self.estimate
    }

    fn joint_velocity(&mut self, position: &[f64; NUM_SLOTS], dt: f64) {
        let mut raw = [0.0; NUM_SLOTS];
        if let Some(last) = &mut self.last_position {
            for s in 0..NUM_SLOTS {
                if position[s].is_finite() {
                    raw[s] = (position[s] - last[s]) / dt;
                    last[s] = position[s];
                } else {
                    raw[s] = f64::NAN; // skipped by the filter: the velocity holds
                }
            }
        } else {
            self.last_position = Some(position.map(|p| if p.is_finite() { p } else { 0.0 }));
        }
        self.estimate.velocity = *self.velocity.update(&raw, dt);
    }

    fn attitude(&mut self, imu: &ImuState, dt: f64) {
        let a = Vector3::from(imu.accel);
        let w = Vector3::from(imu.gyro);
        if imu.available == 0 || !a.iter().chain(w.iter()).all(|v| v.is_finite()) {
            return; // held: no (or a bad) reading
        }
        let e = &mut self.estimate;
        match self.imu_kind {
            ImuKind::Tilt => {
                // The board's own angles; yaw from the gyro's integral.
                let yaw = if e.attitude_known {
                    e.attitude.euler_angles().2 + w.z * dt
                } else {
                    0.0
                };
                e.attitude = UnitQuaternion::from_euler_angles(a.x, a.y, yaw);
            }
            ImuKind::Accelerometer => {
                let g = a.norm();
                let trusted = (g - hubo_stability::G).abs()
                    <= self.settings.accel_tolerance * hubo_stability::G
                    && g > 0.0;
                if !e.attitude_known {
                    if !trusted {
                        return; // wait for a still moment to start from
                    }
                    // Tilt from gravity alone (yaw 0): the rotation taking the body's measured
                    // up onto the world's.
                    e.attitude = UnitQuaternion::rotation_between(&(a / g), &Vector3::z())
                        .unwrap_or_else(|| {
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::PI,
                            )
                        });
                } else {
                    // Mahony's complementary filter: the measured up (a/|a|) pulls the
                    // estimated up (Rᵀ·z) toward it through a rate correction k·(â × v).
                    let mut rate = w;
                    if trusted {
                        let up = e.attitude.inverse() * Vector3::z();
                        let k = std::f64::consts::TAU * self.settings.attitude_crossover_hz;
                        rate += k * (a / g).cross(&up);
                    }
                    e.attitude *= UnitQuaternion::from_scaled_axis(rate * dt);
                    e.attitude.renormalize();
                }
            }
        }
        e.attitude_known = true;
    }

    fn feet(&mut self, position: &[f64; NUM_SLOTS]) {
        // (`on_sole`: a centre of pressure lies on the sole; one off it is of a wrench that is
        // not the sole's alone — a swinging foot's inertia, a toe against a riser.)
        let q = position.map(|p| if p.is_finite() { p } else { 0.0 });
        let base = Isometry3::from_parts(Default::default(), self.estimate.attitude);
        self.robot
            .forward_kinematics_into(&q, &base, &mut self.poses);
        let s = self.settings;
        let e = &mut self.estimate;
        let mut in_contact = [false; 2];
        let (mut sum, mut load) = (Vector3::zeros(), 0.0);
        for foot in 0..2 {
            let ft = &e.ft[FOOT_FT[foot]];
            let (Some(link), true) = (self.foot_sensors[foot], ft.available != 0) else {
                e.foot_load[foot] = 0.0;
                e.foot_cop[foot] = None;
                continue;
            };
            let f = Vector3::from(ft.force);
            let sensor = &self.poses[link];
            // The vertical load: the ground's force on the foot, turned into the level frame.
            let fz = (sensor.rotation * f).z;
            e.foot_load[foot] = fz;
            let was = e.foot_cop[foot].is_some();
            in_contact[foot] = fz > s.contact_on_n || (was && fz > s.contact_off_n);
            e.foot_cop[foot] = if in_contact[foot] {
                cop_from_ft(&f, &Vector3::from(ft.torque), SOLE_BELOW_SENSOR, 0.0)
                    .map(|c| (sensor * Point3::from(on_sole(c, self.soles[foot]))).coords)
            } else {
                None
            };
            if let Some(c) = e.foot_cop[foot] {
                sum += c * fz;
                load += fz;
            }
        }
        e.zmp = (load > 0.0).then(|| sum / load);
        e.support = match in_contact {
            [true, true] => Support::Double,
            [true, false] => Support::Right,
            [false, true] => Support::Left,
            [false, false] => Support::None,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimator(kind: ImuKind) -> Estimator {
        Estimator::new(&Robot::drchubo(), EstimatorSettings::default(), kind).unwrap()
    }

    fn still_imu(roll: f64, pitch: f64) -> ImuState {
        // At rest the accelerometer measures +g along the world's up, seen from the body.
        let r = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
        let up = r.inverse() * Vector3::new(0.0, 0.0, hubo_stability::G);
        ImuState {
            available: 1,
            reserved: 0,
            accel: up.into(),
            gyro: [0.0; 3],
        }
    }

    /// The state frame's IMUs with `imu` as the pelvis's.
    fn pelvis(imu: ImuState) -> [ImuState; 3] {
        let mut all = [ImuState::default(); 3];
        all[PELVIS_IMU] = imu;
        all
    }

    /// Both feet loaded with `right` and `left` N straight up, no torque.
    fn feet_ft(right: f64, left: f64) -> [FtState; 4] {
        let mut ft = [FtState::default(); 4];
        for (k, n) in [(2, right), (3, left)] {
            ft[k] = FtState {
                available: 1,
                reserved: 0,
                force: [0.0, 0.0, n],
                torque: [0.0; 3],
            };
        }
        ft
    }

    #[test]
    fn velocity_ft_and_imu_filters_pass_their_cut_off_at_minus_3_db() {
        use crate::filter::{gain_at, low_pass_gain};
        let s = EstimatorSettings::default();
        let dt = 0.01;
        let half_power = std::f64::consts::FRAC_1_SQRT_2;
        // Velocity: a joint at sin(ωt)/ω moves at cos(ωt), amplitude 1; the estimate is the
        // difference quotient (gain sin(ωdt/2)/(ωdt/2) of the true rate) low-passed.
        let fc = s.velocity_cutoff_hz;
        let w = std::f64::consts::TAU * fc;
        let mut e = estimator(ImuKind::Accelerometer);
        let mut q = [0.0; NUM_SLOTS];
        let g = gain_at(fc, dt, 2.0, |x| {
            q[5] = x / w;
            e.update(&q, &feet_ft(0.0, 0.0), &pelvis(still_imu(0.0, 0.0)), dt)
                .velocity[5]
        });
        let want = low_pass_gain(fc, fc, dt) * (w * dt / 2.0).sin() / (w * dt / 2.0);
        assert!((g - want).abs() < 1e-3, "velocity: {g} vs {want}");
        assert!(
            (g - half_power).abs() < 0.02,
            "velocity gain {g:.3} at {fc} Hz"
        );
        // FT: the right foot's Fz around 300 N.
        let fc = s.ft_cutoff_hz;
        let mut e = estimator(ImuKind::Accelerometer);
        let g = gain_at(fc, dt, 2.0, |x| {
            e.update(
                &q,
                &feet_ft(300.0 + x, 300.0),
                &pelvis(still_imu(0.0, 0.0)),
                dt,
            )
            .ft[2]
                .force[2]
        });
        assert!((g - low_pass_gain(fc, fc, dt)).abs() < 1e-3, "FT: {g}");
        assert!((g - half_power).abs() < 0.05, "FT gain {g:.3} at {fc} Hz");
        // IMU: the pelvis gyro's roll rate.
        let fc = s.imu_cutoff_hz;
        let mut e = estimator(ImuKind::Accelerometer);
        let g = gain_at(fc, dt, 2.0, |x| {
            let mut imu = still_imu(0.0, 0.0);
            imu.gyro[0] = x;
            e.update(&q, &feet_ft(0.0, 0.0), &pelvis(imu), dt).imu[PELVIS_IMU].gyro[0]
        });
        assert!((g - low_pass_gain(fc, fc, dt)).abs() < 1e-3, "IMU: {g}");
        assert!((g - half_power).abs() < 0.05, "IMU gain {g:.3} at {fc} Hz");
        // An IMU that is not there stays not there.
        assert_eq!(e.estimate().imu[0].available, 0);
    }

    #[test]
    fn a_ramp_in_position_gives_its_velocity() {
        let mut e = estimator(ImuKind::Accelerometer);
        let mut q = [0.0; NUM_SLOTS];
        for k in 0..200 {
            q[5] = 0.5 * k as f64 * 0.01; // 0.5 rad/s
            e.update(&q, &feet_ft(0.0, 0.0), &pelvis(ImuState::default()), 0.01);
        }
        assert!((e.estimate().velocity[5] - 0.5).abs() < 1e-9);
        assert_eq!(e.estimate().velocity[4], 0.0);
        // A NaN position holds the velocity, and does not poison the filter.
        q[5] = f64::NAN;
        e.update(&q, &feet_ft(0.0, 0.0), &pelvis(ImuState::default()), 0.01);
        assert!(e.estimate().velocity[5].is_finite());
    }

    #[test]
    fn the_attitude_starts_from_gravity_and_the_accelerometer_pulls_a_biased_gyro_back() {
        let mut e = estimator(ImuKind::Accelerometer);
        let q = [0.0; NUM_SLOTS];
        let tilted = still_imu(0.05, -0.1);
        // The tilt error: between the estimated and the true up, seen from the body.
        let tilt_error = |e: &Estimator| {
            let up = e.estimate().attitude.inverse() * Vector3::z();
            up.angle(&Vector3::from(tilted.accel))
        };
        e.update(&q, &feet_ft(0.0, 0.0), &pelvis(tilted), 0.01);
        assert!(tilt_error(&e) < 1e-9, "{}", tilt_error(&e));
        // A gyro biased by 0.01 rad/s about x: the tilt error stays bounded (bias / k), where a
        // gyro alone would drift 0.1 rad in these 10 s.
        let mut biased = tilted;
        biased.gyro = [0.01, 0.0, 0.0];
        for _ in 0..1000 {
            e.update(&q, &feet_ft(0.0, 0.0), &pelvis(biased), 0.01);
        }
        let k = std::f64::consts::TAU * EstimatorSettings::default().attitude_crossover_hz;
        assert!(tilt_error(&e) < 1.5 * 0.01 / k, "{}", tilt_error(&e));
        assert!(tilt_error(&e) > 0.1 * 0.01 / k, "the bias shows, a little");
    }

    #[test]
    fn an_impact_does_not_tilt_the_estimate() {
        let mut e = estimator(ImuKind::Accelerometer);
        let q = [0.0; NUM_SLOTS];
        e.update(&q, &feet_ft(0.0, 0.0), &pelvis(still_imu(0.0, 0.0)), 0.01);
        let mut bump = still_imu(0.0, 0.0);
        bump.accel = [30.0, 0.0, 9.81]; // 3 g sideways for 0.1 s
        for _ in 0..10 {
            e.update(&q, &feet_ft(0.0, 0.0), &pelvis(bump), 0.01);
        }
        assert!(e.estimate().attitude.angle() < 1e-9);
    }

    #[test]
    fn tilt_boards_report_their_angles() {
        let mut e = estimator(ImuKind::Tilt);
        let imu = ImuState {
            available: 1,
            reserved: 0,
            accel: [0.02, 0.03, 0.0],
            gyro: [0.0, 0.0, 0.1],
        };
        e.update(&[0.0; NUM_SLOTS], &feet_ft(0.0, 0.0), &pelvis(imu), 0.01);
        e.update(&[0.0; NUM_SLOTS], &feet_ft(0.0, 0.0), &pelvis(imu), 0.01);
        let (r, p, y) = e.estimate().attitude.euler_angles();
        assert!((r - 0.02).abs() < 1e-12 && (p - 0.03).abs() < 1e-12);
        assert!((y - 0.001).abs() < 1e-12, "yaw from the gyro: {y}");
    }

    #[test]
    fn a_centre_of_pressure_off_the_sole_is_moved_onto_its_edge() {
        let half = Robot::drchubo().box_half_extents("r_foot_pad");
        assert_eq!(
            half,
            Some([0.11, 0.055]),
            "the DRC-Hubo sole is 220 × 110 mm"
        );
        let c = on_sole(Vector3::new(0.4, -0.01, -0.14), half);
        assert_eq!((c.x, c.y, c.z), (0.11, -0.01, -0.14));
        let inside = Vector3::new(0.05, 0.02, -0.14);
        assert_eq!(on_sole(inside, half), inside);
        assert_eq!(on_sole(Vector3::new(1.0, 1.0, 0.0), None).x, 1.0);
    }

    #[test]
    fn the_zmp_lies_between_the_feet_by_their_loads_and_the_phase_has_hysteresis() {
        let mut e = estimator(ImuKind::Accelerometer);
        let q = [0.0; NUM_SLOTS];
        let imu = still_imu(0.0, 0.0);
        let est = *e.update(&q, &feet_ft(300.0, 100.0), &pelvis(imu), 0.01);
        assert_eq!(est.support, Support::Double);
        let [r, l] = est.foot_cop.map(Option::unwrap);
        assert!(r.y < 0.0 && l.y > 0.0, "right foot on the right: {r} {l}");
        let z = est.zmp.unwrap();
        let want = (r * 300.0 + l * 100.0) / 400.0;
        assert!((z - want).norm() < 1e-9);
        // The soles are below the pelvis by its home height.
        assert!(
            (z.z + hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT).abs() < 0.01,
            "{z}"
        );
        // The left foot unloads to 30 N: still in contact (above the off threshold), at 10 N not;
        // back at 30 N it is not again (below the on threshold). The filter settles first.
        let settle = |e: &mut Estimator, right, left| {
            for _ in 0..100 {
                e.update(&q, &feet_ft(right, left), &pelvis(imu), 0.01);
            }
            e.estimate().support
        };
        assert_eq!(settle(&mut e, 370.0, 30.0), Support::Double);
        assert_eq!(settle(&mut e, 390.0, 10.0), Support::Right);
        assert_eq!(settle(&mut e, 370.0, 30.0), Support::Right);
        assert_eq!(settle(&mut e, 0.0, 0.0), Support::None);
        assert_eq!(e.estimate().zmp, None);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let s = EstimatorSettings {
            contact_on_n: 10.0,
            ..Default::default()
        };
        let err = Estimator::new(&Robot::drchubo(), s, ImuKind::Tilt)
            .err()
            .unwrap();
        assert_eq!(err.key, "estimate.contact_on_n");
        assert!(err.to_string().starts_with("estimate.contact_on_n = 10: "));
        let s = EstimatorSettings {
            ft_cutoff_hz: f64::NAN,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().key, "estimate.ft_cutoff_hz");
    }
}
