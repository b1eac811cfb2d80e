//! The walker (hubo-control) with its stabilizer on the simulated robot, in process and in
//! lock-step at hubod's period (`hubo_experiments::walking`): walks checked against the
//! simulator's truth — where the pelvis went, how low it got, that only the soles touched the
//! floor or the stair, and that it still stands 2 s after the walk.
//!
//! `HUBO_WALK_TRACE=FILE` writes one line per cycle to FILE.<period> (see `walking::walk`), for
//! looking at a walk.

#![allow(clippy::unwrap_used)] // a test: a panic is the failed test

use hubo_control::controller::Status;
use hubo_control::walk::{WalkParams, WalkerSettings};
use hubo_experiments::walking::{self, Run, Walked, stairs};
use hubo_model::Scene;
use hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT;

fn walk(params: WalkParams) -> Walked {
    walk_in(Scene::default(), params)
}

/// A shipped scene of the simulator.
fn scene(name: &str) -> Scene {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-backend/scenes");
    Scene::load(&dir.join(format!("{name}.toml"))).unwrap()
}

/// `params` walked in `scene`; `HUBO_WALK_TRACE=FILE` writes its trace to FILE.<period>.
fn walk_in(scene: Scene, params: WalkParams) -> Walked {
    let mut trace = std::env::var("HUBO_WALK_TRACE")
        .ok()
        .map(|p| std::fs::File::create(format!("{p}.{}", params.period)).unwrap());
    walking::walk(
        &Run::new(scene, params),
        trace.as_mut().map(|f| f as &mut dyn std::io::Write),
    )
    .unwrap()
}

/// Ended standing: the walk done, the pelvis never below 0.6 m and only the soles touching the
/// floor, through the walk and the 2 s after it.
fn check_standing(o: &Walked) {
    assert_eq!(o.status, Status::Done, "{o:?}");
    assert!(o.lowest > 0.6, "the pelvis fell below 0.6 m: {o:?}");
    assert!(!o.tipped, "the pelvis tipped: {o:?}");
    assert_eq!(
        o.touched, 0,
        "more than the soles touched the floor, first {:?}: {o:?}",
        o.first_touch
    );
}

/// The CI's short walk: it ends standing, about where planned, straight.
#[test]
fn a_short_slow_walk_ends_standing_where_planned() {
    let o = walk(WalkParams {
        steps: 6,
        length: 0.1,
        period: 1.0,
        ..WalkParams::default()
    });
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
    let o = walk(WalkParams {
        steps: 10,
        length: 0.25,
        period: 0.8,
        ..WalkParams::default()
    });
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
    let o = walk(WalkParams {
        steps: 7,
        length: 0.0,
        turn: 15f64.to_radians(),
        period: 0.8,
        ..WalkParams::default()
    });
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
    let o = walk(WalkParams {
        steps: 10,
        length: 0.0,
        side: 0.05,
        period: 0.8,
        ..WalkParams::default()
    });
    eprintln!("{o:?}");
    check_standing(&o);
    assert!((o.left - 0.5).abs() <= 0.05, "not 0.5 m to the left: {o:?}");
    assert!(o.forward.abs() <= 0.05, "drifted forward or back: {o:?}");
    assert!(o.yaw.abs() <= 3f64.to_radians(), "yaw drift over 3°: {o:?}");
}

/// Ended standing on the stair: the walk done, the pelvis `climbed` the stair's height (within
/// 5 cm), never more than 0.15 m below the lower of its start and end heights, only the soles
/// touching the stair and the floor.
fn check_climbed(o: &Walked, height: f64) {
    assert_eq!(o.status, Status::Done, "{o:?}");
    assert!(!o.tipped, "the pelvis tipped: {o:?}");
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
    let o = walk_in(scene("stairs"), stairs(4, 0.195, 2.0));
    eprintln!("{o:?}");
    check_climbed(&o, 4.0 * 0.195);
}

/// Four steps down it, from its top landing.
#[test]
fn four_steps_down_the_stair() {
    let o = walk_in(scene("stairs-top"), stairs(4, -0.195, 2.5));
    eprintln!("{o:?}");
    check_climbed(&o, -4.0 * 0.195);
}
