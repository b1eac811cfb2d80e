//! The four-point ladder stance of thesis §6.5 in the simulator: a vertical round-rung ladder of
//! Table 6.3 (rungs 0.3 m apart, 0.04 m thick, stringers 0.65 m apart), the soles on the bottom
//! rung, the palms against a rung above, the pelvis a given distance from the ladder's plane,
//! solved by the whole-body IK; then settled in the simulator with the fingers closing around the
//! rung until they touch it or reach their torque limit.

use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::ladder_pose::FourPoint;
use hubo_model::robot::ShapeKind;
use hubo_model::scene::{Ladder, ScenePart};
use hubo_model::sim::SimConfig;
use hubo_model::wbik::{ComGoal, Solution, Solver, Tolerances};
use hubo_model::{JointTable, Robot, Scene};
use nalgebra::{Isometry3, Point3};

use hubo_stability::robot::{RobotStance, StanceSettings};
use hubo_stability::{Caps, Exact, Group, Stance, Wrench};

use crate::Verdict;
use crate::lockstep::{Sim, start_at};

/// The largest force scale tried (the thesis's 10).
pub(crate) const MAX_SCALE: f64 = 10.0;
/// The methods the ladder experiments judge a stance by: the exact LP (the full Minkowski sum),
/// then the thesis's partial Minkowski sums of depth 1 (its linear combination) to 4 (Fig. 6.9).
pub(crate) const METHODS: [&str; 5] = [
    "exact",
    "linear hull",
    "minkowski depth 2",
    "minkowski depth 3",
    "minkowski depth 4",
];

/// The rung the soles stand on and the one the palms hold (1.2 m above).
pub const FOOT_RUNG: u32 = 0;
/// See [`FOOT_RUNG`].
pub const HAND_RUNG: u32 = 4;

/// Table 6.3's ladder, vertical, its rungs' plane 0.6 m ahead of the world origin.
pub fn ladder() -> Ladder {
    Ladder {
        distance: 0.6,
        incline_deg: 90.0,
        rung_spacing: 0.3,
        rung_diameter: 0.04,
        stringer_spacing: 0.65,
        rungs: 6,
        ..Ladder::default()
    }
}

/// The x of the rungs' axes (the ladder's plane; all rungs share it on a vertical ladder).
fn plane_x(ladder: &Ladder) -> Result<f64, String> {
    Scene {
        ladder: Some(ladder.clone()),
        ..Scene::default()
    }
    .shapes()
    .iter()
    .find(|s| s.part == ScenePart::Rung(FOOT_RUNG))
    .map(|s| s.pose.translation.x)
    .ok_or_else(|| "the ladder has no rungs".to_string())
}

/// A four-point pose with the pelvis `torso` m from the ladder's plane (horizontally): joint
/// angles, fingers closed onto the rung, and the scene start base. The distance comes from the
/// COM goal (priority 3, below the four supports): from the pose the supports alone give, the
/// goal moves 1 cm at a time toward the distance, each solve starting from the last (so nearby
/// distances give nearby poses, not another branch of the IK), then bisects to 0.5 mm (2 mm
/// where the family of poses jumps).
pub fn pose(
    robot: &Robot,
    ladder: &Ladder,
    torso: f64,
) -> Result<([f64; NUM_SLOTS], [f64; 6]), String> {
    let plane = plane_x(ladder)?;
    let fp = FourPoint::on(robot, ladder, FOOT_RUNG, HAND_RUNG)?;
    let mut goals = fp.goals();
    let mut solver = Solver::new(robot);
    let com_distance = |s: &Solution| {
        let poses = robot.forward_kinematics(&s.q, &s.base);
        plane - robot.center_of_mass(&poses).x
    };
    let mut solve = |com: Option<f64>, from: &Solution| {
        goals.com = com.map(|c| ComGoal {
            position: Point3::new(plane - c, 0.0, 0.0),
            height: false,
        });
        solver
            .solve_with_restarts(&goals, &from.q, &from.base, Tolerances::default(), 20)
            .ok()
            .map(|s| (plane - s.base.translation.x, s))
    };
    let start = Solution {
        q: fp.seed,
        base: fp.pelvis,
        iterations: 0,
        damped_iterations: 0,
        position_m: 0.0,
        angle_rad: 0.0,
    };
    let unreachable = |d: f64| {
        format!(
            "torso {torso} m from the ladder: out of reach with the four contacts held (the pelvis got to {d:.3} m)"
        )
    };
    let (mut d, mut s) = solve(None, &start)
        .ok_or_else(|| format!("torso {torso} m: no four-point pose on this ladder"))?;
    let dir = if torso >= d { 1.0 } else { -1.0 };
    let mut c = com_distance(&s);
    for _ in 0..60 {
        if (d - torso).abs() < 5e-4 {
            break;
        }
        let (dn, sn) = solve(Some(c + 0.01 * dir), &s).ok_or_else(|| unreachable(d))?;
        if (dn - torso) * dir < 0.0 {
            (c, d, s) = (c + 0.01 * dir, dn, sn);
            continue;
        }
        // Bracketed between c and c + 1 cm: bisect, each solve from the nearer side.
        let (mut lo, mut hi) = (c, c + 0.01 * dir);
        let (mut best, mut best_d) = (sn, dn);
        for _ in 0..20 {
            if (best_d - torso).abs() < 5e-4 {
                break;
            }
            let mid = 0.5 * (lo + hi);
            // A start that fails here may succeed from the other side of the bracket.
            let Some((dm, sm)) = solve(Some(mid), &s).or_else(|| solve(Some(mid), &best)) else {
                hi = mid;
                continue;
            };
            if (dm - torso) * dir < 0.0 {
                lo = mid
            } else {
                hi = mid
            }
            (best, best_d) = (sm, dm);
        }
        (d, s) = (best_d, best);
        break;
    }
    // Where the IK's family of poses jumps (another branch), the bisection ends beside the
    // distance: 2 mm is close enough for these experiments.
    if (d - torso).abs() >= 2e-3 {
        return Err(unreachable(d));
    }
    let mut q = s.q;
    close_fingers(robot, ladder, &mut q, &s.base)?;
    let (r, p, y) = s.base.rotation.euler_angles();
    let t = s.base.translation;
    Ok((q, [t.x, t.y, t.z, r, p, y]))
}

/// The four finger channels, and the angle they are commanded to close to (their upper limit:
/// they stop on the rung, at their torque limit).
const FINGERS: [&str; 4] = ["RF1", "RF2", "LF1", "LF2"];

/// Closes each finger channel of `q` to the first angle (5 mrad steps) at which one of its
/// phalanges touches the hand rung: the grasp of the planned pose, as the thesis closed it by
/// bisection (§6.5). The phalanges are the URDF's cylinders, the rung a cylinder along y.
pub fn close_fingers(
    robot: &Robot,
    ladder: &Ladder,
    q: &mut [f64; NUM_SLOTS],
    base: &Isometry3<f64>,
) -> Result<(), String> {
    let rung = Scene {
        ladder: Some(ladder.clone()),
        ..Scene::default()
    }
    .shapes()
    .into_iter()
    .find(|s| s.part == ScenePart::Rung(HAND_RUNG))
    .ok_or("the ladder has no hand rung")?
    .pose
    .translation
    .vector;
    let radius = ladder.rung_diameter / 2.0;
    for channel in FINGERS {
        let slot = slot_of(channel).ok_or("finger names")?;
        // The phalanges this channel moves (its joint and those that mimic it).
        let links: Vec<usize> = robot
            .joints
            .iter()
            .filter(|j| j.drive.is_some_and(|d| d.slot == slot))
            .map(|j| j.child)
            .collect();
        let touches = |q: &[f64; NUM_SLOTS]| {
            let poses = robot.forward_kinematics(q, base);
            links.iter().any(|&l| {
                robot.links[l].shapes.iter().any(|shape| {
                    let ShapeKind::Cylinder { radius: r, length } = shape.kind else {
                        return false;
                    };
                    let frame = poses[l] * shape.pose;
                    // The cylinder's axis (z in its frame) against the rung's axis (along y):
                    // their closest distance in the x-z plane, sampled along the phalanx.
                    (0..=8).any(|k| {
                        let t = (k as f64 / 8.0 - 0.5) * length;
                        let p = frame * Point3::new(0.0, 0.0, t);
                        let d = ((p.x - rung.x).powi(2) + (p.z - rung.z).powi(2)).sqrt();
                        d <= radius + r
                    })
                })
            })
        };
        let mut angle = 0.0;
        while !touches(q) {
            angle += 0.005;
            if angle > 1.6 {
                return Err(format!("{channel} closes without touching the rung"));
            }
            q[slot] = angle;
        }
    }
    Ok(())
}

/// The robot started in `q`/`base` on the ladder (fingers as planned, touching the rung), the
/// finger torque limited to `finger_torque` N·m.
pub fn start(
    robot: &Robot,
    table: &JointTable,
    ladder: &Ladder,
    q: &[f64; NUM_SLOTS],
    base: [f64; 6],
    finger_torque: f64,
) -> Result<Sim, String> {
    let scene = start_at(
        Scene {
            ladder: Some(ladder.clone()),
            ..Scene::default()
        },
        table,
        q,
        base,
    );
    let cfg = SimConfig {
        finger_torque_limit: Some(finger_torque),
        ..SimConfig::default()
    };
    Sim::new(robot, table, &scene, cfg).map_err(|e| e.to_string())
}

/// One period of closing the grip: the finger references move on toward fully closed at the
/// fingers' 2 rad/s, so blocked by the rung they press at their torque limit.
pub fn close_grip(sim: &mut Sim) {
    let fingers = FINGERS.map(|f| slot_of(f).expect("Hubo-ACH finger names"));
    sim.slew(&fingers, 1.6, 2.0);
    sim.step();
}

/// What one run gave: whether it held, the pelvis drop, the stance after the grip second, and
/// when the exact method watching the simulated state first called it unstable.
pub(crate) struct Run {
    /// The finger torque limit, N·m.
    pub torque: f64,
    /// The pelvis ended within [`FAIL_DROP`] of the planned pose.
    pub held: bool,
    /// The pelvis's drop at the end, m.
    pub drop_m: f64,
    /// Its largest drop during the run, m.
    pub most_drop_m: f64,
    /// When the pelvis first dropped [`FAIL_DROP`], s from the start.
    pub dropped_s: Option<f64>,
    /// When the exact method on the simulated state (its own contact points, every period from
    /// [`STANCE_AT`] until the drop) first called it unstable, s.
    pub warned_s: Option<f64>,
    /// The simulated stance at [`STANCE_AT`].
    pub stance: Stance,
    /// What gravity asks of it.
    pub required: Wrench,
}

impl Run {
    /// The online exact method's verdict: unstable at some state before the drop, or not.
    pub fn online(&self) -> Verdict {
        Verdict::from(self.warned_s.is_none())
    }
}

/// The online method's name: the one zmp-lean runs on the simulator's contact points, so the
/// confusion table pools the two.
pub(crate) const ONLINE: &str = "exact, online (sim contact points)";

/// The thesis's failure (§6.6): the pelvis this far below the planned pose, m.
pub(crate) const FAIL_DROP: f64 = 0.01;

/// The stability process's settings with gravity from the base pose and the finger limit of
/// eq. 6.7 at `torque`.
pub fn settings(torque: f64) -> StanceSettings {
    StanceSettings {
        gravity: "base".into(),
        finger_torque_nm: torque,
        ..StanceSettings::default()
    }
}

/// The grip closes for this many periods (1 s) before the hold.
const GRIP_PERIODS: usize = 100;
/// The stance the methods judge is the simulated state after this many periods (0.1 s): the
/// fingers already press at their limit, and a weak grip has not yet slipped.
const STANCE_AT: usize = 10;

/// One run: the pose started with the grip at `torque` N·m, the grip closed for 1 s, then held
/// `hold_s` seconds. Failed (the thesis's criterion, §6.6): at the end, the pelvis is ≥
/// [`FAIL_DROP`] below the planned pose. From [`STANCE_AT`] until the pelvis first drops that
/// far, the exact method also judges every simulated state, as the stability process would.
pub(crate) fn simulate(
    robot: &Robot,
    table: &JointTable,
    pose: &([f64; hubo_ipc::wire::NUM_SLOTS], [f64; 6]),
    torque: f64,
    hold_s: f64,
) -> Result<Run, String> {
    let mut sim = start(robot, table, &ladder(), &pose.0, pose.1, torque)?;
    let judge = RobotStance::new(robot.clone())?;
    let cfg = settings(torque);
    let mut lp = Exact::new();
    // The drop counts from the planned pose: a grip that lets go while closing fails too.
    let z0 = pose.1[2];
    let mut most: f64 = 0.0;
    let mut stance = None;
    let (mut dropped_s, mut warned_s) = (None, None);
    for k in 0..GRIP_PERIODS + (hold_s * 100.0).round() as usize {
        if k < GRIP_PERIODS {
            close_grip(&mut sim);
        } else {
            sim.step();
        }
        let drop = z0 - sim.base().translation.z;
        most = most.max(drop);
        if dropped_s.is_none() && drop >= FAIL_DROP {
            dropped_s = Some(sim.time());
        }
        if k + 1 >= STANCE_AT && dropped_s.is_none() {
            let e = judge.evaluate(&sim.state(), &cfg);
            if warned_s.is_none() && !lp.feasible_at(&e.stance, &e.required, Caps::PerBody, 1.0) {
                warned_s = Some(sim.time());
            }
            if k + 1 == STANCE_AT {
                stance = Some(e);
            }
        }
    }
    let drop = z0 - sim.base().translation.z;
    let e = match stance {
        Some(e) => e,
        None => judge.evaluate(&sim.state(), &cfg),
    };
    Ok(Run {
        torque,
        held: drop < FAIL_DROP,
        drop_m: drop,
        most_drop_m: most,
        dropped_s,
        warned_s,
        stance: e.stance,
        required: e.required,
    })
}

/// The online exact method against the runs (labelled): a Markdown table of when it first
/// called each run unstable and when the pelvis dropped, and a line of counts.
pub(crate) fn online_table(runs: &[(String, &Run)]) -> String {
    let secs = |v: Option<f64>| v.map_or("–".into(), |t| format!("{t:.2}"));
    let mut md = format!(
        "The exact method watching the simulated state ({ONLINE}: every period from 0.1 s until the pelvis drops {FAIL_DROP} m): when it first called the stance unstable, against when the pelvis dropped.\n\n| run | outcome | first called unstable (s) | pelvis {FAIL_DROP} m down (s) | warning ahead of the drop (s) |\n|---|---|---|---|---|\n"
    );
    let (mut caught, mut missed, mut alarms, mut quiet) = (0, 0, 0, 0);
    for (label, r) in runs {
        match (r.held, r.warned_s.is_some()) {
            (false, true) => caught += 1,
            (false, false) => missed += 1,
            (true, true) => alarms += 1,
            (true, false) => quiet += 1,
        }
        let ahead = match (r.warned_s, r.dropped_s) {
            (Some(w), Some(d)) => format!("{:.2}", d - w),
            _ => "–".into(),
        };
        md.push_str(&format!(
            "| {label} | {} | {} | {} | {ahead} |\n",
            if r.held { "held" } else { "**fell**" },
            secs(r.warned_s),
            secs(r.dropped_s)
        ));
    }
    md.push_str(&format!(
        "\nFalls it called unstable before the drop: {caught}; falls it missed (false positives): {missed}; holds it called unstable at some state (false negatives): {alarms}; holds it called stable throughout: {quiet}.\n"
    ));
    md
}

/// `stance` with the limits of feet and hands (palms and fingers) scaled.
pub fn scaled(stance: &Stance, feet: f64, hands: f64) -> Stance {
    let mut s = stance.clone();
    for b in &mut s.bodies {
        b.force_limit *= match b.group {
            Group::Feet => feet,
            Group::Palms | Group::Fingers => hands,
            Group::Other => 1.0,
        };
    }
    s
}

/// Whether method `m` (an index into [`METHODS`]) calls the stance stable. The partial sums are
/// decided by their LP ([`Exact::within_partial_sum`]): the same sets qhull would build from the
/// enumerated points (the stability crate's tests compare the two), but at depths 3–4 on these
/// stances (8–10 bodies, 4-edge pyramids) enumeration means 2–3·10⁴ and 2–3·10⁵ points per
/// hull, qhull fails on some even at depth 2, and Fig. 6.9 bisects over hundreds of hulls. `None`: the method does not apply (an infinite limit).
pub(crate) fn method_stable(stance: &Stance, required: &Wrench, m: usize) -> Option<bool> {
    let mut lp = Exact::new();
    if m == 0 {
        Some(lp.feasible_at(stance, required, Caps::PerBody, 1.0))
    } else {
        lp.within_partial_sum(stance, required, m)
    }
}

/// Every method's verdict on a stance, in [`METHODS`] order.
pub(crate) fn verdicts(stance: &Stance, required: &Wrench) -> [Verdict; 5] {
    std::array::from_fn(|m| {
        method_stable(stance, required, m).map_or(Verdict::NotApplicable, Verdict::from)
    })
}

/// The smallest foot scale (≤ [`MAX_SCALE`], to 0.01) at which `stable` holds with the hands at
/// `hands`; `None` if not even at the largest.
pub(crate) fn foot_scale(hands: f64, stable: &mut dyn FnMut(f64, f64) -> bool) -> Option<f64> {
    if !stable(MAX_SCALE, hands) {
        return None;
    }
    let (mut lo, mut hi) = (0.0, MAX_SCALE);
    while hi - lo > 0.01 {
        let mid = 0.5 * (lo + hi);
        if stable(mid, hands) {
            hi = mid
        } else {
            lo = mid
        }
    }
    Some(hi)
}

/// A value for the tables, to 0.01; "–" for none.
pub(crate) fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{x:.2}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_distance_of_the_sweep_has_a_pose_there_with_the_fingers_on_the_rung() {
        let robot = Robot::drchubo();
        let l = ladder();
        let plane = plane_x(&l).unwrap();
        for k in 0..12 {
            let torso = 0.34 + 0.02 * k as f64;
            let (q, base) = pose(&robot, &l, torso).unwrap();
            assert!((plane - base[0] - torso).abs() < 2e-3, "{torso}: {base:?}");
            for f in FINGERS {
                let v = q[slot_of(f).unwrap()];
                assert!(
                    v > 0.0 && v < 1.6,
                    "{f} = {v}: closed onto the rung, not past it"
                );
            }
        }
        assert!(pose(&robot, &l, 0.65).unwrap_err().contains("out of reach"));
    }
}
