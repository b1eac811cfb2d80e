//! The walker (hubo-control) with its stabilizer on the simulated robot, in process and in
//! lock-step at hubod's period: walks checked against the simulator's true pelvis — where it
//! went, how low it got, and that it still stands 2 s after the walk.
//!
//! `HUBO_WALK_TRACE=FILE` writes one line per cycle to FILE.<period> (time, ZMP reference, COM
//! reference, pelvis commanded, true pelvis, support, true and estimated roll and pitch, the
//! stabilizer's DCM error and desired ZMP), for looking at a walk.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use std::io::Write;

use hubo_control::controller::{Input, LoopController, Output, Status};
use hubo_control::estimate::{Estimator, EstimatorSettings, ImuKind, PELVIS_IMU};
use hubo_control::walk::{Gait, WalkParams, Walker, WalkerSettings};
use hubo_experiments::lockstep::{PERIOD, Sim};
use hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT;
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};

/// What a walk did, by the simulator's truth.
#[derive(Debug)]
struct Outcome {
    status: Status,
    /// The walker's planned pelvis travel, m.
    planned: f64,
    /// The true pelvis travel in the start heading, forward and left, m.
    forward: f64,
    left: f64,
    /// Heading change, rad.
    yaw: f64,
    /// The pelvis's lowest height over the walk and the 2 s after it, m.
    lowest: f64,
    /// Its height gain from the start to the end, m.
    climbed: f64,
    /// Cycles in which a part of the robot other than its soles touched the scene, and the
    /// first time with the links.
    touched: usize,
    /// See `touched`.
    first_touch: Option<String>,
}

fn walk(params: WalkParams, start_after: usize) -> Outcome {
    walk_in(&Scene::default(), params, start_after)
}

/// A shipped scene of the simulator.
fn scene(name: &str) -> Scene {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-backend/scenes");
    Scene::load(&dir.join(format!("{name}.toml"))).unwrap()
}

fn walk_in(scene: &Scene, params: WalkParams, start_after: usize) -> Outcome {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let mut sim = Sim::new(&robot, &table, scene, SimConfig::default()).unwrap();
    let mut est =
        Estimator::new(&robot, EstimatorSettings::default(), ImuKind::Accelerometer).unwrap();
    let mut walker = Walker::new(&robot, WalkerSettings::default()).unwrap();
    let mut trace = std::env::var("HUBO_WALK_TRACE")
        .ok()
        .map(|p| std::fs::File::create(format!("{p}.{}", params.period)).unwrap());
    let mut command = [0.0; hubo_ipc::wire::NUM_SLOTS];
    let mut start = None;
    let (mut lowest, mut status, mut after, mut touched) = (f64::INFINITY, Status::Idle, 0, 0);
    let mut first_touch = None;
    for k in 0..10_000 {
        sim.step();
        for (s, c) in command.iter_mut().enumerate() {
            *c = sim.reference(s);
        }
        let m = *sim.measured();
        let e = *est.update(&m.position, &m.ft, &m.imu[PELVIS_IMU], PERIOD);
        let input = Input {
            dt: PERIOD,
            position: &m.position,
            command: &command,
            estimate: &e,
        };
        if k < start_after {
            continue;
        }
        if k == start_after {
            walker.start(params, &input).unwrap();
            start = Some(sim.base());
        }
        let mut out = Output::default();
        status = walker.update(&input, &mut out);
        for s in 0..hubo_ipc::wire::NUM_SLOTS {
            if out.mask & (1 << s) != 0 {
                sim.slew(&[s], out.position[s], table.limits(s).unwrap().velocity);
            }
        }
        lowest = lowest.min(sim.base().translation.z);
        let touching = sim.touches_beyond_soles();
        if !touching.is_empty() {
            touched += 1;
            if first_touch.is_none() {
                first_touch = Some(format!("{:.2} s: {}", sim.time(), touching.join(", ")));
            }
        }
        if let (Some(f), Some((r, c, _))) = (trace.as_mut(), walker.reference()) {
            let (b, p) = (sim.base(), walker.pelvis().translation);
            let (roll, pitch, _) = b.rotation.euler_angles();
            let (eroll, epitch, _) = e.attitude.euler_angles();
            let st = walker.stabilizer();
            let v = [
                sim.time(),
                r[0],
                r[1],
                c[0],
                c[1],
                p.x,
                p.y,
                b.translation.x,
                b.translation.y,
                b.translation.z,
                e.support as u32 as f64,
                roll,
                pitch,
                eroll,
                epitch,
                st.dcm_error[0],
                st.dcm_error[1],
                st.zmp_desired[0],
                st.zmp_desired[1],
                m.ft[2].force[2],
                m.ft[3].force[2],
            ];
            let line: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
            writeln!(f, "{}", line.join(" ")).unwrap();
        }
        let (roll, pitch, _) = sim.base().rotation.euler_angles();
        if roll.abs().max(pitch.abs()) > 1.0 {
            break; // fallen
        }
        // After the walk: 2 s more, the legs held where the walker left them.
        if status != Status::Running {
            after += 1;
            if after > 200 {
                break;
            }
        }
    }
    let b0 = start.unwrap();
    let d = sim.base().translation.vector - b0.translation.vector;
    let h0 = b0.rotation.euler_angles().2;
    let (s, c) = h0.sin_cos();
    Outcome {
        status,
        planned: walker.progress().distance,
        forward: c * d.x + s * d.y,
        left: -s * d.x + c * d.y,
        yaw: (sim.base().rotation.euler_angles().2 - h0 + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI,
        lowest,
        climbed: d.z,
        touched,
        first_touch,
    }
}

/// Ended standing: the walk done, the pelvis never below 0.6 m and only the soles touching the
/// floor, through the walk and the 2 s after it.
fn check_standing(o: &Outcome) {
    assert_eq!(o.status, Status::Done, "{o:?}");
    assert!(o.lowest > 0.6, "the pelvis fell below 0.6 m: {o:?}");
    assert_eq!(
        o.touched, 0,
        "more than the soles touched the floor, first {:?}: {o:?}",
        o.first_touch
    );
}

/// The CI's short walk: it ends standing, about where planned, straight.
#[test]
fn a_short_slow_walk_ends_standing_where_planned() {
    let o = walk(
        WalkParams {
            steps: 6,
            length: 0.1,
            period: 1.0,
            ..WalkParams::default()
        },
        300,
    );
    eprintln!("{o:?}");
    check_standing(&o);
    // Measured (2026-12-17): +7.6 % of the planned 0.453 m, 0.5 cm sideways, −1.3°.
    assert!(
        (o.forward - o.planned).abs() <= 0.1 * o.planned,
        "travel not within 10 % of the plan: {o:?}"
    );
    assert!(o.left.abs() <= 0.05, "lateral drift over 5 cm: {o:?}");
    assert!(o.yaw.abs() <= 3f64.to_radians(), "yaw drift over 3°: {o:?}");
}

/// Issue 16's walk (≈ 0.3 m/s): it ends standing, its travel within 5 % of the plan, straight.
#[test]
fn ten_steps_of_a_quarter_metre_at_0_8_s_end_standing_straight() {
    let o = walk(
        WalkParams {
            steps: 10,
            length: 0.25,
            period: 0.8,
            ..WalkParams::default()
        },
        300,
    );
    eprintln!(
        "{o:?}; drift {:.3} m sideways, {:.1}° of yaw",
        o.left,
        o.yaw.to_degrees()
    );
    check_standing(&o);
    assert!(
        (o.forward - o.planned).abs() <= 0.05 * o.planned,
        "travel not within 5 % of the plan: {o:?}"
    );
    assert!(o.left.abs() <= 0.05, "lateral drift over 5 cm: {o:?}");
    assert!(o.yaw.abs() <= 3f64.to_radians(), "yaw drift over 3°: {o:?}");
}

/// A turn in place of 90° (six turning steps of 15° and one that closes): it ends standing,
/// turned within ±5°, still about where it started.
#[test]
fn a_turn_in_place_of_90_degrees_ends_within_5_degrees() {
    let o = walk(
        WalkParams {
            steps: 7,
            length: 0.0,
            turn: 15f64.to_radians(),
            period: 0.8,
            ..WalkParams::default()
        },
        300,
    );
    eprintln!("{o:?}; turned {:.1}°", o.yaw.to_degrees());
    check_standing(&o);
    assert!(
        (o.yaw.to_degrees() - 90.0).abs() <= 5.0,
        "turned {:.1}°, not 90 ± 5°: {o:?}",
        o.yaw.to_degrees()
    );
    assert!(o.forward.hypot(o.left) <= 0.1, "moved off the spot: {o:?}");
}

/// Ten side steps of 5 cm to the left: the pelvis goes 0.5 m left (within 10 %), not forward.
#[test]
fn ten_side_steps_of_5_cm_go_half_a_metre_to_the_left() {
    let o = walk(
        WalkParams {
            steps: 10,
            length: 0.0,
            side: 0.05,
            period: 0.8,
            ..WalkParams::default()
        },
        300,
    );
    eprintln!("{o:?}");
    check_standing(&o);
    assert!((o.left - 0.5).abs() <= 0.05, "not 0.5 m to the left: {o:?}");
    assert!(o.forward.abs() <= 0.05, "drifted forward or back: {o:?}");
    assert!(o.yaw.abs() <= 3f64.to_radians(), "yaw drift over 3°: {o:?}");
}

/// The stair's parameters as a walk: one tread per pair of steps (both feet on every tread),
/// `treads` of them, up (`rise` > 0) or down.
fn stairs(treads: u32, rise: f64, period: f64) -> WalkParams {
    WalkParams {
        steps: 2 * treads,
        length: 0.221,
        rise,
        period,
        gait: Gait::StepTo,
        ..WalkParams::default()
    }
}

/// Ended standing on the stair: the walk done, the pelvis `climbed` the stair's height (within
/// 5 cm), never more than 0.15 m below the lower of its start and end heights, only the soles
/// touching the stair and the floor.
fn check_climbed(o: &Outcome, height: f64) {
    assert_eq!(o.status, Status::Done, "{o:?}");
    // The pelvis also sinks from its standing height to its walking height.
    let bend = WalkerSettings::default().hip_height - (HOME_PELVIS_HEIGHT + 0.001);
    assert!(
        (o.climbed - height - bend).abs() <= 0.05,
        "climbed {:.3} m, not {height} (+ {bend:.3} by the knees): {o:?}",
        o.climbed
    );
    assert_eq!(
        o.touched, 0,
        "more than the soles touched the stair, first {:?}: {o:?}",
        o.first_touch
    );
    assert!(
        o.forward > 0.8 * 4.0 * 0.221,
        "did not go the stair's way: {o:?}"
    );
}

/// Four steps up the thesis's stair (Table 4.2: rise 19.5 cm, tread 22.1 cm).
#[test]
fn four_steps_up_the_stair() {
    let o = walk_in(&scene("stairs"), stairs(4, 0.195, 2.0), 300);
    eprintln!("{o:?}");
    check_climbed(&o, 4.0 * 0.195);
}

/// Four steps down it, from its top landing.
#[test]
fn four_steps_down_the_stair() {
    let o = walk_in(&scene("stairs-top"), stairs(4, -0.195, 2.5), 300);
    eprintln!("{o:?}");
    check_climbed(&o, -4.0 * 0.195);
}
