//! The simulator backend through hubod and its channels, in lock-step (issue 3).

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::time::Duration;

use hubo_ipc::wire::{StateFrame, daemon_flags};
use hubo_model::Robot;
use hubo_tests::{Daemon, unique_instance};

/// Runs hubod's sim backend in lock-step for `seconds` of simulated time; returns every frame
/// the reader saw, the last one being the STOPPING frame.
fn run_sim(seconds: f64) -> Vec<StateFrame> {
    let inst = unique_instance("sim");
    let secs = seconds.to_string();
    let (mut d, reader) = Daemon::start_with_reader(
        &inst,
        &[
            "--backend",
            "sim",
            "--clock",
            "lockstep",
            "--duration",
            &secs,
        ],
    );
    let mut frames: Vec<StateFrame> = Vec::new();
    loop {
        match reader.next(Duration::from_secs(30)) {
            Some(f) => {
                let stopping = f.daemon_flags & daemon_flags::STOPPING != 0;
                frames.push(f);
                if stopping {
                    break;
                }
            }
            None => panic!("no state for 30 s; hubod log:\n{}", d.log()),
        }
    }
    assert_eq!(d.child.wait().unwrap().code(), Some(0), "{}", d.log());
    frames
}

fn t(f: &StateFrame) -> f64 {
    f.robot_time_ns as f64 * 1e-9
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn standing_at_home_for_20_s_holds_and_its_sensors_agree_with_physics() {
    let frames = run_sim(20.0);
    let last = frames.last().unwrap();
    assert!((t(last) - 20.0).abs() < 0.011, "stopped at {} s", t(last));
    assert!(
        frames.len() > 500,
        "reader saw only {} frames",
        frames.len()
    );
    assert!(frames.iter().all(|f| f.base.available == 1));

    // Does not fall; hip height drifts < 1 cm after settling.
    let settled = frames.iter().find(|f| t(f) >= 0.5).unwrap().base.position[2];
    for f in frames.iter().filter(|f| t(f) >= 0.5) {
        let z = f.base.position[2];
        assert!(
            (z - settled).abs() < 0.01,
            "hip height {z} at {} s, settled {settled}",
            t(f)
        );
    }

    // Stays where it stood: no creeping or turning on its feet.
    let (first, end) = (frames.iter().find(|f| t(f) >= 0.5).unwrap(), last);
    let drift = ((end.base.position[0] - first.base.position[0]).powi(2)
        + (end.base.position[1] - first.base.position[1]).powi(2))
    .sqrt();
    assert!(drift < 0.01, "pelvis moved {drift} m over the floor");
    let yaw = |f: &StateFrame| {
        let [x, y, z, w] = f.base.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    };
    assert!(
        (yaw(end) - yaw(first)).abs().to_degrees() < 1.0,
        "turned {}° about z",
        (yaw(end) - yaw(first)).to_degrees()
    );

    // Settled standing, averaged over the last 2 s of frames (each frame is already the mean of
    // its ten physics steps, as a sensor's filter would give).
    let tail: Vec<&StateFrame> = frames.iter().filter(|f| t(f) >= 18.0).collect();
    assert!(tail.len() > 50);
    let m = Robot::drchubo().total_mass();
    let g = 9.81;
    let fz = mean(tail.iter().map(|f| f.ft[2].force[2] + f.ft[3].force[2]));
    assert!(
        (fz - m * g).abs() < 0.02 * m * g,
        "feet carry {fz} N, m·g = {} N",
        m * g
    );
    // Each foot's centre of pressure lies inside its 220 × 110 mm sole. The ankle FT frame is
    // 0.14 m above the sole (Table 6.6): CoP = (−τy − h·Fx, τx − h·Fy) / Fz.
    for (i, name) in [(2, "right"), (3, "left")] {
        let h = 0.14;
        let (fx, fy, fz) = (
            mean(tail.iter().map(|f| f.ft[i].force[0])),
            mean(tail.iter().map(|f| f.ft[i].force[1])),
            mean(tail.iter().map(|f| f.ft[i].force[2])),
        );
        let (tx, ty) = (
            mean(tail.iter().map(|f| f.ft[i].torque[0])),
            mean(tail.iter().map(|f| f.ft[i].torque[1])),
        );
        let cop = ((-ty - h * fx) / fz, (tx - h * fy) / fz);
        assert!(fz > 0.3 * m * g, "{name} foot carries only {fz} N");
        assert!(
            cop.0.abs() < 0.11 && cop.1.abs() < 0.055,
            "{name} CoP {cop:?} outside the sole"
        );
    }
    // Touch sensing: each sole reports its contact points on its bottom face, inside the sole,
    // pushed upward, together carrying about what its FT sensor measures.
    for (i, name) in [(2, "right"), (3, "left")] {
        let c = &last.contacts[i];
        assert_eq!(c.available, 1);
        assert!(
            c.count >= 3,
            "{name} sole has only {} contact points",
            c.count
        );
        let mut total = 0.0;
        for p in &c.points[..c.count as usize] {
            assert!(
                (p.position[2] + 0.005).abs() < 0.002,
                "{name} point {:?} not on the sole face",
                p.position
            );
            // Within 2 mm of the sole rectangle (points sit on the floor surface, f32 physics).
            assert!(
                p.position[0].abs() <= 0.112 && p.position[1].abs() <= 0.057,
                "{name} point {:?} outside the sole",
                p.position
            );
            assert!(p.normal[2] > 0.99, "{name} normal {:?}", p.normal);
            total += p.force;
        }
        let fz = last.ft[i].force[2];
        assert!(
            (total - fz).abs() < 0.1 * fz,
            "{name}: contact points carry {total} N, FT {fz} N"
        );
    }
    assert!(
        last.contacts[0].count == 0 && last.contacts[1].count == 0,
        "the palms touch nothing"
    );

    // The IMU in the pelvis reads +g upward.
    let a = [0, 1, 2].map(|k| mean(tail.iter().map(|f| f.imu[2].accel[k])));
    let err = ((a[0]).powi(2) + (a[1]).powi(2) + (a[2] - g).powi(2)).sqrt();
    assert!(err < 0.1, "IMU reads {a:?}, expected [0, 0, {g}]");
    assert!(
        tail.iter()
            .all(|f| f.imu[2].available == 1 && f.imu[0].available == 0)
    );

    // The loop's estimate, in every frame: both feet carry the weight, the pelvis attitude from
    // the IMU alone agrees with the simulator's true base pose, the ZMP is between the feet, the
    // joints are still.
    let weight = m * g;
    for f in tail {
        let e = &f.estimate;
        assert_eq!(e.support, hubo_ipc::wire::support::DOUBLE);
        assert_eq!((e.attitude_known, e.zmp_valid, e.cop_valid), (1, 1, 0b11));
        let q = |v: [f64; 4]| {
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v[3], v[0], v[1], v[2],
            ))
        };
        let up = |r: nalgebra::UnitQuaternion<f64>| r.inverse() * nalgebra::Vector3::z();
        let tilt = up(q(e.attitude)).angle(&up(q(f.base.orientation)));
        assert!(tilt < 0.25_f64.to_radians(), "attitude off by {tilt} rad");
        let load = e.foot_load[0] + e.foot_load[1];
        assert!(
            (load - weight).abs() < 0.05 * weight,
            "feet carry {load} N of {weight} N"
        );
        assert!(
            e.zmp[0].abs() < 0.03 && e.zmp[1].abs() < 0.03,
            "ZMP at {:?}",
            e.zmp
        );
        assert!(
            e.foot_cop[0][1] < 0.0 && e.foot_cop[1][1] > 0.0,
            "feet {:?}",
            e.foot_cop
        );
        assert!(
            e.velocity.iter().all(|v| v.abs() < 0.01),
            "{:?}",
            e.velocity
        );
        assert!(f.timing.estimate_ns > 0);
    }
}

#[test]
fn two_lockstep_runs_give_identical_states() {
    // Long enough for the test to connect before the run ends.
    let a = run_sim(5.0);
    let b = run_sim(5.0);
    let (fa, fb) = (a.last().unwrap(), b.last().unwrap());
    assert_eq!(fa.header.seq, fb.header.seq);
    assert_eq!(fa.robot_time_ns, fb.robot_time_ns);
    // Bit for bit: positions, velocities, commands, sensors, base.
    for (ja, jb) in fa.joints.iter().zip(fb.joints.iter()) {
        assert_eq!(
            (
                ja.position.to_bits(),
                ja.velocity.to_bits(),
                ja.command.to_bits()
            ),
            (
                jb.position.to_bits(),
                jb.velocity.to_bits(),
                jb.command.to_bits()
            )
        );
    }
    assert_eq!(fa.ft, fb.ft);
    assert_eq!(fa.imu, fb.imu);
    assert_eq!(fa.base, fb.base);
    assert!(
        fa.base.position[2] > 0.8,
        "the robot fell: {:?}",
        fa.base.position
    );
}

/// `hubo view --out <tmp>.svg` on `inst`: the picture.
fn view_svg(inst: &str) -> String {
    let out_file = std::env::temp_dir().join(format!("{inst}.svg"));
    let out = hubo_tests::hubo(inst, &["view", "--out", out_file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&out_file).unwrap();
    let _ = std::fs::remove_file(&out_file);
    svg
}

#[test]
fn view_draws_the_simulated_robot_with_its_foot_forces() {
    let inst = unique_instance("view");
    let (_d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim"]);
    // Let it settle on its feet.
    while reader
        .next(Duration::from_secs(5))
        .is_some_and(|f| t(&f) < 0.5)
    {}
    let svg = view_svg(&inst);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    let shapes: usize = Robot::drchubo().links.iter().map(|l| l.shapes.len()).sum();
    assert_eq!(
        svg.matches("<polygon").count(),
        2 * (shapes + 1),
        "robot shapes and the floor, in two views"
    );
    // Two loaded feet, in two views; each arrow labelled with its force (≈ half the weight).
    assert_eq!(svg.matches(r#"class="force""#).count(), 4);
    assert!(
        svg.matches(r#"class="contact""#).count() >= 2 * 6,
        "the soles' contact points, in two views"
    );
    assert!(svg.contains("sim backend"));

    // The same picture as PNG.
    let png = std::env::temp_dir().join(format!("{inst}.png"));
    let out = hubo_tests::hubo(&inst, &["view", "--out", png.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    let _ = std::fs::remove_file(&png);
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
        "not a PNG picture: {} bytes",
        bytes.len()
    );
}

#[test]
fn view_draws_the_scene_hubod_runs_without_being_told_which() {
    let inst = unique_instance("view-scene");
    let file = format!(
        "{}/../sim-backend/scenes/ladder-on-rung.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let (_d, reader) =
        Daemon::start_with_reader(&inst, &["--backend", "sim", "--scene", file.as_str()]);
    reader.next(Duration::from_secs(5)).expect("a state frame");
    // What a client reads from the scene channel: the file's scene, named.
    let ep = hubo_ipc::Endpoint::new(&hubo_ipc::Instance::new(&inst).unwrap(), "t").unwrap();
    let frame = ep
        .scene_reader()
        .unwrap()
        .history(Duration::from_secs(2))
        .unwrap()
        .expect("the scene frame, as the channel's history");
    let scene = hubo_model::Scene::load(std::path::Path::new(&file)).unwrap();
    let published = hubo_model::Scene::parse(frame.text().unwrap(), "channel").unwrap();
    assert_eq!(published, scene);
    assert_eq!(frame.file(), Some(file.as_str()));
    assert_eq!(frame.backend, hubo_ipc::wire::backend_kind::SIM);
    let svg = view_svg(&inst);
    let shapes: usize = Robot::drchubo().links.iter().map(|l| l.shapes.len()).sum();
    assert_eq!(
        svg.matches("<polygon").count(),
        2 * (shapes + scene.shapes().len()),
        "robot shapes and every rung and stringer of the ladder, in two views"
    );
}

#[test]
fn shipped_scene_files_load() {
    for name in ["stairs", "stairs-top", "ladder", "ladder-on-rung"] {
        let path = format!(
            "{}/../sim-backend/scenes/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scene =
            hubo_model::Scene::load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{e}"));
        assert!(scene.shapes().len() > 5, "{name}");
    }
}

#[test]
fn the_ladder_scene_starts_on_the_first_rung_with_palms_on_a_rung() {
    let path = format!(
        "{}/../sim-backend/scenes/ladder-on-rung.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let scene = hubo_model::Scene::load(std::path::Path::new(&path)).unwrap();
    let robot = Robot::drchubo();
    // The file's pose, by the model alone: soles on top of rung 0, palms against rung 4.
    let rung = |n| {
        scene
            .shapes()
            .into_iter()
            .find(|s| s.part == hubo_model::scene::ScenePart::Rung(n))
            .unwrap()
            .pose
            .translation
            .vector
    };
    let [x, y, z, r, p, w] = scene.start.base.unwrap();
    let base = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::from_euler_angles(r, p, w),
    );
    let mut q = [0.0; hubo_ipc::wire::NUM_SLOTS];
    for (name, v) in &scene.start.joints {
        q[hubo_ipc::slot_of(name).unwrap()] = *v;
    }
    let poses = robot.forward_kinematics(&q, &base);
    for side in ["r", "l"] {
        let sole = poses[robot.link(&format!("{side}_foot_pad")).unwrap()]
            .translation
            .vector;
        assert!(
            (sole.z - 0.005 - (rung(0).z + 0.02)).abs() < 1e-3 && (sole.x - rung(0).x).abs() < 0.11,
            "{side} sole at {sole:?}, rung 0 at {:?}",
            rung(0)
        );
        let palm = poses[robot.link(&format!("{side}_palm_pad")).unwrap()]
            .translation
            .vector;
        // Pad centre 2.5 mm behind its face, the face 1 mm into the 2 cm-radius rung (a preload).
        assert!(
            (palm.x + 0.0215 - rung(4).x).abs() < 1e-3 && (palm.z - rung(4).z).abs() < 0.05,
            "{side} palm at {palm:?}, rung 4 at {:?}",
            rung(4)
        );
    }

    // In the simulator it stays there: weight on the rung, the palms touching theirs.
    let inst = unique_instance("ladder");
    let (mut d, reader) = Daemon::start_with_reader(
        &inst,
        &[
            "--backend",
            "sim",
            "--clock",
            "lockstep",
            "--duration",
            "5",
            "--scene",
            &path,
        ],
    );
    let mut frames = Vec::new();
    while let Some(f) = reader.next(Duration::from_secs(30)) {
        let stopping = f.daemon_flags & daemon_flags::STOPPING != 0;
        frames.push(f);
        if stopping {
            break;
        }
    }
    assert_eq!(d.child.wait().unwrap().code(), Some(0), "{}", d.log());
    let last = frames.last().unwrap();
    assert!((t(last) - 5.0).abs() < 0.011);
    assert!(
        (last.base.position[2] - z).abs() < 0.01 && (last.base.position[0] - x).abs() < 0.01,
        "pelvis moved from {:?} to {:?}",
        [x, y, z],
        last.base.position
    );
    let m = robot.total_mass();
    let tail: Vec<&StateFrame> = frames.iter().filter(|f| t(f) >= 4.0).collect();
    let fz = mean(tail.iter().map(|f| f.ft[2].force[2] + f.ft[3].force[2]));
    assert!(
        fz > 0.9 * m * 9.81 && fz < 1.1 * m * 9.81,
        "the feet carry {fz} N"
    );
    for (i, name) in [(0, "right"), (1, "left")] {
        // The palms press lightly on a round rung and slip a little now and then (stick-slip:
        // the wrist force ramps to ~5 N and lets go, twice a second), so most frames, not all.
        let touching = tail.iter().filter(|f| f.contacts[i].count > 0).count();
        assert!(
            touching * 10 >= tail.len() * 9,
            "{name} palm touched its rung in only {touching} of {} frames",
            tail.len()
        );
    }
}

/// A scene with the right hand hanging, pointing down, its two fingers curled (RF1 = 1.0) under a
/// free 4 cm bar of `mass` kg that rests in them — a hook grip, as on a rung or a bag's handle.
fn bar_in_hand_scene(mass: f64) -> String {
    let robot = Robot::drchubo();
    let start = [("RSP", 0.17), ("RWP", 1.4), ("RF1", 1.0), ("RF2", 0.4)];
    let mut q = [0.0; hubo_ipc::wire::NUM_SLOTS];
    for (n, v) in start {
        q[hubo_ipc::slot_of(n).unwrap()] = v;
    }
    let base = nalgebra::Isometry3::translation(
        0.0,
        0.0,
        hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT + 0.001,
    );
    let hand = robot.forward_kinematics(&q, &base)[robot.link("r_hand").unwrap()];
    // In the hand frame: 0.157 m out along the hand, 0.04 m to the palm side — touching both
    // phalanges of the curled fingers (worked out from the URDF's finger geometry).
    let c = hand * nalgebra::Point3::new(0.1565, 0.0405, 0.0);
    let joints: Vec<String> = start.iter().map(|(n, v)| format!("{n} = {v}")).collect();
    format!(
        "[start]\njoints = {{ {} }}\n\n[[bars]]\naxis = \"x\"\ncenter = [{}, {}, {}]\nmass = {mass}\n",
        joints.join(", "),
        c.x,
        c.y,
        c.z
    )
}

/// Whether the right hand still holds the bar after 3 s with the fingers' torque limited to
/// `limit`: the wrist FT sensor carries the bar's weight.
fn holds(limit: f64, mass: f64) -> bool {
    let inst = unique_instance("grip");
    let dir = std::env::temp_dir();
    let (scene, config) = (
        dir.join(format!("{inst}-scene.toml")),
        dir.join(format!("{inst}-hubod.toml")),
    );
    std::fs::write(&scene, bar_in_hand_scene(mass)).unwrap();
    std::fs::write(&config, format!("[sim]\nfinger_torque_limit = {limit}\n")).unwrap();
    let (mut d, reader) = Daemon::start_with_reader(
        &inst,
        &[
            "--backend",
            "sim",
            "--clock",
            "lockstep",
            "--duration",
            "3",
            "--scene",
            scene.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
        ],
    );
    let mut last = None;
    while let Some(f) = reader.next(Duration::from_secs(30)) {
        let stopping = f.daemon_flags & daemon_flags::STOPPING != 0;
        last = Some(f);
        if stopping {
            break;
        }
    }
    assert_eq!(d.child.wait().unwrap().code(), Some(0), "{}", d.log());
    let _ = (std::fs::remove_file(&scene), std::fs::remove_file(&config));
    let f = last.expect("state frames");
    assert!((t(&f) - 3.0).abs() < 0.011);
    let load = f.ft[0].force.iter().map(|v| v * v).sum::<f64>().sqrt();
    let weight = mass * 9.81;
    // Held: the wrist carries the weight; dropped: nothing. In between would be a bar still
    // sliding off at the end of the run — not a clean answer, so it fails the test.
    assert!(
        load > 0.8 * weight || load < 0.2 * weight,
        "limit {limit} N·m, {mass} kg: the wrist carries {load:.1} N of {weight:.1} N"
    );
    load > 0.8 * weight
}

#[test]
fn a_stronger_grip_holds_a_heavier_bar() {
    // For each finger torque limit, the heaviest bar of 0.125 · 2^k kg the hand holds. Limits
    // run in parallel (lock-step runs do not depend on timing); masses climb until one drops.
    let limits = [0.1, 0.4, 1.6];
    let heaviest: Vec<f64> = std::thread::scope(|s| {
        let runs: Vec<_> = limits
            .iter()
            .map(|&limit| {
                s.spawn(move || {
                    let mut held = 0.0;
                    let mut mass = 0.125;
                    while mass <= 64.0 && holds(limit, mass) {
                        held = mass;
                        mass *= 2.0;
                    }
                    held
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    eprintln!(
        "finger torque limit (N·m) → heaviest bar held (kg): {:?}",
        limits.iter().zip(&heaviest).collect::<Vec<_>>()
    );
    assert!(
        heaviest[0] > 0.0,
        "the weakest grip holds nothing, not even 0.125 kg"
    );
    assert!(
        heaviest.windows(2).all(|w| w[1] > w[0]),
        "holding mass does not grow with the finger torque limit: {heaviest:?}"
    );
    // And the strongest grip drops what is too heavy for it: the search stopped at a slip.
    assert!(heaviest[2] < 64.0);
}

#[test]
fn the_command_line_clients_drive_the_simulator_as_they_drive_the_kinematic_robot() {
    let inst = unique_instance("simcli");
    let (_d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim"]);
    // pose --wait returns once the simulated elbow is there (servo, not teleport).
    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "REP=-0.8",
            "--wait",
            "--tolerance",
            "0.02",
            "--timeout",
            "10",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reb = hubo_ipc::slot_of("REB").unwrap();
    let f = reader.next(Duration::from_secs(2)).unwrap();
    assert!(
        (f.joints[reb].position + 0.8).abs() < 0.02,
        "elbow at {}",
        f.joints[reb].position
    );
    // read --json names the backend.
    let out = hubo_tests::hubo(&inst, &["read", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "sim", "{v}");
    // estop: references refused, the arm holds; release: it moves again.
    assert!(hubo_tests::hubo(&inst, &["cmd", "estop"]).status.success());
    let refused = hubo_tests::hubo(&inst, &["pose", "REB=-0.2", "--wait", "--timeout", "1"]);
    assert!(
        !refused.status.success(),
        "a pose during e-stop must not succeed"
    );
    let f = reader.next(Duration::from_secs(2)).unwrap();
    assert!(
        (f.joints[reb].position + 0.8).abs() < 0.03,
        "elbow moved during e-stop: {}",
        f.joints[reb].position
    );
    assert!(
        hubo_tests::hubo(&inst, &["cmd", "release"])
            .status
            .success()
    );
    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "REB=-0.2",
            "--wait",
            "--tolerance",
            "0.02",
            "--timeout",
            "10",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `hubo cmd push` pushes the simulated torso: a lateral impulse moves the pelvis sideways
/// (a hard one tips the robot over); a push beyond range changes nothing and names its field.
#[test]
fn a_push_moves_the_simulated_robot_and_a_bad_one_is_refused_by_name() {
    let inst = unique_instance("simpush");
    let (_d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim"]);
    let before = reader.next(Duration::from_secs(5)).unwrap();
    let bad = hubo_tests::hubo(&inst, &["cmd", "push", "--y", "5000"]);
    assert_eq!(bad.status.code(), Some(1));
    let text = String::from_utf8_lossy(&bad.stdout);
    assert!(
        text.contains("push.y = 5000") && text.contains("1000"),
        "{text}"
    );
    std::thread::sleep(Duration::from_millis(500));
    let still = reader.next(Duration::from_secs(2)).unwrap();
    let moved = |a: &StateFrame, b: &StateFrame| (b.base.position[1] - a.base.position[1]).abs();
    assert!(moved(&before, &still) < 0.005, "a refused push moved it");
    let out = hubo_tests::hubo(&inst, &["cmd", "push", "--y", "60"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("pushed the torso by (0, 60, 0)"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    std::thread::sleep(Duration::from_millis(500));
    let after = reader.next(Duration::from_secs(2)).unwrap();
    assert!(
        moved(&still, &after) > 0.02,
        "60 N·s to the left moved the pelvis {:.3} m",
        moved(&still, &after)
    );
}

/// `hubo ladder grid` writes the thesis's grid (§5.2.2: 70-90° by 1°, 20-35 cm by 1 cm): every
/// file a scene that loads, its parameters in ladders.csv, and hubod simulates one of them.
#[test]
fn the_ladder_grid_is_every_incline_by_every_spacing_and_hubod_runs_its_scenes() {
    let dir = std::env::temp_dir().join(format!("hubo-ladder-grid-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = hubo_tests::hubo(
        "unused",
        &["ladder", "grid", "--out", dir.to_str().unwrap(), "--json"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["count"], 336, "{v}");
    let index = std::fs::read_to_string(dir.join("ladders.csv")).unwrap();
    assert_eq!(index.lines().count(), 337);
    for line in index.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let scene = hubo_model::Scene::load(&dir.join(f[0])).unwrap();
        let l = scene.ladder.unwrap();
        assert_eq!(l.incline_deg, f[1].parse::<f64>().unwrap(), "{line}");
        assert_eq!(l.rung_spacing, f[2].parse::<f64>().unwrap(), "{line}");
    }
    let one = dir.join("ladder-90deg-35cm.toml");
    let status = std::process::Command::new(hubo_tests::bin("hubod"))
        .args([
            "--backend",
            "sim",
            "--no-rt",
            "--cycles",
            "10",
            "--instance",
        ])
        .arg(unique_instance("grid"))
        .arg("--scene")
        .arg(&one)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "hubod on {}", one.display());
    // A bad range changes nothing and names itself.
    let bad = hubo_tests::hubo(
        "unused",
        &[
            "ladder",
            "grid",
            "--out",
            dir.to_str().unwrap(),
            "--inclines",
            "80:95:5",
        ],
    );
    assert!(!bad.status.success());
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(e.contains("ladder.incline_deg") && e.contains("95"), "{e}");
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        337,
        "the refused grid wrote files"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
