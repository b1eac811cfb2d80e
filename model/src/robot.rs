//! The robot's kinematic tree, parsed from URDF: links with mass, inertia and collision shapes;
//! joints with their axis, limits and the Hubo-ACH slot that drives them. Forward kinematics,
//! centre of mass and total mass, shared by the simulator and the stability estimator.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};

use hubo_ipc::slots::{NUM_SLOTS, slot_of};

use crate::FileError;

/// A collision primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// Half extents along x, y, z.
    Cuboid(Vector3<f64>),
    /// Radius and full length along the shape frame's z.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Length, m.
        length: f64,
    },
    /// Radius and full length of the cylinder part along z.
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Length, m.
        length: f64,
    },
    /// Radius.
    Sphere(f64),
}

/// A collision shape and where it sits in its link's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    /// The primitive.
    pub kind: ShapeKind,
    /// Pose in the link frame.
    pub pose: Isometry3<f64>,
}

/// A rigid link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// URDF name.
    pub name: String,
    /// Mass, kg (0 for frames such as `imu`).
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Point3<f64>,
    /// Inertia about the centre of mass, in the link frame.
    pub inertia: Matrix3<f64>,
    /// Collision shapes.
    pub shapes: Vec<Shape>,
}

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotates about `axis`.
    Revolute,
    /// Rigid.
    Fixed,
}

/// Which Hubo-ACH slot drives a joint: angle = multiplier × slot value + offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// The slot.
    pub slot: usize,
    /// URDF `mimic` multiplier (1 for a joint named after its slot).
    pub multiplier: f64,
    /// URDF `mimic` offset, rad.
    pub offset: f64,
}

/// A joint between two links.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Revolute or fixed.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Child frame at angle 0, in the parent frame.
    pub origin: Isometry3<f64>,
    /// Rotation axis in the child frame (= joint frame).
    pub axis: Unit<Vector3<f64>>,
    /// Lower, upper position limits, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// Torque limit, N·m.
    pub effort: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
    /// The driving slot, for revolute joints whose name (or mimic master) is a Hubo-ACH name.
    pub drive: Option<Drive>,
}

/// The whole tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Robot name.
    pub name: String,
    /// Links; `links[root]` is the floating base (the pelvis).
    pub links: Vec<Link>,
    /// Joints, parents before children.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// Per link, the joint whose child it is (`None` for the root).
    pub parent_joint: Vec<Option<usize>>,
}

/// The text of our DRC-Hubo-class URDF (`model/data/drchubo.urdf`).
pub const DRCHUBO_URDF: &str = include_str!("../data/drchubo.urdf");

fn iso(xyz: &[f64; 3], rpy: &[f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2])),
    )
}

impl Robot {
    /// Our DRC-Hubo-class robot (`model/data/drchubo.urdf`, built into the binary).
    pub fn drchubo() -> Self {
        Self::from_urdf(DRCHUBO_URDF, "model/data/drchubo.urdf").expect("the shipped URDF is valid")
    }

    /// Parses URDF text; `file` names it in errors.
    pub fn from_urdf(text: &str, file: &str) -> Result<Self, FileError> {
        let err = |message: String| FileError::new(file, 0, message);
        let urdf =
            urdf_rs::read_from_string(text).map_err(|e| err(format!("not valid URDF: {e}")))?;
        let mut links = Vec::with_capacity(urdf.links.len());
        for l in &urdf.links {
            let i = &l.inertial;
            let frame = iso(&i.origin.xyz, &i.origin.rpy);
            let r = frame.rotation.to_rotation_matrix();
            let local = Matrix3::new(
                i.inertia.ixx,
                i.inertia.ixy,
                i.inertia.ixz,
                i.inertia.ixy,
                i.inertia.iyy,
                i.inertia.iyz,
                i.inertia.ixz,
                i.inertia.iyz,
                i.inertia.izz,
            );
            let shapes = l
                .collision
                .iter()
                .map(|c| {
                    let kind = match &c.geometry {
                        urdf_rs::Geometry::Box { size } => Ok(ShapeKind::Cuboid(Vector3::new(size[0], size[1], size[2]) / 2.0)),
                        urdf_rs::Geometry::Cylinder { radius, length } => Ok(ShapeKind::Cylinder { radius: *radius, length: *length }),
                        urdf_rs::Geometry::Capsule { radius, length } => Ok(ShapeKind::Capsule { radius: *radius, length: *length }),
                        urdf_rs::Geometry::Sphere { radius } => Ok(ShapeKind::Sphere(*radius)),
                        _ => Err(err(format!("link '{}': only box, cylinder, capsule and sphere collision shapes are supported", l.name))),
                    }?;
                    Ok(Shape { kind, pose: iso(&c.origin.xyz, &c.origin.rpy) })
                })
                .collect::<Result<Vec<_>, FileError>>()?;
            links.push(Link {
                name: l.name.clone(),
                mass: i.mass.value,
                com: Point3::from(frame.translation.vector),
                inertia: r.matrix() * local * r.matrix().transpose(),
                shapes,
            });
        }
        let index = |name: &str| links.iter().position(|l| l.name == name);
        let mut joints = Vec::with_capacity(urdf.joints.len());
        for j in &urdf.joints {
            let parent = index(&j.parent.link).ok_or_else(|| {
                err(format!(
                    "joint '{}': unknown parent link '{}'",
                    j.name, j.parent.link
                ))
            })?;
            let child = index(&j.child.link).ok_or_else(|| {
                err(format!(
                    "joint '{}': unknown child link '{}'",
                    j.name, j.child.link
                ))
            })?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                _ => {
                    return Err(err(format!(
                        "joint '{}': only revolute, continuous and fixed joints are supported",
                        j.name
                    )));
                }
            };
            let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = Unit::try_new(axis, 1e-9)
                .ok_or_else(|| err(format!("joint '{}': zero axis", j.name)))?;
            let drive = match (&j.mimic, kind) {
                (_, JointKind::Fixed) => None,
                (Some(m), _) => slot_of(&m.joint).map(|slot| Drive {
                    slot,
                    multiplier: m.multiplier.unwrap_or(1.0),
                    offset: m.offset.unwrap_or(0.0),
                }),
                (None, _) => slot_of(&j.name).map(|slot| Drive {
                    slot,
                    multiplier: 1.0,
                    offset: 0.0,
                }),
            };
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                origin: iso(&j.origin.xyz, &j.origin.rpy),
                axis,
                lower: j.limit.lower,
                upper: j.limit.upper,
                effort: j.limit.effort,
                velocity: j.limit.velocity,
                drive,
            });
        }
        let mut parent_joint = vec![None; links.len()];
        for (ji, j) in joints.iter().enumerate() {
            if parent_joint[j.child].replace(ji).is_some() {
                return Err(err(format!(
                    "link '{}' has two parent joints",
                    links[j.child].name
                )));
            }
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|l| parent_joint[*l].is_none())
            .collect();
        let [root] = roots[..] else {
            return Err(err(format!(
                "the tree must have exactly one root link, found {}",
                roots.len()
            )));
        };
        // Order joints parents-first, so forward kinematics is one pass.
        let mut ordered = Vec::with_capacity(joints.len());
        let mut frontier = vec![root];
        while let Some(l) = frontier.pop() {
            for (ji, j) in joints.iter().enumerate() {
                if j.parent == l {
                    ordered.push(ji);
                    frontier.push(j.child);
                }
            }
        }
        if ordered.len() != joints.len() {
            return Err(err("the joints do not form a tree".into()));
        }
        let joints: Vec<Joint> = ordered.iter().map(|&i| joints[i].clone()).collect();
        let mut parent_joint = vec![None; links.len()];
        for (ji, j) in joints.iter().enumerate() {
            parent_joint[j.child] = Some(ji);
        }
        Ok(Self {
            name: urdf.name,
            links,
            joints,
            root,
            parent_joint,
        })
    }

    /// Index of the link called `name`.
    pub fn link(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// The half length and half width of the box of link `name` (a sole pad), m: where a centre
    /// of pressure on it can be.
    pub fn box_half_extents(&self, name: &str) -> Option<[f64; 2]> {
        self.links[self.link(name)?]
            .shapes
            .iter()
            .find_map(|s| match s.kind {
                ShapeKind::Cuboid(h) => Some([h.x, h.y]),
                _ => None,
            })
    }

    /// A joint's angle for the slot values `q` (0 for fixed and undriven joints).
    pub fn joint_angle(&self, joint: &Joint, q: &[f64; NUM_SLOTS]) -> f64 {
        match (joint.kind, joint.drive) {
            (JointKind::Revolute, Some(d)) => d.multiplier * q[d.slot] + d.offset,
            _ => 0.0,
        }
    }

    /// Pose of every link in the world, for slot values `q` and the root's pose `base`.
    pub fn forward_kinematics(
        &self,
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
    ) -> Vec<Isometry3<f64>> {
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        self.forward_kinematics_into(q, base, &mut poses);
        poses
    }

    /// [`Robot::forward_kinematics`] into `poses` (one per link), without allocating.
    pub fn forward_kinematics_into(
        &self,
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
        poses: &mut [Isometry3<f64>],
    ) {
        poses[self.root] = *base;
        for j in &self.joints {
            let rot = UnitQuaternion::from_axis_angle(&j.axis, self.joint_angle(j, q));
            poses[j.child] = poses[j.parent] * j.origin * rot;
        }
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }

    /// Centre of mass in the world, for link poses from [`Robot::forward_kinematics`].
    pub fn center_of_mass(&self, poses: &[Isometry3<f64>]) -> Point3<f64> {
        let m = self.total_mass();
        let sum = self
            .links
            .iter()
            .zip(poses)
            .fold(Vector3::zeros(), |acc, (l, p)| {
                acc + (p * l.com).coords * l.mass
            });
        Point3::from(sum / m)
    }

    /// Moment of inertia of everything beyond joint `joint` about its axis, kg·m², at `poses`
    /// (from [`Robot::forward_kinematics`]): the inertia the joint's motor moves when the rest of
    /// the robot stands still.
    pub fn subtree_inertia(&self, joint: usize, poses: &[Isometry3<f64>]) -> f64 {
        let j = &self.joints[joint];
        let frame = poses[j.child];
        let axis = frame.rotation * j.axis.into_inner();
        let origin = frame.translation.vector;
        let mut inside = vec![false; self.links.len()];
        inside[j.child] = true;
        // Joints are ordered parents first, so one pass marks every descendant.
        for k in &self.joints {
            if inside[k.parent] {
                inside[k.child] = true;
            }
        }
        let mut total = 0.0;
        for (l, link) in self.links.iter().enumerate().filter(|(l, _)| inside[*l]) {
            let r = poses[l].rotation.to_rotation_matrix();
            let about_com = axis.dot(&(r.matrix() * link.inertia * r.matrix().transpose() * axis));
            let offset = (poses[l] * link.com).coords - origin;
            let perpendicular = offset - axis * offset.dot(&axis);
            total += about_com + link.mass * perpendicular.norm_squared();
        }
        total
    }

    /// Slots driven by some joint of this robot.
    pub fn driven_slots(&self) -> [bool; NUM_SLOTS] {
        let mut out = [false; NUM_SLOTS];
        for j in &self.joints {
            if let Some(d) = j.drive {
                out[d.slot] = true;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointTable;
    use crate::drchubo_urdf::{HOME_PELVIS_HEIGHT, generate};

    #[test]
    fn committed_urdf_matches_its_generator() {
        let generated = generate(&JointTable::drchubo());
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/drchubo.urdf");
        if std::env::var_os("HUBO_REGENERATE_URDF").is_some() {
            std::fs::write(path, &generated).unwrap();
        }
        assert!(
            generated == DRCHUBO_URDF,
            "model/data/drchubo.urdf is stale: run HUBO_REGENERATE_URDF=1 cargo test -p hubo-model"
        );
    }

    #[test]
    fn mass_and_structure_follow_table_6_1() {
        let r = Robot::drchubo();
        let m = r.total_mass();
        assert!((m - 48.0).abs() < 1.0, "total mass {m}");
        assert_eq!(r.links[r.root].name, "pelvis");
        let mass = |n: &str| r.links[r.link(n).unwrap()].mass;
        assert_eq!(
            (mass("l_thigh"), mass("l_shank"), mass("l_foot")),
            (5.1, 4.0, 2.2)
        );
        assert_eq!((mass("r_upper_arm"), mass("r_forearm")), (3.5, 2.0));
        // Every joint of the joint table but the (optional) neck is driven by a URDF joint.
        let driven = r.driven_slots();
        let table = JointTable::drchubo();
        for slot in 0..NUM_SLOTS {
            let name = hubo_ipc::JOINT_NAMES[slot];
            if table.limits(slot).is_some() && table.part(slot) != Some(crate::JointPart::Neck) {
                assert!(driven[slot], "{name} has no URDF joint");
            }
        }
        // Three fingers of two phalanges per hand: six joints driven by RF1 / RF2.
        let rf = r
            .joints
            .iter()
            .filter(|j| {
                j.drive.is_some_and(|d| {
                    d.slot == slot_of("RF1").unwrap() || d.slot == slot_of("RF2").unwrap()
                })
            })
            .count();
        assert_eq!(rf, 6);
    }

    #[test]
    fn home_pose_stands_on_its_soles_with_com_over_the_feet() {
        let r = Robot::drchubo();
        let base = Isometry3::translation(0.0, 0.0, HOME_PELVIS_HEIGHT);
        let poses = r.forward_kinematics(&[0.0; NUM_SLOTS], &base);
        for side in ["l", "r"] {
            let pad = &r.links[r.link(&format!("{side}_foot_pad")).unwrap()];
            let ShapeKind::Cuboid(h) = pad.shapes[0].kind else {
                panic!()
            };
            let bottom = (poses[r.link(&format!("{side}_foot_pad")).unwrap()]
                * Point3::new(0.0, 0.0, -h.z))
            .z;
            assert!(bottom.abs() < 1e-12, "{side} sole at {bottom}");
        }
        let com = r.center_of_mass(&poses);
        assert!(com.x.abs() < 0.03 && com.y.abs() < 1e-9, "{com}");
    }

    #[test]
    fn forward_kinematics_turns_joints_about_their_axes() {
        let r = Robot::drchubo();
        let mut q = [0.0; NUM_SLOTS];
        q[slot_of("REB").unwrap()] = -std::f64::consts::FRAC_PI_2;
        let poses = r.forward_kinematics(&q, &Isometry3::identity());
        let elbow = poses[r.link("r_forearm").unwrap()];
        let wrist = poses[r.link("r_wrist_yaw").unwrap()];
        // Elbow bent -90° about y: the forearm points forward (+x), the wrist 0.28 m ahead.
        let d = wrist.translation.vector - elbow.translation.vector;
        assert!((d - Vector3::new(0.28, 0.0, 0.0)).norm() < 1e-9, "{d}");
    }

    #[test]
    fn subtree_inertia_of_a_hanging_arm_about_its_yaw_axis() {
        let r = Robot::drchubo();
        let poses = r.forward_kinematics(&[0.0; NUM_SLOTS], &Isometry3::identity());
        let rsy = r.joints.iter().position(|j| j.name == "RSY").unwrap();
        let i = r.subtree_inertia(rsy, &poses);
        // Upper arm and forearm spin about their own axes (m r²/2); the hand and fingers sit ahead.
        assert!(
            i > 3.5 * 0.045f64.powi(2) / 2.0 + 2.0 * 0.04f64.powi(2) / 2.0 && i < 0.05,
            "{i}"
        );
        // Bending the elbow 90° puts the forearm's mass 0.14 m off the axis: more inertia.
        let mut q = [0.0; NUM_SLOTS];
        q[slot_of("REB").unwrap()] = -std::f64::consts::FRAC_PI_2;
        let bent = r.subtree_inertia(rsy, &r.forward_kinematics(&q, &Isometry3::identity()));
        assert!(bent > i + 2.0 * 0.1 * 0.1, "{bent} vs {i}");
    }

    #[test]
    fn bad_urdf_is_refused() {
        assert!(Robot::from_urdf("<robot name=\"x\"><link name=\"a\"/><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>", "x.urdf").unwrap_err().to_string().contains("unknown child link 'b'"));
        assert!(Robot::from_urdf("not xml", "x.urdf").is_err());
    }
}
