//! Trajectory files checked as hubod would (issue 6, the part that is done: `hubo traj check`).

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use hubo_tests::{Daemon, unique_instance};

fn check(inst: &str, file: &std::path::Path) -> (Option<i32>, serde_json::Value) {
    let out = hubo_tests::hubo(inst, &["traj", "check", file.to_str().unwrap(), "--json"]);
    (
        out.status.code(),
        serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr))),
    )
}

#[test]
fn traj_check_uses_the_daemons_limits_and_current_position() {
    let inst = unique_instance("traj");
    let _d = Daemon::start(&inst, &[]);
    let dir = std::env::temp_dir();
    let file = dir.join(format!("{inst}.csv"));
    // A first point 0.1 s away at RSP = -1: too fast from home ...
    std::fs::write(&file, "t,RSP\n0.1,-1.0\n1.0,-0.5\n").unwrap();
    let (code, v) = check(&inst, &file);
    assert_eq!(code, Some(1), "{v}");
    assert!(
        v["reason"]
            .as_str()
            .unwrap()
            .contains("from the current position to the first point")
            && v["line"] == 2,
        "{v}"
    );
    // ... fine once the arm is there.
    assert!(
        hubo_tests::hubo(&inst, &["pose", "RSP=-1.0", "--wait", "--timeout", "5"])
            .status
            .success()
    );
    let (code, v) = check(&inst, &file);
    assert_eq!(code, Some(0), "{v}");
    assert!(
        v["against"].as_str().unwrap().contains("hubod") && v["points"] == 2,
        "{v}"
    );
    // Each kind of invalid file is refused with its line and reason.
    for (text, line, why) in [
        ("t,RSP\n1.0,-1.0\n0.5,-1.0\n", 3, "increase strictly"),
        ("t,RSX\n1.0,0.0\n", 1, "not a joint name"),
        ("t,RSP\n1.0,nan\n", 2, "not finite"),
        ("t,RSP\n1.0,-9.0\n", 2, "outside its limits"),
        ("t,RSP\n1.0,-1.0\n1.05,1.0\n", 3, "too fast"),
    ] {
        std::fs::write(&file, text).unwrap();
        let (code, v) = check(&inst, &file);
        assert_eq!(code, Some(1), "{text}: {v}");
        assert!(
            v["line"] == line && v["reason"].as_str().unwrap().contains(why),
            "{text}: {v}"
        );
    }
    let _ = std::fs::remove_file(file);
}

fn run(inst: &str, file: &std::path::Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let mut args = vec!["traj", "run", file.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = hubo_tests::hubo(inst, &args);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const ARMS: &str = "t,RSP,LSP,REB\n1.0,-0.4,-0.3,0.0\n2.0,-0.4,-0.3,-0.8\n3.0,0.0,0.0,-0.4\n";

/// Runs ARMS on a daemon started with `args` and checks every waypoint was passed within the
/// path tolerance (from the state frames recorded meanwhile).
fn reaches_every_waypoint(args: &[&str]) {
    let inst = unique_instance("trajrun");
    let (_d, reader) = Daemon::start_with_reader(&inst, args);
    let file = std::env::temp_dir().join(format!("{inst}.csv"));
    std::fs::write(&file, ARMS).unwrap();
    let (inst2, file2) = (inst.clone(), file.clone());
    let client = std::thread::spawn(move || {
        run(
            &inst2,
            &file2,
            &[
                "--wait",
                "--json",
                "--path-tolerance",
                "0.15",
                "--goal-tolerance",
                "0.02",
            ],
        )
    });
    let frames = reader.collect(std::time::Duration::from_secs(5));
    let (code, out, err) = client.join().unwrap();
    assert_eq!(code, Some(0), "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["status"], "succeeded", "{v}");
    let slot = |n| hubo_ipc::slot_of(n).unwrap();
    let (rsp, lsp, reb) = (slot("RSP"), slot("LSP"), slot("REB"));
    let id = v["id"].as_u64().unwrap();
    let ours: Vec<_> = frames.iter().filter(|f| f.traj[0].id == id).collect();
    for (t, want) in [
        (1.0, [-0.4, -0.3, 0.0]),
        (2.0, [-0.4, -0.3, -0.8]),
        (3.0, [0.0, 0.0, -0.4]),
    ] {
        let f = ours
            .iter()
            .min_by(|a, b| {
                (a.traj[0].time_s - t)
                    .abs()
                    .total_cmp(&(b.traj[0].time_s - t).abs())
            })
            .expect("frames of the trajectory");
        assert!((f.traj[0].time_s - t).abs() < 0.05, "no frame near t = {t}");
        for (s, w) in [rsp, lsp, reb].iter().zip(want) {
            assert!(
                (f.joints[*s].position - w).abs() < 0.15,
                "t = {t}: {} at {} (waypoint {w})",
                hubo_ipc::JOINT_NAMES[*s],
                f.joints[*s].position
            );
        }
    }
    let _ = std::fs::remove_file(file);
}

#[test]
fn a_trajectory_reaches_every_waypoint_on_the_kinematic_robot() {
    reaches_every_waypoint(&[]);
}

#[test]
fn a_trajectory_reaches_every_waypoint_in_the_simulator() {
    reaches_every_waypoint(&["--backend", "sim"]);
}

#[test]
fn estop_during_a_trajectory_aborts_it_naming_the_joint_and_invalid_files_move_nothing() {
    let inst = unique_instance("trajabort");
    let (_d, reader) = Daemon::start_with_reader(&inst, &[]);
    let file = std::env::temp_dir().join(format!("{inst}.csv"));
    std::fs::write(&file, ARMS).unwrap();
    let inst2 = inst.clone();
    let file2 = file.clone();
    let waiter = std::thread::spawn(move || run(&inst2, &file2, &["--wait", "--json"]));
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(hubo_tests::hubo(&inst, &["cmd", "estop"]).status.success());
    let (code, out, err) = waiter.join().unwrap();
    assert_eq!(code, Some(1), "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["status"], "aborted", "{v}");
    let joint = v["error_joint"].as_str().unwrap();
    assert!(
        ["RSP", "LSP", "REB"].contains(&joint) && v["error_rad"].as_f64().unwrap() > 0.2,
        "{v}"
    );
    // While the e-stop holds, a new trajectory is refused up front (not accepted, then aborted).
    let (code, out, err) = run(&inst, &file, &["--wait"]);
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(err.contains("in e-stop"), "{err}");
    assert!(
        hubo_tests::hubo(&inst, &["cmd", "release"])
            .status
            .success()
    );
    // Invalid files: refused (by the file check or by hubod), and nothing moves.
    let before = reader.next(std::time::Duration::from_secs(2)).unwrap();
    for (text, why) in [
        ("t,RSP\n1.0,-0.2\n0.5,-0.1\n", "increase strictly"),
        ("t,RSX\n1.0,0.0\n", "not a joint name"),
        ("t,RSP\n1.0,nan\n", "not finite"),
        ("t,RSP\n1.0,-9.0\n", "outside its limits"),
        ("t,RSP\n0.05,-1.5\n", "too fast"),
    ] {
        std::fs::write(&file, text).unwrap();
        let (code, out, err) = run(&inst, &file, &[]);
        assert_eq!(code, Some(1), "{text}: {out}{err}");
        assert!(err.contains(why), "{text}: {err}");
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let after = reader.next(std::time::Duration::from_secs(2)).unwrap();
    for s in 0..hubo_ipc::NUM_SLOTS {
        assert!(
            (after.joints[s].position - before.joints[s].position).abs() < 1e-9,
            "{} moved",
            hubo_ipc::JOINT_NAMES[s]
        );
    }
    // Cancel holds where it is.
    std::fs::write(&file, ARMS).unwrap();
    assert_eq!(run(&inst, &file, &[]).0, Some(0));
    std::thread::sleep(std::time::Duration::from_millis(500));
    let out = hubo_tests::hubo(&inst, &["traj", "cancel"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // The loop takes the cancel at its next cycle.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while reader.next(std::time::Duration::from_secs(2)).unwrap().traj[0].status
        != hubo_ipc::wire::traj_status::CANCELLED
    {
        assert!(std::time::Instant::now() < deadline, "not cancelled");
    }
    let _ = std::fs::remove_file(file);
}

#[test]
fn a_walk_on_the_kinematic_robot_puts_the_feet_on_the_planned_footholds() {
    use hubo_model::walk::{WalkParams, plan};
    let inst = unique_instance("walk");
    let (_d, reader) = Daemon::start_with_reader(&inst, &[]);
    let params = WalkParams {
        steps: 3,
        ..WalkParams::default()
    };
    let w = plan(&params).unwrap();
    let inst2 = inst.clone();
    let client = std::thread::spawn(move || {
        let out = hubo_tests::hubo(
            &inst2,
            &["traj", "walk", "--steps", "3", "--wait", "--json"],
        );
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned()
                + &String::from_utf8_lossy(&out.stderr),
        )
    });
    let frames = reader.collect(std::time::Duration::from_secs_f64(
        w.trajectory.duration() + 1.5,
    ));
    let (code, text) = client.join().unwrap();
    assert_eq!(code, Some(0), "{text}");
    let robot = hubo_model::Robot::drchubo();
    let sole = |q: &[f64; hubo_ipc::NUM_SLOTS], right: bool| {
        let poses = robot.forward_kinematics(q, &nalgebra::Isometry3::identity());
        poses[robot
            .link(if right { "r_foot_pad" } else { "l_foot_pad" })
            .unwrap()]
            * nalgebra::Point3::new(0.0, 0.0, -0.005)
    };
    // Just after each landing, the landed foot is where the plan put it, relative to the hip.
    for s in &w.steps {
        let t = params.crouch_s + s.land_s + 0.05;
        let f = frames
            .iter()
            .filter(|f| f.traj[0].status == hubo_ipc::wire::traj_status::RUNNING)
            .min_by(|a, b| {
                (a.traj[0].time_s - t)
                    .abs()
                    .total_cmp(&(b.traj[0].time_s - t).abs())
            })
            .expect("frames");
        assert!((f.traj[0].time_s - t).abs() < 0.05, "no frame near t = {t}");
        let q: [f64; hubo_ipc::NUM_SLOTS] = std::array::from_fn(|k| f.joints[k].position);
        let i = ((f.traj[0].time_s - params.crouch_s) / w.grid_dt).round() as usize;
        let (hip, foot) = (w.hip[i], w.feet[i][usize::from(!s.right)]);
        let got = sole(&q, s.right);
        let want = (s.x - hip.0, s.y - hip.1, -params.hip_height);
        let err =
            ((got.x - want.0).powi(2) + (got.y - want.1).powi(2) + (got.z - want.2).powi(2)).sqrt();
        assert!(
            err < 0.01 && foot.2 == 0.0,
            "step to x = {}: sole at {got:?}, planned {want:?} ({err:.4} m off)",
            s.x
        );
    }
}

#[test]
fn trajectories_on_disjoint_joints_run_together_and_a_shared_joint_replaces() {
    use hubo_ipc::wire::traj_status as st;
    let inst = unique_instance("trajmany");
    let (_d, reader) = Daemon::start_with_reader(&inst, &[]);
    let dir = std::env::temp_dir();
    let (arms, legs, elbow) = (
        dir.join(format!("{inst}-a.csv")),
        dir.join(format!("{inst}-l.csv")),
        dir.join(format!("{inst}-e.csv")),
    );
    std::fs::write(&arms, "t,RSP,LSP\n2.0,-0.4,-0.4\n").unwrap();
    std::fs::write(&legs, "t,RKN,LKN\n2.0,0.3,0.3\n").unwrap();
    std::fs::write(&elbow, "t,LSP,LEB\n2.0,-0.2,-0.5\n").unwrap();
    assert_eq!(run(&inst, &arms, &[]).0, Some(0));
    assert_eq!(run(&inst, &legs, &[]).0, Some(0));
    std::thread::sleep(std::time::Duration::from_millis(300));
    let f = reader.next(std::time::Duration::from_secs(2)).unwrap();
    assert_eq!(
        f.traj.iter().filter(|t| t.status == st::RUNNING).count(),
        2,
        "{:?}",
        f.traj
    );
    // LSP is the arms' too: the arm trajectory is replaced, the legs' keeps running.
    assert_eq!(run(&inst, &elbow, &[]).0, Some(0));
    std::thread::sleep(std::time::Duration::from_millis(300));
    let f = reader.next(std::time::Duration::from_secs(2)).unwrap();
    let statuses: Vec<u32> = f
        .traj
        .iter()
        .filter(|t| t.id != 0)
        .map(|t| t.status)
        .collect();
    assert_eq!(
        (
            statuses.iter().filter(|s| **s == st::RUNNING).count(),
            statuses.iter().filter(|s| **s == st::REPLACED).count()
        ),
        (2, 1),
        "{:?}",
        f.traj
    );
    std::thread::sleep(std::time::Duration::from_secs(2));
    let f = reader.next(std::time::Duration::from_secs(2)).unwrap();
    let knee = f.joints[hubo_ipc::slot_of("RKN").unwrap()].position;
    assert!(
        (knee - 0.3).abs() < 0.02,
        "the legs' trajectory ran to its end: RKN {knee}"
    );
    for p in [arms, legs, elbow] {
        let _ = std::fs::remove_file(p);
    }
}
