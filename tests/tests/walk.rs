//! `hubo walk` against a real hubod (the kinematic robot: the walker's interface in the loop —
//! start, progress, stop, refusals, e-stop — not physics, which the simulator's tests judge).

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use std::time::Duration;

use hubo_ipc::slot_of;
use hubo_ipc::wire::{controller_status, daemon_flags};
use hubo_tests::{Daemon, Reader, assert_commands_unchanged, hubo, output_text, unique_instance};

fn text(out: &std::process::Output) -> String {
    output_text(out)
}

#[test]
fn a_walk_runs_in_the_loop_to_its_end_and_reports_its_steps() {
    let inst = unique_instance("walk");
    let _d = Daemon::start(&inst, &[]);
    let out = hubo(
        &inst,
        &[
            "walk", "--steps", "4", "--length", "0.1", "--period", "0.6", "--json",
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["landed"], 4, "{v}");
    // Four steps, the last closing up: the COM moves three step lengths (the pelvis a little
    // less or more, where the arms and legs put the COM).
    let d = v["distance_m"].as_f64().unwrap();
    assert!((0.25..=0.35).contains(&d), "{v}");
    // The legs stand bent at the end, and the controller's time is in every frame.
    let r = Reader::connect(&inst).unwrap();
    let f = r.next(Duration::from_secs(2)).unwrap();
    assert_eq!(f.controller.status, controller_status::DONE);
    let knee = f.joints[slot_of("RKN").unwrap()].command;
    assert!(knee > 0.2, "knee {knee}");
    // `hubo read` shows the walk; its JSON too.
    let out = hubo(&inst, &["read"]);
    assert!(
        text(&out).contains("walk  done  step 4/4"),
        "{}",
        text(&out)
    );
    let out = hubo(&inst, &["read", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["controller"]["status"], "done", "{v}");
    assert!(v["timing"]["control_ns"].is_u64(), "{v}");
}

#[test]
fn bad_walks_are_refused_by_name_and_move_nothing() {
    let inst = unique_instance("walkbad");
    let _d = Daemon::start(&inst, &[]);
    let r = Reader::connect(&inst).unwrap();
    let before = r.next(Duration::from_secs(2)).unwrap();
    for (args, says) in [
        (
            &["--length", "0.5"][..],
            "length = 0.5: must be -0.2 to 0.35 m",
        ),
        (&["--length", "NaN"][..], "length = NaN"),
        (&["--period", "0.1"][..], "period = 0.1: must be 0.4-3 s"),
        (&["--turn", "45"][..], "turn = 0.78"),
        (&["--steps", "0"][..], "steps = 0"),
    ] {
        let mut a = vec!["walk"];
        a.extend_from_slice(args);
        let out = hubo(&inst, &a);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {}", text(&out));
        assert!(text(&out).contains(says), "{args:?}: {}", text(&out));
    }
    let after = r.next(Duration::from_secs(2)).unwrap();
    assert_eq!(
        after.controller.run, before.controller.run,
        "nothing started"
    );
    assert_commands_unchanged(&before, &after);
}

#[test]
fn stop_ends_a_walk_early_on_both_feet_and_estop_aborts_one() {
    let inst = unique_instance("walkstop");
    let _d = Daemon::start(&inst, &[]);
    let out = hubo(
        &inst,
        &["walk", "--steps", "40", "--period", "0.5", "--no-wait"],
    );
    assert!(out.status.success(), "{}", text(&out));
    std::thread::sleep(Duration::from_secs(4));
    let out = hubo(&inst, &["walk", "stop"]);
    assert!(text(&out).contains("stopping"), "{}", text(&out));
    let r = Reader::connect(&inst).unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let f = loop {
        let f = r.next(Duration::from_secs(2)).unwrap();
        if f.controller.status != controller_status::RUNNING {
            break f;
        }
        assert!(std::time::Instant::now() < deadline, "the walk never ended");
    };
    assert_eq!(f.controller.status, controller_status::DONE);
    assert!(
        f.controller.steps < 40 && f.controller.landed == f.controller.steps,
        "{:?}",
        f.controller
    );

    // A walk in progress, then e-stop: the walker gives up, the joints hold, no walk starts.
    let out = hubo(
        &inst,
        &["walk", "--steps", "40", "--period", "0.5", "--no-wait"],
    );
    assert!(out.status.success(), "{}", text(&out));
    std::thread::sleep(Duration::from_secs(3));
    assert!(hubo(&inst, &["cmd", "estop"]).status.success());
    std::thread::sleep(Duration::from_millis(300));
    let f = r.next(Duration::from_secs(2)).unwrap();
    assert_eq!(f.controller.status, controller_status::FAILED);
    assert_eq!(
        f.controller.failure(),
        "aborted (e-stop)",
        "{:?}",
        f.controller
    );
    assert!(f.daemon_flags & daemon_flags::ESTOP != 0);
    let held = f.joints[slot_of("RHP").unwrap()].command;
    std::thread::sleep(Duration::from_millis(500));
    let g = r.next(Duration::from_secs(2)).unwrap();
    assert_eq!(g.joints[slot_of("RHP").unwrap()].command, held);
    let out = hubo(&inst, &["walk"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).contains("e-stop"), "{}", text(&out));
}

/// Through hubod and the simulator in lock-step, as a user would: `hubo walk` and `hubo walk
/// --stairs up` end standing, about where planned (the simulator's true pelvis, from `--json`).
#[test]
fn through_hubod_the_simulated_robot_walks_and_climbs_where_planned() {
    let scenes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-backend/scenes");
    let json = |out: &std::process::Output| -> serde_json::Value {
        assert!(out.status.success(), "{}", text(out));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    // Flat: 6 steps of 0.1 m.
    let inst = unique_instance("simwalk");
    let d = Daemon::start(&inst, &["--backend", "sim", "--clock", "lockstep"]);
    let v = json(&hubo(
        &inst,
        &["walk", "--steps", "6", "--length", "0.1", "--json"],
    ));
    drop(d);
    assert_eq!(v["status"], "done", "{v}");
    let planned = v["distance_m"].as_f64().unwrap();
    let travel = &v["sim"]["travel_m"];
    let (x, y) = (travel[0].as_f64().unwrap(), travel[1].as_f64().unwrap());
    assert!(
        planned > 0.4 && (x - planned).abs() <= 0.1 * planned && y.abs() <= 0.05,
        "walked ({x:.3}, {y:.3}) m of {planned:.3}: {v}"
    );
    assert!(v["sim"]["lowest_pelvis_m"].as_f64().unwrap() > 0.6, "{v}");
    // The measured ZMP follows the reference to within centimetres on average (5.6 cm measured
    // in real time); its worst is a touchdown's moment.
    let zmp = v["mean_zmp_error_m"].as_f64().unwrap();
    assert!(zmp < 0.1, "mean ZMP error {zmp} m: {v}");
    // Stairs: the rise and tread from hubod's scene; 2 treads up.
    let inst = unique_instance("simstair");
    let scene = scenes.join("stairs.toml");
    let _d = Daemon::start(
        &inst,
        &[
            "--backend",
            "sim",
            "--clock",
            "lockstep",
            "--scene",
            scene.to_str().unwrap(),
        ],
    );
    let v = json(&hubo(
        &inst,
        &["walk", "--stairs", "up", "--steps", "2", "--json"],
    ));
    assert_eq!(
        (&v["status"], &v["landed"]),
        (&"done".into(), &4.into()),
        "{v}"
    );
    // Two rises of 0.195 m above the walking height (0.8 m over the lower sole), 1 mm of start gap.
    let z = v["sim"]["pelvis_end_m"][2].as_f64().unwrap();
    assert!(
        (z - (0.8 + 2.0 * 0.195)).abs() < 0.03,
        "pelvis at {z:.3} m: {v}"
    );
}
