//! Clearance between the robot and its scene: the model's collision primitives as the physics'
//! own geometry (parry3d, the library under rapier3d), so that a planner and the simulator agree
//! on what touches what.

use nalgebra::Isometry3;
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::shape::SharedShape;

use crate::Robot;
use crate::robot::ShapeKind;
use crate::scene::{ScenePart, SceneShape};

/// `iso` as parry's pose (f32: micrometres at the scale of a robot).
pub fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// A model primitive as parry's shape, and the pose of that shape in the primitive's frame
/// (parry's cylinders run along y, ours along z).
pub fn shape_of(kind: &ShapeKind) -> (SharedShape, Pose) {
    let none = Pose::IDENTITY;
    match *kind {
        ShapeKind::Cuboid(h) => (
            SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
            none,
        ),
        ShapeKind::Cylinder { radius, length } => (
            SharedShape::cylinder(length as f32 / 2.0, radius as f32),
            Pose::from_parts(
                Vector::ZERO,
                parry3d::math::Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
            ),
        ),
        ShapeKind::Capsule { radius, length } => (
            SharedShape::capsule_z(length as f32 / 2.0, radius as f32),
            none,
        ),
        ShapeKind::Sphere(r) => (SharedShape::ball(r as f32), none),
    }
}

/// The closest approach of a robot link to a scene part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// The robot's link (index into [`Robot::links`]).
    pub link: usize,
    /// The scene part.
    pub part: ScenePart,
    /// Their distance, m (0 when they touch or overlap).
    pub distance: f64,
}

/// Every collision shape of a robot and of a scene, built once; distances at any pose.
pub struct Clearance {
    /// Per robot shape: its link, shape, and pose in the link frame.
    robot: Vec<(usize, SharedShape, Isometry3<f64>)>,
    /// Per scene shape: its part, shape, world pose and bounding box.
    scene: Vec<(ScenePart, SharedShape, Pose, Aabb)>,
}

impl Clearance {
    /// The shapes of `robot` and of `scene` (see [`crate::Scene::shapes`]).
    pub fn new(robot: &Robot, scene: &[SceneShape]) -> Self {
        let robot = robot
            .links
            .iter()
            .enumerate()
            .flat_map(|(l, link)| {
                link.shapes.iter().map(move |s| {
                    let (shape, offset) = shape_of(&s.kind);
                    (l, shape, s.pose * iso_of(&offset))
                })
            })
            .collect();
        let scene = scene
            .iter()
            .map(|s| {
                let (shape, offset) = shape_of(&s.kind);
                let at = pose_of(&s.pose) * offset;
                let aabb = shape.compute_aabb(&at);
                (s.part, shape, at, aabb)
            })
            .collect();
        Self { robot, scene }
    }

    /// The closest link–part pair nearer than `within` m at link poses `poses` (from
    /// [`Robot::forward_kinematics`]), leaving out the pairs `ignore` names (a foot on its rung, a
    /// hand on the rung it holds). Pairs whose bounding boxes are farther apart are not measured.
    pub fn closest(
        &self,
        poses: &[Isometry3<f64>],
        within: f64,
        ignore: impl Fn(usize, ScenePart) -> bool,
    ) -> Option<Closest> {
        let mut best: Option<Closest> = None;
        for (link, shape, in_link) in &self.robot {
            let at = pose_of(&(poses[*link] * in_link));
            let near = shape.compute_aabb(&at).loosened(within as f32);
            for (part, other, where_, aabb) in &self.scene {
                if !near.intersects(aabb) || ignore(*link, *part) {
                    continue;
                }
                // Every pair of these primitives is supported by parry's dispatcher.
                let Ok(d) = parry3d::query::distance(&at, shape.as_ref(), where_, other.as_ref())
                else {
                    continue;
                };
                let d = f64::from(d.distance);
                if d < within && best.is_none_or(|b| d < b.distance) {
                    best = Some(Closest {
                        link: *link,
                        part: *part,
                        distance: d,
                    });
                }
            }
        }
        best
    }
}

/// parry's pose back as nalgebra's.
fn iso_of(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        nalgebra::Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scene;
    use hubo_ipc::wire::NUM_SLOTS;

    /// Standing at home on the floor, the soles touch it, the feet's boxes are 1 cm above it, and
    /// the ladder 0.4 m ahead is far from everything.
    #[test]
    fn standing_at_home_only_the_soles_touch_the_floor() {
        let robot = Robot::drchubo();
        let scene = Scene {
            ladder: Some(crate::scene::Ladder::default()),
            ..Scene::default()
        };
        let clearance = Clearance::new(&robot, &scene.shapes());
        let q = [0.0; NUM_SLOTS];
        let base = Isometry3::translation(0.0, 0.0, 0.0);
        let poses0 = robot.forward_kinematics(&q, &base);
        // The pelvis height that puts the soles' bottoms on the floor.
        let sole = robot.link("r_foot_pad").unwrap();
        let z = -(poses0[sole].translation.z - 0.005);
        let poses = robot.forward_kinematics(&q, &Isometry3::translation(0.0, 0.0, z));
        let pads = [sole, robot.link("l_foot_pad").unwrap()];
        let on_floor = clearance
            .closest(&poses, 1.0, |l, p| {
                !(p == ScenePart::Floor && pads.contains(&l))
            })
            .unwrap();
        assert!(on_floor.distance < 1e-4, "{on_floor:?}");
        let other = clearance
            .closest(&poses, 1.0, |l, p| {
                p == ScenePart::Floor && pads.contains(&l)
            })
            .unwrap();
        // Next nearest: a foot's box, 1 cm above its pad's bottom.
        assert!((other.distance - 0.01).abs() < 1e-4, "{other:?}");
        assert!(robot.links[other.link].name.ends_with("_foot"), "{other:?}");
        // Nothing reaches the ladder 0.4 m ahead.
        let ladder = clearance.closest(&poses, 1.0, |_, p| p == ScenePart::Floor);
        assert!(ladder.is_some_and(|c| c.distance > 0.2), "{ladder:?}");
    }
}
