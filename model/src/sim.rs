//! The simulator's settings (the `[sim]` table of hubod's config) as plain data: hubod's config,
//! its fuzz target and the tools read them without linking the physics engine (`hubo-sim`).

use std::collections::BTreeMap;

/// Simulator settings (the `[sim]` table of hubod's config).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics step, s [0.001].
    pub dt: f64,
    /// Solver iterations (= substeps) per physics step [1].
    pub solver_iterations: usize,
    /// Servo gains for every joint [eq. 3.8: kp 150, ki 0, kd 0.9, kf 0.9998, ka 0.1].
    pub gains: ServoGains,
    /// Velocity-loop gain of the legs and waist, N·m per rad/s [100]: with kp 150, a joint
    /// stiffness of 15 kN·m/rad, so the ankles hold the leaning robot within a few mrad.
    pub motor_gain_legs: f64,
    /// Velocity-loop gain of shoulders and elbows, N·m per rad/s [20].
    pub motor_gain_arms: f64,
    /// Velocity-loop gain of wrists and fingers, N·m per rad/s [0.5].
    pub motor_gain_hands: f64,
    /// Torque limit of every finger joint, N·m [the joint table's RF1/LF1 torque].
    pub finger_torque_limit: Option<f64>,
    /// Per-joint servo gains by Hubo-ACH name, replacing `gains` for that joint.
    pub joint_gains: BTreeMap<String, ServoGains>,
    /// Joints solved as impulse joints, splitting the robot into several multibodies: speed
    /// against exactness, because rapier rebuilds each multibody's dense mass matrix every step
    /// while an impulse joint gives a little (measured: ≤ 1.3 mm with the arms swinging at full
    /// speed, 0.01 mm at rest; BENCHMARKS.md §3). Default: the arms split off at the
    /// shoulder pitch and the hands at the wrist pitch (3.7× faster than one multibody);
    /// ["RWP", "LWP"]: only the hands; []: one multibody, exact.
    pub split_at: Vec<String>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 0.001,
            solver_iterations: 1,
            gains: ServoGains::default(),
            motor_gain_legs: 100.0,
            motor_gain_arms: 20.0,
            motor_gain_hands: 0.5,
            finger_torque_limit: None,
            joint_gains: BTreeMap::new(),
            split_at: ["RSP", "LSP", "RWP", "LWP"].map(String::from).to_vec(),
        }
    }
}

/// Gains of one joint's servo. Defaults are eq. 3.8's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoGains {
    /// Proportional gain, 1/s (desired velocity per rad of error).
    pub kp: f64,
    /// Integral gain, 1/s².
    pub ki: f64,
    /// Derivative gain (dimensionless).
    pub kd: f64,
    /// Integral decay per step (1 = no decay).
    pub kf: f64,
    /// Derivative low-pass: weight of the previous filtered value (0 = no filtering).
    pub ka: f64,
}

impl Default for ServoGains {
    fn default() -> Self {
        Self {
            kp: 150.0,
            ki: 0.0,
            kd: 0.9,
            kf: 0.9998,
            ka: 0.1,
        }
    }
}
