//! The whole-body IK allocates nothing once its solver is built (`hubo_model::wbik`): a four-point
//! ladder solve from the standing pose, the same solve with restarts, and one that cannot
//! converge, counted by the counting allocator.

#![allow(clippy::unwrap_used)]

use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::Robot;
use hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT;
use hubo_model::ladder_pose::FourPoint;
use hubo_model::scene::Ladder;
use hubo_model::wbik::{ComGoal, Solver, Tolerances};
use nalgebra::{Isometry3, Point3};

#[global_allocator]
static ALLOC: hubo_tests::alloc::Counting = hubo_tests::alloc::Counting;

#[test]
fn a_whole_body_solve_allocates_nothing_after_set_up() {
    let robot = Robot::drchubo();
    let mut solver = Solver::new(&robot);
    let fp = FourPoint::on(&robot, &Ladder::default(), 0, 4).unwrap();
    let mut goals = fp.goals();
    let home = Isometry3::translation(0.0, 0.0, HOME_PELVIS_HEIGHT);
    let standing = [0.0; NUM_SLOTS];
    assert!(hubo_tests::alloc::installed());
    let (reached, counts) =
        hubo_tests::alloc::count(|| solver.solve(&goals, &standing, &home, Tolerances::default()));
    assert!(reached.is_ok());
    assert_eq!(counts, hubo_tests::alloc::Counts::default(), "{counts:?}");
    // Out of reach: every iteration, the fallback and the restarts run.
    goals.com = Some(ComGoal {
        position: Point3::new(3.0, 0.0, 0.0),
        height: false,
    });
    let tol = Tolerances {
        max_iterations: 30,
        ..Tolerances::default()
    };
    let (missed, counts) =
        hubo_tests::alloc::count(|| solver.solve_with_restarts(&goals, &standing, &home, tol, 2));
    assert!(missed.is_err());
    assert_eq!(counts, hubo_tests::alloc::Counts::default(), "{counts:?}");
}
