//! End-to-end tests of issue 2: hubod, hubo and helper processes over real iceoryx2 shared memory.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hubo_ipc::slot_of;
use hubo_ipc::wire::{Rejection, StateFrame, joint_flags};
use hubo_tests::{Daemon, Peer, Reader, bin, hubo, unique_instance};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The loop never waits on a client: the median cycle's own work (read, estimate, update, write) stays
/// under a tenth of a period. (Single cycles can still be preempted on a loaded 2-core VM; a loop
/// that blocked on a dead client would be slow every cycle.)
fn assert_work_within_period(frames: &[StateFrame]) {
    let mut work: Vec<u64> = frames
        .iter()
        .map(|f| f.timing.read_ns + f.timing.estimate_ns + f.timing.update_ns + f.timing.write_ns)
        .collect();
    work.sort_unstable();
    let median = work[work.len() / 2];
    let period = frames[0].timing.period_ns;
    assert!(
        median < period / 10,
        "median cycle work {median} ns, period {period} ns"
    );
}

#[test]
fn pose_wait_then_read_json_shows_joints_at_targets() {
    let inst = unique_instance("pose");
    let _d = Daemon::start(&inst, &[]);
    let out = hubo(
        &inst,
        &[
            "pose",
            "REP=-1.2",
            "lep=-0.8",
            "WST=0.3",
            "--wait",
            "--tolerance",
            "0.005",
            "--timeout",
            "20",
        ],
    );
    assert!(out.status.success(), "pose failed: {}", text(&out.stderr));
    let out = hubo(&inst, &["read", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("read --json is JSON");
    let joint = |name: &str| {
        v["joints"]
            .as_array()
            .unwrap()
            .iter()
            .find(|j| j["name"] == name)
            .cloned()
            .unwrap()
    };
    for (name, target) in [("REB", -1.2), ("LEB", -0.8), ("WST", 0.3)] {
        let j = joint(name);
        assert_eq!(j["goal"].as_f64().unwrap(), target, "{name}");
        let p = j["position"].as_f64().unwrap();
        assert!(
            (p - target).abs() <= 0.005,
            "{name} at {p}, target {target}"
        );
    }
    assert_eq!(v["backend"], "kinematic");
    // The kinematic backend cannot measure FT or IMU: they are marked unavailable, not faked.
    assert!(
        v["ft"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["available"] == false)
    );
    assert!(
        v["imu"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["available"] == false)
    );
}

#[test]
fn pose_errors_name_the_problem_and_move_nothing() {
    let inst = unique_instance("poseerr");
    let _d = Daemon::start(&inst, &[]);
    // A name that is no joint is a usage error (2); a value hubod's limits refuse is a refused
    // request (1), as the README's exit codes say.
    let out = hubo(&inst, &["pose", "RBE=-1.0"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("'RBE' is not a joint name (did you mean") && err.contains("REB"),
        "{err}"
    );
    let out = hubo(&inst, &["pose", "REB=-3.0"]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("REB = -3 is outside its limits [-2.66, 0.35]"),
        "{err}"
    );
    let out = hubo(&inst, &["pose", "RF4=0.1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("not driven"),
        "{}",
        text(&out.stderr)
    );
    let f = Reader::connect(&inst)
        .unwrap()
        .next(Duration::from_secs(2))
        .unwrap();
    assert_eq!(
        f.joints[slot_of("REB").unwrap()].goal,
        0.0,
        "a refused pose moved a joint"
    );
    // --wait that cannot finish in time reports the remaining error.
    let out = hubo(
        &inst,
        &[
            "pose",
            "REB=-2.5",
            "--mode",
            "direct",
            "--wait",
            "--timeout",
            "0.1",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("REB: position"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn no_daemon_gives_a_clear_message() {
    let inst = unique_instance("none");
    for args in [&["read"][..], &["pose", "REB=-1"], &["cmd", "estop"]] {
        let out = hubo(&inst, args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = text(&out.stderr);
        assert!(
            err.contains(&format!("no hubod is running on instance '{inst}'")),
            "{args:?}: {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("[W]") && !err.contains("[E]"),
            "{err}"
        );
    }
}

#[test]
fn two_clients_with_disjoint_masks_do_not_overwrite_each_other() {
    let inst = unique_instance("masks");
    let _d = Daemon::start(&inst, &[]);
    let reader = Reader::connect(&inst).unwrap();
    let mut a = Peer::stream(
        &inst,
        "REB",
        (-1.0, 0.3, 1.0),
        &["--rate", "200", "--duration", "4"],
    );
    let mut b = Peer::stream(
        &inst,
        "LEB",
        (-0.5, 0.0, 0.5),
        &["--rate", "200", "--duration", "4"],
    );
    std::thread::sleep(Duration::from_millis(700));
    let frames = reader.collect(Duration::from_secs(2));
    assert!(frames.len() > 100, "only {} frames", frames.len());
    let (reb, leb) = (slot_of("REB").unwrap(), slot_of("LEB").unwrap());
    let mut reb_goals: Vec<f64> = Vec::new();
    for f in &frames {
        assert_eq!(
            f.joints[leb].goal, -0.5,
            "client A overwrote LEB in cycle {}",
            f.header.seq
        );
        let g = f.joints[reb].goal;
        assert!(
            (-1.3 - 1e-9..=-0.7 + 1e-9).contains(&g),
            "client B overwrote REB: {g}"
        );
        reb_goals.push(g);
    }
    let spread = reb_goals.iter().cloned().fold(f64::MIN, f64::max)
        - reb_goals.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        spread > 0.2,
        "client A's stream did not come through (spread {spread})"
    );
    assert!(a.wait() && b.wait());
}

#[test]
fn killed_client_leaves_daemon_running_and_joints_holding() {
    let inst = unique_instance("kill");
    let mut d = Daemon::start(&inst, &["--ref-timeout", "0.3"]);
    let reader = Reader::connect(&inst).unwrap();
    let reb = slot_of("REB").unwrap();
    let mut peer = Peer::stream(&inst, "REB", (-1.0, 0.5, 1.0), &["--rate", "100"]);
    let before = reader.collect(Duration::from_millis(1500));
    assert!(
        before.iter().any(|f| f.joints[reb].goal != 0.0),
        "stream never arrived"
    );
    peer.0.kill().unwrap(); // SIGKILL mid-stream
    peer.0.wait().unwrap();
    let after = reader.collect(Duration::from_secs(2));
    assert!(
        d.alive(),
        "hubod died when a client was killed:\n{}",
        d.log()
    );
    assert!(
        after.len() > 100,
        "state stopped coming: {} frames in 2 s",
        after.len()
    );
    assert!(after.windows(2).all(|w| w[1].header.seq > w[0].header.seq));
    assert_work_within_period(&before);
    assert_work_within_period(&after);
    let last = after.last().unwrap();
    assert!(
        last.joints[reb].flags & joint_flags::STALE_HOLD != 0,
        "stale stream not flagged"
    );
    assert_eq!(last.rejected(Rejection::StaleSource), 1);
    // Once held, the command does not move.
    let held: Vec<f64> = after
        .iter()
        .filter(|f| f.joints[reb].flags & joint_flags::STALE_HOLD != 0)
        .map(|f| f.joints[reb].command)
        .collect();
    assert!(held.len() > 50);
    assert!(held.iter().all(|c| *c == held[0]), "held command moved");
    let j = &last.joints[reb];
    assert!(j.lower <= held[0] && held[0] <= j.upper);
}

/// Every active joint's command and goal in `frames` is finite and inside its limits, and between
/// consecutive frames no command moved faster than the joint's velocity limit. Returns how many
/// joint steps it checked.
fn check_commands_safe(frames: &[StateFrame]) -> usize {
    let mut checked = 0;
    for w in frames.windows(2) {
        for (slot, (j0, j1)) in w[0].joints.iter().zip(w[1].joints.iter()).enumerate() {
            if j1.flags & joint_flags::ACTIVE == 0 {
                continue;
            }
            assert!(
                j1.command.is_finite() && j1.lower <= j1.command && j1.command <= j1.upper,
                "slot {slot}: command {} outside limits",
                j1.command
            );
            assert!(
                j1.goal.is_finite() && j1.lower <= j1.goal && j1.goal <= j1.upper,
                "slot {slot}: goal {}",
                j1.goal
            );
            if w[1].header.seq == w[0].header.seq + 1 {
                // hubod slew-limits over at most two periods of robot time.
                let dt = ((w[1].robot_time_ns - w[0].robot_time_ns).min(2 * w[1].timing.period_ns))
                    as f64
                    * 1e-9;
                let jump = (j1.command - j0.command).abs();
                assert!(
                    jump <= j1.max_velocity * dt + 1e-9,
                    "slot {slot} jumped {jump} rad in {dt} s"
                );
                checked += 1;
            }
        }
    }
    checked
}

#[test]
fn rogue_publisher_never_moves_a_joint_unsafely_and_every_refusal_is_counted() {
    let inst = unique_instance("rogue");
    let _d = Daemon::start(&inst, &[]);
    let reader = Reader::connect(&inst).unwrap();
    let mut rogue = Peer::start(&["--instance", &inst, "rogue", "--duration", "3"]);
    let frames = reader.collect(Duration::from_millis(3300));
    assert!(rogue.wait(), "rogue peer failed");
    assert!(frames.len() > 150, "{} frames", frames.len());
    let checked = check_commands_safe(&frames);
    assert!(
        checked > 1000,
        "too few consecutive frames checked: {checked}"
    );
    let last = frames.last().unwrap();
    let reb = slot_of("REB").unwrap();
    assert!(
        frames
            .iter()
            .any(|f| f.joints[reb].flags & joint_flags::SLEW_LIMITED != 0),
        "valid jumps were not slew-limited"
    );
    for why in [
        Rejection::NotANumber,
        Rejection::Infinite,
        Rejection::OutsideLimits,
        Rejection::BadSlot,
        Rejection::BadMode,
        Rejection::InactiveJoint,
        Rejection::BadKind,
        Rejection::WrongVersion,
    ] {
        assert!(
            last.rejected(why) > 0,
            "{} not counted: {:?}",
            why.name(),
            last.rejections
        );
    }
    // The JSON output names the counters.
    let out = hubo(&inst, &["read", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["rejections"]["not_a_number"].as_u64().unwrap() > 0);
}

#[test]
fn restarted_after_sigkill_daemon_starts_cleanly_and_watch_reconnects() {
    let inst = unique_instance("restart");
    let mut d1 = Daemon::start(&inst, &[]);
    let mut watch = Command::new(bin("hubo"))
        .args([
            "--instance",
            &inst,
            "read",
            "--watch",
            "--json",
            "--interval",
            "0.05",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (tx, rx) = mpsc::channel::<u64>();
    let stdout = watch.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line)
                && tx.send(v["seq"].as_u64().unwrap_or(0)).is_err()
            {
                break;
            }
        }
    });
    // Let the first daemon run a while so its sequence numbers are well above a fresh start's.
    let mut last_seq = 0;
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(3) {
        if let Ok(s) = rx.recv_timeout(Duration::from_secs(5)) {
            last_seq = s;
        }
    }
    assert!(
        last_seq > 150,
        "watch did not show the first daemon (last seq {last_seq})"
    );
    d1.kill9();
    let mut d2 = Daemon::start(&inst, &[]);
    assert!(d2.alive());
    // Frames of the new daemon start again from 1.
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut reconnected = false;
    while Instant::now() < deadline {
        if let Ok(s) = rx.recv_timeout(Duration::from_millis(200))
            && s < last_seq / 2
        {
            reconnected = true;
            break;
        }
    }
    let _ = watch.kill();
    let _ = watch.wait();
    assert!(
        reconnected,
        "hubo read --watch did not reconnect to the restarted daemon"
    );
    // The restarted daemon works: it takes a pose.
    let out = hubo(&inst, &["pose", "REB=-0.5", "--wait", "--timeout", "20"]);
    assert!(out.status.success(), "{}\n{}", text(&out.stderr), d2.log());
    assert_eq!(d2.terminate(), Some(0), "clean stop failed:\n{}", d2.log());
}

#[test]
fn sigterm_stops_cleanly_and_marks_the_last_frame() {
    let inst = unique_instance("term");
    let mut d = Daemon::start(&inst, &[]);
    let reader = Reader::connect(&inst).unwrap();
    assert_eq!(d.terminate(), Some(0), "{}", d.log());
    let mut saw_stopping = false;
    while let Some(f) = reader.next(Duration::from_millis(300)) {
        if f.daemon_flags & hubo_ipc::wire::daemon_flags::STOPPING != 0 {
            saw_stopping = true;
            break;
        }
    }
    assert!(saw_stopping, "last frame was not marked STOPPING");
    // Once the last reader lets go, the shared memory is gone: the services no longer exist.
    drop(reader);
    let out = hubo(&inst, &["read"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("does not exist"),
        "shared memory was not released: {err}"
    );
}

#[test]
fn estop_holds_and_refuses_until_release() {
    let inst = unique_instance("estop");
    let _d = Daemon::start(&inst, &[]);
    let reb = slot_of("REB").unwrap();
    assert!(hubo(&inst, &["pose", "REB=-2.0"]).status.success());
    std::thread::sleep(Duration::from_millis(300));
    let out = hubo(&inst, &["cmd", "estop"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("e-stop engaged"));
    let reader = Reader::connect(&inst).unwrap();
    let frames = reader.collect(Duration::from_millis(500));
    let held = frames.last().unwrap().joints[reb].command;
    assert!(held < -0.1 && held > -2.0, "{held}");
    assert!(frames.last().unwrap().joints[reb].flags & joint_flags::ESTOP_HOLD != 0);
    // Refused during e-stop: exit 1 (the request was refused), with and without --wait.
    let out = hubo(&inst, &["pose", "REB=0.0"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("e-stop"),
        "{}",
        text(&out.stderr)
    );
    let out = hubo(&inst, &["pose", "REB=-0.2", "--wait"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let out = hubo(&inst, &["demo", "--hold", "0.2"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("e-stop"),
        "{}",
        text(&out.stderr)
    );
    assert!(
        text(&out.stderr).contains("e-stop"),
        "{}",
        text(&out.stderr)
    );
    let frames = reader.collect(Duration::from_millis(300));
    assert!(
        frames.iter().all(|f| f.joints[reb].command == held),
        "joint moved during e-stop"
    );
    assert!(frames.last().unwrap().rejected(Rejection::EStopActive) > 0);
    assert!(hubo(&inst, &["cmd", "release"]).status.success());
    let out = hubo(&inst, &["pose", "REB=0.0", "--wait", "--timeout", "20"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn config_errors_name_the_key() {
    let dir = std::env::temp_dir().join(format!("hubo-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (body, key) in [
        ("perod_s = 0.01\n", "perod_s"),
        ("period_s = \"fast\"\n", "period_s"),
        ("period_s = -0.01\n", "period_s"),
        ("[safety]\nref_timeout = 1\n", "ref_timeout"),
        (
            "[can.gains.RKX]\nkp = 1\nki = 1\nkd = 1\n",
            "can.gains = 'RKX'",
        ),
        ("[can.gains.RKN]\nkp = 70000\nki = 1\nkd = 1\n", "kp"),
    ] {
        let path = dir.join("hubod.toml");
        std::fs::write(&path, body).unwrap();
        let out = Command::new(bin("hubod"))
            .args(["--no-rt", "--instance", &unique_instance("cfg"), "--config"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{body}");
        let err = text(&out.stderr);
        assert!(err.contains(key), "{body}: {err}");
    }
    // A malformed joint table is refused with its line and field.
    let limits = dir.join("limits.toml");
    std::fs::write(&limits, "variant = \"x\"\n\n[[joint]]\nname = \"REB\"\npart = \"elbow\"\nlower = 0.5\nupper = -0.5\nvelocity = 1.0\ntorque = 1.0\n").unwrap();
    let out = Command::new(bin("hubod"))
        .args(["--no-rt", "--instance", &unique_instance("lim"), "--limits"])
        .arg(&limits)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("limits.toml:3: joint 'REB', field 'upper'"),
        "{err}"
    );
    // A CAN table of a robot with no shipped joint table needs its limits: refused before any bus
    // is opened, naming the variant. A wrong dir names its line.
    let plus = include_str!("../../drivers/data/huboplus-can.toml");
    for (text_of, want) in [
        (
            plus.replace("variant = \"huboplus\"", "variant = \"hubo4\""),
            "is for variant 'hubo4', which has no shipped joint table".to_string(),
        ),
        (
            plus.replacen("\ndir = 1", "\ndir = 2", 1),
            "field 'dir': 2 must be 1 or -1".to_string(),
        ),
    ] {
        let can = dir.join("robot-can.toml");
        std::fs::write(&can, text_of).unwrap();
        let out = Command::new(bin("hubod"))
            .args(["--no-rt", "--instance", &unique_instance("cantab")])
            .args(["--backend", "can", "--table"])
            .arg(&can)
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = text(&out.stderr);
        assert!(err.contains(&want), "{err}");
    }
    let out = Command::new(bin("hubod"))
        .args(["--no-rt", "--period", "-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("period_s = -1: must be between"),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn client_of_another_wire_version_is_refused_clearly() {
    use iceoryx2::prelude::*;
    use iceoryx2::service::attribute::AttributeVerifier;
    let inst = unique_instance("ver");
    // A "daemon" of another wire version: same service, version attribute 999.
    hubo_ipc::access::prepare_dir(&hubo_ipc::access::ipc_dir()).unwrap();
    let instance = hubo_ipc::Instance::new(&inst).unwrap();
    let dir = hubo_ipc::access::prepare_instance_dir(&instance).unwrap();
    let config = hubo_ipc::channels::node_config(&dir).unwrap();
    let node = NodeBuilder::new()
        .config(&config)
        .create::<hubo_ipc::channels::Transport>()
        .unwrap();
    let verifier = AttributeVerifier::new()
        .require(
            &"hubo.wire_version".try_into().unwrap(),
            &"999".try_into().unwrap(),
        )
        .unwrap();
    let _svc = node
        .service_builder(&format!("{inst}/state").as_str().try_into().unwrap())
        .publish_subscribe::<StateFrame>()
        .open_or_create_with_attributes(&verifier)
        .unwrap();
    let out = hubo(&inst, &["read"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("speaks another wire format") && err.contains("rebuild"),
        "{err}"
    );
}

#[test]
fn board_commands_are_refused_by_a_backend_without_boards() {
    let inst = unique_instance("nobrd");
    let _d = Daemon::start(&inst, &[]);
    let out = hubo(&inst, &["cmd", "home", "all"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    assert!(
        text(&out.stdout).contains("no boards"),
        "{}",
        text(&out.stdout)
    );
    // Nor can the kinematic robot be pushed; a push that is not a number is refused by name.
    let out = hubo(&inst, &["cmd", "push", "--x", "10"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    assert!(
        text(&out.stdout).contains("only the simulated robot can be pushed"),
        "{}",
        text(&out.stdout)
    );
    let out = hubo(&inst, &["cmd", "push", "--z", "NaN"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    assert!(
        text(&out.stdout).contains("push.z = NaN"),
        "{}",
        text(&out.stdout)
    );
    // Board parameters exist on the can backend only; a write is not even sent.
    for args in [
        &["board", "params"][..],
        &[
            "board",
            "set-limits",
            "LSP",
            "--lower",
            "-1",
            "--upper",
            "1",
            "--write",
            "--yes",
        ],
    ] {
        let out = hubo(&inst, args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            text(&out.stderr).contains(
                "runs the kinematic backend: board parameters exist only on the can backend"
            ),
            "{args:?}: {}",
            text(&out.stderr)
        );
    }
    let out = hubo(
        &inst,
        &["board", "set-limits", "LSP", "--lower", "-1", "--yes"],
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "--yes without --write, no --upper"
    );
}

#[test]
fn a_command_the_stalled_loop_cannot_answer_is_refused_after_command_timeout_s() {
    let inst = unique_instance("cmdstall");
    let config = std::env::temp_dir().join(format!("{inst}.toml"));
    std::fs::write(&config, "command_timeout_s = 0.3\n").unwrap();
    // The test-only fault switch: the loop stops after 100 cycles (1 s); the command relay runs on.
    let mut child = Command::new(bin("hubod"))
        .args(["--instance", &inst, "--config", config.to_str().unwrap()])
        .env("HUBOD_TEST_STALL_AFTER_CYCLES", "100")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let reader = loop {
        if let Ok(r) = Reader::connect(&inst) {
            break r;
        }
        assert!(Instant::now() < deadline, "hubod did not start");
        std::thread::sleep(Duration::from_millis(50));
    };
    // Wait until the frames stop: the loop has stalled.
    while reader.next(Duration::from_millis(500)).is_some() {
        assert!(Instant::now() < deadline, "the loop did not stall");
    }
    let out = hubo(&inst, &["cmd", "--timeout", "5", "estop"]);
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_file(&config);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(
        text(&out.stdout).contains("did not answer within 0.3 s (command_timeout_s)"),
        "{}",
        text(&out.stdout)
    );
    // The out-of-band path was tried too: hubod has the request, its loop has not taken it.
    assert!(
        text(&out.stdout).contains("e-stop requested, not engaged")
            && text(&out.stdout).contains("loop has not run since cycle"),
        "{}",
        text(&out.stdout)
    );
}

/// Overwrites every file under `dir` with 0xA5 bytes (its whole length); returns how many.
fn scribble(dir: &std::path::Path) -> usize {
    let mut n = 0;
    for e in std::fs::read_dir(dir)
        .expect("the instance directory")
        .flatten()
    {
        let path = e.path();
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            n += scribble(&path);
        } else if let Ok(len) = std::fs::metadata(&path).map(|m| m.len())
            && std::fs::write(&path, vec![0xA5u8; len.max(1) as usize]).is_ok()
        {
            n += 1;
        }
    }
    n
}

#[test]
fn hubod_starts_again_on_a_scribbled_instance_once_no_live_process_is_in_it() {
    let inst = unique_instance("brick");
    let mut d = Daemon::start(&inst, &[]);
    // An idle client that holds its slots, sending nothing.
    let holder = Peer::start(&["--instance", &inst, "hold", "--duration", "60"]);
    let dir = hubo_ipc::access::instance_dir(&hubo_ipc::Instance::new(&inst).unwrap());
    let deadline = Instant::now() + Duration::from_secs(10);
    while !text(&hubo(&inst, &["read", "--json"]).stdout).contains("\"seq\"") {
        assert!(Instant::now() < deadline, "hubod did not serve");
    }
    std::thread::sleep(Duration::from_millis(300)); // the holder's node is made
    d.kill9();
    let files = scribble(&dir);
    assert!(
        files > 10,
        "only {files} files to scribble in {}",
        dir.display()
    );

    // A live process is still in the instance: hubod keeps its files, says who, and exits.
    let mut second = Command::new(bin("hubod"))
        .args(["--instance", &inst])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while second.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = second.kill();
            panic!("hubod ran on scribbled channels");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = second.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(&format!("is in use by pid {}", holder.0.id())),
        "{err}"
    );

    // The holder dies (SIGKILL: it cleans nothing up). Now hubod removes what is left and runs.
    drop(holder);
    let d = Daemon::start(&inst, &[]);
    let log = d.log();
    assert!(
        log.contains("shared-memory file(s) that dead processes left"),
        "{log}"
    );
    let out = hubo(&inst, &["read", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn floods_of_random_frames_and_garbage_commands_move_nothing_unsafely_and_estop_still_answers() {
    let inst = unique_instance("flood");
    let (d, reader) = Daemon::start_with_reader(&inst, &[]);
    // Four processes send random reference frames as fast as they can, four send random
    // commands as fast as hubod answers them.
    let mut peers: Vec<Peer> = (1..=4)
        .flat_map(|seed| {
            let seed = seed.to_string();
            [
                Peer::start(&[
                    "--instance",
                    &inst,
                    "random",
                    "--duration",
                    "4",
                    "--seed",
                    &seed,
                ]),
                Peer::start(&[
                    "--instance",
                    &inst,
                    "garbage",
                    "--duration",
                    "4",
                    "--seed",
                    &seed,
                ]),
            ]
        })
        .collect();
    let first = reader.collect(Duration::from_millis(1500));
    // E-stop through the flood: hubod answers it through the channel, and it holds.
    let out = hubo(&inst, &["cmd", "estop"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).starts_with("e-stop engaged"),
        "{}",
        text(&out.stdout)
    );
    let rest = reader.collect(Duration::from_millis(2000));
    for p in &mut peers {
        assert!(p.wait(), "a flooding peer failed");
    }
    let frames: Vec<StateFrame> = first.into_iter().chain(rest).collect();
    let checked = check_commands_safe(&frames);
    assert!(
        checked > 1000,
        "too few consecutive frames checked: {checked}"
    );
    let last = frames.last().unwrap();
    assert!(
        last.daemon_flags & hubo_ipc::wire::daemon_flags::ESTOP != 0,
        "e-stop did not hold"
    );
    for why in [
        Rejection::NotANumber,
        Rejection::Infinite,
        Rejection::BadSlot,
        Rejection::BadMode,
        Rejection::BadKind,
        Rejection::WrongVersion,
        Rejection::BadCommand,
    ] {
        assert!(last.rejections[why as usize] > 0, "{why:?} never counted");
    }
    drop(d);
}
