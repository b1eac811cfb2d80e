//! The state estimator (hubo-control) on the simulated robot, against the simulator's truth: the
//! pelvis attitude from the IMU alone against the true base orientation, and the ZMP from the
//! feet's FT sensors against the centre of the contact forces the physics reports, while the
//! robot stands and while it leans on its ankles.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use hubo_control::estimate::{Estimator, EstimatorSettings, ImuKind, Support};
use hubo_experiments::lockstep::{PERIOD, Sim};
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use nalgebra::{Point3, Vector3};

/// The force-weighted centre of the feet's contact points in the level frame (the pelvis's
/// position, the world's orientation), from the simulator's contacts and true base pose.
fn true_cop(robot: &Robot, sim: &Sim) -> Option<Vector3<f64>> {
    let m = sim.measured();
    let base = sim.base();
    let poses = robot.forward_kinematics(&m.position, &base);
    let (mut sum, mut load) = (Vector3::zeros(), 0.0);
    for (k, pad) in [(2, "r_foot_pad"), (3, "l_foot_pad")] {
        let pose = poses[robot.link(pad).unwrap()];
        let c = &m.contacts[k];
        for p in &c.points[..c.count as usize] {
            sum += (pose * Point3::from(p.position)).coords * p.force;
            load += p.force;
        }
    }
    (load > 0.0).then(|| sum / load - base.translation.vector)
}

#[test]
fn the_estimate_follows_the_simulated_pelvis_and_feet_standing_and_leaning() {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let mut sim = Sim::new(&robot, &table, &Scene::default(), SimConfig::default()).unwrap();
    let mut est =
        Estimator::new(&robot, EstimatorSettings::default(), ImuKind::Accelerometer).unwrap();
    let ankles = ["RAP", "LAP"].map(|j| hubo_ipc::slot_of(j).unwrap());
    // Worst errors while still (standing, then the lean held) and while the robot leans.
    let (mut still, mut moving) = ((0.0_f64, 0.0_f64), (0.0_f64, 0.0_f64));
    let mut tilt_max = 0.0_f64;
    // 1 s standing, then both ankles lean the robot 0.05 rad at 0.1 rad/s (0.5 s), then held.
    for k in 0..350 {
        if k >= 100 {
            sim.slew(&ankles, 0.05, 0.1);
        }
        sim.step();
        let m = sim.measured();
        let e = *est.update(&m.position, &m.ft, &m.imu, PERIOD);
        if k < 50 {
            continue; // the first half second: the robot settles on its soles
        }
        let truth = sim.base().rotation;
        let up = |r: nalgebra::UnitQuaternion<f64>| r.inverse() * Vector3::z();
        let tilt = up(e.attitude).angle(&up(truth));
        tilt_max = tilt_max.max(up(truth).angle(&Vector3::z()));
        assert_eq!(e.support, Support::Double, "at {:.2} s", sim.time());
        let zmp = (e.zmp.unwrap() - true_cop(&robot, &sim).unwrap())
            .xy()
            .norm();
        // Still: standing, and from a second after the lean stopped (the filter's settling).
        let w = if !(100..250).contains(&k) {
            &mut still
        } else {
            &mut moving
        };
        *w = (w.0.max(tilt), w.1.max(zmp));
    }
    eprintln!(
        "pelvis tilted up to {:.2}°; still: attitude within {:.3}°, ZMP within {:.1} mm of the \
         contact forces' centre; leaning: {:.2}°, {:.1} mm",
        tilt_max.to_degrees(),
        still.0.to_degrees(),
        still.1 * 1e3,
        moving.0.to_degrees(),
        moving.1 * 1e3
    );
    assert!(tilt_max > 0.03, "the robot did not lean: {tilt_max} rad");
    assert!(
        still.0 < 0.25_f64.to_radians(),
        "still: tilt error {} rad",
        still.0
    );
    assert!(still.1 < 0.005, "still: ZMP error {} m", still.1);
    // Leaning, the pelvis accelerates: a complementary filter takes part of that for tilt, and
    // the FT ZMP (the period's mean, low-passed) lags the contact points (the period's last
    // step). Bounded, not small: at the 0.1 Hz crossover 0.40° and 102 mm, at 0.5 Hz 1.89° and
    // 79 mm (issue 16's note: the walk needs the lower crossover).
    assert!(
        moving.0 < 3_f64.to_radians(),
        "leaning: tilt error {} rad",
        moving.0
    );
    assert!(moving.1 < 0.12, "leaning: ZMP error {} m", moving.1);
}
