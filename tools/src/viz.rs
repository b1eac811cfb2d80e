//! The robot in 3-D for the Rerun viewer: the scene and the robot's shapes once, then per state
//! frame the links' poses by the model's FK, contact points and forces, FT wrenches, centre of
//! pressure, ZMP and support polygon, the stability verdict and margins, trajectory progress and
//! faulted joints. Pure: frames in, [`Batch`]es of Rerun log calls out. One [`Painter`] serves the
//! live view (`hubo viz`), 3-D recordings (`hubo record --out FILE.rrd`) and the playback of MCAP
//! recordings (`hubo viz FILE.mcap`); the bridge (`viz_bridge.py`) hands the batches to Rerun's
//! Python SDK, whose wheel also carries the viewer.
//!
//! Why a bridge and not the `rerun` crate: built from source, the crate's SDK alone is 415 crates
//! and 22 CPU-minutes (`cargo build --release` of a one-line program on this machine), more than
//! all of hubo-rs; the PyPI wheel is prebuilt.
//!
//! Entity paths (what the tests and a person's own blueprint rely on):
//! `world/scene/<part>`; the robot as `world/robot/{boxes,cylinders,capsules,spheres}`, each shape
//! one instance (its class id is its link, named by the AnnotationContext at `world/robot`), its
//! world pose (FK of the link, times the shape's pose in it) per frame; `world/contacts/{points,forces}`, `world/ft/{forces,torques}`,
//! `world/support/{cop,zmp,polygon}`, `world/verdict`, `world/faults`, `robot/q` (the joint angles
//! by slot), `robot/base` (the pelvis pose: x y z, quaternion x y z w), `stability/<method>/margin`, `stability/exact/scale`, `trajectory/<n>/progress`,
//! `events`, `robot/urdf`, `scene/toml`. Timelines: `robot_time` (the state frame's robot time, s)
//! and `cycle` (its sequence number).

use hubo_ipc::wire::{
    MAX_TRAJS, StabilityFrame, StateFrame, daemon_flags, joint_flags, stability_method, traj_status,
};
use hubo_model::robot::ShapeKind;
use hubo_model::scene::ScenePart;
use hubo_model::{Robot, Scene};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;
use serde_json::{Value, json};

use crate::view::{NEWTONS_PER_M, Snapshot, hull};

/// The robot's shapes (the pads, where it touches, stand out).
pub const ROBOT: [u8; 3] = [235, 140, 40];
const PAD: [u8; 3] = [200, 60, 30];
const FLOOR: [u8; 3] = [120, 120, 125];
const FIXTURE: [u8; 3] = [150, 155, 170];
const CONTACT: [u8; 3] = [250, 230, 40];
const FORCE: [u8; 3] = [40, 110, 250];
const TORQUE: [u8; 3] = [150, 60, 220];
const FAULT: [u8; 3] = [255, 0, 0];
const STABLE: [u8; 3] = [30, 180, 60];
const UNSTABLE: [u8; 3] = [230, 30, 30];
/// Newton-metres per metre of torque arrow.
const NEWTON_METRES_PER_M: f64 = 100.0;
/// Half the floor slab drawn, m (the simulator's is 20 m wide; the view frames the robot instead).
const FLOOR_HALF_WIDTH: f64 = 1.5;

/// How many cycles (2 s at 100 Hz) a stability result stays shown without a newer one.
const STABILITY_FRESH_CYCLES: u64 = 200;

/// The stability methods' names, by [`stability_method`] index (their entity paths).
pub const METHOD_PATHS: [&str; 4] = ["exact", "linear", "minkowski", "zmp"];

/// One call of the Rerun SDK: `rr.log(path, rr.<archetype>(**args), static=is_static)`, or
/// with `rr.<archetype>.from_fields(**args)` when `partial` (some components updated, the others
/// kept: the robot's shapes are static, their poses per frame), or `rr.<archetype>.cleared()`
/// when `cleared` (a part of an earlier scene, gone from this one).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Log {
    /// The entity path.
    pub path: String,
    /// The archetype's class name in Rerun's Python SDK (`ViewCoordinates` takes `{"name": ..}`).
    pub archetype: &'static str,
    /// Its keyword arguments.
    pub args: Value,
    /// Logged once, for every time.
    #[serde(rename = "static")]
    pub is_static: bool,
    /// Only the components in `args`.
    pub partial: bool,
    /// Every component emptied (`args` is empty).
    pub cleared: bool,
}

/// What one frame (or the static scene) turns into.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Batch {
    /// The `robot_time` timeline's value, s (none for static data).
    pub robot_time_s: Option<f64>,
    /// The `cycle` timeline's value.
    pub cycle: Option<u64>,
    /// The calls, in order.
    pub logs: Vec<Log>,
}

impl Batch {
    fn push(&mut self, path: impl Into<String>, archetype: &'static str, args: Value) {
        let is_static = self.robot_time_s.is_none();
        self.logs.push(Log {
            path: path.into(),
            archetype,
            args,
            is_static,
            partial: false,
            cleared: false,
        });
    }

    /// Empties every component of `path` (drawn before as `archetype`).
    fn clear(&mut self, path: impl Into<String>, archetype: &'static str) {
        self.push(path, archetype, json!({}));
        if let Some(l) = self.logs.last_mut() {
            l.cleared = true;
        }
    }

    fn update(&mut self, path: impl Into<String>, archetype: &'static str, args: Value) {
        self.push(path, archetype, args);
        if let Some(l) = self.logs.last_mut() {
            l.partial = true;
        }
    }
}

fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

fn v32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn xyzw(pose: &Isometry3<f64>) -> [f32; 4] {
    let q = pose.rotation.quaternion();
    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
}

/// One primitive posed by `pose` in its entity's frame.
fn shape(
    kind: &ShapeKind,
    pose: &Isometry3<f64>,
    rgb: [u8; 3],
    label: &str,
) -> (&'static str, Value) {
    let centre = v32(&pose.translation.vector);
    let common =
        json!({"colors": [rgb], "fill_mode": "solid", "labels": [label], "show_labels": false});
    let mut args = match *kind {
        ShapeKind::Cuboid(h) => (
            "Boxes3D",
            json!({"half_sizes": [v32(&h)], "centers": [centre], "quaternions": [xyzw(pose)]}),
        ),
        ShapeKind::Cylinder { radius, length } => (
            "Cylinders3D",
            json!({"lengths": [length], "radii": [radius], "centers": [centre], "quaternions": [xyzw(pose)]}),
        ),
        // Rerun's capsule starts at its translation and runs `length` along its +z.
        ShapeKind::Capsule { radius, length } => {
            let start =
                pose.translation.vector - pose.rotation * Vector3::new(0.0, 0.0, length / 2.0);
            (
                "Capsules3D",
                json!({"lengths": [length], "radii": [radius], "translations": [v32(&start)], "quaternions": [xyzw(pose)]}),
            )
        }
        ShapeKind::Sphere(r) => (
            "Ellipsoids3D",
            json!({"half_sizes": [[r, r, r]], "centers": [centre]}),
        ),
    };
    if let (Value::Object(a), Value::Object(c)) = (&mut args.1, common) {
        a.extend(c);
    }
    args
}

fn part_path(part: ScenePart, stringers: &mut u32, rails: &mut u32) -> String {
    match part {
        ScenePart::Floor => "world/scene/floor".into(),
        ScenePart::Step(n) => format!("world/scene/step_{n}"),
        ScenePart::Rung(n) => format!("world/scene/rung_{n}"),
        ScenePart::Stringer => {
            *stringers += 1;
            format!("world/scene/stringer_{}", *stringers - 1)
        }
        ScenePart::Handrail => {
            *rails += 1;
            format!("world/scene/handrail_{}", *rails - 1)
        }
    }
}

/// What a painter remembers between frames: to log events only when something changes.
#[derive(Debug, Default)]
struct Seen {
    verdict: Option<bool>,
    estop: bool,
    faults: Vec<usize>,
    traj: [(u64, u32); MAX_TRAJS],
}

/// Where one hubod run lies on the view's timelines. A restarted hubod counts its robot time and
/// cycles from zero again; the view's continue after the last run's, so that the timelines only
/// go forward and a viewer following the newest time shows the new run, not the old one's end.
#[derive(Debug, Default)]
struct Runs {
    started_ns: Option<u64>,
    time_offset_ns: u64,
    cycle_offset: u64,
    last: (u64, u64),
}

impl Runs {
    /// The frame's place on the timelines (robot time ns, cycle), and whether it starts a new run
    /// after an earlier one.
    fn place(&mut self, f: &StateFrame) -> (u64, u64, bool) {
        let restarted = self.started_ns.is_some_and(|s| s != f.started_ns);
        if restarted {
            // The new run's first frame one cycle after the old run's last.
            let (time, cycle) = self.last;
            self.time_offset_ns = (time + 10_000_000).saturating_sub(f.robot_time_ns);
            self.cycle_offset = (cycle + 1).saturating_sub(f.header.seq);
        }
        self.started_ns = Some(f.started_ns);
        self.last = (
            f.robot_time_ns + self.time_offset_ns,
            f.header.seq + self.cycle_offset,
        );
        (self.last.0, self.last.1, restarted)
    }
}

/// The robot's shapes of one kind, drawn as one entity of many instances: the sizes, colours and
/// links (class ids) are static, the poses change every frame. Fewer, larger log calls: Rerun's
/// Python SDK costs about 0.15 ms per call, whatever its size.
struct Group {
    path: &'static str,
    archetype: &'static str,
    /// (link, shape pose in the link) per instance.
    shapes: Vec<(usize, Isometry3<f64>, ShapeKind)>,
}

/// The groups' entity paths, by shape kind.
pub const ROBOT_GROUPS: [&str; 4] = [
    "world/robot/boxes",
    "world/robot/cylinders",
    "world/robot/capsules",
    "world/robot/spheres",
];

/// Turns state (and stability) frames into Rerun log calls.
pub struct Painter {
    robot: Robot,
    groups: [Group; 4],
    poses: Vec<Isometry3<f64>>,
    seen: Seen,
    /// The scene's parts last drawn (path, archetype): cleared when a new scene lacks them.
    scene_parts: Vec<(String, &'static str)>,
    runs: Runs,
}

impl Painter {
    /// A painter of `robot`.
    pub fn new(robot: Robot) -> Self {
        let archetypes = ["Boxes3D", "Cylinders3D", "Capsules3D", "Ellipsoids3D"];
        let mut groups = core::array::from_fn(|k| Group {
            path: ROBOT_GROUPS[k],
            archetype: archetypes[k],
            shapes: Vec::new(),
        });
        for (l, link) in robot.links.iter().enumerate() {
            for s in &link.shapes {
                let k = match s.kind {
                    ShapeKind::Cuboid(_) => 0,
                    ShapeKind::Cylinder { .. } => 1,
                    ShapeKind::Capsule { .. } => 2,
                    ShapeKind::Sphere(_) => 3,
                };
                groups[k].shapes.push((l, s.pose, s.kind));
            }
        }
        Self {
            groups,
            poses: vec![Isometry3::identity(); robot.links.len()],
            robot,
            seen: Seen::default(),
            scene_parts: Vec::new(),
            runs: Runs::default(),
        }
    }

    /// Where each shape of `group` is, for link poses `poses`: Rerun's pose components.
    fn group_poses(group: &Group, poses: &[Isometry3<f64>]) -> Value {
        let world: Vec<Isometry3<f64>> =
            group.shapes.iter().map(|(l, p, _)| poses[*l] * p).collect();
        let centres: Vec<[f32; 3]> = world.iter().map(|p| v32(&p.translation.vector)).collect();
        let quats: Vec<[f32; 4]> = world.iter().map(xyzw).collect();
        match group.archetype {
            // Rerun's capsule starts at its translation and runs `length` along its +z.
            "Capsules3D" => {
                let starts: Vec<[f32; 3]> = world
                    .iter()
                    .zip(&group.shapes)
                    .map(|(p, (_, _, k))| {
                        let half = match k {
                            ShapeKind::Capsule { length, .. } => length / 2.0,
                            _ => 0.0,
                        };
                        v32(&(p.translation.vector - p.rotation * Vector3::new(0.0, 0.0, half)))
                    })
                    .collect();
                json!({"translations": starts, "quaternions": quats})
            }
            _ => json!({"centers": centres, "quaternions": quats}),
        }
    }

    /// The static part of a group: sizes, colours, links.
    fn group_shapes(&self, group: &Group) -> Value {
        let colours: Vec<[u8; 3]> = group
            .shapes
            .iter()
            .map(|(l, _, _)| {
                if self.robot.links[*l].name.ends_with("_pad") {
                    PAD
                } else {
                    ROBOT
                }
            })
            .collect();
        let ids: Vec<usize> = group.shapes.iter().map(|(l, _, _)| *l).collect();
        let mut args = json!({"colors": colours, "class_ids": ids, "fill_mode": "solid", "show_labels": false});
        let sizes = match group.archetype {
            "Boxes3D" => json!({"half_sizes": group.shapes.iter().map(|(_, _, k)| match k {
                ShapeKind::Cuboid(h) => v32(h),
                _ => [0.0; 3],
            }).collect::<Vec<_>>()}),
            "Ellipsoids3D" => json!({"half_sizes": group.shapes.iter().map(|(_, _, k)| match k {
                ShapeKind::Sphere(r) => [*r as f32; 3],
                _ => [0.0; 3],
            }).collect::<Vec<_>>()}),
            _ => {
                let (lengths, radii): (Vec<f64>, Vec<f64>) = group
                    .shapes
                    .iter()
                    .map(|(_, _, k)| match *k {
                        ShapeKind::Cylinder { radius, length }
                        | ShapeKind::Capsule { radius, length } => (length, radius),
                        _ => (0.0, 0.0),
                    })
                    .unzip();
                json!({"lengths": lengths, "radii": radii})
            }
        };
        if let (Value::Object(a), Value::Object(b)) = (&mut args, sizes) {
            a.extend(b);
        }
        args
    }

    /// What does not change: the world's axes, the scene, the robot's shapes, its URDF and the
    /// scene's text (`scene_file` names where it came from). Parts of the scene drawn before (hubod
    /// restarted into another) that this one lacks are cleared.
    pub fn scene(&mut self, scene: &Scene, scene_file: &str) -> Batch {
        let mut b = Batch::default();
        b.push(
            "world",
            "ViewCoordinates",
            json!({"name": "RIGHT_HAND_Z_UP"}),
        );
        let (mut stringers, mut rails) = (0, 0);
        for s in scene.shapes() {
            let path = part_path(s.part, &mut stringers, &mut rails);
            let (archetype, args) = match (s.part, s.kind) {
                // The slab's top at z = 0, drawn thin and only around the robot.
                (ScenePart::Floor, ShapeKind::Cuboid(h)) => shape(
                    &ShapeKind::Cuboid(Vector3::new(
                        FLOOR_HALF_WIDTH.min(h.x),
                        FLOOR_HALF_WIDTH.min(h.y),
                        0.005,
                    )),
                    &Isometry3::translation(0.0, 0.0, -0.005),
                    FLOOR,
                    "floor",
                ),
                (_, k) => shape(
                    &k,
                    &s.pose,
                    FIXTURE,
                    path.trim_start_matches("world/scene/"),
                ),
            };
            b.push(path, archetype, args);
        }
        for (n, bar) in scene.bars.iter().enumerate() {
            // A loose bar is a free body whose pose the state does not carry: drawn where it starts.
            let axis = match bar.axis.as_str() {
                "x" => Vector3::y() * std::f64::consts::FRAC_PI_2,
                "y" => Vector3::x() * std::f64::consts::FRAC_PI_2,
                _ => Vector3::zeros(),
            };
            let kind = ShapeKind::Cylinder {
                radius: bar.diameter / 2.0,
                length: bar.length,
            };
            let pose = Isometry3::new(Vector3::from(bar.center), axis);
            let (archetype, args) =
                shape(&kind, &pose, FIXTURE, &format!("bar {n} (where it starts)"));
            b.push(format!("world/scene/bar_{n}"), archetype, args);
        }
        let parts: Vec<(String, &'static str)> = b
            .logs
            .iter()
            .map(|l| (l.path.clone(), l.archetype))
            .filter(|(path, _)| path.starts_with("world/scene/"))
            .collect();
        for (path, archetype) in std::mem::replace(&mut self.scene_parts, parts) {
            if !self.scene_parts.iter().any(|(p, _)| *p == path) {
                b.clear(path, archetype);
            }
        }
        // Link names on hover: each shape's class id is its link.
        let names: Vec<(usize, &str)> = self
            .robot
            .links
            .iter()
            .enumerate()
            .map(|(l, link)| (l, link.name.as_str()))
            .collect();
        b.push(
            "world/robot",
            "AnnotationContext",
            json!({"context": names}),
        );
        for g in &self.groups {
            if !g.shapes.is_empty() {
                b.update(g.path, g.archetype, self.group_shapes(g));
            }
        }
        b.push(
            "robot/urdf",
            "TextDocument",
            json!({"text": hubo_model::robot::DRCHUBO_URDF, "media_type": "text/plain"}),
        );
        let text = toml::to_string(scene).unwrap_or_else(|e| format!("# not shown: {e}\n"));
        let source = if scene_file.is_empty() {
            "hubod's default scene (a flat floor)".to_owned()
        } else {
            format!("scene file `{scene_file}`")
        };
        b.push(
            "scene/toml",
            "TextDocument",
            json!({"text": format!("{source}\n\n```toml\n{text}```\n"), "media_type": "text/markdown"}),
        );
        b
    }

    /// One state frame (and the newest stability result, if any) at its robot time (after a
    /// restart of hubod, continued from the earlier run's: see [`Runs`]).
    pub fn frame(&mut self, f: &StateFrame, stability: Option<&StabilityFrame>) -> Batch {
        let (time_ns, cycle, restarted) = self.runs.place(f);
        let mut b = Batch {
            robot_time_s: Some(time_ns as f64 * 1e-9),
            cycle: Some(cycle),
            logs: Vec::new(),
        };
        if restarted {
            let text = format!(
                "hubod restarted: its robot time and cycles count from here again (the view's +{:.3} s and cycle {cycle} are its {:.3} s and cycle {})",
                time_ns as f64 * 1e-9,
                f.robot_time_ns as f64 * 1e-9,
                f.header.seq
            );
            b.push("events", "TextLog", json!({"text": text, "level": "WARN"}));
        }
        let snap = Snapshot::from_state(&self.robot, f);
        self.robot
            .forward_kinematics_into(&snap.q, &snap.base, &mut self.poses);
        for g in &self.groups {
            if !g.shapes.is_empty() {
                b.update(g.path, g.archetype, Self::group_poses(g, &self.poses));
            }
        }
        b.push("robot/q", "Scalars", json!({"scalars": snap.q.as_slice()}));
        let t = snap.base.translation.vector;
        let r = snap.base.rotation.quaternion();
        b.push(
            "robot/base",
            "Scalars",
            json!({"scalars": [t.x, t.y, t.z, r.i, r.j, r.k, r.w]}),
        );
        contacts(&mut b, &snap);
        support(&mut b, &snap, stability);
        self.faults(&mut b, f);
        self.trajectories(&mut b, f);
        // A result of this run, and of the last STABILITY_FRESH_CYCLES: no old verdict is shown
        // after hubo-stability stopped or hubod restarted.
        let stability = stability.filter(|s| {
            s.state_seq <= f.header.seq && f.header.seq - s.state_seq <= STABILITY_FRESH_CYCLES
        });
        match stability {
            Some(s) => self.stability(&mut b, s),
            None if self.seen.verdict.is_some() => {
                self.seen.verdict = None;
                b.clear("world/verdict", "Points3D");
                b.push(
                    "events",
                    "TextLog",
                    json!({"text": "no stability result for 2 s: the verdict is no longer shown", "level": "WARN"}),
                );
            }
            None => {}
        }
        let estop = f.daemon_flags & daemon_flags::ESTOP != 0;
        if estop != self.seen.estop {
            self.seen.estop = estop;
            let text = if estop {
                "e-stop engaged"
            } else {
                "e-stop released"
            };
            b.push("events", "TextLog", json!({"text": text, "level": "WARN"}));
        }
        b
    }

    /// Faulted joints: a red ball at each one's axis, named.
    fn faults(&mut self, b: &mut Batch, f: &StateFrame) {
        let bad = joint_flags::FAULT | joint_flags::BOARD_ERROR;
        let faults: Vec<usize> = (0..f.joints.len())
            .filter(|&s| f.joints[s].flags & bad != 0)
            .collect();
        let (mut at, mut names) = (Vec::new(), Vec::new());
        for &slot in &faults {
            let joint = self
                .robot
                .joints
                .iter()
                .find(|j| j.drive.is_some_and(|d| d.slot == slot));
            if let Some(j) = joint {
                at.push(p32(&(self.poses[j.child] * Point3::origin())));
                names.push(hubo_ipc::JOINT_NAMES[slot]);
            }
        }
        // Drawn every frame while there are faults (the robot moves), cleared once when they go.
        if !faults.is_empty() || faults != self.seen.faults {
            b.push(
                "world/faults",
                "Points3D",
                json!({"positions": at, "radii": [0.05], "colors": [FAULT], "labels": names}),
            );
        }
        if faults != self.seen.faults {
            let text = if names.is_empty() {
                "no joint faulted".to_owned()
            } else {
                format!("faulted: {}", names.join(", "))
            };
            b.push("events", "TextLog", json!({"text": text, "level": "ERROR"}));
            self.seen.faults = faults;
        }
    }

    fn trajectories(&mut self, b: &mut Batch, f: &StateFrame) {
        for (n, t) in f.traj.iter().enumerate() {
            if t.status == traj_status::NONE {
                continue;
            }
            if t.duration_s > 0.0 {
                let progress = (t.time_s / t.duration_s).clamp(0.0, 1.0);
                b.push(
                    format!("trajectory/{n}/progress"),
                    "Scalars",
                    json!({"scalars": [progress]}),
                );
            }
            if self.seen.traj[n] != (t.id, t.status) {
                self.seen.traj[n] = (t.id, t.status);
                let what = match t.status {
                    traj_status::RUNNING => "running",
                    traj_status::SUCCEEDED => "succeeded",
                    traj_status::ABORTED => "aborted",
                    _ => "in an unknown state",
                };
                let text = format!(
                    "trajectory {} {what} ({:.1} of {:.1} s)",
                    t.id, t.time_s, t.duration_s
                );
                b.push("events", "TextLog", json!({"text": text, "level": "INFO"}));
            }
        }
    }

    /// Margins per method as time series; the exact method's verdict over the robot's head.
    fn stability(&mut self, b: &mut Batch, s: &StabilityFrame) {
        for (k, name) in METHOD_PATHS.iter().enumerate() {
            let m = &s.methods[k];
            if m.ran != 0 && m.margin.is_finite() {
                b.push(
                    format!("stability/{name}/margin"),
                    "Scalars",
                    json!({"scalars": [m.margin]}),
                );
            }
        }
        let exact = &s.methods[stability_method::EXACT];
        if exact.ran == 0 {
            return;
        }
        if exact.scale.is_finite() {
            b.push(
                "stability/exact/scale",
                "Scalars",
                json!({"scalars": [exact.scale]}),
            );
        }
        let stable = exact.stable != 0;
        let head = self
            .robot
            .link("head")
            .map_or(self.poses[self.robot.root], |l| self.poses[l]);
        let above = head * Point3::new(0.0, 0.0, 0.35);
        let label = format!(
            "{}  s* {:.2}  margin {:.0} N",
            if stable { "stable" } else { "UNSTABLE" },
            exact.scale,
            exact.margin
        );
        b.push(
            "world/verdict",
            "Points3D",
            json!({"positions": [p32(&above)], "radii": [0.03],
                "colors": [if stable { STABLE } else { UNSTABLE }], "labels": [label]}),
        );
        if self.seen.verdict != Some(stable) {
            self.seen.verdict = Some(stable);
            let level = if stable { "INFO" } else { "WARN" };
            b.push(
                "events",
                "TextLog",
                json!({"text": format!("exact: {label}"), "level": level}),
            );
        }
    }
}

fn contacts(b: &mut Batch, snap: &Snapshot) {
    let points: Vec<[f32; 3]> = snap.contact_points.iter().map(p32).collect();
    b.push(
        "world/contacts/points",
        "Points3D",
        json!({"positions": points, "radii": [0.012], "colors": [CONTACT]}),
    );
    let normal: Vec<[f32; 3]> = snap
        .contact_forces
        .iter()
        .map(|v| v32(&(v / NEWTONS_PER_M)))
        .collect();
    b.push(
        "world/contacts/forces",
        "Arrows3D",
        json!({"origins": points, "vectors": normal, "colors": [CONTACT]}),
    );
    let origins: Vec<[f32; 3]> = snap.forces.iter().map(|(p, _)| p32(p)).collect();
    let vectors: Vec<[f32; 3]> = snap
        .forces
        .iter()
        .map(|(_, v)| v32(&(v / NEWTONS_PER_M)))
        .collect();
    let labels: Vec<String> = snap
        .forces
        .iter()
        .zip(&snap.ft_sensors)
        .map(|((_, v), (name, _, _))| format!("{name} {:.0} N", v.norm()))
        .collect();
    b.push(
        "world/ft/forces",
        "Arrows3D",
        json!({"origins": origins, "vectors": vectors, "labels": labels, "radii": [0.01], "colors": [FORCE]}),
    );
    let at: Vec<[f32; 3]> = snap.ft_sensors.iter().map(|(_, p, _)| p32(p)).collect();
    let torques: Vec<[f32; 3]> = snap
        .ft_sensors
        .iter()
        .map(|(_, _, t)| v32(&(t / NEWTON_METRES_PER_M)))
        .collect();
    b.push(
        "world/ft/torques",
        "Arrows3D",
        json!({"origins": at, "vectors": torques, "colors": [TORQUE]}),
    );
}

/// Centre of pressure of the loaded feet (FT), the ZMP (stability process) and the support
/// polygon: the hull of the contact points within 1 cm of the lowest one (flat ground).
fn support(b: &mut Batch, snap: &Snapshot, stability: Option<&StabilityFrame>) {
    let feet: Vec<&(Point3<f64>, Vector3<f64>)> = snap
        .forces
        .iter()
        .zip(&snap.ft_sensors)
        .filter(|(_, (name, _, _))| name.ends_with("FFT"))
        .map(|(f, _)| f)
        .filter(|(_, v)| v.z > 1.0)
        .collect();
    let load: f64 = feet.iter().map(|(_, v)| v.z).sum();
    let cop: Vec<[f32; 3]> = (load > 0.0)
        .then(|| {
            v32(&(feet
                .iter()
                .map(|(p, v)| p.coords * v.z)
                .sum::<Vector3<f64>>()
                / load))
        })
        .into_iter()
        .collect();
    b.push(
        "world/support/cop",
        "Points3D",
        json!({"positions": cop, "radii": [0.02], "colors": [FORCE], "labels": ["CoP (feet FT)"]}),
    );
    let lowest = snap
        .contact_points
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let ground: Vec<&Point3<f64>> = snap
        .contact_points
        .iter()
        .filter(|p| p.z < lowest + 0.01)
        .collect();
    let polygon = hull(ground.iter().map(|p| (p.x, p.y)).collect());
    let strips: Vec<Vec<[f32; 3]>> = if polygon.len() >= 3 {
        vec![
            polygon
                .iter()
                .chain(polygon.first())
                .map(|&(x, y)| [x as f32, y as f32, lowest as f32 + 0.002])
                .collect(),
        ]
    } else {
        Vec::new()
    };
    b.push(
        "world/support/polygon",
        "LineStrips3D",
        json!({"strips": strips, "radii": [0.004], "colors": [CONTACT]}),
    );
    // The ZMP is in the hip (pelvis) frame on the support plane: put it at the plane's height in
    // that frame, which the ground contact points give.
    let zmp: Vec<[f32; 3]> = match stability {
        Some(s) if s.zmp_available != 0 && !ground.is_empty() => {
            let inv = snap.base.inverse();
            let h = ground.iter().map(|p| (inv * **p).z).sum::<f64>() / ground.len() as f64;
            vec![p32(&(snap.base * Point3::new(s.zmp[0], s.zmp[1], h)))]
        }
        _ => Vec::new(),
    };
    b.push(
        "world/support/zmp",
        "Points3D",
        json!({"positions": zmp, "radii": [0.02], "colors": [UNSTABLE], "labels": ["ZMP"]}),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shape_is_drawn_once_and_posed_by_the_models_fk() {
        let robot = Robot::drchubo();
        let mut painter = Painter::new(robot.clone());
        let scene = painter.scene(&Scene::default(), "");
        assert!(scene.logs.iter().all(|l| l.is_static));
        let shapes: usize = robot.links.iter().map(|l| l.shapes.len()).sum();
        let drawn: usize = scene
            .logs
            .iter()
            .filter(|l| ROBOT_GROUPS.contains(&l.path.as_str()))
            .map(|l| l.args["class_ids"].as_array().unwrap().len())
            .sum();
        assert_eq!(drawn, shapes);

        let mut f = StateFrame::zeroed();
        let reb = hubo_ipc::slot_of("REB").unwrap();
        f.joints[reb].position = -1.0;
        f.robot_time_ns = 2_500_000_000;
        let b = painter.frame(&f, None);
        assert_eq!(b.robot_time_s, Some(2.5));
        assert!(b.logs.iter().all(|l| !l.is_static));
        let snap = Snapshot::from_state(&robot, &f);
        let poses = robot.forward_kinematics(&snap.q, &snap.base);
        let boxes = b.logs.iter().find(|l| l.path == ROBOT_GROUPS[0]).unwrap();
        assert!(boxes.partial);
        let centres = boxes.args["centers"].as_array().unwrap();
        let mut k = 0;
        for (l, link) in robot.links.iter().enumerate() {
            for s in &link.shapes {
                if let ShapeKind::Cuboid(_) = s.kind {
                    let want = v32(&(poses[l] * s.pose).translation.vector);
                    assert_eq!(centres[k], json!(want), "{}", link.name);
                    k += 1;
                }
            }
        }
        assert_eq!(k, centres.len());
    }

    #[test]
    fn after_a_restart_of_hubod_the_timelines_go_on_forward() {
        let mut painter = Painter::new(Robot::drchubo());
        let mut f = StateFrame::zeroed();
        f.started_ns = 1;
        f.robot_time_ns = 20_000_000_000;
        f.header.seq = 2000;
        let old = painter.frame(&f, None);
        assert_eq!((old.robot_time_s, old.cycle), (Some(20.0), Some(2000)));
        // The new run starts from zero: placed one cycle after the old one's end, and said so.
        f.started_ns = 2;
        f.robot_time_ns = 0;
        f.header.seq = 1;
        let new = painter.frame(&f, None);
        assert_eq!((new.robot_time_s, new.cycle), (Some(20.01), Some(2001)));
        assert!(new.logs.iter().any(|l| {
            l.path == "events"
                && l.args["text"]
                    .as_str()
                    .unwrap()
                    .starts_with("hubod restarted")
        }));
        f.robot_time_ns = 1_000_000_000;
        f.header.seq = 101;
        let later = painter.frame(&f, None);
        assert_eq!((later.robot_time_s, later.cycle), (Some(21.01), Some(2101)));
    }

    #[test]
    fn an_old_stability_result_is_not_shown_as_the_verdict() {
        let mut painter = Painter::new(Robot::drchubo());
        let mut f = StateFrame::zeroed();
        f.header.seq = 1000;
        let mut s = StabilityFrame::zeroed();
        s.state_seq = 990;
        s.methods[stability_method::EXACT].ran = 1;
        s.methods[stability_method::EXACT].stable = 1;
        let verdict = |b: &Batch| b.logs.iter().find(|l| l.path == "world/verdict").cloned();
        let shown = verdict(&painter.frame(&f, Some(&s))).unwrap();
        assert!(
            !shown.cleared
                && shown.args["labels"][0]
                    .as_str()
                    .unwrap()
                    .starts_with("stable")
        );
        // No newer result for more than 2 s: cleared once, and said so.
        f.header.seq = 990 + STABILITY_FRESH_CYCLES + 1;
        let b = painter.frame(&f, Some(&s));
        assert!(verdict(&b).unwrap().cleared);
        assert!(b.logs.iter().any(|l| l.path == "events"));
        f.header.seq += 1;
        assert!(verdict(&painter.frame(&f, Some(&s))).is_none());
        // A result of a later state than the frame's (an older run's) is not shown either.
        f.header.seq = 10;
        assert!(verdict(&painter.frame(&f, Some(&s))).is_none());
    }

    #[test]
    fn a_new_scene_clears_the_parts_of_the_old_one_it_lacks() {
        let ladder = Scene::parse(
            include_str!("../../sim-backend/scenes/ladder-on-rung.toml"),
            "ladder-on-rung.toml",
        )
        .unwrap();
        let mut painter = Painter::new(Robot::drchubo());
        let first = painter.scene(&ladder, "ladder-on-rung.toml");
        assert!(
            first.logs.iter().all(|l| !l.cleared),
            "nothing drawn before"
        );
        let rungs: Vec<&str> = first
            .logs
            .iter()
            .map(|l| l.path.as_str())
            .filter(|p| p.starts_with("world/scene/rung_"))
            .collect();
        assert!(!rungs.is_empty());

        let floor = painter.scene(&Scene::default(), "");
        let cleared: Vec<&Log> = floor.logs.iter().filter(|l| l.cleared).collect();
        for r in &rungs {
            let l = cleared.iter().find(|l| l.path == *r).unwrap();
            assert_eq!((l.archetype, l.is_static), ("Cylinders3D", true), "{r}");
            assert_eq!(l.args, json!({}));
        }
        assert!(
            cleared.iter().all(|l| l.path != "world/scene/floor"),
            "the floor is in both: redrawn, not cleared"
        );
        // The same scene again clears nothing.
        assert!(
            painter
                .scene(&Scene::default(), "")
                .logs
                .iter()
                .all(|l| !l.cleared)
        );
    }
}
