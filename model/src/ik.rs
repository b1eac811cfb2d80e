//! Fixed-base inverse kinematics: place links (feet, palms) at given poses by moving chosen joints,
//! the base held fixed. Damped least squares on a finite-difference Jacobian. The whole-body IK
//! ([`crate::wbik`]) has replaced it everywhere; it stays only as the baseline `hubo bench ik`
//! measures beside it.

use hubo_ipc::wire::NUM_SLOTS;
use nalgebra::{DMatrix, DVector, Isometry3};

use crate::Robot;

/// Where one link should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Link index (see [`Robot::link`]).
    pub link: usize,
    /// Its pose in the same frame as the base pose.
    pub pose: Isometry3<f64>,
}

/// IK that did not reach its goals.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "inverse kinematics stopped {position_m:.4} m and {angle_rad:.4} rad from its goals (out of reach or against a joint limit)"
)]
pub struct IkError {
    /// Largest position error over the goals, m.
    pub position_m: f64,
    /// Largest orientation error over the goals, rad.
    pub angle_rad: f64,
}

/// Position (3) and orientation (3, rotation vector) error of each goal, stacked.
fn errors(
    robot: &Robot,
    base: &Isometry3<f64>,
    q: &[f64; NUM_SLOTS],
    goals: &[Goal],
) -> DVector<f64> {
    let poses = robot.forward_kinematics(q, base);
    let mut e = DVector::zeros(6 * goals.len());
    for (i, g) in goals.iter().enumerate() {
        let p = &poses[g.link];
        let dp = g.pose.translation.vector - p.translation.vector;
        let dr = (g.pose.rotation * p.rotation.inverse()).scaled_axis();
        e.fixed_rows_mut::<3>(6 * i).copy_from(&dp);
        e.fixed_rows_mut::<3>(6 * i + 3).copy_from(&dr);
    }
    e
}

/// Joint angles, starting from `start`, that put every goal's link at its pose with the base at
/// `base`, moving only the joints in `slots` and keeping them inside the model's joint limits.
/// Succeeds when every goal is within 0.1 mm and 0.001 rad.
pub fn solve(
    robot: &Robot,
    base: &Isometry3<f64>,
    start: &[f64; NUM_SLOTS],
    slots: &[usize],
    goals: &[Goal],
) -> Result<[f64; NUM_SLOTS], IkError> {
    let limits: Vec<(f64, f64)> = slots
        .iter()
        .map(|&s| {
            robot
                .joints
                .iter()
                .find(|j| j.name == hubo_ipc::JOINT_NAMES[s])
                .map_or((f64::NEG_INFINITY, f64::INFINITY), |j| (j.lower, j.upper))
        })
        .collect();
    let mut q = *start;
    let worst = |e: &DVector<f64>| {
        let mut w = (0.0f64, 0.0f64);
        for g in 0..goals.len() {
            w.0 = w.0.max(e.fixed_rows::<3>(6 * g).norm());
            w.1 = w.1.max(e.fixed_rows::<3>(6 * g + 3).norm());
        }
        w
    };
    let h = 1e-7;
    let damping = 1e-4;
    for _ in 0..500 {
        let e = errors(robot, base, &q, goals);
        let (dp, da) = worst(&e);
        if dp < 1e-4 && da < 1e-3 {
            return Ok(q);
        }
        let mut jac = DMatrix::zeros(e.len(), slots.len());
        for (c, &s) in slots.iter().enumerate() {
            let mut qh = q;
            qh[s] += h;
            // e is goal − actual, so the Jacobian of the actual pose is −Δe/h.
            jac.set_column(c, &((&e - errors(robot, base, &qh, goals)) / h));
        }
        let jjt = &jac * jac.transpose() + DMatrix::identity(e.len(), e.len()) * damping;
        let Some(step) = jjt.lu().solve(&e).map(|y| jac.transpose() * y) else {
            break;
        };
        // At most 0.2 rad per joint per iteration keeps the linearisation honest.
        let scale = (0.2 / step.amax()).min(1.0);
        for (c, &s) in slots.iter().enumerate() {
            q[s] = (q[s] + scale * step[c]).clamp(limits[c].0, limits[c].1);
        }
    }
    let (position_m, angle_rad) = worst(&errors(robot, base, &q, goals));
    Err(IkError {
        position_m,
        angle_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hubo_ipc::slot_of;

    fn slots(names: &[&str]) -> Vec<usize> {
        names.iter().map(|n| slot_of(n).unwrap()).collect()
    }

    #[test]
    fn finds_the_angles_that_made_a_pose() {
        let robot = Robot::drchubo();
        let base = Isometry3::translation(0.1, -0.2, 0.9);
        let leg = slots(&["RHY", "RHR", "RHP", "RKN", "RAP", "RAR"]);
        let mut truth = [0.0; NUM_SLOTS];
        for (s, v) in leg.iter().zip([0.1, -0.05, -0.4, 0.8, -0.35, 0.03]) {
            truth[*s] = v;
        }
        let foot = robot.link("r_foot_pad").unwrap();
        let goal = Goal {
            link: foot,
            pose: robot.forward_kinematics(&truth, &base)[foot],
        };
        let q = solve(&robot, &base, &[0.0; NUM_SLOTS], &leg, &[goal]).unwrap();
        let reached = robot.forward_kinematics(&q, &base)[foot];
        assert!((reached.translation.vector - goal.pose.translation.vector).norm() < 1e-4);
        assert!((reached.rotation.inverse() * goal.pose.rotation).angle() < 1e-3);
    }

    #[test]
    fn an_unreachable_goal_is_an_error_not_a_wrong_answer() {
        let robot = Robot::drchubo();
        let base = Isometry3::translation(0.0, 0.0, 0.9);
        let foot = robot.link("r_foot_pad").unwrap();
        let goal = Goal {
            link: foot,
            pose: Isometry3::translation(0.0, -0.1, -1.0),
        };
        let e = solve(
            &robot,
            &base,
            &[0.0; NUM_SLOTS],
            &slots(&["RHY", "RHR", "RHP", "RKN", "RAP", "RAR"]),
            &[goal],
        )
        .unwrap_err();
        assert!(e.position_m > 0.5, "{e}");
    }
}
