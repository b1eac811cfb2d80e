//! The 3-D view (issue 15) in the real viewer: hubod on the simulator with the robot on a ladder,
//! `hubo viz --web`, and Rerun's web viewer in headless Chromium, looked at as a person would; and
//! 3-D recordings read back with Rerun's own dataframe API and checked against the model's FK.
//! Needs what `scripts/setup.sh` installs: .venv (rerun-sdk, playwright) and Debian's chromium.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use hubo_model::Robot;
use hubo_tests::{Daemon, unique_instance};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The checkout's venv Python (scripts/setup.sh): a missing one fails the test, naming the fix.
fn python() -> PathBuf {
    let p = root().join(".venv/bin/python");
    assert!(
        p.is_file(),
        "{} is missing: run `bash scripts/setup.sh` (it installs the viewer and the test's browser driver)",
        p.display()
    );
    p
}

fn ladder_scene() -> String {
    root()
        .join("sim-backend/scenes/ladder-on-rung.toml")
        .display()
        .to_string()
}

/// hubod on the simulator with the robot on its ladder: the daemon, its instance, the scene file.
fn on_the_ladder(tag: &str) -> (Daemon, String, String) {
    let inst = unique_instance(tag);
    let scene = ladder_scene();
    let d = Daemon::start(&inst, &["--backend", "sim", "--scene", scene.as_str()]);
    (d, inst, scene)
}

/// Where the pictures go, for a person to look at.
fn out_dir() -> PathBuf {
    let d = root().join("target/viz-test");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn free_port() -> u16 {
    std::net::TcpListener::bind(("127.0.0.1", 0))
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn stability(inst: &str) -> Killed {
    Killed(
        Command::new(hubo_tests::bin("hubo-stability"))
            .args(["--instance", inst, "--priority", "nice:10"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// Fails the test with the command's own message unless it succeeded.
fn succeeded(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs a script of tests/viewer with the venv's Python; its one JSON line.
fn script(name: &str, args: &[&str]) -> (bool, Value) {
    let out = Command::new(python())
        .arg(root().join("tests/viewer").join(name))
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v = serde_json::from_str(stdout.trim()).unwrap_or_else(|_| {
        panic!(
            "{name}: no JSON ({}):\n{stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), v)
}

/// `hubo viz --web` on `inst`, and the address it prints.
fn web_view(inst: &str) -> (Killed, String) {
    let (grpc, web) = (free_port(), free_port());
    let mut viz = Killed(
        Command::new(hubo_tests::bin("hubo"))
            .args(["--instance", inst, "viz", "--web", "--rate", "5"])
            .args(["--port", &grpc.to_string(), "--web-port", &web.to_string()])
            .env("HUBO_PYTHON", python())
            // Fewer, larger messages: a viewer rendering in software takes in only so many per
            // frame it draws; at hubo viz's 0.1 s it fell 20 s behind (BENCHMARKS.md §10). 1 s
            // unless the environment says otherwise (how the benchmark compares).
            .env(
                "RERUN_FLUSH_TICK_SECS",
                std::env::var("RERUN_FLUSH_TICK_SECS").unwrap_or_else(|_| "1".into()),
            )
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    std::io::BufReader::new(viz.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .last()
        .filter(|u| u.starts_with("http://"))
        .unwrap_or_else(|| panic!("hubo viz printed no address: {line:?}"))
        .to_owned();
    (viz, url)
}

/// The robot's pixels' box in a screenshot's report.
fn robot_box(shot: &Value) -> Vec<i64> {
    shot["box"]
        .as_array()
        .unwrap_or_else(|| panic!("the robot never showed in the viewer: {shot}"))
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect()
}

/// The window the tests look through (smaller than a person's: software rendering is slow).
const WINDOW: (i64, i64) = (1024, 640);

/// The web viewer open in headless Chromium (tests/viewer/screenshot.py), looked at stage by
/// stage with the page kept open.
struct Eye {
    script: Child,
    stages: Option<std::process::ChildStdin>,
    reports: std::io::BufReader<std::process::ChildStdout>,
}

impl Drop for Eye {
    /// The end of the stages lets the script close its browser; killed only if it does not.
    fn drop(&mut self) {
        drop(self.stages.take());
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
        while matches!(self.script.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = self.script.kill();
        let _ = self.script.wait();
    }
}

impl Eye {
    fn open(url: &str) -> Self {
        let mut script = Command::new(python())
            .arg(root().join("tests/viewer/screenshot.py"))
            .args([url, "--size", &format!("{}x{}", WINDOW.0, WINDOW.1)])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        Self {
            stages: script.stdin.take(),
            reports: std::io::BufReader::new(script.stdout.take().unwrap()),
            script,
        }
    }

    /// Waits `until` the picture shows it (with `then` run meanwhile, for "moved"), saves it as
    /// `name` in the pictures' folder; the script's report.
    fn look(&mut self, until: &str, name: &str, then: &[&str]) -> Value {
        use std::io::Write as _;
        let stage = serde_json::json!({
            "until": until,
            "out": out_dir().join(name),
            "then": then,
        });
        writeln!(self.stages.as_mut().unwrap(), "{stage}").unwrap();
        let mut line = String::new();
        self.reports.read_line(&mut line).unwrap();
        eprintln!("screenshot.py: {}", line.trim());
        serde_json::from_str(line.trim())
            .unwrap_or_else(|_| panic!("screenshot.py: no report for {stage}: {line:?}"))
    }
}

#[test]
fn the_web_viewer_shows_the_robot_on_its_ladder_and_moving_as_hubo_demo_moves_it() {
    // On its ladder, with the stability process's verdict: the robot shows, upright and tall,
    // in the 3-D view (the left three quarters of the window), and the ladder with it.
    let (mut d, inst, _) = on_the_ladder("viz");
    let s = stability(&inst);
    let (_viz, url) = web_view(&inst);
    let mut eye = Eye::open(&url);
    let shot = eye.look("shown", "ladder.png", &[]);
    let b = robot_box(&shot);
    assert_eq!(shot["found"], true, "{shot}");
    assert!(
        b[2] < WINDOW.0 * 3 / 4 && b[1] > 30,
        "the robot is outside the 3-D view: {shot}"
    );
    assert!(
        b[3] - b[1] > WINDOW.1 / 5,
        "the robot is not upright and large: {shot}"
    );
    assert!(
        shot["scene_pixels"].as_u64().unwrap() > 3000,
        "the ladder is not in the view: {shot}"
    );

    // hubod restarts on the floor, with the page still open: the view follows, and the ladder
    // goes.
    drop(s);
    d.terminate();
    let _d = Daemon::start(&inst, &["--backend", "sim"]);
    let shot = eye.look("cleared", "floor.png", &[]);
    assert_eq!(
        shot["found"], true,
        "after hubod restarted on the floor, the view did not show the robot without the ladder: {shot}"
    );

    // Where nothing holds its hands, `hubo demo` swings its arms (5 s a pose), and the view
    // follows.
    let hubo = hubo_tests::bin("hubo");
    let demo = [
        hubo.to_str().unwrap(),
        "--instance",
        &inst,
        "demo",
        "--hold",
        "5",
    ];
    let shot = eye.look("moved", "demo.png", &demo);
    robot_box(&shot);
    assert!(
        shot["found"] == true && shot["changed"].as_u64().unwrap_or(0) >= 500,
        "the robot in the viewer did not move as hubo demo moved it: {shot}"
    );
}

/// Every box of the robot as a frame of the recording has it, against the model's FK of the
/// frame's joint angles and pelvis pose.
fn check_frame(robot: &Robot, frame: &Value) {
    let mut q = [0.0; hubo_ipc::NUM_SLOTS];
    for (k, v) in frame["q"].as_array().unwrap().iter().enumerate() {
        q[k] = v.as_f64().unwrap();
    }
    let b: Vec<f64> = frame["base"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let base = Isometry3::from_parts(
        Translation3::new(b[0], b[1], b[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(b[6], b[3], b[4], b[5])),
    );
    let poses = robot.forward_kinematics(&q, &base);
    let centres = frame["box_centers"].as_array().unwrap();
    let quats = frame["box_quaternions"].as_array().unwrap();
    let mut k = 0;
    for (l, link) in robot.links.iter().enumerate() {
        for s in &link.shapes {
            if !matches!(s.kind, hubo_model::robot::ShapeKind::Cuboid(_)) {
                continue;
            }
            let want = poses[l] * s.pose;
            let c: Vec<f64> = centres[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let err = (want.translation.vector - nalgebra::Vector3::new(c[0], c[1], c[2])).norm();
            assert!(
                err < 1e-5,
                "{}: box {k} at {c:?}, the FK says {}",
                link.name,
                want.translation.vector
            );
            let r: Vec<f64> = quats[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let got = UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
            assert!(
                got.angle_to(&want.rotation) < 1e-4,
                "{}: box {k} turned {} rad from the FK",
                link.name,
                got.angle_to(&want.rotation)
            );
            k += 1;
        }
    }
    assert_eq!(k, centres.len(), "one box per cuboid of the model");
}

#[test]
fn a_3d_recording_carries_the_scene_and_every_shape_posed_by_the_models_fk() {
    let (_d, inst, scene_file) = on_the_ladder("vizrec");
    let dir = out_dir();
    let rrd = dir.join(format!("{inst}.rrd"));
    let out = Command::new(hubo_tests::bin("hubo"))
        .args([
            "--instance",
            &inst,
            "record",
            "--out",
            rrd.to_str().unwrap(),
        ])
        .args(["--duration", "3", "--rate", "20", "--json"])
        .env("HUBO_PYTHON", python())
        .output()
        .unwrap();
    succeeded(&out);
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = summary["frames"].as_u64().unwrap();
    assert!(frames >= 20, "{summary}");
    assert!(summary["mb_per_minute"].as_f64().unwrap() > 0.0);

    let (ok, back) = script("read_rrd.py", &[rrd.to_str().unwrap(), "--every", "10"]);
    assert!(ok, "{back}");
    let _ = std::fs::remove_file(&rrd);
    assert_eq!(back["posed_rows"].as_u64(), Some(frames), "{summary}");
    let scene = hubo_model::Scene::load(Path::new(&scene_file)).unwrap();
    let recorded = hubo_model::Scene::parse(back["scene_toml"].as_str().unwrap(), "rrd").unwrap();
    assert_eq!(recorded, scene, "the recording names the scene hubod ran");
    let entities: Vec<&str> = back["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for n in 0..scene.ladder.as_ref().unwrap().rungs {
        assert!(
            entities.contains(&format!("/world/scene/rung_{n}").as_str()),
            "rung {n}: {entities:?}"
        );
    }
    for e in [
        "/world/robot/boxes",
        "/world/contacts/points",
        "/world/ft/forces",
        "/robot/urdf",
    ] {
        assert!(entities.contains(&e), "{e}: {entities:?}");
    }
    let robot = Robot::drchubo();
    let sampled = back["frames"].as_array().unwrap();
    assert!(sampled.len() >= 2);
    for f in sampled {
        check_frame(&robot, f);
    }
    // On its ladder, not fallen.
    assert!(sampled.last().unwrap()["base"][2].as_f64().unwrap() > 1.0);
}

#[test]
fn an_mcap_recording_plays_back_in_3d_with_its_scene() {
    let (_d, inst, scene_file) = on_the_ladder("vizmcap");
    let dir = out_dir();
    let mcap = dir.join(format!("{inst}.mcap"));
    let rrd = dir.join(format!("{inst}-from-mcap.rrd"));
    let out = hubo_tests::hubo(
        &inst,
        &["record", "--out", mcap.to_str().unwrap(), "--duration", "1"],
    );
    succeeded(&out);
    let states = mcap::MessageStream::new(&std::fs::read(&mcap).unwrap())
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/hubo/state")
        .count();
    let out = Command::new(hubo_tests::bin("hubo"))
        .args([
            "viz",
            mcap.to_str().unwrap(),
            "--save",
            rrd.to_str().unwrap(),
        ])
        .env("HUBO_PYTHON", python())
        .output()
        .unwrap();
    succeeded(&out);
    let (ok, back) = script("read_rrd.py", &[rrd.to_str().unwrap(), "--every", "20"]);
    assert!(ok, "{back}");
    let _ = (std::fs::remove_file(&mcap), std::fs::remove_file(&rrd));
    assert_eq!(back["posed_rows"].as_u64(), Some(states as u64));
    let scene = hubo_model::Scene::load(Path::new(&scene_file)).unwrap();
    let recorded = hubo_model::Scene::parse(back["scene_toml"].as_str().unwrap(), "rrd").unwrap();
    assert_eq!(recorded, scene);
    let robot = Robot::drchubo();
    for f in back["frames"].as_array().unwrap() {
        check_frame(&robot, f);
    }
}

#[test]
fn killing_hubo_viz_leaves_no_viewer_holding_its_ports() {
    let inst = unique_instance("vizkill");
    let _d = Daemon::start(&inst, &[]);
    let (mut viz, url) = web_view(&inst);
    let port = |prefix: &str| -> u16 {
        let rest = url.split(prefix).nth(1).unwrap();
        rest[..rest
            .find(|c: char| !c.is_ascii_digit())
            .unwrap_or(rest.len())]
            .parse()
            .unwrap()
    };
    // The web viewer's port is in the address; the gRPC port in its `url=` parameter.
    let (web, grpc) = (port("127.0.0.1:"), port("127.0.0.1%3A"));
    let _ = viz.0.kill(); // SIGKILL: hubo viz cleans nothing up itself
    let _ = viz.0.wait();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    for p in [web, grpc] {
        while std::net::TcpListener::bind(("0.0.0.0", p)).is_err() {
            assert!(
                std::time::Instant::now() < deadline,
                "port {p} is still held after hubo viz was killed"
            );
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
}

#[test]
fn viz_refuses_bad_input_before_starting_anything() {
    let inst = unique_instance("vizbad");
    for (args, field) in [
        (&["viz", "--rate", "0"][..], "--rate 0"),
        (&["viz", "--rate", "NaN"][..], "--rate NaN"),
        (&["viz", "--duration", "-1"][..], "--duration -1"),
        (&["viz", "/nonexistent.mcap"][..], "/nonexistent.mcap"),
        (&["record", "--out", "x.txt"][..], "--out x.txt"),
        (
            &["record", "--out", "x.mcap", "--rate", "10"][..],
            "--rate 10",
        ),
    ] {
        let out = hubo_tests::hubo(&inst, args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?}: {err}");
    }
    // No daemon: said so, and no viewer started.
    let out = hubo_tests::hubo(&inst, &["viz", "--web"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no hubod is running"), "{err}");
}
