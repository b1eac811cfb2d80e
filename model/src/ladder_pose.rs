//! The four-point ladder pose as IK goals: both soles flat on one rung, both palms against a rung
//! higher up, hands pointing up so the fingers reach over it (the start pose of the ladder scenes,
//! and the stance of the thesis's Tables 6.3–6.4).

use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::scene::{Ladder, ScenePart};
use crate::wbik::{Goals, LinkGoal};
use crate::{Robot, Scene};

/// The goals of one four-point pose, and where a solve may start.
#[derive(Debug, Clone, PartialEq)]
pub struct FourPoint {
    /// Right and left soles on the foot rung.
    pub feet: [LinkGoal; 2],
    /// Right and left palms against the hand rung.
    pub palms: [LinkGoal; 2],
    /// An upright pelvis above the feet, leaning toward the ladder: a start for the whole-body
    /// IK, and the fixed base of the finite-difference IK.
    pub pelvis: Isometry3<f64>,
    /// Joint angles to start from: arms raised, knees bent.
    pub seed: [f64; NUM_SLOTS],
}

impl FourPoint {
    /// Soles on rung `foot_rung`, palms on rung `hand_rung` of `ladder` (rungs counted from 0 at
    /// the bottom).
    pub fn on(
        robot: &Robot,
        ladder: &Ladder,
        foot_rung: u32,
        hand_rung: u32,
    ) -> Result<Self, String> {
        if foot_rung >= hand_rung || hand_rung >= ladder.rungs {
            return Err(format!(
                "rungs {foot_rung} (feet) and {hand_rung} (hands): the hands must be above the feet, on one of the ladder's {} rungs",
                ladder.rungs
            ));
        }
        let scene = Scene {
            ladder: Some(ladder.clone()),
            ..Scene::default()
        };
        let shapes = scene.shapes();
        let rung = |n: u32| {
            shapes
                .iter()
                .find(|s| s.part == ScenePart::Rung(n))
                .map(|s| s.pose.translation.vector)
                .ok_or_else(|| format!("the ladder has no rung {n}"))
        };
        let link = |name: &str| {
            robot
                .link(name)
                .ok_or_else(|| format!("the robot has no link {name}"))
        };
        let radius = ladder.rung_diameter / 2.0;
        let (feet_at, hands_at) = (rung(foot_rung)?, rung(hand_rung)?);
        let mut feet = Vec::new();
        let mut palms = Vec::new();
        for (side, y) in [("r", -1.0), ("l", 1.0)] {
            // Soles flat on the rung, the rung 4 cm ahead of the sole's centre.
            let sole = Vector3::new(feet_at.x - 0.04, 0.0885 * y, feet_at.z + radius + 0.005);
            feet.push(LinkGoal {
                link: link(&format!("{side}_foot_pad"))?,
                pose: Isometry3::from_parts(Translation3::from(sole), UnitQuaternion::identity()),
                orientation: true,
            });
            // Palms against the rung's near side, hands pointing up; 1 mm into the rung, so that
            // the arms press the palms on lightly.
            let palm = Vector3::new(
                hands_at.x - radius - 0.0025 + 0.001,
                0.22 * y,
                hands_at.z - 0.02,
            );
            let turn = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                Matrix3::from_columns(&[
                    Vector3::z(),
                    Vector3::new(-y, 0.0, 0.0),
                    Vector3::new(0.0, -y, 0.0),
                ]),
            ));
            palms.push(LinkGoal {
                link: link(&format!("{side}_palm_pad"))?,
                pose: Isometry3::from_parts(Translation3::from(palm), turn),
                orientation: true,
            });
        }
        let pelvis = Isometry3::translation(
            feet_at.x - 0.02,
            0.0,
            feet_at.z + radius + 0.005 + 0.135 + 0.74,
        );
        let mut seed = [0.0; NUM_SLOTS];
        for (name, v) in [
            ("RSP", -1.0),
            ("LSP", -1.0),
            ("REB", -1.2),
            ("LEB", -1.2),
            ("RKN", 0.3),
            ("LKN", 0.3),
        ] {
            seed[slot_of(name).ok_or_else(|| format!("no joint {name}"))?] = v;
        }
        let pair = |v: Vec<LinkGoal>| [v[0], v[1]];
        Ok(Self {
            feet: pair(feet),
            palms: pair(palms),
            pelvis,
            seed,
        })
    }

    /// As whole-body IK goals: all four links are supports (the hands hold the rung), nothing else.
    pub fn goals(&self) -> Goals {
        Goals {
            supports: vec![self.feet[0], self.feet[1], self.palms[0], self.palms[1]],
            ..Goals::default()
        }
    }
}
