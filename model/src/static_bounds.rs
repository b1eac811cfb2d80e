//! The model's static stability bounds of thesis Table 3.6: the robot stands on both soles with
//! every joint at 0 but one pair, which is turned until the centre of mass, seen from the sole,
//! passes the sole's front or back edge. Pure: forward kinematics and the COM alone.

use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use nalgebra::Isometry3;

use crate::Robot;
use crate::robot::ShapeKind;

/// One row of Table 3.6: the pose and the joint pair turned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pose {
    /// Both ankle pitches (LAP, RAP).
    AnkleTilt,
    /// Both knees (LKN, RKN).
    KneeBend,
    /// Both hip pitches (LHP, RHP).
    HipTilt,
    /// Both shoulder pitches (LSP, RSP).
    ShoulderSwing,
}

impl Pose {
    /// Every row, in the table's order.
    pub const ALL: [Pose; 4] = [
        Pose::AnkleTilt,
        Pose::KneeBend,
        Pose::HipTilt,
        Pose::ShoulderSwing,
    ];

    /// The table's name of the row.
    pub fn name(self) -> &'static str {
        match self {
            Pose::AnkleTilt => "ankle tilt",
            Pose::KneeBend => "knee bend",
            Pose::HipTilt => "hip tilt",
            Pose::ShoulderSwing => "shoulder-pitch swing",
        }
    }

    /// The joints turned together (Hubo-ACH names).
    pub fn joints(self) -> [&'static str; 2] {
        match self {
            Pose::AnkleTilt => ["RAP", "LAP"],
            Pose::KneeBend => ["RKN", "LKN"],
            Pose::HipTilt => ["RHP", "LHP"],
            Pose::ShoulderSwing => ["RSP", "LSP"],
        }
    }

    /// Thesis Table 3.6: the hardware's and OpenHubo's bounds, ± rad.
    pub fn thesis_bounds(self) -> (f64, f64) {
        match self {
            Pose::AnkleTilt => (0.14, 0.17),
            Pose::KneeBend => (0.2, 0.21),
            Pose::HipTilt => (1.0, 1.2),
            Pose::ShoulderSwing => (3.6, 3.6),
        }
    }
}

/// Where a turned pose tips, one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// The COM passes the sole's edge at this angle, rad (signed as the joint turns).
    TipsAt(f64),
    /// It stays over the sole all the way to the joint's limit, rad.
    StandsToLimit(f64),
}

/// The model's bound of `pose` turned in the direction of `sign` (+1 or −1), with the robot on
/// its soles (the `r_foot_pad` link). `None` if the robot lacks the joints, the pad, or the joint
/// cannot turn that way.
pub fn static_bound(robot: &Robot, pose: Pose, sign: f64) -> Option<Bound> {
    let pad = robot.link("r_foot_pad")?;
    let half = robot.links[pad].shapes.iter().find_map(|s| match s.kind {
        ShapeKind::Cuboid(h) => Some(h.x),
        _ => None,
    })?;
    let slots: Vec<usize> = pose
        .joints()
        .iter()
        .map(|j| slot_of(j))
        .collect::<Option<_>>()?;
    let joint = robot
        .joints
        .iter()
        .find(|j| j.drive.is_some_and(|d| d.slot == slots[0]))?;
    let limit = if sign > 0.0 { joint.upper } else { joint.lower };
    if limit * sign <= 0.0 {
        return None;
    }
    // The COM's x in the sole's frame (forward), and how far past the edge it is.
    let past_edge = |theta: f64| {
        let mut q = [0.0; NUM_SLOTS];
        for &s in &slots {
            q[s] = theta;
        }
        let poses = robot.forward_kinematics(&q, &Isometry3::identity());
        let x = (poses[pad].inverse() * robot.center_of_mass(&poses)).x;
        x.abs() - half
    };
    // Walk out in small steps to the first crossing (the COM may come back over the sole
    // further on, as an arm swings through), then bisect it.
    let steps = 400;
    let mut before = 0.0;
    for k in 1..=steps {
        let theta = limit * k as f64 / steps as f64;
        if past_edge(theta) > 0.0 {
            let (mut lo, mut hi) = (before, theta);
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if past_edge(mid) > 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(Bound::TipsAt(0.5 * (lo + hi)));
        }
        before = theta;
    }
    Some(Bound::StandsToLimit(limit))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ankle_tilt_tips_both_ways_within_a_quarter_radian() {
        let robot = Robot::drchubo();
        let Some(Bound::TipsAt(fwd)) = static_bound(&robot, Pose::AnkleTilt, 1.0) else {
            panic!("ankle forward does not tip");
        };
        let Some(Bound::TipsAt(back)) = static_bound(&robot, Pose::AnkleTilt, -1.0) else {
            panic!("ankle back does not tip");
        };
        assert!(
            fwd > 0.0 && fwd < 0.25 && back < 0.0 && back > -0.25,
            "{fwd} {back}"
        );
    }

    #[test]
    fn every_row_has_a_bound_or_stands_to_its_limit_and_the_direction_is_kept() {
        let robot = Robot::drchubo();
        for pose in Pose::ALL {
            for sign in [1.0, -1.0] {
                match static_bound(&robot, pose, sign) {
                    Some(Bound::TipsAt(a)) | Some(Bound::StandsToLimit(a)) => {
                        assert!(a * sign > 0.0, "{} {sign}: {a}", pose.name())
                    }
                    // A joint that turns one way only (the knee).
                    None => assert_eq!(pose, Pose::KneeBend, "{} {sign}", pose.name()),
                }
            }
        }
    }

    #[test]
    fn a_robot_without_the_joints_has_no_bound() {
        let mut robot = Robot::drchubo();
        robot.joints.iter_mut().for_each(|j| j.drive = None);
        assert_eq!(static_bound(&robot, Pose::HipTilt, 1.0), None);
    }
}
