//! One simulated robot, stepped in lock-step at hubod's 100 Hz period: the experiment writes the
//! references and reads the measurement each period, as a controller inside hubod would. Each run
//! owns its physics world, so runs in parallel never share state, and the same inputs give the
//! same numbers.

use hubo_drivers::{Backend, Command, Measured};
use hubo_ipc::wire::{NUM_SLOTS, StateFrame, backend_kind};
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use hubo_sim::SimBackend;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// hubod's control period, s.
pub const PERIOD: f64 = 0.01;

/// Tipping onset: a sole turned off the floor by more than this, rad (0.5°; standing flat it
/// stays below 0.2°, tests/tests/sim.rs).
pub const TIP_ONSET: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The link whose frame is a sole, per foot.
const SOLES: [&str; 2] = ["r_foot_pad", "l_foot_pad"];

/// A failure to set a run up: the simulator refused its scene or settings.
#[derive(Debug, thiserror::Error)]
#[error("the simulator refused the run's set-up: {0}")]
pub struct SetupError(pub String);

/// A simulated robot in lock-step.
pub struct Sim {
    backend: SimBackend,
    robot: Robot,
    table: JointTable,
    measured: Measured,
    command: Command,
    soles: [usize; 2],
    time: f64,
}

impl Sim {
    /// The robot of `robot` and `table` in `scene`, started at the scene's start pose, holding it.
    pub fn new(
        robot: &Robot,
        table: &JointTable,
        scene: &Scene,
        cfg: SimConfig,
    ) -> Result<Self, SetupError> {
        let mut backend =
            SimBackend::new(robot, table, scene, cfg).map_err(|e| SetupError(e.to_string()))?;
        let mut measured = Measured::default();
        backend
            .start(&mut measured)
            .map_err(|e| SetupError(e.to_string()))?;
        let mut start = [0.0; NUM_SLOTS];
        for (name, v) in &scene.start.joints {
            if let Some(slot) = hubo_ipc::slot_of(name) {
                start[slot] = *v;
            }
        }
        let soles = SOLES.map(|s| robot.link(s).expect("the DRC-Hubo model has both soles"));
        Ok(Self {
            backend,
            robot: robot.clone(),
            table: table.clone(),
            measured,
            command: Command::for_table(table, &start),
            soles,
            time: 0.0,
        })
    }

    /// One period: this period's references out, the measurement `PERIOD` later in.
    pub fn step(&mut self) {
        self.backend
            .write(&self.command)
            .expect("experiments command only positions inside the joint table's limits");
        self.backend
            .read(PERIOD, &mut self.measured)
            .expect("the simulator reads once started");
        self.time += PERIOD;
    }

    /// Simulated time since the start, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The latest measurement.
    pub fn measured(&self) -> &Measured {
        &self.measured
    }

    /// The reference of `slot`, rad.
    pub fn reference(&self, slot: usize) -> f64 {
        self.command.position[slot]
    }

    /// Moves the references of `slots` one period toward `target` at `velocity` rad/s (inside
    /// the joint's limits), as hubod's safety layer slews them. Returns whether all are there.
    pub fn slew(&mut self, slots: &[usize], target: f64, velocity: f64) -> bool {
        let mut there = true;
        for &s in slots {
            let lim = self
                .table
                .limits(s)
                .expect("experiments move joints of the table");
            let goal = lim.clamp(target);
            let now = self.command.position[s];
            let step = (goal - now).clamp(-velocity * PERIOD, velocity * PERIOD);
            self.command.position[s] = lim.clamp(now + step);
            there &= (self.command.position[s] - goal).abs() < 1e-12;
        }
        there
    }

    /// The pelvis pose the simulator reports.
    pub fn base(&self) -> Isometry3<f64> {
        base_pose(&self.measured.base)
    }

    /// Pushes the torso with `impulse` (world frame, N·s) within the next physics step.
    pub fn push(&mut self, impulse: [f64; 3]) -> Result<(), SetupError> {
        self.backend
            .push_torso(impulse)
            .map_err(|e| SetupError(e.to_string()))
    }

    /// The robot's links other than its soles that touch the scene now, by name.
    pub fn touches_beyond_soles(&self) -> Vec<String> {
        self.backend
            .scene_touches_beyond_soles()
            .into_iter()
            .map(|l| self.robot.links[l].name.clone())
            .collect()
    }

    /// The simulator's own centre of mass (world, m) and mass (kg).
    pub fn true_center_of_mass(&self) -> ([f64; 3], f64) {
        self.backend.center_of_mass()
    }

    /// How far the more tilted sole has turned off the floor, rad.
    pub fn sole_tilt(&self) -> f64 {
        let poses = self
            .robot
            .forward_kinematics(&self.measured.position, &self.base());
        self.soles
            .iter()
            .map(|&s| (poses[s].rotation * Vector3::z()).z.clamp(-1.0, 1.0).acos())
            .fold(0.0, f64::max)
    }

    /// The latest measurement as the state frame hubod would publish (what the stability
    /// process reads): joints, FT, IMU, base, contacts.
    pub fn state(&self) -> StateFrame {
        let m = &self.measured;
        let mut f = StateFrame::zeroed();
        f.backend = backend_kind::SIM;
        f.robot_time_ns = (self.time * 1e9).round() as u64;
        for s in 0..NUM_SLOTS {
            f.joints[s].position = m.position[s];
            f.joints[s].velocity = m.velocity[s];
        }
        f.ft = m.ft;
        f.imu = m.imu;
        f.base = m.base;
        f.contacts = m.contacts;
        f
    }

    /// Whether a sole has turned off the floor past [`TIP_ONSET`].
    pub fn tipping(&self) -> bool {
        self.sole_tilt() > TIP_ONSET
    }
}

/// A measured pelvis pose (the simulator's, in a state frame or a measurement) as an isometry.
pub fn base_pose(b: &hubo_ipc::wire::BaseState) -> Isometry3<f64> {
    let [x, y, z, w] = b.orientation;
    Isometry3::from_parts(
        Translation3::new(b.position[0], b.position[1], b.position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// `scene` starting at joint angles `q` (the table's joints that are not 0) with the pelvis at
/// `base` (a scene's `start.base`).
pub fn start_at(
    mut scene: Scene,
    table: &JointTable,
    q: &[f64; NUM_SLOTS],
    base: [f64; 6],
) -> Scene {
    scene.start = hubo_model::scene::Start::at(table, q, base);
    scene
}

/// The pelvis pose that puts both soles of `robot` flat on the floor (z = 0 under the pads) for
/// the joint angles `q`, as a scene's `start.base` (x, y, z, roll, pitch, yaw): the pelvis above
/// the origin, turned so the right sole is level, the soles 1 mm above the floor (as the
/// simulator's home start).
pub fn standing_base(robot: &Robot, q: &[f64; NUM_SLOTS]) -> [f64; 6] {
    let pad = robot.link(SOLES[0]).expect("the DRC-Hubo model has soles");
    let poses = robot.forward_kinematics(q, &Isometry3::identity());
    // The pad's frame is its centre, 5 mm above its bottom.
    let level = poses[pad].rotation.inverse();
    let sole = level * poses[pad].translation.vector;
    let (r, p, y) = level.euler_angles();
    [0.0, 0.0, -sole.z + 0.005 + 0.001, r, p, y]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_home_pose_stands_where_the_simulator_starts_it() {
        let robot = Robot::drchubo();
        let b = standing_base(&robot, &[0.0; NUM_SLOTS]);
        let home = hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT + 0.001;
        assert!((b[2] - home).abs() < 1e-9, "{b:?}");
        assert!(b[3].abs() + b[4].abs() + b[5].abs() < 1e-12, "{b:?}");
    }
}
