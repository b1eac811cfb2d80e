//! A walking pattern (thesis §3.1.1, eqs. 3.1–3.4): footsteps, a ZMP reference that rests on the
//! support foot in single support and moves between feet in double support (3.2), the hip (COM)
//! path that the linear inverted pendulum needs for that ZMP, a cycloidal forward (3.3) and
//! half-sine vertical (3.4) swing-foot path, and joint angles from an analytic leg IK — as a
//! [`Trajectory`] hubod can run.
//!
//! The LIPM `ẍ = ω² (x − p)`, `ω = √(g/h)`, is solved as a boundary-value problem on the pattern's
//! time grid (a tridiagonal system: the hip starts and ends over the ZMP), so the hip path's own
//! ZMP equals the reference up to the grid. The step time is the pendulum's natural period
//! `2π/ω` (eq. 3.1's frequency, inverted), 8/9 single support and 1/9 double support.

use hubo_ipc::slots::{NUM_SLOTS, slot_of};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::trajectory::{Interpolation, Trajectory};

/// Standard gravity, m/s².
const G: f64 = 9.81;
/// Thigh and shank, hip-to-ankle (our DRC-Hubo model, Table 6.1).
const THIGH: f64 = 0.35;
const SHANK: f64 = 0.35;
/// Hip joints relative to the pelvis, and the sole below the ankle (Table 6.6).
pub const HIP_Y: f64 = 0.0885;
const HIP_Z: f64 = -0.05;
const ANKLE_TO_SOLE: f64 = 0.14;
/// A sole's half length and half width, m.
pub const SOLE_HALF: (f64, f64) = (0.11, 0.055);

/// What to walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkParams {
    /// Steps (≥ 2; the last brings the trailing foot alongside).
    pub steps: usize,
    /// Step length, m (each step moves a foot this far past the other).
    pub length: f64,
    /// Swing-foot lift, m.
    pub height: f64,
    /// Pelvis height while walking, m (below the 0.89 m of straight legs: bent knees).
    pub hip_height: f64,
    /// Time to crouch from straight legs before walking, s.
    pub crouch_s: f64,
    /// Waypoint spacing of the output, s.
    pub dt: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        Self {
            steps: 4,
            length: 0.1,
            height: 0.04,
            hip_height: 0.84,
            crouch_s: 2.0,
            dt: 0.05,
        }
    }
}

/// One footstep of the plan: which foot lands where, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footstep {
    /// The right foot (else the left).
    pub right: bool,
    /// Where the sole's centre lands, m (walking frame: x forward, y left, ground z = 0).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// When the foot lifts and lands, s from the trajectory's start.
    pub lift_s: f64,
    /// See `lift_s`.
    pub land_s: f64,
}

/// The pattern: footsteps, task-space paths on the time grid, and the joint trajectory.
#[derive(Debug, Clone)]
pub struct Walk {
    /// The footsteps.
    pub steps: Vec<Footstep>,
    /// Grid times, s (from the start of the walk, after the crouch).
    pub t: Vec<f64>,
    /// ZMP reference (x, y) on the grid.
    pub zmp: Vec<(f64, f64)>,
    /// Hip (COM) path (x, y) on the grid.
    pub hip: Vec<(f64, f64)>,
    /// Feet (x, y, z of the sole centre) on the grid: right, left.
    pub feet: Vec<[(f64, f64, f64); 2]>,
    /// Which foot supports at each grid time: Some(true) right only, Some(false) left only, None both.
    pub support: Vec<Option<bool>>,
    /// Grid step, s.
    pub grid_dt: f64,
    /// Pendulum frequency ω, 1/s.
    pub omega: f64,
    /// The joint trajectory (legs), ready for hubod: crouch, then walk.
    pub trajectory: Trajectory,
}

/// Why a walk cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct WalkError(pub String);

/// Leg joint angles (HY, HR, HP, KN, AP, AR) putting the sole centre at `sole` (pelvis frame,
/// the pelvis upright, the foot flat and straight ahead); `right` selects the leg. `None` when out
/// of reach.
pub fn leg_ik(right: bool, sole: (f64, f64, f64)) -> Option<[f64; 6]> {
    leg_ik_pose(
        right,
        &Isometry3::identity(),
        &Isometry3::translation(sole.0, sole.1, sole.2),
    )
}

/// The highest the pelvis (upright, at `pelvis`'s x, y and heading; its z ignored) can be with
/// the leg `right` still reaching `sole`, keeping the knee bent by at least `knee` rad.
pub fn highest_pelvis(
    right: bool,
    pelvis: &Isometry3<f64>,
    sole: &Isometry3<f64>,
    knee: f64,
) -> f64 {
    let mut at0 = *pelvis;
    at0.translation.z = 0.0;
    let hip = at0 * Point3::new(0.0, if right { -HIP_Y } else { HIP_Y }, HIP_Z);
    let ankle = sole * Point3::new(0.0, 0.0, ANKLE_TO_SOLE);
    // Hip to ankle with the knee bent by `knee`: the triangle's third side.
    let reach = (THIGH * THIGH + SHANK * SHANK + 2.0 * THIGH * SHANK * knee.cos()).sqrt();
    let level = (hip - ankle).xy().norm();
    ankle.z - hip.z + (reach * reach - level * level).max(0.0).sqrt()
}

/// Leg joint angles (HY, HR, HP, KN, AP, AR) that put the sole (the centre of the pad's bottom)
/// at `sole` with the pelvis at `pelvis`, both poses in one frame; `right` selects the leg.
/// `None` when out of reach. The closed form for a leg whose three hip axes (yaw, roll, pitch)
/// meet in a point and whose two ankle axes meet (Kajita et al., *Introduction to Humanoid
/// Robotics*, §2.5): the knee from the hip–ankle distance, the ankle from that vector in the
/// foot's frame, the hip from the rotation left over.
pub fn leg_ik_pose(
    right: bool,
    pelvis: &Isometry3<f64>,
    sole: &Isometry3<f64>,
) -> Option<[f64; 6]> {
    let hip = pelvis * Point3::new(0.0, if right { -HIP_Y } else { HIP_Y }, HIP_Z);
    let ankle = sole * Point3::new(0.0, 0.0, ANKLE_TO_SOLE);
    // The hip seen from the ankle, in the foot's frame.
    let r = sole.rotation.inverse() * (hip - ankle);
    let c = r.norm();
    let cos_knee = (c * c - THIGH * THIGH - SHANK * SHANK) / (2.0 * THIGH * SHANK);
    // Straight legs land on 1 give or take rounding; beyond that, out of reach.
    if !(-1.0..=1.0 + 1e-9).contains(&cos_knee) || c < 1e-9 {
        return None;
    }
    let cos_knee = cos_knee.min(1.0);
    let knee = cos_knee.acos();
    // The angle at the ankle between the shank and the ankle–hip line.
    let alpha = (THIGH / c * (std::f64::consts::PI - knee).sin())
        .clamp(-1.0, 1.0)
        .asin();
    let ankle_roll = r.y.atan2(r.z);
    let ankle_pitch = -r.x.atan2(r.z.signum() * (r.y * r.y + r.z * r.z).sqrt()) - alpha;
    // What the hip must do: the pelvis-to-foot rotation with the ankle and knee taken out.
    let rest = pelvis.rotation.inverse()
        * sole.rotation
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -ankle_roll)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -(ankle_pitch + knee));
    let m = rest.to_rotation_matrix();
    let m = m.matrix();
    let hip_yaw = (-m[(0, 1)]).atan2(m[(1, 1)]);
    let (s, co) = hip_yaw.sin_cos();
    let hip_roll = m[(2, 1)].atan2(-m[(0, 1)] * s + m[(1, 1)] * co);
    let hip_pitch = (-m[(2, 0)]).atan2(m[(2, 2)]);
    Some([hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])
}

/// Solves `x[i-1] − (2 + k) x[i] + x[i+1] = −k p[i]` with `x[0] = p[0]`, `x[n-1] = p[n-1]`
/// (Thomas algorithm: a tridiagonal system, O(n)).
fn lipm_path(p: &[f64], k: f64) -> Vec<f64> {
    let n = p.len();
    let mut x = p.to_vec();
    if n < 3 {
        return x;
    }
    let m = n - 2; // unknowns x[1..n-1]
    let (mut c, mut d) = (vec![0.0; m], vec![0.0; m]);
    let b = -(2.0 + k);
    for i in 0..m {
        let mut rhs = -k * p[i + 1];
        if i == 0 {
            rhs -= p[0];
        }
        if i == m - 1 {
            rhs -= p[n - 1];
        }
        let denom = if i == 0 { b } else { b - c[i - 1] };
        c[i] = 1.0 / denom;
        d[i] = if i == 0 {
            rhs / denom
        } else {
            (rhs - d[i - 1]) / denom
        };
    }
    x[m] = d[m - 1];
    for i in (0..m - 1).rev() {
        x[i + 1] = d[i] - c[i] * x[i + 2];
    }
    x
}

/// Plans a walk.
pub fn plan(p: &WalkParams) -> Result<Walk, WalkError> {
    let bad = |s: String| Err(WalkError(s));
    if !(2..=20).contains(&p.steps) {
        return bad(format!("steps = {}: must be 2-20", p.steps));
    }
    if !(p.length.is_finite() && (0.0..=0.3).contains(&p.length)) {
        return bad(format!("length = {} m: must be 0-0.3", p.length));
    }
    if !(p.height.is_finite() && (0.0..=0.15).contains(&p.height)) {
        return bad(format!("height = {} m: must be 0-0.15", p.height));
    }
    if !(p.hip_height.is_finite() && (0.70..=0.88).contains(&p.hip_height)) {
        return bad(format!(
            "hip height = {} m: must be 0.70-0.88 (legs bent, in reach)",
            p.hip_height
        ));
    }
    let crouch_ok = p.crouch_s.is_finite() && (0.5..=10.0).contains(&p.crouch_s);
    let dt_ok = p.dt.is_finite() && (0.01..=0.2).contains(&p.dt);
    if !(crouch_ok && dt_ok) {
        return bad(format!(
            "crouch {} s / dt {} s: must be 0.5-10 / 0.01-0.2",
            p.crouch_s, p.dt
        ));
    }
    let omega = (G / p.hip_height).sqrt();
    let ts = std::f64::consts::TAU / omega;
    let (tss, tds) = (ts * 8.0 / 9.0, ts / 9.0);
    let settle = 1.0; // shifting the weight onto the first support foot, and back at the end
    // Footsteps: the right foot first, alternating; the last brings the trailing foot alongside.
    let mut feet_x = [0.0f64, 0.0];
    let mut steps = Vec::new();
    let mut t = settle;
    for k in 1..=p.steps {
        let right = k % 2 == 1;
        let x = if k < p.steps {
            k as f64 * p.length
        } else {
            (p.steps - 1) as f64 * p.length
        };
        steps.push(Footstep {
            right,
            x,
            y: if right { -HIP_Y } else { HIP_Y },
            lift_s: t,
            land_s: t + tss,
        });
        feet_x[usize::from(!right)] = x;
        t += tss + tds;
    }
    let total = t - tds + settle;
    let grid_dt = 0.005;
    let n = (total / grid_dt).round() as usize + 1;
    let times: Vec<f64> = (0..n).map(|i| i as f64 * grid_dt).collect();
    // Where each foot is at time t, and which supports.
    let foot_at = |right: bool, t: f64| -> (f64, f64, f64) {
        let y = if right { -HIP_Y } else { HIP_Y };
        let mut x = 0.0;
        for s in steps.iter().filter(|s| s.right == right) {
            if t >= s.land_s {
                x = s.x;
            } else if t > s.lift_s {
                // Cycloid forward (3.3), half sine up (3.4).
                let th = std::f64::consts::TAU * (t - s.lift_s) / (s.land_s - s.lift_s);
                let z = p.height
                    * (std::f64::consts::PI * (t - s.lift_s) / (s.land_s - s.lift_s)).sin();
                return (
                    x + (s.x - x) * (th - th.sin()) / std::f64::consts::TAU,
                    y,
                    z,
                );
            } else {
                break;
            }
        }
        (x, y, 0.0)
    };
    let support_at = |t: f64| -> Option<bool> {
        steps
            .iter()
            .find(|s| t > s.lift_s && t < s.land_s)
            .map(|s| !s.right)
    };
    // ZMP (3.2): on the support foot in single support; moving between feet in double support;
    // from the middle to the first support foot, and back to the middle at the end.
    let mid = |t: f64| {
        let (r, l) = (foot_at(true, t), foot_at(false, t));
        ((r.0 + l.0) / 2.0, (r.1 + l.1) / 2.0)
    };
    let zmp_at = |t: f64| -> (f64, f64) {
        if let Some(right) = support_at(t) {
            let f = foot_at(right, t);
            return (f.0, f.1);
        }
        let first = steps.first().expect("≥ 2 steps");
        let last = steps.last().expect("≥ 2 steps");
        let on = |right: bool, t: f64| {
            let f = foot_at(right, t);
            (f.0, f.1)
        };
        let lerp =
            |a: (f64, f64), b: (f64, f64), u: f64| (a.0 + (b.0 - a.0) * u, a.1 + (b.1 - a.1) * u);
        if t <= first.lift_s {
            return lerp(mid(0.0), on(!first.right, t), (t / settle).clamp(0.0, 1.0));
        }
        if t >= last.land_s {
            return lerp(
                on(!last.right, t),
                mid(t),
                ((t - last.land_s) / settle).clamp(0.0, 1.0),
            );
        }
        // Between a landing and the next lift: from the old support foot to the new one.
        let k = steps
            .iter()
            .position(|s| {
                s.land_s <= t
                    && steps
                        .iter()
                        .any(|n| n.lift_s >= t && n.lift_s - s.land_s < tds + 1e-9)
            })
            .expect("a double support");
        let (prev, next) = (steps[k], steps[k + 1]);
        lerp(
            on(!prev.right, t),
            on(!next.right, t),
            ((t - prev.land_s) / (next.lift_s - prev.land_s)).clamp(0.0, 1.0),
        )
    };
    let zmp: Vec<(f64, f64)> = times.iter().map(|t| zmp_at(*t)).collect();
    let k = omega * omega * grid_dt * grid_dt;
    let hx = lipm_path(&zmp.iter().map(|z| z.0).collect::<Vec<_>>(), k);
    let hy = lipm_path(&zmp.iter().map(|z| z.1).collect::<Vec<_>>(), k);
    let hip: Vec<(f64, f64)> = hx.into_iter().zip(hy).collect();
    let feet: Vec<[(f64, f64, f64); 2]> = times
        .iter()
        .map(|t| [foot_at(true, *t), foot_at(false, *t)])
        .collect();
    let support: Vec<Option<bool>> = times.iter().map(|t| support_at(*t)).collect();
    // Joints on the output grid: the crouch first (from straight legs), then the walk.
    let names = [
        "RHY", "RHR", "RHP", "RKN", "RAP", "RAR", "LHY", "LHR", "LHP", "LKN", "LAP", "LAR",
    ];
    let joints: Vec<usize> = names
        .iter()
        .map(|n| slot_of(n).expect("leg joint names"))
        .collect();
    let mut traj = Trajectory {
        joints,
        times: Vec::new(),
        positions: Vec::new(),
        velocities: Vec::new(),
        velocities_given: false,
        interpolation: Interpolation::Cubic,
        path_tolerance: vec![crate::trajectory::DEFAULT_PATH_TOLERANCE; 12],
        goal_tolerance: vec![crate::trajectory::DEFAULT_GOAL_TOLERANCE; 12],
        lines: Vec::new(),
    };
    let legs_at = |i: usize| -> Result<Vec<f64>, WalkError> {
        let mut q = Vec::with_capacity(12);
        for (right, f) in [(true, feet[i][0]), (false, feet[i][1])] {
            let sole = (f.0 - hip[i].0, f.1 - hip[i].1, f.2 - p.hip_height);
            let a = leg_ik(right, sole).ok_or_else(|| {
                WalkError(format!(
                    "a foot out of reach at t = {:.2} s (shorter steps, or a lower hip)",
                    times[i]
                ))
            })?;
            q.extend_from_slice(&a);
        }
        Ok(q)
    };
    let start = legs_at(0)?;
    traj.times.push(p.crouch_s);
    traj.positions.push(start);
    traj.velocities.push(vec![0.0; 12]);
    traj.lines.push(1);
    let every = (p.dt / grid_dt).round().max(1.0) as usize;
    for i in (every..n).step_by(every).chain(std::iter::once(n - 1)) {
        if traj
            .times
            .last()
            .is_some_and(|t| *t >= p.crouch_s + times[i] - 1e-9)
        {
            continue;
        }
        traj.times.push(p.crouch_s + times[i]);
        traj.positions.push(legs_at(i)?);
        traj.velocities.push(vec![0.0; 12]);
        traj.lines.push(traj.times.len());
    }
    traj.fill_velocities();
    Ok(Walk {
        steps,
        t: times,
        zmp,
        hip,
        feet,
        support,
        grid_dt,
        omega,
        trajectory: traj,
    })
}

impl Walk {
    /// The ZMP of the hip path itself (LIPM: `p = x − ẍ/ω²`, by finite differences), on the grid.
    pub fn hip_zmp(&self) -> Vec<(f64, f64)> {
        let w2 = self.omega * self.omega;
        let n = self.hip.len();
        (0..n)
            .map(|i| {
                let (a, b, c) = (
                    self.hip[i.saturating_sub(1)],
                    self.hip[i],
                    self.hip[(i + 1).min(n - 1)],
                );
                let dd = |a: f64, b: f64, c: f64| {
                    if i == 0 || i == n - 1 {
                        0.0
                    } else {
                        (a - 2.0 * b + c) / (self.grid_dt * self.grid_dt)
                    }
                };
                (b.0 - dd(a.0, b.0, c.0) / w2, b.1 - dd(a.1, b.1, c.1) / w2)
            })
            .collect()
    }
}

/// The positions of the 42 slots for the pattern's joints `q` (legs), the rest 0.
pub fn slots_of(traj: &Trajectory, q: &[f64]) -> [f64; NUM_SLOTS] {
    let mut out = [0.0; NUM_SLOTS];
    for (j, s) in traj.joints.iter().enumerate() {
        out[*s] = q[j];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{JointTable, Robot};
    use nalgebra::Vector3;

    fn sole_by_fk(robot: &Robot, q: &[f64; NUM_SLOTS], right: bool) -> Point3<f64> {
        let poses = robot.forward_kinematics(q, &Isometry3::identity());
        let pad = robot
            .link(if right { "r_foot_pad" } else { "l_foot_pad" })
            .unwrap();
        // The pad's centre is 5 mm above its sole.
        poses[pad] * Point3::new(0.0, 0.0, -0.005)
    }

    #[test]
    fn the_leg_ik_puts_the_sole_where_asked_by_the_model_fk() {
        let robot = Robot::drchubo();
        for (right, target) in [
            (true, (0.0, -0.0885, -0.84)),
            (false, (0.12, 0.10, -0.80)),
            (true, (-0.08, -0.05, -0.78)),
            (false, (0.05, 0.0885, -0.70)),
        ] {
            let a = leg_ik(right, target).unwrap();
            let mut q = [0.0; NUM_SLOTS];
            let names = if right {
                ["RHY", "RHR", "RHP", "RKN", "RAP", "RAR"]
            } else {
                ["LHY", "LHR", "LHP", "LKN", "LAP", "LAR"]
            };
            for (n, v) in names.iter().zip(a) {
                q[slot_of(n).unwrap()] = v;
            }
            let p = sole_by_fk(&robot, &q, right);
            assert!(
                (p.x - target.0).abs() < 1e-9
                    && (p.y - target.1).abs() < 1e-9
                    && (p.z - target.2).abs() < 1e-9,
                "{target:?} → {p:?} ({a:?})"
            );
        }
        assert!(leg_ik(true, (0.0, -0.0885, -1.2)).is_none(), "out of reach");
    }

    #[test]
    fn the_leg_ik_reaches_turned_feet_under_a_tilted_pelvis_by_the_model_fk() {
        let robot = Robot::drchubo();
        let pad_bottom = Isometry3::translation(0.0, 0.0, -0.005);
        for (right, pelvis, sole) in [
            (
                true,
                Isometry3::new(
                    Vector3::new(0.02, 0.01, 0.82),
                    Vector3::new(0.03, -0.05, 0.2),
                ),
                Isometry3::new(Vector3::new(0.1, -0.12, 0.0), Vector3::new(0.0, 0.0, 0.35)),
            ),
            (
                false,
                Isometry3::new(
                    Vector3::new(-0.05, 0.0, 0.78),
                    Vector3::new(-0.04, 0.06, -0.3),
                ),
                Isometry3::new(
                    Vector3::new(-0.15, 0.14, 0.05),
                    Vector3::new(0.05, -0.1, -0.2),
                ),
            ),
        ] {
            let a = leg_ik_pose(right, &pelvis, &sole).unwrap();
            let mut q = [0.0; NUM_SLOTS];
            let (names, pad) = if right {
                (["RHY", "RHR", "RHP", "RKN", "RAP", "RAR"], "r_foot_pad")
            } else {
                (["LHY", "LHR", "LHP", "LKN", "LAP", "LAR"], "l_foot_pad")
            };
            for (n, v) in names.iter().zip(a) {
                q[slot_of(n).unwrap()] = v;
            }
            let got = robot.forward_kinematics(&q, &pelvis)[robot.link(pad).unwrap()] * pad_bottom;
            assert!(
                (got.translation.vector - sole.translation.vector).norm() < 1e-9
                    && got.rotation.angle_to(&sole.rotation) < 1e-9,
                "{sole:?} → {got:?} ({a:?})"
            );
        }
    }

    #[test]
    fn the_zmp_stays_on_the_support_foot_in_single_support() {
        let w = plan(&WalkParams::default()).unwrap();
        let zmp = w.hip_zmp();
        let mut checked = 0;
        for i in 0..w.t.len() {
            let Some(right) = w.support[i] else { continue };
            let f = w.feet[i][usize::from(!right)];
            let (dx, dy) = (zmp[i].0 - f.0, zmp[i].1 - f.1);
            assert!(
                dx.abs() <= SOLE_HALF.0 && dy.abs() <= SOLE_HALF.1,
                "t = {:.3}: ZMP ({:.4}, {:.4}) off the {} sole at ({:.3}, {:.3})",
                w.t[i],
                zmp[i].0,
                zmp[i].1,
                if right { "right" } else { "left" },
                f.0,
                f.1
            );
            checked += 1;
        }
        assert!(checked > 500, "{checked}");
        // And the feet land where planned, flat.
        for s in &w.steps {
            let i = (s.land_s / w.grid_dt).ceil() as usize + 1;
            let f = w.feet[i][usize::from(!s.right)];
            assert!((f.0 - s.x).abs() < 1e-9 && f.2.abs() < 1e-9);
        }
    }

    #[test]
    fn the_walk_is_a_valid_trajectory_from_straight_legs() {
        let w = plan(&WalkParams::default()).unwrap();
        w.trajectory
            .validate(JointTable::drchubo().slots(), &[0.0; NUM_SLOTS], "walk")
            .unwrap();
        assert!(w.trajectory.times.len() <= hubo_ipc::wire::MAX_TRAJ_POINTS);
        assert_eq!(
            plan(&WalkParams {
                steps: 1,
                ..WalkParams::default()
            })
            .unwrap_err()
            .0,
            "steps = 1: must be 2-20"
        );
    }
}
