//! Building the rapier world from the model and scene, stepping it, and reading the sensors.

use hubo_drivers::{
    Backend, BackendError, BoardCommand, Command, Hold, HoldAt, Measured, Refusal, follow,
};
use hubo_ipc::wire::{
    BaseState, ContactPoint, FtState, ImuState, MAX_PAD_CONTACTS, NUM_SLOTS, PadContacts,
    backend_kind,
};
use hubo_model::collide::{pose_of, shape_of};
use hubo_model::robot::{Drive, JointKind, ShapeKind};
use hubo_model::{JointLimits, JointPart, JointTable, Robot, Scene, SettingError};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rapier3d::glamx::glam::{Mat3, Quat, Vec3};
use rapier3d::prelude::*;

use crate::servo::Servo;
pub use hubo_model::sim::SimConfig;

/// A simulator that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A setting out of range.
    #[error(transparent)]
    Setting(#[from] SettingError),
    /// A start angle outside the joint's limits.
    #[error(
        "scene start.joints: {joint} = {value} rad is outside the joint's limits [{lower}, {upper}]"
    )]
    StartAngle {
        /// Joint name as given.
        joint: String,
        /// Value, rad.
        value: f64,
        /// Lower limit, rad.
        lower: f64,
        /// Upper limit, rad.
        upper: f64,
    },
    /// The model and the joint table disagree.
    #[error("{0}")]
    Model(String),
}

/// How a joint is simulated: in a multibody (reduced coordinates), or as an impulse joint between
/// two bodies (the joints of `SimConfig::split_at`). By default the body and legs, each arm and
/// each hand (palm and six phalanges) are multibodies of their own, joined at the shoulder and
/// wrist pitch: rapier rebuilds each multibody's dense mass matrix every step, so five small
/// ones cost far less than one big one, while finger loads stay exact (light phalanges on
/// impulse joints give way under a held bar).
#[derive(Clone, Copy)]
enum Handle {
    Multibody(MultibodyJointHandle),
    Impulse {
        parent: RigidBodyHandle,
        child: RigidBodyHandle,
        axis: Vec3,
        anchor: Vec3,
    },
}

struct SimJoint {
    handle: Handle,
    drive: Drive,
    servo: Servo,
    max_torque: f32,
    motor_gain: f32,
    /// Whether rapier's multibody applies the velocity loop's damping (implicitly).
    damped_by_multibody: bool,
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    /// Joint axis in the child body's frame.
    axis: Vec3,
    /// Whether this joint's angle is the slot's measured position (the joint named after it).
    is_master: bool,
}

struct Pad {
    /// The pad's collider (its contact points are the touch sensors).
    collider: ColliderHandle,
    /// Every collider beyond the FT sensor (the pad, the foot or palm, the fingers): the wrench
    /// the sensor measures is that of all their contacts.
    beyond: Vec<ColliderHandle>,
    /// Body the sensor is fixed to, and the sensor frame in that body's frame.
    body: RigidBodyHandle,
    sensor_in_body: Pose,
    /// The pad's own frame in the body's frame.
    pad_in_body: Pose,
    /// A hand's phalanges: their colliders and `ContactPoint::part` numbers.
    fingers: Vec<(ColliderHandle, u32)>,
    force: Vec3,
    torque: Vec3,
    /// Contact points of the latest physics step, in the pad frame.
    contacts: PadContacts,
}

/// See the crate docs.
pub struct SimBackend {
    world: PhysicsWorld,
    joints: Vec<SimJoint>,
    pelvis: RigidBodyHandle,
    /// The torso's body, and a push waiting for the next physics step (an impulse, N·s).
    torso: RigidBodyHandle,
    push: Option<Vec3>,
    /// FT sensors in Hubo-ACH's order: RHFT, LHFT, RFFT, LFFT.
    pads: [Pad; 4],
    /// The joint table's limits: what `write` accepts.
    limits: [Option<JointLimits>; NUM_SLOTS],
    target: [f64; NUM_SLOTS],
    /// Slots with no URDF joint (the neck): ideal, velocity-limited followers.
    ideal: [bool; NUM_SLOTS],
    ideal_position: [f64; NUM_SLOTS],
    velocity_limit: [f64; NUM_SLOTS],
    /// The scene's loose bars.
    bars: Vec<RigidBodyHandle>,
    /// Each robot collider's link (for naming what touches the scene).
    collider_links: Vec<(ColliderHandle, usize)>,
    started: bool,
    cfg: SimConfig,
}

fn f64s(v: Vec3) -> [f64; 3] {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn v3(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

fn mat3(m: &Matrix3<f64>) -> Mat3 {
    Mat3::from_cols_array(&[
        m[(0, 0)] as f32,
        m[(1, 0)] as f32,
        m[(2, 0)] as f32,
        m[(0, 1)] as f32,
        m[(1, 1)] as f32,
        m[(2, 1)] as f32,
        m[(0, 2)] as f32,
        m[(1, 2)] as f32,
        m[(2, 2)] as f32,
    ])
}

/// A rapier collider for a model primitive at `pose` (relative to its body, or the world for
/// scene shapes), the model's own conversion (so the climb planner's clearance is the physics').
fn collider_for(kind: &ShapeKind, pose: Pose) -> ColliderBuilder {
    let (shape, in_primitive) = shape_of(kind);
    ColliderBuilder::new(shape).position(pose * in_primitive)
}

/// Closer than this, m, two colliders touch (a standing sole rests 1 mm from the floor, in the
/// solver's contact skin).
pub const TOUCHING: f32 = 0.002;

const ROBOT: Group = Group::GROUP_1;
const SCENE: Group = Group::GROUP_2;

impl SimBackend {
    /// Builds the robot of `robot` with the limits of `table`, standing at home in `scene`.
    pub fn new(
        robot: &Robot,
        table: &JointTable,
        scene: &Scene,
        cfg: SimConfig,
    ) -> Result<Self, SimError> {
        if !(1e-4..=0.01).contains(&cfg.dt) {
            return Err(SimError::Setting(SettingError {
                key: "sim.dt",
                value: cfg.dt.to_string(),
                limit: "must be between 0.0001 and 0.01 s",
            }));
        }
        for name in &cfg.split_at {
            let slot = hubo_ipc::slot_of(name).ok_or_else(|| {
                SimError::Setting(SettingError {
                    key: "sim.split_at",
                    value: name.clone(),
                    limit: "is not a Hubo-ACH joint name",
                })
            })?;
            let canonical = hubo_ipc::JOINT_NAMES[slot];
            if table.part(slot) == Some(JointPart::Finger) {
                return Err(SimError::Setting(SettingError {
                    key: "sim.split_at",
                    value: name.clone(),
                    limit: "finger joints always stay in their hand's multibody",
                }));
            }
            if !robot.joints.iter().any(|j| j.name == canonical) {
                return Err(SimError::Setting(SettingError {
                    key: "sim.split_at",
                    value: name.clone(),
                    limit: "is not a joint of the robot model",
                }));
            }
        }
        if !(1..=50).contains(&cfg.solver_iterations) {
            return Err(SimError::Setting(SettingError {
                key: "sim.solver_iterations",
                value: cfg.solver_iterations.to_string(),
                limit: "must be 1-50",
            }));
        }
        for (field, v) in [
            ("sim.motor_gain_legs", cfg.motor_gain_legs),
            ("sim.motor_gain_arms", cfg.motor_gain_arms),
            ("sim.motor_gain_hands", cfg.motor_gain_hands),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return Err(SettingError::new(field, v, "must be > 0 and < 1e6").into());
            }
        }
        if let Some(t) = cfg.finger_torque_limit
            && !(t.is_finite() && t > 0.0 && t <= 100.0)
        {
            return Err(SimError::Setting(SettingError {
                key: "sim.finger_torque_limit",
                value: t.to_string(),
                limit: "must be > 0 and ≤ 100 N·m",
            }));
        }
        for name in cfg.joint_gains.keys() {
            if hubo_ipc::slot_of(name).is_none() {
                return Err(SimError::Setting(SettingError {
                    key: "sim.joint_gains",
                    value: name.clone(),
                    limit: "is not a Hubo-ACH joint name",
                }));
            }
        }

        // Start angles by slot; the daemon takes them as its first references.
        let mut start = [0.0; NUM_SLOTS];
        for (name, &value) in &scene.start.joints {
            let slot = hubo_ipc::slot_of(name).ok_or_else(|| {
                SimError::Setting(SettingError {
                    key: "scene start.joints",
                    value: name.clone(),
                    limit: "is not a Hubo-ACH joint name",
                })
            })?;
            let lim = table.limits(slot).ok_or_else(|| {
                SimError::Setting(SettingError {
                    key: "scene start.joints",
                    value: name.clone(),
                    limit: "is not a joint of this robot",
                })
            })?;
            if !lim.contains(value) {
                return Err(SimError::StartAngle {
                    joint: name.clone(),
                    value,
                    lower: lim.lower,
                    upper: lim.upper,
                });
            }
            start[slot] = value;
        }
        let mut world = PhysicsWorld {
            gravity: Vec3::new(0.0, 0.0, -9.81),
            ..PhysicsWorld::default()
        };
        world.integration_parameters.dt = cfg.dt as f32;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations;
        // One Coulomb friction constraint per contact point: rapier's default "simplified" model
        // (one per manifold plus a twist constraint) lets standing feet creep and turn.
        world.integration_parameters.friction_model = FrictionModel::Coulomb;

        for s in scene.shapes() {
            let c = collider_for(&s.kind, pose_of(&s.pose))
                .friction(s.friction as f32)
                .collision_groups(InteractionGroups::new(
                    SCENE,
                    Group::ALL,
                    InteractionTestMode::And,
                ));
            world.colliders.insert(c);
        }

        // Loose bars: free bodies in the scene's collision group (rapier's cylinder lies along y).
        let mut bars = Vec::new();
        for b in &scene.bars {
            let [x, y, z] = b.center.map(|v| v as f32);
            let turn = match b.axis.as_str() {
                "x" => Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2),
                "z" => Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
                _ => Quat::IDENTITY,
            };
            let body = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(Pose::from_parts(Vec3::new(x, y, z), turn))
                    .can_sleep(false),
            );
            let c = ColliderBuilder::cylinder(b.length as f32 / 2.0, b.diameter as f32 / 2.0)
                .mass(b.mass as f32)
                .friction(b.friction as f32)
                .collision_groups(InteractionGroups::new(
                    SCENE,
                    Group::ALL,
                    InteractionTestMode::And,
                ));
            world
                .colliders
                .insert_with_parent(c, body, &mut world.bodies);
            bars.push(body);
        }

        // Links joined by fixed joints become one rigid body (pads and sensor frames).
        let base = match scene.start.base {
            Some([x, y, z, r, p, yaw]) => Isometry3::from_parts(
                nalgebra::Translation3::new(x, y, z),
                nalgebra::UnitQuaternion::from_euler_angles(r, p, yaw),
            ),
            None => Isometry3::translation(
                0.0,
                0.0,
                hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT + 0.001,
            ),
        };
        let poses = robot.forward_kinematics(&start, &base);
        let n = robot.links.len();
        // Per link: (the link that owns its rigid body, this link's frame in that body's frame).
        let mut owner: Vec<(usize, Isometry3<f64>)> =
            (0..n).map(|l| (l, Isometry3::identity())).collect();
        for j in &robot.joints {
            if j.kind == JointKind::Fixed {
                let (o, off) = owner[j.parent];
                owner[j.child] = (o, off * j.origin);
            }
        }
        let mut bodies: Vec<Option<RigidBodyHandle>> = vec![None; n];
        for l in 0..n {
            if owner[l].0 != l {
                continue;
            }
            // Mass properties of the link and everything fixed to it, in the body frame.
            let mut mp = MassProperties::default();
            for m in 0..n {
                let (o, off) = owner[m];
                if o != l || robot.links[m].mass <= 0.0 {
                    continue;
                }
                let link = &robot.links[m];
                let local = MassProperties::with_inertia_matrix(
                    v3(&link.com.coords),
                    link.mass as f32,
                    mat3(&link.inertia),
                );
                mp += local.transform_by(&pose_of(&off));
            }
            let rb = RigidBodyBuilder::dynamic()
                .pose(pose_of(&poses[l]))
                .can_sleep(false)
                .additional_mass_properties(mp);
            bodies[l] = Some(world.bodies.insert(rb));
        }
        let mut collider_links = Vec::new();
        for m in 0..n {
            let (o, off) = owner[m];
            let body = bodies[o].expect("owner has a body");
            for s in &robot.links[m].shapes {
                let c = collider_for(&s.kind, pose_of(&(off * s.pose)))
                    .density(0.0)
                    .friction(2.0)
                    .collision_groups(InteractionGroups::new(
                        ROBOT,
                        SCENE,
                        InteractionTestMode::And,
                    ));
                let h = world
                    .colliders
                    .insert_with_parent(c, body, &mut world.bodies);
                collider_links.push((h, m));
            }
        }

        let finger_slots =
            ["RF1", "RF2", "LF1", "LF2"].map(|n| hubo_ipc::slot_of(n).expect("finger slot"));
        let split: Vec<usize> = cfg
            .split_at
            .iter()
            .filter_map(|n| hubo_ipc::slot_of(n))
            .collect();
        let mut joints = Vec::new();
        // (child body, start angle) of each multibody joint.
        let mut start_dofs = Vec::new();
        for j in &robot.joints {
            if j.kind != JointKind::Revolute {
                continue;
            }
            let parent = bodies[owner[j.parent].0].expect("body");
            let child = bodies[j.child]
                .ok_or_else(|| SimError::Model(format!("joint {} has no child body", j.name)))?;
            let anchor1 = owner[j.parent].1 * j.origin;
            let axis = v3(&j.axis.into_inner());
            let joint = RevoluteJointBuilder::new(axis)
                .local_anchor1(v3(&anchor1.translation.vector))
                .local_anchor2(Vec3::ZERO)
                .contacts_enabled(false)
                .limits([j.lower as f32, j.upper as f32]);
            let Some(drive) = j.drive else {
                return Err(SimError::Model(format!(
                    "joint {} is not driven by any Hubo-ACH slot",
                    j.name
                )));
            };
            let handle = if split.contains(&drive.slot) {
                {
                    world.impulse_joints.insert(parent, child, joint, true);
                    Handle::Impulse {
                        parent,
                        child,
                        axis,
                        anchor: v3(&anchor1.translation.vector),
                    }
                }
            } else {
                let h = world
                    .multibody_joints
                    .insert(parent, child, joint, true)
                    .ok_or_else(|| SimError::Model(format!("rapier refused joint {}", j.name)))?;
                start_dofs.push((child, robot.joint_angle(j, &start)));
                Handle::Multibody(h)
            };
            let name = hubo_ipc::JOINT_NAMES[drive.slot];
            let lim = table.limits(drive.slot).ok_or_else(|| {
                SimError::Model(format!("joint {name} is not in the joint table"))
            })?;
            let finger = finger_slots.contains(&drive.slot);
            let motor_gain = match table.part(drive.slot) {
                _ if finger => cfg.motor_gain_hands,
                Some(JointPart::Wrist | JointPart::Finger) => cfg.motor_gain_hands,
                Some(JointPart::Shoulder | JointPart::Elbow) => cfg.motor_gain_arms,
                _ => cfg.motor_gain_legs,
            };
            let max_torque = if finger {
                cfg.finger_torque_limit.unwrap_or(lim.torque)
            } else {
                lim.torque
            };
            let gains = cfg.joint_gains.get(name).copied().unwrap_or(cfg.gains);
            joints.push(SimJoint {
                handle,
                drive,
                servo: Servo::new(gains),
                max_torque: max_torque as f32,
                motor_gain: motor_gain as f32,
                damped_by_multibody: matches!(handle, Handle::Multibody(_)),
                parent,
                child,
                axis,
                is_master: j.name == name,
            });
        }
        for j in joints.iter().filter(|j| j.damped_by_multibody) {
            if let Handle::Multibody(h) = j.handle {
                let (mb, link_id) = world.multibody_joints.get_mut(h).expect("joint");
                let dof = mb.link(link_id).expect("link").assembly_id();
                mb.damping_mut()[dof] = j.motor_gain;
            }
        }
        let pelvis = bodies[robot.root].expect("root body");
        let torso = robot
            .link("torso")
            .and_then(|l| bodies[owner[l].0])
            .ok_or_else(|| SimError::Model("the model has no torso".into()))?;
        if world.multibody_joints.rigid_body_link(pelvis).is_none() {
            return Err(SimError::Model("the pelvis is not in a multibody".into()));
        }
        // Rapier's multibodies start at angle 0 whatever the bodies' poses: move their
        // coordinates to the start angles, then their bodies to match.
        let links: Vec<(MultibodyLinkId, f64)> = start_dofs
            .iter()
            .map(|(child, angle)| {
                (
                    *world
                        .multibody_joints
                        .rigid_body_link(*child)
                        .expect("multibody link"),
                    *angle,
                )
            })
            .collect();
        let mut multibodies: Vec<MultibodyIndex> = Vec::new();
        for (link, _) in &links {
            if !multibodies.contains(&link.multibody) {
                multibodies.push(link.multibody);
            }
        }
        for index in multibodies {
            let mb = world
                .multibody_joints
                .get_multibody_mut(index)
                .expect("multibody");
            let mut disp = vec![0.0; mb.ndofs()];
            for (link, angle) in links.iter().filter(|(l, _)| l.multibody == index) {
                disp[mb.link(link.id).expect("link").assembly_id()] = *angle as f32;
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, false);
        }

        let pad = |pad: &str, sensor: &str| -> Result<Pad, SimError> {
            let pl = robot
                .link(pad)
                .ok_or_else(|| SimError::Model(format!("no link {pad}")))?;
            let sl = robot
                .link(sensor)
                .ok_or_else(|| SimError::Model(format!("no link {sensor}")))?;
            let body = bodies[owner[pl].0].expect("body");
            let collider = *world.bodies[body]
                .colliders()
                .iter()
                .find(|c| {
                    world.colliders[**c].position_wrt_parent().is_some_and(|p| {
                        (p.translation
                            - pose_of(&(owner[pl].1 * robot.links[pl].shapes[0].pose)).translation)
                            .length()
                            < 1e-6
                    })
                })
                .ok_or_else(|| SimError::Model(format!("no collider for {pad}")))?;
            // Links beyond the sensor's body (joints are ordered parents first).
            let mut inside = vec![false; robot.links.len()];
            inside[owner[pl].0] = true;
            for j in &robot.joints {
                if inside[j.parent] {
                    inside[j.child] = true;
                }
            }
            let mut beyond = Vec::new();
            for (l, b) in bodies.iter().enumerate() {
                if let (true, Some(b)) = (inside[l], b) {
                    beyond.extend_from_slice(world.bodies[*b].colliders());
                }
            }
            // A hand's phalanges report their contacts through its palm pad.
            let side = &pad[..1];
            let mut fingers = Vec::new();
            for (k, part) in hubo_ipc::wire::FINGER_PARTS.iter().enumerate() {
                if let Some(l) = robot.link(&format!("{side}_{part}"))
                    && pad.contains("palm")
                    && let Some(b) = bodies[owner[l].0]
                {
                    for c in world.bodies[b].colliders() {
                        fingers.push((*c, k as u32 + 1));
                    }
                }
            }
            Ok(Pad {
                collider,
                beyond,
                fingers,
                body,
                sensor_in_body: pose_of(&owner[sl].1),
                pad_in_body: pose_of(&owner[pl].1),
                force: Vec3::ZERO,
                torque: Vec3::ZERO,
                contacts: PadContacts {
                    available: 1,
                    ..PadContacts::default()
                },
            })
        };
        let pads = [
            pad("r_palm_pad", "r_wrist_ft")?,
            pad("l_palm_pad", "l_wrist_ft")?,
            pad("r_foot_pad", "r_ankle_ft")?,
            pad("l_foot_pad", "l_ankle_ft")?,
        ];
        let driven = robot.driven_slots();
        let mut ideal = [false; NUM_SLOTS];
        let mut velocity_limit = [0.0; NUM_SLOTS];
        for slot in 0..NUM_SLOTS {
            if let Some(l) = table.limits(slot) {
                velocity_limit[slot] = l.velocity;
                ideal[slot] = !driven[slot];
            }
        }
        Ok(Self {
            world,
            joints,
            pelvis,
            torso,
            push: None,
            pads,
            limits: *table.slots(),
            target: start,
            ideal,
            ideal_position: start,
            velocity_limit,
            bars,
            collider_links,
            started: false,
            cfg,
        })
    }

    /// A joint's angle and velocity.
    fn joint_state(&self, handle: Handle) -> (f64, f64) {
        match handle {
            Handle::Multibody(h) => {
                let (mb, link_id) = self.world.multibody_joints.get(h).expect("joint");
                let link = mb.link(link_id).expect("link");
                (
                    f64::from(link.joint().coords()[3]),
                    f64::from(mb.generalized_velocity()[link.assembly_id()]),
                )
            }
            Handle::Impulse {
                parent,
                child,
                axis,
                ..
            } => {
                // Both bodies' frames are aligned at angle 0, so the relative rotation is the joint's.
                let (p, c) = (&self.world.bodies[parent], &self.world.bodies[child]);
                let rel = p.position().rotation.inverse() * c.position().rotation;
                let q = rel.to_scaled_axis().dot(axis);
                let w = (c.angvel() - p.angvel()).dot(p.position().rotation * axis);
                (f64::from(q), f64::from(w))
            }
        }
    }

    /// One physics step with the servo model on every joint.
    fn step(&mut self) {
        let dt = self.cfg.dt;
        for i in 0..self.joints.len() {
            let (q, qd) = self.joint_state(self.joints[i].handle);
            let j = &mut self.joints[i];
            let target = j.drive.multiplier * self.target[j.drive.slot] + j.drive.offset;
            let w = j.servo.desired_velocity(target, q, dt) as f32;
            // The velocity loop as a joint torque on the two bodies. In a multibody, rapier damps
            // the joint by motor_gain implicitly (stable at any gain), so add back what it takes;
            // the joints of `split_at` (impulse joints) are damped here, explicitly.
            let implicit = if j.damped_by_multibody {
                j.motor_gain * qd as f32
            } else {
                0.0
            };
            let torque =
                (j.motor_gain * (w - qd as f32)).clamp(-j.max_torque, j.max_torque) + implicit;
            let axis = *self.world.bodies[j.child].rotation() * j.axis;
            self.world.bodies[j.child].add_torque(axis * torque, false);
            self.world.bodies[j.parent].add_torque(-axis * torque, false);
        }
        // A push: its impulse as a force over this one physics step, at the torso's centre of
        // mass (a force rather than a velocity change: the torso is a link of a multibody).
        let push = self.push.take();
        if let Some(impulse) = push {
            let dt = self.world.integration_parameters.dt;
            self.world.bodies[self.torso].add_force(impulse / dt, true);
        }
        self.world.step();
        for j in &self.joints {
            self.world.bodies[j.child].reset_torques(false);
            self.world.bodies[j.parent].reset_torques(false);
        }
        if push.is_some() {
            self.world.bodies[self.torso].reset_forces(false);
        }
        // Contact wrenches on the pads, summed over this control period.
        let inv_dt = 1.0 / self.world.integration_parameters.dt;
        for pad in &mut self.pads {
            let body_pose = *self.world.bodies[pad.body].position();
            let sensor = body_pose * pad.sensor_in_body;
            let pad_frame = (body_pose * pad.pad_in_body).inverse();
            pad.contacts.count = 0;
            for &collider in &pad.beyond {
                for pair in self.world.narrow_phase.contact_pairs_with(collider) {
                    let ours_is_first = pair.collider1 == collider;
                    let c1 = *self.world.colliders[pair.collider1].position();
                    for m in pair.solver_manifolds() {
                        for p in &m.points {
                            // On collider 2's body: the normal impulse along the normal (which
                            // points from 1 to 2) minus the friction impulse, which rapier gives
                            // in world space as applied to collider 1's body.
                            let on_second =
                                m.data.normal * p.data.impulse - p.data.warmstart_tangent_world;
                            let f = if ours_is_first { -on_second } else { on_second } * inv_dt;
                            let at = c1 * p.local_p1;
                            pad.force += f;
                            pad.torque += (at - sensor.translation).cross(f);
                            let part = if collider == pad.collider {
                                Some(0)
                            } else {
                                pad.fingers.iter().find(|f| f.0 == collider).map(|f| f.1)
                            };
                            if let Some(part) = part
                                && p.data.impulse > 0.0
                            {
                                let n = if ours_is_first {
                                    -m.data.normal
                                } else {
                                    m.data.normal
                                };
                                record_contact(
                                    &mut pad.contacts,
                                    &pad_frame,
                                    at,
                                    n,
                                    p.data.impulse * inv_dt,
                                    part,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Adds a point to a pad's bounded list; when full, it replaces the weakest if stronger.
fn record_contact(
    list: &mut PadContacts,
    pad_frame: &Pose,
    at: Vec3,
    normal: Vec3,
    force: f32,
    part: u32,
) {
    let p = *pad_frame * at;
    let n = pad_frame.rotation * normal;
    let point = ContactPoint {
        position: f64s(p),
        normal: f64s(n),
        force: force as f64,
        part,
        reserved: 0,
    };
    let count = list.count as usize;
    if count < MAX_PAD_CONTACTS {
        list.points[count] = point;
        list.count += 1;
    } else if let Some(weakest) =
        (0..MAX_PAD_CONTACTS).min_by(|a, b| list.points[*a].force.total_cmp(&list.points[*b].force))
        && list.points[weakest].force < point.force
    {
        list.points[weakest] = point;
    }
}

impl Backend for SimBackend {
    fn kind(&self) -> u32 {
        backend_kind::SIM
    }

    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
        self.started = true;
        self.read(0.0, out)
    }

    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        let steps = (dt / self.cfg.dt).round() as usize;
        for pad in &mut self.pads {
            pad.force = Vec3::ZERO;
            pad.torque = Vec3::ZERO;
        }
        let v0 = self.world.bodies[self.pelvis].linvel();
        let r0 = self.world.bodies[self.pelvis].position().rotation;
        for _ in 0..steps {
            self.step();
        }
        for j in self.joints.iter().filter(|j| j.is_master) {
            let (q, qd) = self.joint_state(j.handle);
            out.position[j.drive.slot] = q;
            out.velocity[j.drive.slot] = qd;
        }
        for slot in 0..NUM_SLOTS {
            if self.ideal[slot] {
                out.velocity[slot] = follow(
                    &mut self.ideal_position[slot],
                    self.target[slot],
                    self.velocity_limit[slot],
                    dt,
                );
                out.position[slot] = self.ideal_position[slot];
            }
        }
        out.fault = [false; NUM_SLOTS];
        for (i, pad) in self.pads.iter().enumerate() {
            out.contacts[i] = pad.contacts;
        }
        // FT: the period's mean wrench, in the sensor frame.
        let n = steps.max(1) as f32;
        for (i, pad) in self.pads.iter().enumerate() {
            let r = (*self.world.bodies[pad.body].position() * pad.sensor_in_body)
                .rotation
                .inverse();
            let f = r * (pad.force / n);
            let t = r * (pad.torque / n);
            out.ft[i] = FtState {
                available: 1,
                reserved: 0,
                force: f64s(f),
                torque: f64s(t),
            };
        }
        // IMU in the pelvis: proper acceleration (mean over the period) and angular rate.
        let rb = &self.world.bodies[self.pelvis];
        let r = rb.position().rotation.inverse();
        let v1 = rb.linvel();
        let accel = if steps > 0 {
            (v1 - v0) / (steps as f32 * self.world.integration_parameters.dt)
        } else {
            Vec3::ZERO
        };
        let proper = r * (accel - self.world.gravity);
        // The period's mean rate, as the accelerometer's is the period's mean: the rotation from
        // the period's start to its end over its length, in the body frame (an IMU's delta
        // angle). The instant rate at the period's end aliases the contacts' vibration: its
        // integral drifted 0.13 rad from the true pelvis in 10 s of walking.
        let gyro = if steps > 0 {
            let (axis, angle) = (r0.inverse() * rb.position().rotation).to_axis_angle();
            axis * angle / (steps as f32 * self.world.integration_parameters.dt)
        } else {
            r * rb.angvel()
        };
        out.imu[2] = ImuState {
            available: 1,
            reserved: 0,
            accel: f64s(proper),
            gyro: f64s(gyro),
        };
        let p = rb.position();
        let w = rb.angvel();
        out.base = BaseState {
            available: 1,
            reserved: 0,
            position: f64s(p.translation),
            orientation: [
                p.rotation.x as f64,
                p.rotation.y as f64,
                p.rotation.z as f64,
                p.rotation.w as f64,
            ],
            linear_velocity: f64s(v1),
            angular_velocity: f64s(w),
        };
        // The foot tilt sensors of Hubo are not modelled.
        out.imu[0] = ImuState::default();
        out.imu[1] = ImuState::default();
        Ok(())
    }

    fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        cmd.store_into(&self.limits, &mut self.target)
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        self.started = false;
        Ok(())
    }

    fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        match cmd {
            BoardCommand::Push { impulse } => {
                self.push_torso(impulse).map_err(|_| Refusal {
                    reason: "a push must be finite and within ±1000 N·s",
                    slot: None,
                })?;
                Ok([Hold::Keep; NUM_SLOTS])
            }
            _ => Err(hubo_drivers::NO_BOARDS),
        }
    }
}

impl SimBackend {
    /// How far apart the two sides of the impulse joints (shoulder and wrist pitch) have drifted,
    /// at most, m: the price of solving them iteratively instead of in reduced coordinates.
    pub fn joint_separation(&self) -> f64 {
        let mut worst: f32 = 0.0;
        for j in &self.joints {
            if let Handle::Impulse {
                parent,
                child,
                anchor,
                ..
            } = j.handle
            {
                let at_parent = *self.world.bodies[parent].position() * anchor;
                worst = worst.max((at_parent - self.world.bodies[child].translation()).length());
            }
        }
        f64::from(worst)
    }

    /// The robot's links other than its two sole pads that touch the scene (floor, stairs,
    /// ladder, bars) now — within [`TOUCHING`] of it or inside it; the solver's speculative
    /// contacts further away do not count, though it may give them an impulse — by index into
    /// the model's links, once per contact pair: a walk touches the scene with its soles alone
    /// (for tests).
    pub fn scene_touches_beyond_soles(&self) -> Vec<usize> {
        let soles = [self.pads[2].collider, self.pads[3].collider];
        let scene = |h: ColliderHandle| {
            self.world
                .colliders
                .get(h)
                .is_some_and(|c| c.collision_groups().memberships.contains(SCENE))
        };
        let touching = |p: &ContactPair| {
            p.solver_manifolds()
                .iter()
                .flat_map(|m| &m.points)
                .any(|q| q.dist < TOUCHING)
        };
        let link = |h: ColliderHandle| {
            self.collider_links
                .iter()
                .find(|(c, _)| *c == h)
                .map(|(_, l)| *l)
        };
        self.world
            .narrow_phase
            .contact_pairs()
            .filter_map(|p| match (scene(p.collider1), scene(p.collider2)) {
                (true, false) if !soles.contains(&p.collider2) => Some((p, p.collider2)),
                (false, true) if !soles.contains(&p.collider1) => Some((p, p.collider1)),
                _ => None,
            })
            .filter(|(p, _)| touching(p))
            .filter_map(|(_, robot)| link(robot))
            .collect()
    }

    /// Pushes the torso: `impulse` (world frame, N·s) delivered within the next physics step.
    /// Refused when not finite or over 1000 N·s (the robot's momentum at 7 m/s).
    pub fn push_torso(&mut self, impulse: [f64; 3]) -> Result<(), SettingError> {
        for (field, v) in ["push.x", "push.y", "push.z"].into_iter().zip(impulse) {
            if !(v.is_finite() && v.abs() <= 1000.0) {
                return Err(SettingError::new(field, v, "must be within ±1000 N·s"));
            }
        }
        self.push = Some(v3(&Vector3::from(impulse)));
        Ok(())
    }

    /// Centre of the scene's loose bar `i` in the world (for tests).
    pub fn bar_position(&self, i: usize) -> Option<[f64; 3]> {
        self.bars
            .get(i)
            .map(|h| f64s(self.world.bodies[*h].translation()))
    }

    /// The simulated robot's centre of mass in the world and its mass, from the physics bodies'
    /// own mass properties (the scene's loose bars excluded): the truth the model's COM is
    /// compared with.
    pub fn center_of_mass(&self) -> ([f64; 3], f64) {
        let (mut sum, mut mass) = (Vec3::ZERO, 0.0f32);
        for (h, b) in self.world.bodies.iter() {
            if b.is_dynamic() && !self.bars.contains(&h) {
                sum += b.center_of_mass() * b.mass();
                mass += b.mass();
            }
        }
        (f64s(sum / mass.max(f32::MIN_POSITIVE)), f64::from(mass))
    }

    /// The pelvis pose in the world (for tests and pictures).
    pub fn pelvis_pose(&self) -> Isometry3<f64> {
        let p = self.world.bodies[self.pelvis].position();
        let t = p.translation;
        let q = p.rotation;
        Isometry3::from_parts(
            nalgebra::Translation3::new(t.x as f64, t.y as f64, t.z as f64),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q.w as f64, q.x as f64, q.y as f64, q.z as f64,
            )),
        )
    }
}
