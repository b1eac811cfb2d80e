//! The climbing gate (`hubo_stability::gate`) on the simulated robot's real stance: standing on a
//! ladder's first rung with its palms on a rung above (`ladder-on-rung.toml`), in lock-step, the
//! stance built from the state as the stability process builds it.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use hubo_experiments::lockstep::Sim;
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use hubo_stability::gate::{Gate, GateSettings, Limb, Verdict};
use hubo_stability::robot::{RobotStance, StanceSettings};

/// Each limb's verdict on the settled robot, each foot able to take `foot_limit_n`.
fn verdicts(foot_limit_n: f64) -> Vec<(Limb, Verdict)> {
    let robot = Robot::drchubo();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-backend/scenes");
    let scene = Scene::load(&dir.join("ladder-on-rung.toml")).unwrap();
    let mut sim = Sim::new(&robot, &JointTable::drchubo(), &scene, SimConfig::default()).unwrap();
    for _ in 0..100 {
        sim.step();
    }
    let cfg = StanceSettings {
        gravity: "base".into(),
        foot_limit_n,
        ..StanceSettings::default()
    };
    let e = RobotStance::new(robot)
        .unwrap()
        .evaluate(&sim.state(), &cfg);
    let names: Vec<&str> = e.stance.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        ["r_palm", "l_palm", "r_foot", "l_foot"],
        "the stance's bodies"
    );
    let mut gate = Gate::new(GateSettings::default());
    Limb::ALL
        .iter()
        .map(|&l| (l, gate.may_leave(&e.stance, &e.required, l)))
        .inspect(|(l, v)| eprintln!("{}: {v:?}", l.name()))
        .collect()
}

fn verdict(v: &[(Limb, Verdict)], limb: Limb) -> Verdict {
    v.iter().find(|(l, _)| *l == limb).unwrap().1
}

/// On the first rung with open hands on a rung above: either hand may leave — the feet carry
/// the weight, s* 0.23 (measured), within the margin — and neither foot may: open palms cannot
/// hold the robot up.
#[test]
fn on_the_rung_a_hand_may_leave_and_a_foot_may_not() {
    let v = verdicts(StanceSettings::default().foot_limit_n);
    for hand in [Limb::LeftHand, Limb::RightHand] {
        match verdict(&v, hand) {
            Verdict::Go { s_star } => assert!(s_star > 0.1 && s_star < 0.4, "{s_star}"),
            other => panic!("{}: {other:?}", hand.name()),
        }
    }
    for foot in [Limb::LeftFoot, Limb::RightFoot] {
        assert!(
            !verdict(&v, foot).go(),
            "{}: {:?}",
            foot.name(),
            verdict(&v, foot)
        );
    }
}

/// The same stance with feet that can take only 150 N each (the robot weighs 470 N): the gate
/// reads the limits, and no hand may leave either.
#[test]
fn with_weak_feet_no_limb_may_leave() {
    let v = verdicts(150.0);
    for (limb, verdict) in &v {
        assert!(!verdict.go(), "{}: {verdict:?}", limb.name());
    }
    match verdict(&v, Limb::LeftHand) {
        Verdict::Refuse {
            s_star: Some(k), ..
        } => assert!(k > 1.0, "{k}"),
        other => panic!("{other:?}"),
    }
}
