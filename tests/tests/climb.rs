//! `hubo climb` against a real hubod on the simulator: the robot standing before the thesis's
//! reference ladder (a scene of `hubo ladder grid`) mounts it and climbs a rung, the references
//! streamed from `hubo climb`, every limb's leaving gated; and what it refuses.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use std::time::Duration;

use hubo_tests::{Daemon, Reader, assert_commands_unchanged, hubo, output_text, unique_instance};

fn text(out: &std::process::Output) -> String {
    output_text(out)
}

/// The grid's 70°, 20 cm ladder, written by `hubo ladder grid` into a fresh directory.
fn reference_scene(dir: &str) -> std::path::PathBuf {
    let out_dir = std::env::temp_dir().join(dir);
    let _ = std::fs::remove_dir_all(&out_dir);
    let out = hubo(
        "unused",
        &[
            "ladder",
            "grid",
            "--out",
            out_dir.to_str().unwrap(),
            "--inclines",
            "70:70:1",
            "--spacings",
            "0.2:0.2:0.01",
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    out_dir.join("ladder-70deg-20cm.toml")
}

#[test]
fn through_hubod_the_simulated_robot_mounts_the_ladder_and_climbs_a_rung() {
    let scene = reference_scene(&unique_instance("climbscene"));
    let inst = unique_instance("climb");
    let _d = Daemon::start(
        &inst,
        &["--backend", "sim", "--scene", scene.to_str().unwrap()],
    );
    let r = Reader::connect(&inst).unwrap();
    let before = r.next(Duration::from_secs(2)).unwrap();
    let out = hubo(&inst, &["climb", "--rungs", "1", "--json"]);
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&out)));
    // In real time the climb is played at the pace the client keeps: on a loaded machine the
    // physics differs a little from run to run, and the watch may stop a climb and hold (it did
    // once in CI: a foot's contact lost for 0.3 s during moveLHand). The lock-step tests
    // (experiments/tests/climb.rs) judge the climb itself; here: hubo climb through hubod mounts
    // the ladder, every change gated, and ends climbed or holding — never fallen.
    let completed = v["completed"].as_u64().unwrap();
    assert!(completed >= 3, "not even mounted: {v}");
    match v["status"].as_str() {
        Some("done") => assert!(out.status.success() && completed == 7, "{v}"),
        Some("stopped") => assert_eq!(out.status.code(), Some(1), "{v}"),
        _ => panic!("{v}"),
    }
    assert_eq!(v["primitives"].as_u64(), Some(7), "{v}");
    // Every limb that left a hold was let go by the gate with its s* in the margin; a refusal
    // can only be the last verdict, and then the climb stopped there.
    let gates: Vec<&serde_json::Value> = v["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["what"] == "gate")
        .collect();
    assert!(gates.len() >= 2, "{v}");
    for (k, g) in gates.iter().enumerate() {
        if g["verdict"] == "go" {
            let s = g["s_star"].as_f64().unwrap();
            assert!(s > 0.0 && s <= 0.8, "{g}");
        } else {
            assert!(k + 1 == gates.len(), "{v}");
            let why = v["reason"].as_str().unwrap();
            assert!(why.starts_with("the gate refused"), "{v}");
        }
    }
    // The robot is on the ladder (mounting alone crouches onto the first rung: a full climb
    // raises the pelvis by a rung), and it stays there.
    let after = r.next(Duration::from_secs(2)).unwrap();
    let rose = after.base.position[2] - before.base.position[2];
    let least = if v["status"] == "done" { 0.15 } else { -0.05 };
    assert!(rose > least, "the pelvis rose {rose:.3} m: {v}");
    std::thread::sleep(Duration::from_secs(1));
    let later = r.next(Duration::from_secs(2)).unwrap();
    assert!(
        (later.base.position[2] - after.base.position[2]).abs() < 0.02,
        "it holds: {} → {}",
        after.base.position[2],
        later.base.position[2]
    );
}

#[test]
fn climbs_that_cannot_be_are_refused_by_name_and_move_nothing() {
    // The kinematic robot has no body to climb with.
    let inst = unique_instance("climbkin");
    let _d = Daemon::start(&inst, &[]);
    let r = Reader::connect(&inst).unwrap();
    let before = r.next(Duration::from_secs(2)).unwrap();
    let out = hubo(&inst, &["climb"]);
    assert_ne!(out.status.code(), Some(0), "{}", text(&out));
    assert!(text(&out).contains("kinematic backend"), "{}", text(&out));
    for (args, says) in [
        (
            &["--margin", "1.5"][..],
            "--margin = 1.5: must be above 0 and at most 1",
        ),
        (&["--finger-torque", "NaN"][..], "--finger-torque = NaN"),
        (&["--incline", "50"][..], "ladder.incline_deg"),
    ] {
        let mut a = vec!["climb"];
        a.extend_from_slice(args);
        let out = hubo(&inst, &a);
        assert_ne!(out.status.code(), Some(0), "{args:?}: {}", text(&out));
        assert!(text(&out).contains(says), "{args:?}: {}", text(&out));
    }
    let after = r.next(Duration::from_secs(2)).unwrap();
    assert_commands_unchanged(&before, &after);
}

/// The sweep as GNU parallel runs it (`hubo climb sweep --emit parallel`), here with this machine
/// as its only host: its result lands where `hubo climb map` reads it, and a rerun resumes (the
/// joblog says it was done: nothing runs again).
#[test]
fn the_sweeps_gnu_parallel_command_runs_and_resumes_and_its_result_is_mapped() {
    let dir = std::env::temp_dir().join(unique_instance("climbpar"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let hubo_at = |args: &[&str]| {
        std::process::Command::new(hubo_tests::bin("hubo"))
            .current_dir(&dir)
            .args(args)
            .output()
            .unwrap()
    };
    let out = hubo_at(&[
        "ladder",
        "grid",
        "--out",
        "ladders",
        "--inclines",
        "70:70:1",
        "--spacings",
        "0.2:0.2:0.01",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    std::fs::write(dir.join("hosts.txt"), ":\n").unwrap();
    // Mounting only (--rungs 0): what is tested is the route through the scheduler.
    let out = hubo_at(&[
        "climb", "sweep", "--emit", "parallel", "--gate", "on", "--rungs", "0",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let script = dir.join("run.sh");
    std::fs::write(&script, &out.stdout).unwrap();
    let bin_dir = hubo_tests::bin("hubo").parent().unwrap().to_path_buf();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let run = || {
        std::process::Command::new("bash")
            .arg(&script)
            .current_dir(&dir)
            .env("PATH", &path)
            .output()
            .unwrap()
    };
    let out = run();
    assert!(out.status.success(), "{}", text(&out));
    let result = dir.join("climb-results/gate-on/ladder-70deg-20cm.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result).unwrap()).unwrap();
    assert_eq!(
        (v["completed"].as_u64(), v["climbed"].as_bool()),
        (Some(3), Some(true)),
        "{v}"
    );
    // Run again: GNU parallel's joblog has it done, so the file is not written again.
    let written = std::fs::metadata(&result).unwrap().modified().unwrap();
    let out = run();
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(
        std::fs::metadata(&result).unwrap().modified().unwrap(),
        written
    );
    let out = hubo_at(&["climb", "map"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("| ours, gate on (physics) | 1 | 1 (100.0 %)"),
        "{}",
        text(&out)
    );
    assert!(dir.join("climb-results/climb-map.svg").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
