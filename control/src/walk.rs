//! Walking inside hubod's cycle: footsteps generated ahead as the robot walks (turning by the
//! hip yaw, side steps, stairs by a rise per step), a ZMP reference from them, the real centre of
//! mass driven by ZMP preview control ([`crate::preview`]: the cart-table model of the whole
//! robot's COM, not of the hip), the pelvis placed each cycle so that the model's COM — legs,
//! arms and all — lands where the preview wants it, and the legs by closed-form IK.
//!
//! Frames: the *walk frame* is fixed at the start of a walk: its origin on the floor midway
//! between the soles, x forward along the feet, z up. Poses of the pelvis and feet are in it.

use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::Robot;
use hubo_model::walk::{HIP_Y, highest_pelvis, leg_ik_pose};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::controller::{Input, LoopController, Output, Refusal, Status};
use crate::estimate::on_sole;
use crate::preview::{MAX_HORIZON, PreviewAxis, PreviewError, PreviewGains};
use crate::stabilizer::{Foot, Sample, Stabilizer, StabilizerSettings};
use hubo_stability::zmp::cop_from_ft;

/// FT slots of the feet (right, left), in `hubo_ipc::wire::FT_NAMES` order.
const FOOT_FT: [usize; 2] = [2, 3];
/// The sole below a foot's FT sensor, m (the sensor sits in the ankle: thesis Table 6.6).
const SOLE_BELOW_SENSOR: f64 = 0.14;
/// A foot carries load above this, N (below it its centre of pressure means nothing).
const LOADED_N: f64 = 50.0;

/// The leg joints, right then left, hip to ankle.
pub const LEG_JOINTS: [[&str; 6]; 2] = [
    ["RHY", "RHR", "RHP", "RKN", "RAP", "RAR"],
    ["LHY", "LHR", "LHP", "LKN", "LAP", "LAR"],
];
/// Footsteps kept ahead (at most a 0.4 s period over a 2 s preview needs 6).
const RING: usize = 16;
/// The preview model's sample time, s, whatever the loop's period (a 1 kHz loop steps it every
/// tenth cycle and eases the COM between samples).
const PREVIEW_DT: f64 = 0.01;
/// The sole pads, right and left.
const PADS: [&str; 2] = ["r_foot_pad", "l_foot_pad"];
/// The sole pad's bottom below the pad link's origin, m.
const PAD_BOTTOM: f64 = 0.005;

/// What one walk is asked to do (the `hubo walk` command's arguments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkParams {
    /// Footsteps, the last of which brings the trailing foot alongside.
    pub steps: u32,
    /// Forward travel per step, m (negative: backwards).
    pub length: f64,
    /// Sideways travel per step, m (positive: to the left), made in pairs: the leading foot
    /// steps out twice as far, the other closes up.
    pub side: f64,
    /// Turn per step, rad (positive: to the left).
    pub turn: f64,
    /// Time per step, s.
    pub period: f64,
    /// Swing-foot lift, m.
    pub lift: f64,
    /// Height gained per step, m (stairs: the rise; negative going down).
    pub rise: f64,
    /// The gait.
    pub gait: Gait,
}

/// How the feet take turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Gait {
    /// Each step passes the other foot: `length` and `rise` per step.
    #[default]
    StepOver,
    /// Both feet on every tread: the leading foot steps on, the other closes beside it (the
    /// stair gait of thesis §4.2.2); `length` and `rise` per such pair of steps.
    StepTo,
}

impl Gait {
    /// The gait of a wire code (`hubo_ipc::wire::walk_args::GAIT`): 0 step-over, 1 step-to.
    pub fn from_code(code: f64) -> Option<Self> {
        if code == 0.0 {
            Some(Self::StepOver)
        } else if code == 1.0 {
            Some(Self::StepTo)
        } else {
            None
        }
    }
}

impl Default for WalkParams {
    fn default() -> Self {
        Self {
            steps: 4,
            length: 0.1,
            side: 0.0,
            turn: 0.0,
            period: 1.0,
            lift: 0.04,
            rise: 0.0,
            gait: Gait::StepOver,
        }
    }
}

impl WalkParams {
    /// Checks every field against its range; the refusal names the first that is outside.
    pub fn validate(&self) -> Result<(), Refusal> {
        let check = |field, value: f64, lo: f64, hi: f64, rule| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(Refusal { field, value, rule })
            }
        };
        check(
            "steps",
            f64::from(self.steps),
            1.0,
            10_000.0,
            "must be 1-10000",
        )?;
        check("length", self.length, -0.2, 0.35, "must be -0.2 to 0.35 m")?;
        check("side", self.side, -0.1, 0.1, "must be -0.1 to 0.1 m")?;
        check(
            "turn",
            self.turn,
            -0.35,
            0.35,
            "must be -0.35 to 0.35 rad (20° per step)",
        )?;
        check("period", self.period, 0.4, 3.0, "must be 0.4-3 s")?;
        check("lift", self.lift, 0.0, 0.15, "must be 0-0.15 m")?;
        check("rise", self.rise, -0.25, 0.25, "must be -0.25 to 0.25 m")?;
        Ok(())
    }
}

/// The walker's settings (hubod's config `[walk]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkerSettings {
    /// Pelvis height above the soles while walking, m (legs bent: 0.89 is straight).
    pub hip_height: f64,
    /// Share of a step's period with both feet down.
    pub double_support: f64,
    /// Time to bend the knees and centre the COM before the first step, s.
    pub prepare_s: f64,
    /// Time to move the ZMP from the first support foot's partner onto it, s.
    pub shift_s: f64,
    /// Time to centre the COM over both feet after the last step, s.
    pub settle_s: f64,
    /// How far the preview looks ahead, s.
    pub preview_s: f64,
    /// Weight of the COM's jerk against the ZMP error (larger: gentler, less exact).
    pub jerk_weight: f64,
    /// The stabilizer: feedback from the feet's FT sensors and the IMU.
    pub stabilizer: StabilizerSettings,
}

impl Default for WalkerSettings {
    fn default() -> Self {
        Self {
            hip_height: 0.80,
            double_support: 0.2,
            prepare_s: 1.5,
            shift_s: 0.8,
            settle_s: 1.0,
            preview_s: 1.6,
            jerk_weight: 1e-6,
            stabilizer: StabilizerSettings::default(),
        }
    }
}

impl WalkerSettings {
    /// Checks the settings; the error names the key.
    pub fn validate(&self) -> Result<(), hubo_model::SettingError> {
        let check = hubo_model::SettingError::check_range;
        check(
            "walk.hip_height",
            self.hip_height,
            0.6,
            0.87,
            "must be 0.6-0.87 m (the knees bent, the feet in reach)",
        )?;
        check(
            "walk.double_support",
            self.double_support,
            0.05,
            0.5,
            "must be 0.05-0.5",
        )?;
        check(
            "walk.prepare_s",
            self.prepare_s,
            0.2,
            10.0,
            "must be 0.2-10 s",
        )?;
        check("walk.shift_s", self.shift_s, 0.2, 5.0, "must be 0.2-5 s")?;
        check(
            "walk.settle_s",
            self.settle_s,
            0.2,
            10.0,
            "must be 0.2-10 s",
        )?;
        let most = MAX_HORIZON as f64 * PREVIEW_DT;
        if !(self.preview_s.is_finite() && self.preview_s >= 0.5 && self.preview_s <= most) {
            return Err(hubo_model::SettingError::new(
                "walk.preview_s",
                self.preview_s,
                "must be 0.5-4 s",
            ));
        }
        check(
            "walk.jerk_weight",
            self.jerk_weight,
            1e-9,
            1e-2,
            "must be 1e-9 to 1e-2",
        )?;
        self.stabilizer.validate()
    }
}

/// A pose on the floor: position and heading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// Position, m.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Height, m.
    pub z: f64,
    /// Heading, rad.
    pub yaw: f64,
}

impl Pose2 {
    /// This pose moved by `(dx, dy)` in its own heading, turned by `dyaw` and raised by `dz`.
    fn then(self, dx: f64, dy: f64, dz: f64, dyaw: f64) -> Self {
        let (s, c) = self.yaw.sin_cos();
        Self {
            x: self.x + c * dx - s * dy,
            y: self.y + s * dx + c * dy,
            z: self.z + dz,
            yaw: self.yaw + dyaw,
        }
    }

    fn isometry(self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, self.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }

    fn lerp(self, to: Self, u: f64) -> Self {
        Self {
            x: self.x + (to.x - self.x) * u,
            y: self.y + (to.y - self.y) * u,
            z: self.z + (to.z - self.z) * u,
            yaw: self.yaw + angle_diff(to.yaw, self.yaw) * u,
        }
    }
}

/// Both soles under their hips at the origin of the walk frame (right, left).
fn feet_under_hips() -> [Pose2; 2] {
    [-HIP_Y, HIP_Y].map(|y| Pose2 {
        y,
        ..Pose2::default()
    })
}

/// The heading of a pose's x axis, rad.
fn heading(pose: &Isometry3<f64>) -> f64 {
    let x = pose.rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// `a − b` wrapped into (−π, π].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

/// 0 → 1 with zero slope at both ends.
fn smooth(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Where a swinging foot is at `u` (0 lift-off, 1 touch-down) on its way from `from` to `to`.
fn swing(from: &Pose2, to: &Pose2, lift: f64, u: f64) -> Pose2 {
    // `smooth` from 0 at `a` to 1 at `b`.
    let part = |a: f64, b: f64| smooth((u - a) / (b - a));
    let dz = to.z - from.z;
    if dz.abs() < 1e-3 {
        // Level: forward by a cycloid (zero speed and acceleration at both ends); up and down
        // by a raised cosine that lands at zero speed.
        let tau = std::f64::consts::TAU;
        let mut p = from.lerp(*to, (tau * u - (tau * u).sin()) / tau);
        p.z = from.z + dz * smooth(u) + lift * 0.5 * (1.0 - (tau * u).cos());
        return p;
    }
    // A stair: the toe stands 2 cm before the riser going up and the heel the tread's depth
    // behind the nosing going down, so the sole first rises clear of the tread above, or first
    // passes the nosing below, before it moves the other way.
    let top = from.z.max(to.z) + lift;
    let (up, forward, down) = if dz > 0.0 {
        ((0.0, 0.4), (0.35, 0.9), (0.85, 1.0))
    } else {
        ((0.0, 0.25), (0.1, 0.7), (0.6, 1.0))
    };
    let mut p = from.lerp(*to, part(forward.0, forward.1));
    p.z = from.z + (top - from.z) * part(up.0, up.1) - (top - to.z) * part(down.0, down.1);
    p
}

/// One footstep: a foot lifts from `from` and lands on `to` while the other stands on `support`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Step {
    /// 1-based number in the walk.
    k: u32,
    right: bool,
    from: Pose2,
    to: Pose2,
    support: Pose2,
    lift: f64,
    land: f64,
    /// Where the plan's centre was before this step (to replan from it on a stop).
    center_before: Pose2,
}

/// The footsteps, generated ahead of time as the walk goes: a small ring, never the whole walk.
#[derive(Debug, Clone)]
struct Plan {
    params: WalkParams,
    /// Steps in order; `steps[..len]` are kept.
    steps: [Step; RING],
    len: usize,
    /// Steps in the walk (lowered by a stop).
    total: u32,
    next_k: u32,
    next_right: bool,
    center: Pose2,
    /// Each foot's latest target, as generated (right, left).
    last: [Pose2; 2],
    /// Each foot's pose before the first kept step that moves it.
    rest: [Pose2; 2],
    /// Midway between the feet at the start.
    start_mid: Pose2,
    /// When the first step lifts, s.
    first_lift: f64,
    /// When the ZMP starts to move onto the first support foot, s.
    shift_from: f64,
    settle_s: f64,
    single_support_s: f64,
}

impl Plan {
    fn new(params: WalkParams, feet: [Pose2; 2], s: &WalkerSettings) -> Self {
        let start_mid = feet[0].lerp(feet[1], 0.5);
        // The foot toward the side or the turn leads; otherwise the right.
        let first_left = params.side > 0.0 || (params.side == 0.0 && params.turn > 0.0);
        Self {
            params,
            steps: [Step::default(); RING],
            len: 0,
            total: params.steps,
            next_k: 1,
            next_right: !first_left,
            center: start_mid,
            last: feet,
            rest: feet,
            start_mid,
            first_lift: s.prepare_s + s.shift_s,
            shift_from: s.prepare_s,
            settle_s: s.settle_s,
            single_support_s: params.period * (1.0 - s.double_support),
        }
    }

    fn lift_of(&self, k: u32) -> f64 {
        self.first_lift + f64::from(k - 1) * self.params.period
    }

    fn make_next(&mut self) -> Step {
        let (k, right, p) = (self.next_k, self.next_right, self.params);
        let center_before = self.center;
        if k < self.total {
            match p.gait {
                Gait::StepOver => {
                    let leading = (p.side > 0.0 && !right) || (p.side < 0.0 && right);
                    let side = if leading { 2.0 * p.side } else { 0.0 };
                    self.center = self.center.then(p.length, side, p.rise, p.turn);
                }
                // Odd steps lead onto the next tread; even ones close beside them.
                Gait::StepTo if k % 2 == 1 => {
                    self.center = self.center.then(p.length, p.side, p.rise, p.turn);
                }
                Gait::StepTo => {}
            }
        }
        let f = usize::from(!right);
        let to = self
            .center
            .then(0.0, if right { -HIP_Y } else { HIP_Y }, 0.0, 0.0);
        let lift = self.lift_of(k);
        let step = Step {
            k,
            right,
            from: self.last[f],
            to,
            support: self.last[1 - f],
            lift,
            land: lift + self.single_support_s,
            center_before,
        };
        self.last[f] = to;
        self.next_k += 1;
        // Step-to: the foot that closed leads onto the next tread, so the feet take turns at
        // leading (always the same leading foot walked the simulated robot off to one side).
        self.next_right = if p.gait == Gait::StepTo && k % 2 == 0 {
            right
        } else {
            !right
        };
        step
    }

    /// Generates steps that lift before `until` (room permitting).
    fn generate_until(&mut self, until: f64) {
        while self.len < RING && self.next_k <= self.total && self.lift_of(self.next_k) <= until {
            let s = self.make_next();
            self.steps[self.len] = s;
            self.len += 1;
        }
    }

    /// Forgets steps whose double support has ended by `t`.
    fn forget_before(&mut self, t: f64) {
        while self.len >= 2 && self.steps[1].lift <= t {
            let s = self.steps[0];
            self.rest[usize::from(!s.right)] = s.to;
            self.steps.copy_within(1..self.len, 0);
            self.len -= 1;
        }
    }

    /// Ends the walk as soon as it can at `t`: the first step not lifted yet brings its foot
    /// alongside the other (the walk never stops with a foot in the air).
    fn stop_at(&mut self, t: f64) {
        if t < self.first_lift {
            self.total = 0;
            self.len = 0;
            return;
        }
        if let Some(i) = self.steps[..self.len].iter().position(|s| s.lift > t) {
            let s = self.steps[i];
            self.total = s.k;
            self.len = i;
            self.center = s.center_before;
            let f = usize::from(!s.right);
            self.last[f] = s.from;
            self.last[1 - f] = s.support;
            self.next_k = s.k;
            self.next_right = s.right;
        } else {
            self.total = self.total.min(self.next_k);
        }
    }

    /// The last kept step that has lifted by `t` (optionally of one foot).
    fn active(&self, t: f64, right: Option<bool>) -> Option<&Step> {
        self.steps[..self.len]
            .iter()
            .rev()
            .find(|s| s.lift <= t && right.is_none_or(|r| r == s.right))
    }

    /// The ZMP reference at `t`.
    fn zmp(&self, t: f64) -> (f64, f64) {
        let xy = |p: Pose2| (p.x, p.y);
        if self.total == 0 {
            return xy(self.start_mid);
        }
        let Some((i, s)) = self.steps[..self.len]
            .iter()
            .enumerate()
            .rev()
            .find(|(_, s)| s.lift <= t)
        else {
            // Before the first step: from the middle onto the first support foot.
            let first = self.steps[..self.len]
                .first()
                .map_or(self.start_mid, |s| s.support);
            let u = smooth((t - self.shift_from) / (self.first_lift - self.shift_from));
            return xy(self.start_mid.lerp(first, u));
        };
        if t < s.land {
            return xy(s.support);
        }
        if let Some(n) = self.steps[..self.len].get(i + 1) {
            return xy(s
                .support
                .lerp(n.support, smooth((t - s.land) / (n.lift - s.land))));
        }
        if s.k >= self.total {
            let mid = s.support.lerp(s.to, 0.5);
            return xy(s.support.lerp(mid, smooth((t - s.land) / self.settle_s)));
        }
        xy(s.to) // beyond what is generated: the next support foot
    }

    /// Where foot `right` is at `t`.
    fn foot(&self, right: bool, t: f64) -> Pose2 {
        let Some(s) = self.active(t, Some(right)) else {
            return self.rest[usize::from(!right)];
        };
        if t >= s.land {
            return s.to;
        }
        let u = (t - s.lift) / (s.land - s.lift);
        swing(&s.from, &s.to, self.params.lift, u)
    }

    /// When the walk is over (the last step landed and the COM had time to settle), if known.
    fn end(&self) -> Option<f64> {
        if self.total == 0 {
            return Some(self.shift_from);
        }
        let last = self.steps[..self.len].last()?;
        (last.k >= self.total).then_some(last.land + 2.0 * self.settle_s)
    }
}

/// How a walk is going (for the state frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WalkProgress {
    /// Steps landed.
    pub landed: u32,
    /// Steps in the walk (lowered by a stop).
    pub steps: u32,
    /// The pelvis's travel from its start, in the walk frame, m.
    pub distance: f64,
    /// The measured ZMP's distance from the reference, m (NaN while the feet measure none).
    pub zmp_error: f64,
    /// Time since the walk started, s.
    pub time: f64,
    /// Why it failed, if it did.
    pub failure: Option<&'static str>,
}

/// Why the walker cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum WalkerError {
    /// A setting outside its range.
    #[error(transparent)]
    Setting(#[from] hubo_model::SettingError),
    /// The preview controller refused.
    #[error(transparent)]
    Preview(#[from] PreviewError),
    /// The model lacks a joint or link the walker needs.
    #[error("the robot model has no {0}")]
    Model(String),
}

/// The walking controller. See the module docs.
pub struct Walker {
    robot: Robot,
    poses: Vec<Isometry3<f64>>,
    legs: [[usize; 6]; 2],
    mask: u64,
    settings: WalkerSettings,
    gains: PreviewGains,
    axes: [PreviewAxis; 2],
    plan: Option<Plan>,
    status: Status,
    /// Time into the walk, s.
    t: f64,
    /// Time of the preview model's latest sample, s.
    preview_t: f64,
    /// The pelvis height at the start, over the walk frame, m.
    start_height: f64,
    pelvis: Isometry3<f64>,
    start_pelvis: Vector3<f64>,
    window: [[f64; 2]; MAX_HORIZON + 1],
    progress: WalkProgress,
    stabilizer: Stabilizer,
    /// The foot the measured COM was anchored at last cycle (right: 0).
    anchor: Option<usize>,
    /// Each sole pad's half length and width, m.
    soles: [Option<[f64; 2]>; 2],
    /// The IMU's heading and the pelvis's (walk frame) at the start, rad; NaN if unknown.
    heading0: [f64; 2],
    /// Per foot (right, left), its measured heading beyond the plan's, given to the IK, rad.
    foot_yaw: [f64; 2],
    /// Per foot, `foot_yaw` when it lifted (it returns to the plan over the swing), rad.
    lift_yaw: [f64; 2],
}

impl Walker {
    /// A walker for `robot` (in a loop of any period).
    pub fn new(robot: &Robot, settings: WalkerSettings) -> Result<Self, WalkerError> {
        settings.validate()?;
        let mut legs = [[0usize; 6]; 2];
        let mut mask = 0u64;
        for (side, names) in LEG_JOINTS.iter().enumerate() {
            for (i, n) in names.iter().enumerate() {
                let s = slot_of(n).ok_or_else(|| WalkerError::Model(format!("joint {n}")))?;
                legs[side][i] = s;
                mask |= 1 << s;
            }
        }
        for pad in PADS {
            robot
                .link(pad)
                .ok_or_else(|| WalkerError::Model(format!("link {pad}")))?;
        }
        let mut w = Self {
            robot: robot.clone(),
            poses: vec![Isometry3::identity(); robot.links.len()],
            legs,
            mask,
            settings,
            gains: PreviewGains::new(PREVIEW_DT, 0.8, 1, settings.jerk_weight)?,
            axes: [PreviewAxis::at(0.0); 2],
            plan: None,
            status: Status::Idle,
            t: 0.0,
            preview_t: 0.0,
            start_height: 0.0,
            pelvis: Isometry3::identity(),
            start_pelvis: Vector3::zeros(),
            window: [[0.0; 2]; MAX_HORIZON + 1],
            progress: WalkProgress::default(),
            stabilizer: Stabilizer::new(settings.stabilizer),
            anchor: None,
            soles: PADS.map(|p| robot.box_half_extents(p)),
            heading0: [f64::NAN; 2],
            foot_yaw: [0.0; 2],
            lift_yaw: [0.0; 2],
        };
        // The cart-table's height: the model's COM over the soles in the walking posture.
        let feet = feet_under_hips();
        let pelvis = Isometry3::translation(0.0, 0.0, settings.hip_height);
        let mut q = [0.0; NUM_SLOTS];
        w.legs_into(&pelvis, &feet, &mut q)
            .ok_or_else(|| WalkerError::Model("walking posture in reach of the legs".into()))?;
        let com = w.com(&q, &pelvis);
        let horizon = (settings.preview_s / PREVIEW_DT).round() as usize;
        w.gains = PreviewGains::new(PREVIEW_DT, com.z, horizon, settings.jerk_weight)?;
        Ok(w)
    }

    /// The cart-table model's height, m.
    pub fn model_height(&self) -> f64 {
        self.gains.height()
    }

    /// How the walk goes.
    pub fn progress(&self) -> &WalkProgress {
        &self.progress
    }

    /// The commanded pelvis in the walk frame.
    pub fn pelvis(&self) -> &Isometry3<f64> {
        &self.pelvis
    }

    /// The ZMP reference now, and the preview model's COM and ZMP (walk frame, m).
    pub fn reference(&self) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
        let plan = self.plan.as_ref()?;
        let (x, y) = plan.zmp(self.t);
        Some((
            [x, y],
            [self.axes[0].state[0], self.axes[1].state[0]],
            [self.axes[0].zmp(&self.gains), self.axes[1].zmp(&self.gains)],
        ))
    }

    /// Where it is.
    pub fn status(&self) -> Status {
        self.status
    }

    /// Starts a walk from the posture of `input.command`, the feet where the model puts them.
    pub fn start(&mut self, params: WalkParams, input: &Input<'_>) -> Result<(), Refusal> {
        if self.status == Status::Running {
            return Err(Refusal {
                field: "walk",
                value: f64::from(self.progress.landed),
                rule: "a walk is running (its steps landed so far): stop it first",
            });
        }
        params.validate()?;
        // The pelvis upright over level feet (a walk starts standing): the walk depends on the
        // commanded posture alone, not on the estimate.
        let pelvis_level = Isometry3::identity();
        self.robot
            .forward_kinematics_into(input.command, &pelvis_level, &mut self.poses);
        let sole = |w: &Self, pad: &str| {
            let i = w.robot.link(pad).expect("checked in new");
            w.poses[i] * Isometry3::translation(0.0, 0.0, -PAD_BOTTOM)
        };
        let soles = [sole(self, "r_foot_pad"), sole(self, "l_foot_pad")];
        let mid = (soles[0].translation.vector + soles[1].translation.vector) / 2.0;
        let yaw = heading(&soles[0]) + angle_diff(heading(&soles[1]), heading(&soles[0])) / 2.0;
        let frame = Pose2 {
            x: mid.x,
            y: mid.y,
            z: mid.z,
            yaw,
        }
        .isometry();
        let to_walk = frame.inverse();
        let feet = soles.map(|s| {
            let p = to_walk * s;
            Pose2 {
                x: p.translation.x,
                y: p.translation.y,
                z: p.translation.z,
                yaw: heading(&p),
            }
        });
        let apart = (feet[1].y - feet[0].y).abs();
        if (feet[0].z - feet[1].z).abs() > 0.01 || !(0.1..=0.35).contains(&apart) {
            return Err(Refusal {
                field: "feet",
                value: apart,
                rule: "the feet must stand level and 0.1-0.35 m apart (their distance, m) to start a walk",
            });
        }
        self.pelvis = to_walk * pelvis_level;
        self.start_height = self.pelvis.translation.z;
        self.start_pelvis = self.pelvis.translation.vector;
        let com = to_walk * self.robot.center_of_mass(&self.poses);
        self.axes = [PreviewAxis::at(com.x), PreviewAxis::at(com.y)];
        self.plan = Some(Plan::new(params, feet, &self.settings));
        self.t = 0.0;
        self.preview_t = 0.0;
        self.stabilizer.reset();
        self.anchor = None;
        let e = input.estimate;
        self.heading0 = if e.attitude_known {
            [e.attitude.euler_angles().2, heading(&self.pelvis)]
        } else {
            [f64::NAN; 2]
        };
        self.foot_yaw = [0.0; 2];
        self.lift_yaw = [0.0; 2];
        self.progress = WalkProgress {
            steps: params.steps,
            ..WalkProgress::default()
        };
        self.status = Status::Running;
        Ok(())
    }

    fn com(&mut self, q: &[f64; NUM_SLOTS], pelvis: &Isometry3<f64>) -> Point3<f64> {
        self.robot
            .forward_kinematics_into(q, pelvis, &mut self.poses);
        self.robot.center_of_mass(&self.poses)
    }

    /// Both legs' angles into `q` for `pelvis` and the feet; `None` if a foot is out of reach.
    fn legs_into(
        &self,
        pelvis: &Isometry3<f64>,
        feet: &[Pose2; 2],
        q: &mut [f64; NUM_SLOTS],
    ) -> Option<()> {
        for (side, foot) in feet.iter().enumerate() {
            let a = leg_ik_pose(side == 0, pelvis, &foot.isometry())?;
            for (s, v) in self.legs[side].iter().zip(a) {
                q[*s] = v;
            }
        }
        Some(())
    }

    /// The stabilizer's cycle: the measured COM (the measured joints' FK, turned by the IMU's
    /// tilt, anchored at the standing foot's planned place), the plan's DCM, the feet's centres
    /// of pressure; returns each ankle's (roll, pitch) offset.
    fn stabilize(
        &mut self,
        input: &Input<'_>,
        support: Option<bool>,
        feet: &[Pose2; 2],
        zmp_ref: (f64, f64),
        yaw: f64,
        dt: f64,
    ) -> [[f64; 2]; 2] {
        let e = input.estimate;
        let com = if e.attitude_known {
            let (roll, pitch, _) = e.attitude.euler_angles();
            let pelvis = Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                    * UnitQuaternion::from_euler_angles(roll, pitch, 0.0),
            );
            let mut q = *input.position;
            for (v, c) in q.iter_mut().zip(input.command) {
                if !v.is_finite() {
                    *v = *c;
                }
            }
            let anchor = match support {
                Some(right) => usize::from(!right),
                None => usize::from(e.foot_load[1] > e.foot_load[0]),
            };
            let com = self.com(&q, &pelvis);
            self.follow_foot_yaw(e, support, feet, yaw, dt);
            let pad = self.robot.link(PADS[anchor]).expect("checked in new");
            let sole = self.poses[pad] * Point3::new(0.0, 0.0, -PAD_BOTTOM);
            let changed = self.anchor != Some(anchor);
            self.anchor = Some(anchor);
            let f = feet[anchor];
            Some(([f.x + com.x - sole.x, f.y + com.y - sole.y], changed))
        } else {
            self.anchor = None;
            None
        };
        let omega = (9.81 / self.gains.height()).sqrt();
        let dcm_ref = self.com_at(self.t).map(|(x, v)| x + v / omega);
        let foot = |side: usize| {
            let ft = &e.ft[FOOT_FT[side]];
            let right = side == 0;
            Foot {
                x: feet[side].x,
                y: feet[side].y,
                yaw: feet[side].yaw,
                cop: (ft.available != 0)
                    .then(|| {
                        cop_from_ft(
                            &Vector3::from(ft.force),
                            &Vector3::from(ft.torque),
                            SOLE_BELOW_SENSOR,
                            LOADED_N,
                        )
                    })
                    .flatten()
                    .map(|c| on_sole(c, self.soles[side]))
                    .map(|c| [c.x, c.y]),
                swinging: support == Some(!right),
                alone: support == Some(right),
            }
        };
        let roll = e.attitude_known.then(|| e.attitude.euler_angles().0);
        self.stabilizer.update(&Sample {
            dt,
            omega,
            roll,
            zmp_ref: [zmp_ref.0, zmp_ref.1],
            dcm_ref,
            com: com.map(|c| c.0),
            anchor_changed: com.is_some_and(|c| c.1),
            feet: [foot(0), foot(1)],
            loads: e.foot_load,
        })
    }

    /// Each standing, loaded foot's heading as measured — the pelvis's from the IMU (its change
    /// since the start), plus the foot's from the measured legs (in `self.poses`, posed with the
    /// pelvis at heading `yaw`) — against the plan's, followed into `foot_yaw`.
    fn follow_foot_yaw(
        &mut self,
        e: &crate::estimate::Estimate,
        support: Option<bool>,
        feet: &[Pose2; 2],
        yaw: f64,
        dt: f64,
    ) {
        if self.heading0[0].is_nan() {
            return;
        }
        let pelvis = self.heading0[1] + angle_diff(e.attitude.euler_angles().2, self.heading0[0]);
        let follow = (dt / self.settings.stabilizer.foot_yaw_s).min(1.0);
        for (side, pad) in PADS.iter().enumerate() {
            if support == Some(side == 1) || e.foot_load[side] < LOADED_N {
                continue; // in the air, or not carrying load
            }
            let link = self.robot.link(pad).expect("checked in new");
            let measured = pelvis + angle_diff(heading(&self.poses[link]), yaw);
            // `feet` carries last cycle's `foot_yaw`: the plan's heading is without it.
            let error = angle_diff(measured, feet[side].yaw - self.foot_yaw[side]);
            self.foot_yaw[side] += (error - self.foot_yaw[side]) * follow;
        }
    }

    /// What the stabilizer did last.
    pub fn stabilizer(&self) -> &crate::stabilizer::Report {
        self.stabilizer.report()
    }

    /// The highest the pelvis may be above both feet (knees bent at least 0.05 rad).
    fn highest(&self, pelvis: &Isometry3<f64>, feet: &[Pose2; 2]) -> f64 {
        let [r, l] = feet.map(|f| f.isometry());
        highest_pelvis(true, pelvis, &r, 0.05).min(highest_pelvis(false, pelvis, &l, 0.05))
    }

    fn fail(&mut self, why: &'static str) -> Status {
        self.progress.failure = Some(why);
        self.status = Status::Failed;
        self.plan = None;
        self.status
    }

    /// One preview sample of the COM.
    fn advance(&mut self) {
        let Some(plan) = self.plan.as_mut() else {
            return;
        };
        self.preview_t += PREVIEW_DT;
        let t = self.preview_t;
        let horizon = self.gains.horizon();
        plan.forget_before(t);
        plan.generate_until(t + horizon as f64 * PREVIEW_DT + plan.params.period);
        for (j, w) in self.window.iter_mut().take(horizon + 1).enumerate() {
            let (x, y) = plan.zmp(t + j as f64 * PREVIEW_DT);
            *w = [x, y];
        }
        for (a, axis) in self.axes.iter_mut().enumerate() {
            let window = &self.window;
            axis.step(&self.gains, |j| window[j][a]);
        }
    }

    /// The preview model's COM at walk time `t` (at or a little past its latest sample).
    /// Per axis, its position and velocity.
    fn com_at(&self, t: f64) -> [(f64, f64); 2] {
        let tau = t - self.preview_t;
        self.axes.map(|a| {
            (
                a.state[0] + a.state[1] * tau + 0.5 * a.state[2] * tau * tau,
                a.state[1] + a.state[2] * tau,
            )
        })
    }
}

impl LoopController for Walker {
    fn update(&mut self, input: &Input<'_>, out: &mut Output) -> Status {
        if self.status != Status::Running {
            return self.status;
        }
        // The walk's clock is the loop's (at most two periods after a stall); the preview
        // samples every PREVIEW_DT of it (bounded: at most 0.1 s worth, ten samples, per cycle).
        let dt = if input.dt.is_finite() {
            input.dt.clamp(0.0, 0.1)
        } else {
            0.0
        };
        self.t += dt;
        while self.preview_t + PREVIEW_DT <= self.t + 1e-9 {
            self.advance();
        }
        let Some(plan) = self.plan.as_ref() else {
            return self.fail("no plan");
        };
        let t = self.t;
        let feet = [plan.foot(true, t), plan.foot(false, t)];
        let end = plan.end();
        let landed = plan.steps[..plan.len]
            .iter()
            .filter(|s| s.land <= t)
            .map(|s| s.k)
            .fold(self.progress.landed, u32::max);
        let total = plan.total;
        let zmp_ref = plan.zmp(t);
        // The pelvis: its height eased from the start to the walking height, above the feet;
        // its heading between the feet's; upright.
        // Above the lower foot: on a stair the legs never stretch to reach the lower tread, and
        // the body rises with the trailing foot (the upper leg pushes up as it swings).
        let bend = smooth(t / self.settings.prepare_s);
        let z = self.start_height
            + (self.settings.hip_height - self.start_height) * bend
            + feet[0].z.min(feet[1].z);
        let yaw = feet[0].yaw + angle_diff(feet[1].yaw, feet[0].yaw) / 2.0;
        let support = plan
            .active(t, None)
            .filter(|s| t < s.land)
            .map(|s| !s.right);
        // A foot in the air returns from its measured heading at lift-off to the plan's, so it
        // lands as planned; on the floor it keeps its measured heading (`follow_foot_yaw`).
        let mut feet = feet;
        for (side, f) in feet.iter_mut().enumerate() {
            if let Some(s) = plan.active(t, Some(side == 0)).filter(|s| t < s.land) {
                let u = smooth((t - s.lift) / (s.land - s.lift));
                self.foot_yaw[side] = self.lift_yaw[side] * (1.0 - u);
            } else {
                self.lift_yaw[side] = self.foot_yaw[side];
            }
            f.yaw += self.foot_yaw[side];
        }
        let ankle = if self.settings.stabilizer.enabled {
            self.stabilize(input, support, &feet, zmp_ref, yaw, dt)
        } else {
            [[0.0; 2]; 2]
        };
        if self.settings.stabilizer.enabled {
            for (f, dz) in feet.iter_mut().zip(self.stabilizer.foot_height()) {
                f.z += dz;
            }
        }
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let want = self.com_at(t).map(|(x, _)| x);
        let mut q = *input.command;
        let mut pelvis = Isometry3::from_parts(
            Translation3::new(self.pelvis.translation.x, self.pelvis.translation.y, z),
            rotation,
        );
        // Where the pelvis must be for the whole model's COM to be where the preview wants it:
        // a few fixed-point steps from last cycle's answer (the COM moves with the pelvis almost
        // one to one).
        for _ in 0..3 {
            // Never higher than the legs reach (straight legs at the start are at the edge).
            pelvis.translation.z = z.min(self.highest(&pelvis, &feet));
            if self.legs_into(&pelvis, &feet, &mut q).is_none() {
                return self.fail("a foot out of the legs' reach");
            }
            let com = self.com(&q, &pelvis);
            pelvis.translation.x += want[0] - com.x;
            pelvis.translation.y += want[1] - com.y;
        }
        if self.legs_into(&pelvis, &feet, &mut q).is_none() {
            return self.fail("a foot out of the legs' reach");
        }
        self.pelvis = pelvis;
        for (side, legs) in self.legs.iter().enumerate() {
            // The stabilizer's ankle roll (AR) and pitch (AP), and hip roll (HR), on top of the
            // IK's.
            q[legs[5]] += ankle[side][0];
            q[legs[4]] += ankle[side][1];
            if self.settings.stabilizer.enabled {
                q[legs[1]] += self.stabilizer.hip_roll()[side];
            }
            for s in legs {
                out.set(*s, q[*s]);
            }
        }
        // Progress, and the ZMP measured against the reference (the estimate's level frame has
        // the pelvis as origin and an IMU heading that drifts: compare relative to the pelvis).
        let p = &mut self.progress;
        p.landed = landed;
        p.steps = total;
        p.time = t;
        p.distance = (pelvis.translation.vector - self.start_pelvis).xy().norm();
        p.zmp_error = input.estimate.zmp.map_or(f64::NAN, |m| {
            let (_, _, heading) = input.estimate.attitude.euler_angles();
            let rel = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw - heading) * m;
            let measured = pelvis.translation.vector.xy() + rel.xy();
            (measured - nalgebra::Vector2::new(zmp_ref.0, zmp_ref.1)).norm()
        });
        if end.is_some_and(|e| t >= e) {
            self.status = Status::Done;
            self.plan = None;
        }
        Status::Running
    }

    fn stop(&mut self) {
        let t = self.t;
        if let Some(plan) = self.plan.as_mut() {
            plan.stop_at(t);
        }
    }

    fn abort(&mut self) {
        if self.status == Status::Running {
            self.fail("aborted (e-stop)");
        }
    }

    fn joints(&self) -> u64 {
        self.mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(params: WalkParams) -> Plan {
        Plan::new(params, feet_under_hips(), &WalkerSettings::default())
    }

    /// Every step of a plan, generated as the walk would (a window at a time).
    fn steps(p: &mut Plan) -> Vec<Step> {
        let mut out: Vec<Step> = Vec::new();
        let mut t = 0.0;
        while p.end().is_none_or(|e| t < e) && t < 1000.0 {
            p.forget_before(t);
            p.generate_until(t + 2.0);
            for s in &p.steps[..p.len] {
                if out.last().is_none_or(|l| l.k < s.k) {
                    out.push(*s);
                }
            }
            t += 0.01;
        }
        out
    }

    #[test]
    fn a_straight_walk_ends_with_the_feet_together_steps_minus_one_lengths_ahead() {
        let mut p = plan(WalkParams {
            steps: 30,
            length: 0.2,
            ..WalkParams::default()
        });
        let s = steps(&mut p);
        assert_eq!(s.len(), 30, "every step, though the ring holds {RING}");
        assert!(s[0].right, "the right foot first");
        let last = s.last().unwrap();
        assert!((last.to.x - 29.0 * 0.2).abs() < 1e-9 && (last.support.x - last.to.x).abs() < 1e-9);
        assert!((last.to.y - last.support.y).abs() > 2.0 * HIP_Y - 1e-9);
    }

    #[test]
    fn side_steps_lead_with_the_foot_on_that_side_and_never_narrow_the_stance() {
        let mut p = plan(WalkParams {
            steps: 10,
            length: 0.0,
            side: 0.05,
            ..WalkParams::default()
        });
        let s = steps(&mut p);
        assert!(!s[0].right, "the left foot leads to the left");
        for st in &s {
            let (r, l) = if st.right {
                (st.to, st.support)
            } else {
                (st.support, st.to)
            };
            assert!(
                l.y - r.y >= 2.0 * HIP_Y - 1e-9,
                "step {}: {r:?} {l:?}",
                st.k
            );
        }
        let last = s.last().unwrap();
        let mid = (last.to.y + last.support.y) / 2.0;
        assert!((mid - 0.5).abs() < 1e-9, "10 steps of 5 cm: {mid}");
    }

    #[test]
    fn a_turn_in_place_turns_by_the_steps_that_move() {
        let turn = 15f64.to_radians();
        let mut p = plan(WalkParams {
            steps: 7,
            length: 0.0,
            turn,
            ..WalkParams::default()
        });
        let s = steps(&mut p);
        assert!(!s[0].right, "the left foot opens a left turn");
        let last = s.last().unwrap();
        assert!((last.to.yaw - 6.0 * turn).abs() < 1e-9);
        assert!((last.support.yaw - 6.0 * turn).abs() < 1e-9);
        // In place: the feet stay about the start.
        let mid = last.to.lerp(last.support, 0.5);
        assert!(mid.x.hypot(mid.y) < 0.05, "{mid:?}");
    }

    #[test]
    fn a_stop_closes_with_the_next_step_that_has_not_lifted() {
        let mut p = plan(WalkParams {
            steps: 40,
            length: 0.1,
            period: 1.0,
            ..WalkParams::default()
        });
        // Into the third step's swing.
        let t = p.first_lift + 2.5;
        p.forget_before(t);
        p.generate_until(t + 2.0);
        p.stop_at(t);
        assert_eq!(p.total, 4, "step 3 is in the air; step 4 closes");
        let s = steps(&mut p);
        let last = s.last().unwrap();
        assert_eq!(last.k, 4);
        assert!((last.to.x - last.support.x).abs() < 1e-9, "{last:?}");
        // Before the first lift, a stop takes no step at all.
        let mut q = plan(WalkParams::default());
        q.generate_until(3.0);
        q.stop_at(0.5);
        assert_eq!((q.total, q.zmp(5.0)), (0, (0.0, 0.0)));
    }

    #[test]
    fn the_zmp_reference_rests_on_the_support_foot_in_single_support() {
        let mut p = plan(WalkParams {
            steps: 8,
            length: 0.15,
            turn: 0.1,
            ..WalkParams::default()
        });
        let mut t = 0.0;
        let mut checked = 0;
        while t < 14.0 {
            p.forget_before(t);
            p.generate_until(t + 2.0);
            if let Some(s) = p.active(t, None).copied()
                && t < s.land
            {
                let (x, y) = p.zmp(t);
                assert!((x - s.support.x).abs() < 1e-12 && (y - s.support.y).abs() < 1e-12);
                checked += 1;
            }
            t += 0.01;
        }
        assert!(checked > 400, "{checked}");
    }

    #[test]
    fn step_to_puts_both_feet_on_every_tread_and_the_feet_take_turns_at_leading() {
        let mut p = plan(WalkParams {
            steps: 8,
            length: 0.221,
            rise: 0.195,
            gait: Gait::StepTo,
            ..WalkParams::default()
        });
        let s = steps(&mut p);
        assert_eq!(s.len(), 8);
        let leads: Vec<bool> = s.iter().step_by(2).map(|st| st.right).collect();
        assert_eq!(leads, [true, false, true, false], "leading feet");
        for (i, pair) in s.chunks(2).enumerate() {
            let tread = (i + 1) as f64;
            for st in pair {
                assert!((st.to.x - 0.221 * tread).abs() < 1e-9, "{st:?}");
                assert!((st.to.z - 0.195 * tread).abs() < 1e-9, "{st:?}");
            }
        }
    }

    /// The sole (half its length before and behind its centre) against the stair's edges: going
    /// up, the toe starts 2 cm before the riser; going down, the toe 2 cm over the nosing it must
    /// pass. Wherever the sole is over the step it passes, it is above it.
    #[test]
    fn a_stair_swing_clears_the_step_it_passes() {
        let (half, tread, rise, lift) = (0.11, 0.221, 0.195, 0.04);
        let at = |x: f64, z: f64| Pose2 {
            x,
            z,
            ..Pose2::default()
        };
        // Up: from the floor at x = 0 onto the tread whose riser is at 0.13.
        let (riser, top) = (half + 0.02, rise);
        let mut lowest_over = f64::INFINITY;
        for i in 0..=1000 {
            let p = swing(&at(0.0, 0.0), &at(tread, rise), lift, f64::from(i) / 1000.0);
            if p.x + half > riser {
                lowest_over = lowest_over.min(p.z - top);
            }
        }
        assert!(lowest_over >= -1e-9, "up: {lowest_over}");
        // Down: from a tread at height `rise` (toe 2 cm over its nosing at 0.09) to the floor.
        let nosing = half - 0.02;
        let mut lowest_over = f64::INFINITY;
        for i in 0..=1000 {
            let p = swing(&at(0.0, rise), &at(tread, 0.0), lift, f64::from(i) / 1000.0);
            if p.x - half < nosing {
                lowest_over = lowest_over.min(p.z - rise);
            }
        }
        assert!(lowest_over >= -1e-9, "down: {lowest_over}");
    }

    #[test]
    fn walk_parameters_out_of_range_are_named() {
        let bad = WalkParams {
            period: 0.1,
            ..WalkParams::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().to_string(),
            "period = 0.1: must be 0.4-3 s"
        );
        let nan = WalkParams {
            side: f64::NAN,
            ..WalkParams::default()
        };
        assert_eq!(nan.validate().unwrap_err().field, "side");
    }
}
