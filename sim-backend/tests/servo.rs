//! The servo model in the simulator: a 0.1 rad step on the right shoulder yaw (no gravity torque
//! about a vertical axis) while standing, against the same servo model run on its own with the
//! same gains and the arm's inertia about that axis from the model.

use hubo_drivers::{Backend, Command, Measured};
use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::{JointTable, Robot, Scene};
use hubo_sim::servo::simulate_joint;
use hubo_sim::{SimBackend, SimConfig};
use nalgebra::Isometry3;

#[test]
fn arm_step_matches_the_servo_model_on_its_own() {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let cfg = SimConfig::default();
    let mut sim = SimBackend::new(&robot, &table, &Scene::default(), cfg.clone()).unwrap();
    let mut m = Measured::default();
    sim.start(&mut m).unwrap();
    let mut cmd = Command::for_table(&table, &m.position);
    sim.write(&cmd).unwrap();
    for _ in 0..100 {
        sim.read(0.01, &mut m).unwrap(); // settle 1 s
    }
    let rsy = slot_of("RSY").unwrap();
    let start = m.position[rsy];
    cmd.position[rsy] = start + 0.1;
    sim.write(&cmd).unwrap();
    let mut simulated = Vec::new();
    for _ in 0..150 {
        sim.read(0.01, &mut m).unwrap();
        simulated.push(m.position[rsy] - start);
    }

    let joint = robot.joints.iter().position(|j| j.name == "RSY").unwrap();
    let inertia = robot.subtree_inertia(
        joint,
        &robot.forward_kinematics(&[0.0; NUM_SLOTS], &Isometry3::identity()),
    );
    let torque = table.limits(rsy).unwrap().torque;
    let alone = simulate_joint(
        cfg.gains,
        inertia,
        cfg.motor_gain_arms,
        torque,
        0.1,
        cfg.dt,
        1500,
    );
    let alone: Vec<f64> = alone.iter().skip(9).step_by(10).copied().collect();

    let peak = simulated.iter().cloned().fold(f64::MIN, f64::max);
    assert!(
        peak < 0.1 * 1.3,
        "overshoot: peak {peak} for a 0.1 rad step"
    );
    assert!(
        (simulated[149] - 0.1).abs() < 0.005,
        "did not settle: {}",
        simulated[149]
    );
    let rms = (simulated
        .iter()
        .zip(&alone)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / alone.len() as f64)
        .sqrt();
    eprintln!("inertia {inertia:.5} kg·m², peak {peak:.4}, rms difference {rms:.5} rad");
    for k in [1, 2, 3, 5, 10, 20, 50] {
        eprintln!(
            "t={:.2}s sim {:.4} model {:.4}",
            (k + 1) as f64 * 0.01,
            simulated[k],
            alone[k]
        );
    }
    // Stated tolerance: the responses differ by less than 2 % of the step, RMS over 1.5 s
    // (measured: 0.00015 rad). The rest of the standing robot barely moves the shoulder.
    assert!(
        rms < 0.002,
        "simulator and servo model differ by {rms} rad RMS"
    );
}

#[test]
fn bad_settings_and_start_angles_are_refused_by_name() {
    let (robot, table) = (Robot::drchubo(), JointTable::drchubo());
    let e = SimBackend::new(
        &robot,
        &table,
        &Scene::default(),
        SimConfig {
            dt: -0.001,
            ..SimConfig::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().starts_with("sim.dt = -0.001"), "{e}");
    let e = SimBackend::new(
        &robot,
        &table,
        &Scene::default(),
        SimConfig {
            motor_gain_arms: 0.0,
            ..SimConfig::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().starts_with("sim.motor_gain_arms = 0"), "{e}");
    for (name, why) in [
        ("RF1", "finger joints always stay"),
        ("NKY", "is not a joint of the robot model"),
        ("XYZ", "is not a Hubo-ACH joint name"),
    ] {
        let e = SimBackend::new(
            &robot,
            &table,
            &Scene::default(),
            SimConfig {
                split_at: vec![name.into()],
                ..SimConfig::default()
            },
        )
        .err()
        .unwrap();
        assert!(
            e.to_string()
                .starts_with(&format!("sim.split_at = {name}: {why}")),
            "{e}"
        );
    }
    let scene = Scene::parse("[start]\njoints = { REB = 0.5 }\n", "s.toml").unwrap();
    let e = SimBackend::new(&robot, &table, &scene, SimConfig::default())
        .err()
        .unwrap();
    let lim = table.limits(slot_of("REB").unwrap()).unwrap();
    assert_eq!(
        e.to_string(),
        format!(
            "scene start.joints: REB = 0.5 rad is outside the joint's limits [{}, {}]",
            lim.lower, lim.upper
        )
    );
}

#[test]
fn the_robot_starts_at_the_scene_s_joint_angles() {
    let (robot, table) = (Robot::drchubo(), JointTable::drchubo());
    let scene = Scene::parse(
        "[start]\njoints = { LEB = -1.2, RSP = -0.5, RF1 = 0.6, NKY = 0.3 }\n",
        "s.toml",
    )
    .unwrap();
    let mut sim = SimBackend::new(&robot, &table, &scene, SimConfig::default()).unwrap();
    let mut m = Measured::default();
    sim.start(&mut m).unwrap();
    let start = m.position;
    for (name, want) in [
        ("LEB", -1.2),
        ("RSP", -0.5),
        ("RF1", 0.6),
        ("NKY", 0.3),
        ("REB", 0.0),
    ] {
        assert!(
            (start[slot_of(name).unwrap()] - want).abs() < 1e-4,
            "{name} starts at {}, not {want}",
            start[slot_of(name).unwrap()]
        );
    }
    // Held there (the simulator's first references are the start angles), standing.
    let mut cmd = Command::for_table(&table, &m.position);
    cmd.position = start;
    sim.write(&cmd).unwrap();
    for _ in 0..100 {
        sim.read(0.01, &mut m).unwrap();
    }
    for name in ["LEB", "RSP", "RF1", "NKY"] {
        let s = slot_of(name).unwrap();
        assert!(
            (m.position[s] - start[s]).abs() < 0.01,
            "{name} moved from {} to {}",
            start[s],
            m.position[s]
        );
    }
    assert!(
        sim.pelvis_pose().translation.z > 0.85,
        "fell: {}",
        sim.pelvis_pose().translation.z
    );
}

#[test]
fn the_split_joints_give_little_while_the_arms_swing() {
    // With the default split each arm and each hand is a multibody of its own, joined at the
    // shoulder and wrist pitch by iteratively solved joints. Swing both arms between -1 and 0.5 rad at their velocity
    // limit (as hubod's slew limiter commands them), then hold: how far do the wrists give?
    let (robot, table) = (Robot::drchubo(), JointTable::drchubo());
    let cfg = SimConfig::default();
    assert_eq!(cfg.split_at, ["RSP", "LSP", "RWP", "LWP"]);
    let mut sim = SimBackend::new(&robot, &table, &Scene::default(), cfg).unwrap();
    let mut m = Measured::default();
    sim.start(&mut m).unwrap();
    let mut cmd = Command::for_table(&table, &m.position);
    let (rsp, lsp) = (slot_of("RSP").unwrap(), slot_of("LSP").unwrap());
    let step = table.limits(rsp).unwrap().velocity * 0.01;
    let (mut swinging, mut holding): (f64, f64) = (0.0, 0.0);
    for k in 0..500 {
        let goal = if k >= 400 {
            0.0
        } else if (k / 100) % 2 == 0 {
            -1.0
        } else {
            0.5
        };
        let at = cmd.position[rsp] + (goal - cmd.position[rsp]).clamp(-step, step);
        cmd.position[rsp] = at;
        cmd.position[lsp] = -0.5 - at; // in anti-phase, as when walking
        sim.write(&cmd).unwrap();
        sim.read(0.01, &mut m).unwrap();
        if k < 400 {
            swinging = swinging.max(sim.joint_separation());
        } else if k >= 450 {
            holding = holding.max(sim.joint_separation());
        }
    }
    eprintln!(
        "shoulder/wrist joint separation: {:.2} mm swinging at 3 rad/s, {:.2} mm holding still",
        swinging * 1e3,
        holding * 1e3
    );
    // Stated bounds (measured 1.2 and 0.0 mm; BENCHMARKS.md §3): under 3 mm while the arms
    // reverse at full speed, under 0.5 mm at rest.
    assert!(
        swinging < 0.003,
        "joints pulled {swinging} m apart while swinging"
    );
    assert!(
        holding < 0.0005,
        "joints {holding} m apart while holding still"
    );
    assert!(
        sim.pelvis_pose().translation.z > 0.85,
        "the swing knocked the robot over"
    );
}
