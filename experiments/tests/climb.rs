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
        eprintln!("{e}");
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

/// The sweep writes one file per ladder and, run again, climbs only the ladders without one: a
/// file half-written when a sweep was killed (`.part`) is not a result.
#[test]
fn the_sweep_goes_on_where_it_stopped() {
    use hubo_experiments::{Quiet, climb_map};
    let results = std::env::temp_dir().join(format!("climb-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&results);
    let ladder = |incline: f64| {
        let mut s = reference_ladder();
        s.ladder.as_mut().unwrap().incline_deg = incline;
        (format!("ladder-{incline}deg-20cm"), s)
    };
    let (a, b) = (ladder(70.0), ladder(90.0));
    // Mounting only (0 rungs): the resumption is what is tested here.
    let ran = climb_map::sweep(std::slice::from_ref(&a), &results, true, 0, 2, &Quiet).unwrap();
    assert_eq!(ran, 1);
    let dir = climb_map::folder(&results, true);
    std::fs::write(dir.join(format!("{}.json.part", b.0)), "{\"ladder\":").unwrap();
    let ran = climb_map::sweep(&[a, b], &results, true, 0, 2, &Quiet).unwrap();
    assert_eq!(ran, 1, "only the ladder without a result");
    let entries = climb_map::read(&dir).unwrap();
    assert_eq!(entries.len(), 2, "{entries:?}");
    assert!(entries.iter().all(|e| e.primitives == 3), "{entries:?}");
    let o = climb_map::outcome(&entries, &[]);
    assert!(
        o.markdown.contains("| ours, gate on (physics) | 2 |"),
        "{}",
        o.markdown
    );
    assert!(o.svg.contains("<svg"), "a picture");
    let _ = std::fs::remove_dir_all(&results);
}
