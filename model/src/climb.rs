//! Ladder climbing planned as the thesis plans it (§5.2): a sequence of motion primitives, each
//! a change of stance — one limb (both hands at the start) leaves its hold and takes another —
//! and a path of whole-body poses between them that keeps the other limbs on their holds
//! (contact-space interpolation, §5.2.1).
//!
//! - The primitives: `placeHands`, `placeLFoot`, `placeRFoot` mount the ladder from the floor;
//!   `moveLHand`, `moveRHand`, `moveLFoot`, `moveRFoot` climb it, one rung each, repeated.
//! - A path: the moving limb backs away from its hold, travels clear of the ladder to just off
//!   its new hold, and goes in; every centimetre of that is one whole-body IK solve with the
//!   holding limbs as supports, each from the last pose (so the path is continuous).
//! - Clearance: every pose of a path is checked against the rungs, stringers and floor
//!   ([`Clearance`]); where the seed path collides or the IK fails, the primitive is planned
//!   again with a randomised back-off and lift (the perturbation of Alg. 5.1).
//!
//! Pure: a robot, a ladder scene and a start pose in, poses out. Fingers are left open in every
//! pose: grasping is the executor's (close until the rung stops them, open before a hand moves).

use hubo_ipc::wire::NUM_SLOTS;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::collide::{Clearance, Closest};
use crate::scene::{Ladder, ScenePart};
use crate::wbik::{ComGoal, Goals, LinkGoal, Solver, Tolerances};
use crate::{Robot, Scene};

/// A limb that holds: a hand (its palm and fingers) or a foot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Limb {
    /// The right hand.
    RightHand,
    /// The left hand.
    LeftHand,
    /// The right foot.
    RightFoot,
    /// The left foot.
    LeftFoot,
}

impl Limb {
    /// Every limb, in [`Limb::index`] order.
    pub const ALL: [Limb; 4] = [
        Limb::RightHand,
        Limb::LeftHand,
        Limb::RightFoot,
        Limb::LeftFoot,
    ];

    /// Its place in [`Limb::ALL`] and [`Stance::holds`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether it is a hand.
    pub fn is_hand(self) -> bool {
        matches!(self, Limb::RightHand | Limb::LeftHand)
    }

    /// `r_` or `l_`.
    fn side(self) -> &'static str {
        match self {
            Limb::RightHand | Limb::RightFoot => "r_",
            Limb::LeftHand | Limb::LeftFoot => "l_",
        }
    }

    /// The link whose pose is the limb's hold: the palm's or the sole's pad.
    pub fn pad(self) -> String {
        let kind = if self.is_hand() {
            "palm_pad"
        } else {
            "foot_pad"
        };
        format!("{}{kind}", self.side())
    }

    /// The link from which every link downstream belongs to the limb (for clearance: a hand's
    /// wrist, hand and fingers; a foot's ankle and foot).
    fn root_link(self) -> String {
        let kind = if self.is_hand() {
            "wrist_yaw"
        } else {
            "ankle_pitch"
        };
        format!("{}{kind}", self.side())
    }

    /// Whether the stance body called `name` (`r_palm`, `l_foot`, a phalanx `r_finger_a_proximal`,
    /// a thumb `l_thumb_distal`) belongs to this limb.
    pub fn owns(self, name: &str) -> bool {
        let Some(rest) = name.strip_prefix(self.side()) else {
            return false;
        };
        if self.is_hand() {
            rest == "palm" || rest.starts_with("finger_") || rest.starts_with("thumb_")
        } else {
            rest == "foot"
        }
    }

    /// For people: "the left hand".
    pub fn name(self) -> &'static str {
        match self {
            Limb::LeftHand => "the left hand",
            Limb::RightHand => "the right hand",
            Limb::LeftFoot => "the left foot",
            Limb::RightFoot => "the right foot",
        }
    }
}

/// Where a limb is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Holding nothing (the hands before they are placed).
    Free,
    /// On the floor where it started (the feet before they are placed).
    Floor,
    /// On rung `n` (0 = lowest): a foot's sole on top of it, a hand's palm against it.
    Rung(u32),
}

/// Where every limb is, by [`Limb::index`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stance {
    /// Each limb's hold.
    pub holds: [Hold; 4],
}

impl Stance {
    /// Standing on the floor, hands free.
    pub const STANDING: Stance = Stance {
        holds: [Hold::Free, Hold::Free, Hold::Floor, Hold::Floor],
    };

    /// `limb`'s hold.
    pub fn hold(&self, limb: Limb) -> Hold {
        self.holds[limb.index()]
    }

    /// The limbs that hold something (a rung or the floor).
    pub fn holding(&self) -> impl Iterator<Item = Limb> + '_ {
        Limb::ALL
            .into_iter()
            .filter(|l| self.hold(*l) != Hold::Free)
    }

    fn with(mut self, limb: Limb, hold: Hold) -> Self {
        self.holds[limb.index()] = hold;
        self
    }
}

/// The primitives of §5.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrimitiveKind {
    /// Both hands from free onto their first rung.
    PlaceHands,
    /// The left foot from the floor onto the lowest rung.
    PlaceLFoot,
    /// The right foot from the floor onto the lowest rung.
    PlaceRFoot,
    /// The left hand one rung up.
    MoveLHand,
    /// The right hand one rung up.
    MoveRHand,
    /// The left foot one rung up.
    MoveLFoot,
    /// The right foot one rung up.
    MoveRFoot,
}

impl PrimitiveKind {
    /// The thesis's name (`placeHands`, `moveLFoot`, …).
    pub fn name(self) -> &'static str {
        match self {
            PrimitiveKind::PlaceHands => "placeHands",
            PrimitiveKind::PlaceLFoot => "placeLFoot",
            PrimitiveKind::PlaceRFoot => "placeRFoot",
            PrimitiveKind::MoveLHand => "moveLHand",
            PrimitiveKind::MoveRHand => "moveRHand",
            PrimitiveKind::MoveLFoot => "moveLFoot",
            PrimitiveKind::MoveRFoot => "moveRFoot",
        }
    }

    /// The limbs it moves.
    pub fn moving(self) -> &'static [Limb] {
        match self {
            PrimitiveKind::PlaceHands => &[Limb::RightHand, Limb::LeftHand],
            PrimitiveKind::PlaceLFoot | PrimitiveKind::MoveLFoot => &[Limb::LeftFoot],
            PrimitiveKind::PlaceRFoot | PrimitiveKind::MoveRFoot => &[Limb::RightFoot],
            PrimitiveKind::MoveLHand => &[Limb::LeftHand],
            PrimitiveKind::MoveRHand => &[Limb::RightHand],
        }
    }
}

/// One change of stance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Primitive {
    /// Which.
    pub kind: PrimitiveKind,
    /// The stance before it.
    pub from: Stance,
    /// The stance after it.
    pub to: Stance,
}

/// How to climb (`[climb]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClimbSettings {
    /// Height above the floor of the rung the hands first take: the rung nearest it, m [1.1]. The
    /// hands stay that many rungs above the feet as the robot climbs.
    pub hand_height: f64,
    /// How far a moving limb backs away from the ladder's plane before it travels, m [0.08].
    pub back_off: f64,
    /// How far above its new hold a foot travels before it goes down onto it, m [0.04].
    pub lift: f64,
    /// Distance between two poses of a path, m [0.01].
    pub step: f64,
    /// Least distance of any link from the scene, apart from the limbs on their holds, m [0.01].
    pub clearance: f64,
    /// Largest change of any joint between two poses of a path, rad [0.15]: a larger one is
    /// another branch of the IK, not a path.
    pub max_joint_step: f64,
    /// Tries of a primitive with a randomised back-off and lift after the seed fails [12].
    pub attempts: u32,
}

impl Default for ClimbSettings {
    fn default() -> Self {
        Self {
            hand_height: 1.1,
            back_off: 0.08,
            lift: 0.04,
            step: 0.01,
            clearance: 0.01,
            max_joint_step: 0.15,
            attempts: 12,
        }
    }
}

/// The rung the hands first take: the one nearest [`ClimbSettings::hand_height`] (rung `n` is
/// `(n + 1)` spacings up the ladder), never the feet's rung 0.
pub fn hand_rung(ladder: &Ladder, settings: &ClimbSettings) -> u32 {
    let rise = ladder.rung_spacing * ladder.incline_deg.to_radians().sin();
    let n = (settings.hand_height / rise - 1.0).round();
    n.max(1.0) as u32
}

/// The primitives that mount `ladder` and climb `rungs` rungs: placeHands, placeLFoot,
/// placeRFoot, then per rung moveLHand, moveRHand, moveLFoot, moveRFoot.
pub fn sequence(
    ladder: &Ladder,
    settings: &ClimbSettings,
    rungs: u32,
) -> Result<Vec<Primitive>, String> {
    let h = hand_rung(ladder, settings);
    let top_hand = h + rungs;
    if top_hand >= ladder.rungs {
        return Err(format!(
            "rungs = {rungs}: the hands would need rung {top_hand}, and the ladder has {} (0-{})",
            ladder.rungs,
            ladder.rungs.saturating_sub(1)
        ));
    }
    let mut out = Vec::new();
    let mut stance = Stance::STANDING;
    let mut push = |kind: PrimitiveKind, to: Stance, stance: &mut Stance| {
        out.push(Primitive {
            kind,
            from: *stance,
            to,
        });
        *stance = to;
    };
    let hands = stance
        .with(Limb::RightHand, Hold::Rung(h))
        .with(Limb::LeftHand, Hold::Rung(h));
    push(PrimitiveKind::PlaceHands, hands, &mut stance);
    push(
        PrimitiveKind::PlaceLFoot,
        stance.with(Limb::LeftFoot, Hold::Rung(0)),
        &mut stance,
    );
    push(
        PrimitiveKind::PlaceRFoot,
        stance.with(Limb::RightFoot, Hold::Rung(0)),
        &mut stance,
    );
    for r in 1..=rungs {
        for (kind, limb, rung) in [
            (PrimitiveKind::MoveLHand, Limb::LeftHand, h + r),
            (PrimitiveKind::MoveRHand, Limb::RightHand, h + r),
            (PrimitiveKind::MoveLFoot, Limb::LeftFoot, r),
            (PrimitiveKind::MoveRFoot, Limb::RightFoot, r),
        ] {
            push(kind, stance.with(limb, Hold::Rung(rung)), &mut stance);
        }
    }
    Ok(out)
}

/// The climb's start: standing on the floor in front of `ladder`, knees a little bent, the soles'
/// centres `stand_back` m before its foot and the COM over their middle. Joint angles, and the
/// pelvis pose (soles 1 mm up).
pub fn standing_start(
    robot: &Robot,
    ladder: &Ladder,
    stand_back: f64,
) -> Result<([f64; NUM_SLOTS], Isometry3<f64>), String> {
    let mut seed = [0.0; NUM_SLOTS];
    for (name, v) in [
        ("RKN", 0.4),
        ("LKN", 0.4),
        ("RHP", -0.2),
        ("LHP", -0.2),
        ("RAP", -0.2),
        ("LAP", -0.2),
        ("REB", -0.4),
        ("LEB", -0.4),
    ] {
        seed[hubo_ipc::slot_of(name).ok_or_else(|| format!("no joint {name}"))?] = v;
    }
    let x = ladder.distance - stand_back;
    let mut supports = Vec::new();
    for (pad, y) in [("r_foot_pad", -0.0885), ("l_foot_pad", 0.0885)] {
        supports.push(LinkGoal {
            link: robot
                .link(pad)
                .ok_or_else(|| format!("the robot has no {pad}"))?,
            // The pad's frame is its centre, 5 mm above its bottom; 1 mm above the floor.
            pose: Isometry3::translation(x, y, 0.006),
            orientation: true,
        });
    }
    let goals = Goals {
        supports,
        com: Some(ComGoal {
            position: Point3::new(x, 0.0, 0.0),
            height: false,
        }),
        posture: Some((seed, 0.1)),
        ..Goals::default()
    };
    let from = Isometry3::translation(x, 0.0, 0.8);
    let s = Solver::new(robot)
        .solve(&goals, &seed, &from, Tolerances::default())
        .map_err(|e| format!("no standing start before the ladder: {e}"))?;
    Ok((s.q, s.base))
}

/// The nearest the soles' centres stand before the ladder's foot at a climb's start, m: near
/// enough for the hands to reach a rung above the shoulders, far enough for the toes to clear the
/// ladder's foot.
pub const STAND_BACK: f64 = 0.15;

/// The climb's start before `ladder`: [`standing_start`] at [`STAND_BACK`], or farther back by
/// 5 cm at a time (up to 0.5 m) until every link is `clearance` m from the ladder (on a steep
/// ladder the hanging hands reach its rungs). Joint angles, pelvis pose, and the distance.
pub fn start_before(
    robot: &Robot,
    ladder: &Ladder,
    clearance: f64,
) -> Result<([f64; NUM_SLOTS], Isometry3<f64>, f64), String> {
    let shapes = Scene {
        ladder: Some(ladder.clone()),
        ..Scene::default()
    }
    .shapes();
    let check = Clearance::new(robot, &shapes);
    for k in 0..=7 {
        let back = STAND_BACK + 0.05 * f64::from(k);
        let (q, base) = standing_start(robot, ladder, back)?;
        let poses = robot.forward_kinematics(&q, &base);
        if check
            .closest(&poses, clearance, |_, part| part == ScenePart::Floor)
            .is_none()
        {
            return Ok((q, base, back));
        }
    }
    Err(format!(
        "the robot cannot stand within 0.5 m before this ladder ({}°) with {:.0} mm to spare",
        ladder.incline_deg,
        clearance * 1e3
    ))
}

/// `scene` with the robot starting where a climb of its ladder starts ([`start_before`]): the
/// scene to run hubod on for `hubo climb`.
pub fn ready(scene: &Scene, robot: &Robot, table: &crate::JointTable) -> Result<Scene, String> {
    let ladder = scene.ladder.as_ref().ok_or("the scene has no ladder")?;
    let (q, base, _) = start_before(robot, ladder, ClimbSettings::default().clearance)?;
    let (r, p, y) = base.rotation.euler_angles();
    let t = base.translation.vector;
    // To the micrometre and microradian: a file for people to read.
    let round = |v: f64| (v * 1e6).round() / 1e6;
    let mut out = scene.clone();
    out.start = crate::scene::Start::at(table, &q.map(round), [t.x, t.y, t.z, r, p, y].map(round));
    Ok(out)
}

/// One pose of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Joint angles by slot (fingers open).
    pub q: [f64; NUM_SLOTS],
    /// The pelvis pose these angles give with the holds kept.
    pub base: Isometry3<f64>,
}

/// A primitive and its path, from the pose where the last one ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// The change of stance.
    pub primitive: Primitive,
    /// The poses, the first one a step from the previous primitive's last.
    pub path: Vec<Waypoint>,
    /// The closest any link came to the scene along it (holds left out), if within 5 cm.
    pub clearance: Option<Closest>,
    /// How many tries it took (1: the seed path).
    pub tries: u32,
}

/// Why a primitive could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{primitive}: {reason}")]
pub struct PlanError {
    /// The primitive's name.
    pub primitive: &'static str,
    /// What stopped it, with the numbers.
    pub reason: String,
}

/// What stopped a try, for [`PlanError`] (the last try's reason is kept).
#[derive(Debug, Clone, PartialEq)]
enum Stop {
    Ik(String),
    Jump { slot: usize, by: f64 },
    Collision(String),
}

/// One pose of a path: a centimetre from the last, it converges in a few iterations; the rest
/// only polish the posture (the null space's pull toward the last pose).
const PATH_TOLERANCES: Tolerances = Tolerances {
    position_m: 1e-4,
    angle_rad: 1e-3,
    max_iterations: 40,
};

/// How near the scene a link is measured for [`Planned::clearance`], m.
const NEAR: f64 = 0.05;

/// The planner for one robot on one ladder.
pub struct Planner<'r> {
    robot: &'r Robot,
    ladder: Ladder,
    rung_at: Vec<Vector3<f64>>,
    clearance: Clearance,
    solver: Solver<'r>,
    settings: ClimbSettings,
    /// Per limb, its pad link and every link of it.
    pads: [usize; 4],
    limb_links: [Vec<usize>; 4],
    /// The feet's floor poses (their pads at the start).
    floor: [Isometry3<f64>; 4],
    rng: u64,
}

impl<'r> Planner<'r> {
    /// A planner on the ladder of `scene`, the robot standing at `q`, `base` on the floor in
    /// front of it.
    pub fn new(
        robot: &'r Robot,
        scene: &Scene,
        settings: ClimbSettings,
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
    ) -> Result<Self, String> {
        let ladder = scene
            .ladder
            .clone()
            .ok_or("the scene has no ladder to climb")?;
        let shapes = scene.shapes();
        let rung_at = (0..ladder.rungs)
            .map(|n| {
                shapes
                    .iter()
                    .find(|s| s.part == ScenePart::Rung(n))
                    .map(|s| s.pose.translation.vector)
                    .ok_or_else(|| format!("the ladder has no rung {n}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let link = |name: &str| {
            robot
                .link(name)
                .ok_or_else(|| format!("the robot has no link {name}"))
        };
        let mut pads = [0; 4];
        let mut limb_links: [Vec<usize>; 4] = Default::default();
        for limb in Limb::ALL {
            pads[limb.index()] = link(&limb.pad())?;
            let root = link(&limb.root_link())?;
            limb_links[limb.index()] = (0..robot.links.len())
                .filter(|&l| descends(robot, l, root))
                .collect();
        }
        let poses = robot.forward_kinematics(q, base);
        let floor = pads.map(|p| poses[p]);
        Ok(Self {
            robot,
            ladder,
            rung_at,
            clearance: Clearance::new(robot, &shapes),
            solver: Solver::new(robot),
            settings,
            pads,
            limb_links,
            floor,
            rng: 0x2545_F491_4F6C_DD1D,
        })
    }

    /// Up the ladder, along its rungs.
    fn along(&self) -> Vector3<f64> {
        let a = self.ladder.incline_deg.to_radians();
        Vector3::new(a.cos(), 0.0, a.sin())
    }

    /// Into the ladder's plane, away from the robot (the normal a palm presses along).
    fn inward(&self) -> Vector3<f64> {
        let a = self.ladder.incline_deg.to_radians();
        Vector3::new(a.sin(), 0.0, -a.cos())
    }

    /// Where `limb`'s pad is when it holds `hold` (`Free` has no place: the caller's pose).
    pub fn goal(&self, limb: Limb, hold: Hold) -> Option<Isometry3<f64>> {
        let y = if matches!(limb, Limb::LeftHand | Limb::LeftFoot) {
            1.0
        } else {
            -1.0
        };
        let radius = self.ladder.rung_diameter / 2.0;
        match hold {
            Hold::Free => None,
            Hold::Floor => Some(self.floor[limb.index()]),
            Hold::Rung(n) => {
                let rung = *self.rung_at.get(n as usize)?;
                if limb.is_hand() {
                    // Palm against the rung's near side, 1 mm into it (the arm presses it on),
                    // the hand pointing up the ladder so the fingers reach over the rung.
                    let (up, into) = (self.along(), self.inward());
                    let palm = rung - into * (radius + 0.0025 - 0.001) - up * 0.02
                        + Vector3::new(0.0, 0.22 * y, 0.0);
                    let turn =
                        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                            Matrix3::from_columns(&[up, into * -y, Vector3::new(0.0, -y, 0.0)]),
                        ));
                    Some(Isometry3::from_parts(Translation3::from(palm), turn))
                } else {
                    // Sole flat on top of the rung, the rung 4 cm ahead of the sole's centre.
                    let sole = Vector3::new(rung.x - 0.04, 0.0885 * y, rung.z + radius + 0.005);
                    Some(Isometry3::from_parts(
                        Translation3::from(sole),
                        UnitQuaternion::identity(),
                    ))
                }
            }
        }
    }

    /// The moving pad's corners of travel from `a` (hold `from`) to `b` (hold `to`): back away
    /// (and, for a foot, up), across clear of the ladder, then in.
    fn corners(
        &self,
        limb: Limb,
        a: &Isometry3<f64>,
        b: &Isometry3<f64>,
        back: f64,
        lift: f64,
        free: bool,
    ) -> Vec<Isometry3<f64>> {
        let shift = |p: &Isometry3<f64>, v: Vector3<f64>| {
            Isometry3::from_parts(Translation3::from(p.translation.vector + v), p.rotation)
        };
        if limb.is_hand() {
            let out = -self.inward() * back;
            let off = shift(b, out);
            if free {
                // From hanging at the side: back as far as the ladder's plane allows (on a steep
                // ladder the hanging hand reaches it), up to the rung's height, then forward, so
                // the hand rises clear of the rungs below and the COM moves forward late.
                let t = off.translation.vector;
                let s = a.translation.vector;
                let x = s.x.min(t.x);
                let back = Isometry3::from_parts(Translation3::new(x, s.y, s.z), a.rotation);
                let up = Isometry3::from_parts(Translation3::new(x, t.y, t.z), off.rotation);
                vec![*a, back, up, off, *b]
            } else {
                vec![*a, shift(a, out), off, *b]
            }
        } else {
            // Back horizontally (a foot on a rung has the next rung's nosing above its toes).
            let up = Vector3::z() * lift;
            let out = Vector3::new(-back, 0.0, 0.0);
            vec![*a, shift(a, up + out), shift(b, up + out), shift(b, up), *b]
        }
    }

    /// Plans every primitive in turn from the start pose, each from where the last ended
    /// (`planned` hears of each as it is done: planning takes seconds). Returns those planned, and
    /// what stopped the first that could not be.
    pub fn plan(
        &mut self,
        primitives: &[Primitive],
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
        planned: &mut dyn FnMut(&Planned),
    ) -> (Vec<Planned>, Option<PlanError>) {
        let mut out = Vec::new();
        let mut at = Waypoint { q: *q, base: *base };
        for p in primitives {
            match self.plan_one(p, &at) {
                Ok(one) => {
                    at = *one.path.last().unwrap_or(&at);
                    planned(&one);
                    out.push(one);
                }
                Err(e) => return (out, Some(e)),
            }
        }
        (out, None)
    }

    /// One primitive from `at`: the seed path, then randomised tries.
    pub fn plan_one(&mut self, p: &Primitive, at: &Waypoint) -> Result<Planned, PlanError> {
        let s = self.settings;
        let mut last = Stop::Ik(String::new());
        for attempt in 0..=s.attempts {
            let (back, lift) = if attempt == 0 {
                (s.back_off, s.lift)
            } else {
                // Alg. 5.1's perturbation: farther out and higher, up to twice the seed's.
                (
                    s.back_off * (1.0 + self.unit()),
                    s.lift * (1.0 + 2.0 * self.unit()),
                )
            };
            match self.try_path(p, at, back, lift) {
                Ok((path, clearance)) => {
                    return Ok(Planned {
                        primitive: *p,
                        path,
                        clearance,
                        tries: attempt + 1,
                    });
                }
                Err(stop) => last = stop,
            }
        }
        let reason = match last {
            Stop::Ik(why) => format!("IK failed: {why}"),
            Stop::Jump { slot, by } => format!(
                "the IK's poses jumped {by:.2} rad at joint {} (limit {:.2}): no continuous path",
                hubo_ipc::JOINT_NAMES[slot],
                s.max_joint_step
            ),
            Stop::Collision(what) => format!("collision: {what}"),
        };
        Err(PlanError {
            primitive: p.kind.name(),
            reason: format!("{reason} (after {} tries)", s.attempts + 1),
        })
    }

    fn unit(&mut self) -> f64 {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }

    fn try_path(
        &mut self,
        p: &Primitive,
        at: &Waypoint,
        back: f64,
        lift: f64,
    ) -> Result<(Vec<Waypoint>, Option<Closest>), Stop> {
        let poses = self.robot.forward_kinematics(&at.q, &at.base);
        let moving = p.kind.moving();
        // The supports: every limb that holds before and after, where it holds.
        let mut supports = Vec::new();
        for limb in Limb::ALL {
            if moving.contains(&limb) {
                continue;
            }
            let hold = p.from.hold(limb);
            let pose = self
                .goal(limb, hold)
                .unwrap_or(poses[self.pads[limb.index()]]);
            if hold != Hold::Free {
                supports.push(LinkGoal {
                    link: self.pads[limb.index()],
                    pose,
                    orientation: true,
                });
            }
        }
        // Each moving pad's corners, sampled every `step` along the longest.
        let mut routes: Vec<(Limb, Vec<Isometry3<f64>>)> = moving
            .iter()
            .map(|&limb| {
                let a = poses[self.pads[limb.index()]];
                let b = self.goal(limb, p.to.hold(limb)).unwrap_or(a);
                let free = p.from.hold(limb) == Hold::Free;
                let mut c = self.corners(limb, &a, &b, back, lift, free);
                // A corner where the last one is (a hand already back) is no segment.
                c.dedup_by(|next, last| {
                    (next.translation.vector - last.translation.vector).norm() < 1e-3
                        && next.rotation.angle_to(&last.rotation) < 1e-3
                });
                (limb, c)
            })
            .collect();
        // Routes of unequal length: the shorter ones wait at their end.
        let segments = routes.iter().map(|r| r.1.len()).max().unwrap_or(1) - 1;
        for (_, c) in &mut routes {
            while c.len() < segments + 1 {
                let last = c[c.len() - 1];
                c.push(last);
            }
        }
        // Standing on the floor alone, the COM stays where it is (over the feet).
        let com = if p.from.holding().all(|l| p.from.hold(l) == Hold::Floor) {
            let c = self.robot.center_of_mass(&poses);
            Some(ComGoal {
                position: Point3::new(c.x, c.y, c.z),
                height: false,
            })
        } else {
            None
        };
        let mut path = Vec::new();
        let mut now = *at;
        let mut closest: Option<Closest> = None;
        for seg in 0..segments {
            let length = routes
                .iter()
                .map(|(_, c)| (c[seg + 1].translation.vector - c[seg].translation.vector).norm())
                .fold(0.0, f64::max);
            let n = ((length / self.settings.step).ceil() as usize).max(1);
            // Each step's target; a step whose pose jumps is halved, down to an eighth (the
            // thesis's recursive contact-space interpolation, §5.2.1).
            let mut targets: Vec<(f64, f64, u32)> = (1..=n)
                .rev()
                .map(|k| ((k - 1) as f64 / n as f64, k as f64 / n as f64, 0))
                .collect();
            while let Some((t0, t, depth)) = targets.pop() {
                let reach = routes
                    .iter()
                    .map(|(limb, c)| LinkGoal {
                        link: self.pads[limb.index()],
                        pose: c[seg].lerp_slerp(&c[seg + 1], t),
                        orientation: true,
                    })
                    .collect();
                let goals = Goals {
                    supports: supports.clone(),
                    com,
                    reach,
                    posture: Some((now.q, 0.05)),
                };
                let s = self
                    .solver
                    .solve(&goals, &now.q, &now.base, PATH_TOLERANCES)
                    .map_err(|e| Stop::Ik(e.to_string()))?;
                if let Some((slot, by)) = (0..NUM_SLOTS)
                    .map(|j| (j, (s.q[j] - now.q[j]).abs()))
                    .find(|(_, d)| *d > self.settings.max_joint_step)
                {
                    if depth >= 3 {
                        return Err(Stop::Jump { slot, by });
                    }
                    let mid = 0.5 * (t0 + t);
                    targets.push((mid, t, depth + 1));
                    targets.push((t0, mid, depth + 1));
                    continue;
                }
                let next = Waypoint {
                    q: s.q,
                    base: s.base,
                };
                let c = self.check(p, &next, seg, segments)?;
                if closest.is_none_or(|b| c.is_some_and(|c| c.distance < b.distance)) {
                    closest = c.or(closest);
                }
                path.push(next);
                now = next;
            }
        }
        Ok((path, closest))
    }

    /// The closest approach at `w`, an error if it is nearer than the clearance. Left out: each
    /// holding limb against its hold; a moving limb against the hold it leaves on the first
    /// segment and the one it takes on the last.
    fn check(
        &self,
        p: &Primitive,
        w: &Waypoint,
        seg: usize,
        segments: usize,
    ) -> Result<Option<Closest>, Stop> {
        let poses = self.robot.forward_kinematics(&w.q, &w.base);
        let moving = p.kind.moving();
        let part_of = |hold: Hold| match hold {
            Hold::Free => None,
            Hold::Floor => Some(ScenePart::Floor),
            Hold::Rung(n) => Some(ScenePart::Rung(n)),
        };
        let ignore = |link: usize, part: ScenePart| {
            Limb::ALL.iter().any(|&limb| {
                if !self.limb_links[limb.index()].contains(&link) {
                    return false;
                }
                let mut holds = Vec::new();
                if !moving.contains(&limb) {
                    holds.push(p.from.hold(limb));
                } else {
                    if seg == 0 {
                        holds.push(p.from.hold(limb));
                    }
                    if seg + 1 == segments {
                        holds.push(p.to.hold(limb));
                    }
                }
                holds.into_iter().any(|h| part_of(h) == Some(part))
            })
        };
        // Beyond 5 cm nothing is measured: far enough to say "clear".
        let c = self.clearance.closest(&poses, NEAR, ignore);
        match c {
            Some(c) if c.distance < self.settings.clearance => Err(Stop::Collision(format!(
                "{} {:.1} mm from {:?} (clearance {:.0} mm)",
                self.robot.links[c.link].name,
                c.distance * 1e3,
                c.part,
                self.settings.clearance * 1e3
            ))),
            other => Ok(other),
        }
    }
}

/// Whether `link` is `root` or downstream of it.
fn descends(robot: &Robot, mut link: usize, root: usize) -> bool {
    loop {
        if link == root {
            return true;
        }
        match robot.parent_joint[link] {
            Some(j) => link = robot.joints[j].parent,
            None => return false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sequence_mounts_then_moves_each_limb_a_rung_per_rung_climbed() {
        let s = ClimbSettings::default();
        let prims = sequence(&Ladder::default(), &s, 2).expect("10 rungs are enough");
        let names: Vec<&str> = prims.iter().map(|p| p.kind.name()).collect();
        assert_eq!(&names[..3], ["placeHands", "placeLFoot", "placeRFoot"]);
        assert_eq!(
            &names[3..7],
            ["moveLHand", "moveRHand", "moveLFoot", "moveRFoot"]
        );
        assert_eq!(names.len(), 11);
        // Each primitive starts where the last ended and changes only the limbs it moves.
        for w in prims.windows(2) {
            assert_eq!(w[0].to, w[1].from);
        }
        for p in &prims {
            for limb in Limb::ALL {
                let moved = p.from.hold(limb) != p.to.hold(limb);
                assert_eq!(moved, p.kind.moving().contains(&limb), "{p:?}");
            }
        }
        let last = prims.last().expect("primitives").to;
        assert_eq!(last.hold(Limb::LeftFoot), Hold::Rung(2));
        let h = hand_rung(&Ladder::default(), &s);
        assert_eq!(last.hold(Limb::RightHand), Hold::Rung(h + 2));
        // The default ladder (75°, 30 cm): rungs 0.29 m apart in height, the 4th at 1.16 m.
        assert_eq!(h, 3);
        // Too few rungs for the hands: refused, naming the count.
        let short = Ladder {
            rungs: 5,
            ..Ladder::default()
        };
        let e = sequence(&short, &s, 2).expect_err("5 rungs are too few");
        assert!(e.contains("rungs = 2") && e.contains("rung 5"), "{e}");
    }

    #[test]
    fn a_limb_owns_its_contact_bodies() {
        assert!(Limb::RightHand.owns("r_palm") && Limb::RightHand.owns("r_thumb_distal"));
        assert!(Limb::LeftFoot.owns("l_foot") && !Limb::LeftFoot.owns("l_palm"));
        assert_eq!(Limb::RightFoot.pad(), "r_foot_pad");
    }
}
