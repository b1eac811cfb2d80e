//! Ladder climbing under physics (issue 17): the thesis's reference ladder (70°, rungs 20 cm
//! apart), the robot standing before it; its climb planned and played in lock-step, every
//! change of stance gated by the exact method on the simulated state.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use hubo_control::climb::{Status, What};
use hubo_experiments::climbing::{Climbed, Run, climb};
use hubo_model::Scene;
use hubo_model::scene::Ladder;
use hubo_stability::gate::Verdict;

fn reference_ladder() -> Scene {
    Scene {
        ladder: Some(Ladder {
            incline_deg: 70.0,
            rung_spacing: 0.2,
            ..Ladder::default()
        }),
        ..Scene::default()
    }
}

fn run(finger_torque: Option<f64>, gate: bool) -> Climbed {
    let mut run = Run::new(reference_ladder(), 2);
    if let Some(t) = finger_torque {
        run.finger_torque = t;
    }
    run.exec.gate = gate;
    let c = climb(&run, None, &mut |_| {}).unwrap();
    for e in &c.events {
        eprintln!(
            "{:7.2} {:2} {:11} {:?}",
            e.time, e.index, e.primitive, e.what
        );
    }
    eprintln!(
        "completed {}/{}, {:?}, worst drop {:.3} m",
        c.completed, c.primitives, c.status, c.worst_drop
    );
    c
}

/// With the joint table's fingers (4 N·m) the robot mounts the ladder and climbs two rungs: all
/// 11 primitives, never falling, every limb's leaving let through by the gate with its s*.
#[test]
fn the_robot_mounts_the_reference_ladder_and_climbs_two_rungs() {
    let c = run(None, true);
    assert_eq!((c.planned, c.primitives), (11, 11), "{:?}", c.plan_error);
    assert!(c.climbed(), "{:?}, fell {}", c.status, c.fell);
    let gates: Vec<f64> = c
        .events
        .iter()
        .filter_map(|e| match e.what {
            What::Gate {
                verdict: Verdict::Go { s_star },
                obeyed: true,
                ..
            } => Some(s_star),
            _ => None,
        })
        .collect();
    // Every primitive but placeHands (the hands hold nothing yet) has one limb leaving.
    assert_eq!(gates.len(), 10, "{:?}", c.events);
    assert!(gates.iter().all(|s| *s > 0.0 && *s <= 0.8), "{gates:?}");
}

/// Fingers of 1 N·m cannot hold the robot with one foot on a rung: the gate refuses the other
/// foot's leaving the floor, and the robot holds where it is.
#[test]
fn with_weak_fingers_the_gate_refuses_and_the_robot_holds() {
    let c = run(Some(1.0), true);
    match &c.status {
        Status::Stopped { reason, .. } => {
            assert!(reason.starts_with("the gate refused"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    assert!(c.completed < c.primitives, "{}", c.completed);
    assert!(!c.fell, "worst drop {:.3} m", c.worst_drop);
}

/// The same with the gate off: the change goes ahead, and the robot falls.
#[test]
fn with_weak_fingers_and_the_gate_off_the_robot_falls() {
    let c = run(Some(1.0), false);
    assert!(c.fell, "worst drop {:.3} m", c.worst_drop);
    assert!(
        c.events.iter().any(|e| matches!(
            e.what,
            What::Gate {
                verdict: Verdict::Refuse { .. },
                obeyed: false,
                ..
            }
        )),
        "the gate would have refused: {:?}",
        c.events
    );
}
