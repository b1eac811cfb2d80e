//! The thesis's servo model (§3.2.2, eqs. 3.5–3.8), pure: PID on the joint error with a leaky
//! integral and a low-pass derivative gives a desired joint velocity; a velocity loop with the
//! joint's torque limit realises it. In the simulator it is a joint torque we apply, its damping
//! part left to the multibody's implicit joint damping — implicit in velocity, as
//! `simulate_joint` models it (the impulse joints of `split_at` damp explicitly).

pub use hubo_model::sim::ServoGains;

/// One joint's servo state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// Gains.
    pub gains: ServoGains,
    integral: f64,
    derivative: f64,
    previous_error: Option<f64>,
}

impl Servo {
    /// A servo at rest.
    pub fn new(gains: ServoGains) -> Self {
        Self {
            gains,
            integral: 0.0,
            derivative: 0.0,
            previous_error: None,
        }
    }

    /// The desired joint velocity for reference `target` at position `q`, one step of `dt`.
    ///
    /// Eq. 3.6 is garbled in the thesis text; its intent, a leaky integral, is
    /// `E ← K_f·E + e·dt`. The derivative is `D ← K_a·D + (1 − K_a)·Δe/dt`.
    pub fn desired_velocity(&mut self, target: f64, q: f64, dt: f64) -> f64 {
        let g = &self.gains;
        let e = target - q;
        self.integral = g.kf * self.integral + e * dt;
        let de = match self.previous_error {
            Some(p) if dt > 0.0 => (e - p) / dt,
            _ => 0.0,
        };
        self.previous_error = Some(e);
        self.derivative = g.ka * self.derivative + (1.0 - g.ka) * de;
        g.kp * e + g.ki * self.integral + g.kd * self.derivative
    }
}

/// The servo model on its own: one joint of inertia `inertia` (kg·m²) driven by a velocity loop
/// of gain `motor_gain` (N·m per rad/s) and torque limit `max_torque`, integrated semi-implicitly
/// with step `dt` — the same law the simulator's joints apply. Returns the positions after each
/// step. Used to check the simulator.
pub fn simulate_joint(
    gains: ServoGains,
    inertia: f64,
    motor_gain: f64,
    max_torque: f64,
    target: f64,
    dt: f64,
    steps: usize,
) -> Vec<f64> {
    let mut servo = Servo::new(gains);
    let (mut q, mut v) = (0.0f64, 0.0f64);
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let w = servo.desired_velocity(target, q, dt);
        // Implicit in v (as a constraint solver does): v' = v + dt/I · clamp(k·(w − v')).
        let unclamped = (inertia * v + dt * motor_gain * w) / (inertia + dt * motor_gain);
        let torque = (motor_gain * (w - unclamped)).clamp(-max_torque, max_torque);
        v += dt * torque / inertia;
        q += dt * v;
        out.push(q);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proportional_part_is_kp_times_error() {
        let mut s = Servo::new(ServoGains {
            kd: 0.0,
            ..ServoGains::default()
        });
        assert!((s.desired_velocity(0.1, 0.0, 0.001) - 15.0).abs() < 1e-12);
    }

    #[test]
    fn integral_leaks() {
        let mut s = Servo::new(ServoGains {
            kp: 0.0,
            kd: 0.0,
            ki: 1.0,
            kf: 0.5,
            ka: 0.0,
        });
        s.desired_velocity(1.0, 0.0, 1.0); // E = 1
        assert!((s.desired_velocity(1.0, 0.0, 1.0) - 1.5).abs() < 1e-12); // E = 0.5·1 + 1
    }

    #[test]
    fn a_step_settles_on_the_target() {
        let q = simulate_joint(ServoGains::default(), 0.05, 5.0, 40.0, 0.1, 0.001, 2000);
        assert!((q[1999] - 0.1).abs() < 1e-3, "{}", q[1999]);
        let peak = q.iter().cloned().fold(f64::MIN, f64::max);
        assert!(peak < 0.13, "overshoot to {peak}");
    }
}
