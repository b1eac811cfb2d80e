//! The stance from the robot's state (Algorithm 6.2, Table 6.6): forward kinematics from the
//! joint angles through `model`, in hip (pelvis) coordinates, so no global knowledge is needed.
//! Contact points come from the pads' touch sensors when the backend has them (the simulator),
//! otherwise from FT thresholds: a loaded foot gives its four sole corners, a loaded palm a line
//! contact of two points (on the CAN backend the IMU gives tilt angles, which give gravity's
//! direction the same way). A phalanx touching something is a body of its own with the finger
//! limit of eq. 6.7 (Table 6.5). The gravity (and inertia) wrench comes from the IMU's proper
//! acceleration (eq. 6.11) or, in simulation, from the base orientation.

use hubo_ipc::wire::{FINGER_PARTS, PAD_NAMES, StateFrame};
use hubo_model::Robot;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::stance::{Body, Contact, Group, Stance, Wrench, gravity_wrench, imu_gravity_wrench};
use crate::zmp::cop_from_ft;

/// Force limits, friction and thresholds for turning a state into a stance.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct StanceSettings {
    /// Normal force a foot can take, N [1000: about twice the robot's weight].
    pub foot_limit_n: f64,
    /// Normal force a palm can take, N [150: the hand's 15 kgF straight-pull rating, §6.3.1].
    pub palm_limit_n: f64,
    /// A finger phalanx's torque limit, N·m [1.5: what held the ladder in the thesis, §6.5].
    pub finger_torque_nm: f64,
    /// Effective finger length, m [0.05]; a phalanx takes `finger_torque_nm / finger_length_m` N
    /// (eq. 6.7: τ_f = L_f F_pull / n_f).
    pub finger_length_m: f64,
    /// Friction coefficient of the soles [0.8].
    pub foot_mu: f64,
    /// Friction coefficient of the palms and fingers [0.5].
    pub palm_mu: f64,
    /// An FT sensor reading above this normal force marks its foot or palm in contact, N [20].
    pub load_threshold_n: f64,
    /// Edges of each friction pyramid [4, as eq. 6.4].
    pub edges: usize,
    /// Where gravity comes from: "imu" (the accelerometer, eq. 6.11) or "base" (the simulator's
    /// base orientation) ["imu"].
    pub gravity: String,
}

impl Default for StanceSettings {
    fn default() -> Self {
        Self {
            foot_limit_n: 1000.0,
            palm_limit_n: 150.0,
            finger_torque_nm: 1.5,
            finger_length_m: 0.05,
            foot_mu: 0.8,
            palm_mu: 0.5,
            load_threshold_n: 20.0,
            edges: 4,
            gravity: "imu".into(),
        }
    }
}

impl StanceSettings {
    /// Checks every value; the error names the key, the value and the limit.
    pub fn validate(&self) -> Result<(), (String, String, &'static str)> {
        let positive = [
            ("stance.foot_limit_n", self.foot_limit_n, "must be > 0 N"),
            ("stance.palm_limit_n", self.palm_limit_n, "must be > 0 N"),
            (
                "stance.load_threshold_n",
                self.load_threshold_n,
                "must be > 0 N",
            ),
            (
                "stance.finger_torque_nm",
                self.finger_torque_nm,
                "must be > 0 N·m",
            ),
            (
                "stance.finger_length_m",
                self.finger_length_m,
                "must be > 0 m",
            ),
        ];
        for (k, v, limit) in positive {
            if !(v > 0.0) || v.is_nan() {
                return Err((k.into(), v.to_string(), limit));
            }
        }
        for (k, v) in [
            ("stance.foot_mu", self.foot_mu),
            ("stance.palm_mu", self.palm_mu),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err((k.into(), v.to_string(), "must be 0-10"));
            }
        }
        if !(3..=64).contains(&self.edges) {
            return Err((
                "stance.edges".into(),
                self.edges.to_string(),
                "must be 3-64",
            ));
        }
        if self.gravity != "imu" && self.gravity != "base" {
            return Err((
                "stance.gravity".into(),
                format!("'{}'", self.gravity),
                "must be \"imu\" or \"base\"",
            ));
        }
        Ok(())
    }
}

/// Pad index in state order ([`PAD_NAMES`]) → FT index ([`FT_NAMES`]): both are R hand, L hand,
/// R foot, L foot.
const SIDES: [(&str, bool); 4] = [("r", false), ("l", false), ("r", true), ("l", true)];

/// What the stability methods need from one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// Contacts and their bodies, hip frame.
    pub stance: Stance,
    /// The wrench the contacts must supply, hip frame, about the hip origin.
    pub required: Wrench,
    /// Centre of pressure of the loaded feet from their FT sensors, hip frame.
    pub cop: Option<Point3<f64>>,
    /// `None` when the state has no gravity (no IMU reading and no base pose).
    pub gravity_known: bool,
}

/// Turns states into stances for one robot model.
pub struct RobotStance {
    robot: Robot,
    mass: f64,
    pads: [usize; 4],
    sensors: [usize; 4],
}

impl RobotStance {
    /// For `robot` (its pads `{r,l}_{palm,foot}_pad` and sensors `{r,l}_{wrist,ankle}_ft`).
    pub fn new(robot: Robot) -> Result<Self, String> {
        let find = |name: String| {
            robot
                .link(&name)
                .ok_or_else(|| format!("the robot model has no link '{name}'"))
        };
        let mut pads = [0; 4];
        let mut sensors = [0; 4];
        for (k, (side, foot)) in SIDES.iter().enumerate() {
            pads[k] = find(PAD_NAMES[k].to_owned())?;
            sensors[k] = find(format!(
                "{side}_{}_ft",
                if *foot { "ankle" } else { "wrist" }
            ))?;
        }
        let mass = robot.total_mass();
        Ok(Self {
            robot,
            mass,
            pads,
            sensors,
        })
    }

    /// A finger phalanx's normal-force limit, N (eq. 6.7).
    pub fn finger_limit(cfg: &StanceSettings) -> f64 {
        cfg.finger_torque_nm / cfg.finger_length_m
    }

    /// The robot's mass, kg.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The stance, required wrench and CoP of `state`.
    pub fn evaluate(&self, state: &StateFrame, cfg: &StanceSettings) -> Evaluated {
        let q: [f64; hubo_ipc::NUM_SLOTS] = std::array::from_fn(|s| state.joints[s].position);
        let poses = self.robot.forward_kinematics(&q, &Isometry3::identity());
        let com = self.robot.center_of_mass(&poses).coords;
        let mut stance = Stance {
            bodies: Vec::new(),
            contacts: Vec::new(),
            edges: cfg.edges,
        };
        let mut cop_sum = Vector3::zeros();
        let mut cop_load = 0.0;
        for k in 0..4 {
            let foot = SIDES[k].1;
            let (limit, mu, group) = if foot {
                (cfg.foot_limit_n, cfg.foot_mu, Group::Feet)
            } else {
                (cfg.palm_limit_n, cfg.palm_mu, Group::Palms)
            };
            let pad = &poses[self.pads[k]];
            let pads = &state.contacts[k];
            let ft = &state.ft[k];
            let ft_force = Vector3::from(ft.force);
            // Points by part: 0 the pad, 1.. a phalanx (each its own body, as in Table 6.5).
            let mut points: Vec<(u32, Vector3<f64>, Vector3<f64>)> = Vec::new();
            if pads.available != 0 {
                for p in &pads.points[..(pads.count as usize).min(pads.points.len())] {
                    let at = Vector3::from(p.position);
                    // The simulator can report one point twice (two manifolds): keep one, or the
                    // LP gets needlessly degenerate.
                    if !points
                        .iter()
                        .any(|q| q.0 == p.part && (q.1 - at).norm() < 1e-3)
                    {
                        points.push((p.part, at, Vector3::from(p.normal)));
                    }
                }
            } else if ft.available != 0
                && (if foot { ft_force.z } else { ft_force.norm() }) > cfg.load_threshold_n
            {
                if foot {
                    // The sole's corners (pad 220 × 110 × 10 mm), pushed on from below.
                    for (x, y) in [
                        (0.11, 0.055),
                        (0.11, -0.055),
                        (-0.11, -0.055),
                        (-0.11, 0.055),
                    ] {
                        points.push((0, Vector3::new(x, y, -0.005), Vector3::z()));
                    }
                } else {
                    // A rung across the palm: a line contact on the inner face, pushed on from the
                    // side the pad faces (toward the body's midline).
                    let inward = if SIDES[k].0 == "l" {
                        Vector3::y()
                    } else {
                        -Vector3::y()
                    };
                    for z in [-0.03, 0.03] {
                        points.push((0, -inward * 0.0025 + Vector3::new(0.0, 0.0, z), inward));
                    }
                }
            }
            for part in 0..=FINGER_PARTS.len() as u32 {
                if !points.iter().any(|p| p.0 == part) {
                    continue;
                }
                let body = stance.bodies.len();
                stance.bodies.push(if part == 0 {
                    Body {
                        name: PAD_NAMES[k].trim_end_matches("_pad").to_owned(),
                        force_limit: limit,
                        group,
                    }
                } else {
                    Body {
                        name: format!("{}_{}", SIDES[k].0, FINGER_PARTS[part as usize - 1]),
                        force_limit: Self::finger_limit(cfg),
                        group: Group::Fingers,
                    }
                });
                for (_, p, n) in points.iter().filter(|p| p.0 == part) {
                    stance.contacts.push(Contact {
                        position: (pad * Point3::from(*p)).coords,
                        normal: (pad.rotation * n).normalize(),
                        mu,
                        body,
                    });
                }
            }
            if foot && ft.available != 0 {
                // CoP from the foot's FT sensor: the sole is 140 mm below it (Table 6.6).
                let sensor = &poses[self.sensors[k]];
                if let Some(c) = cop_from_ft(
                    &ft_force,
                    &Vector3::from(ft.torque),
                    0.14,
                    cfg.load_threshold_n,
                ) {
                    let f = ft_force.z;
                    cop_sum += (sensor * Point3::from(c)).coords * f;
                    cop_load += f;
                }
            }
        }
        let imu = &state.imu[2];
        let base = &state.base;
        let (required, gravity_known) = if cfg.gravity == "base" && base.available != 0 {
            let o = base.orientation;
            let r =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o[3], o[0], o[1], o[2]));
            let g = r.inverse() * Vector3::new(0.0, 0.0, -crate::G);
            (-gravity_wrench(self.mass, &com, &g), true)
        } else if imu.available != 0 && state.backend == hubo_ipc::wire::backend_kind::CAN {
            // Hubo's IMU board reports tilt angles (roll, pitch, rad) where an accelerometer
            // would report acceleration (kept so by the CAN driver, as Hubo-ACH did): gravity in
            // the hip frame is the world's −z turned back by them.
            let tilt = nalgebra::Rotation3::from_euler_angles(imu.accel[0], imu.accel[1], 0.0);
            let g = tilt.inverse() * Vector3::new(0.0, 0.0, -crate::G);
            (-gravity_wrench(self.mass, &com, &g), true)
        } else if imu.available != 0 {
            (
                -imu_gravity_wrench(self.mass, &com, &Vector3::from(imu.accel)),
                true,
            )
        } else {
            (Wrench::zeros(), false)
        };
        let cop = (cop_load > 0.0).then(|| Point3::from(cop_sum / cop_load));
        Evaluated {
            stance,
            required,
            cop,
            gravity_known,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hubo_ipc::wire::{ImuState, backend_kind};

    fn standing(backend: u32, accel: [f64; 3]) -> Evaluated {
        let mut f = StateFrame::zeroed();
        f.backend = backend;
        f.imu[2] = ImuState {
            available: 1,
            reserved: 0,
            accel,
            gyro: [0.0; 3],
        };
        for k in 2..4 {
            f.ft[k].available = 1;
            f.ft[k].force = [0.0, 0.0, 235.0];
        }
        RobotStance::new(Robot::drchubo())
            .unwrap()
            .evaluate(&f, &StanceSettings::default())
    }

    #[test]
    fn feet_loaded_by_ft_give_their_corners_and_the_imu_gives_gravity() {
        // An accelerometer at rest reads +g; the CAN IMU reports zero tilt: the same gravity.
        let sim = standing(backend_kind::SIM, [0.0, 0.0, crate::G]);
        let can = standing(backend_kind::CAN, [0.0, 0.0, 0.0]);
        assert_eq!(sim.stance.contacts.len(), 8);
        assert!(
            (sim.required - can.required).norm() < 1e-9,
            "{:?} vs {:?}",
            sim.required,
            can.required
        );
        assert!(
            (sim.required[2] - RobotStance::new(Robot::drchubo()).unwrap().mass() * crate::G).abs()
                < 1e-9
        );
        // Tilted 0.1 rad in roll: gravity leans in the hip frame.
        let tilted = standing(backend_kind::CAN, [0.1, 0.0, 0.0]);
        let f = tilted.required.fixed_rows::<3>(0);
        assert!(
            (f.y / f.z - 0.1f64.tan()).abs() < 1e-9 || (f.y / f.z + 0.1f64.tan()).abs() < 1e-9,
            "{f:?}"
        );
        // Unloaded feet (below the threshold) are not in contact; no IMU, no gravity.
        let mut f = StateFrame::zeroed();
        f.ft[2].available = 1;
        f.ft[2].force = [0.0, 0.0, 5.0];
        let e = RobotStance::new(Robot::drchubo())
            .unwrap()
            .evaluate(&f, &StanceSettings::default());
        assert!(e.stance.contacts.is_empty() && !e.gravity_known);
    }
}
