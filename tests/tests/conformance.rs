//! The Backend contract (`hubo_tests::conformance`) on the kinematic and simulated robots; the CAN
//! backend runs the same body against hubo-vboards on vcan (`vcan.rs`).

use hubo_ipc::slot_of;
use hubo_model::{JointTable, Robot, Scene};
use hubo_tests::conformance::{Clock, Spec, check};

#[global_allocator]
static ALLOC: hubo_tests::alloc::Counting = hubo_tests::alloc::Counting;

fn all_joints(table: &JointTable) -> Vec<usize> {
    (0..hubo_ipc::NUM_SLOTS)
        .filter(|s| table.limits(*s).is_some())
        .collect()
}

#[test]
fn the_kinematic_backend_keeps_the_contract() {
    let table = JointTable::drchubo();
    let spec = Spec {
        moving: all_joints(&table),
        table: table.clone(),
        dt: 0.01,
        alloc_budget_per_cycle: 0.0,
        resolution: 0.0,
        speed_margin: 0.0,
        clock: Clock::Simulated,
    };
    let r = check(&mut hubo_drivers::KinematicBackend::new(&table), &spec)
        .unwrap_or_else(|e| panic!("{e}"));
    println!("kinematic: {r:?}");
    // It moves exactly at the limit, never beyond.
    assert!((r.fastest_step - 1.0).abs() < 1e-6, "{r:?}");
}

/// rapier allocates inside its step (BENCHMARKS.md §4): measured 320.04 per 10 ms cycle of 10
/// physics steps, standing and moving the arms (the test prints it); the budget leaves 3 %, so
/// one more allocation per physics step shows here.
const SIM_ALLOCATIONS_PER_CYCLE: f64 = 330.0;

/// The thesis's servo (eqs. 3.5–3.8) is a PID on position with no velocity saturation: following
/// a ramp at the limit it lags at the start and catches up, one step up to this fraction faster
/// than the limit (measured 1.23 × the limit, LSR; the test prints it).
const SIM_SPEED_MARGIN: f64 = 0.25;

#[test]
fn the_sim_backend_keeps_the_contract_within_its_allocation_budget() {
    let table = JointTable::drchubo();
    // The arms and the neck: a standing robot that moved its legs would fall, and the contract
    // would be about the fall.
    let moving = ["LSP", "LSR", "LEB", "RSP", "RSR", "REB", "NKY"]
        .map(|n| slot_of(n).expect("a joint"))
        .to_vec();
    let spec = Spec {
        moving,
        table: table.clone(),
        dt: 0.01,
        alloc_budget_per_cycle: SIM_ALLOCATIONS_PER_CYCLE,
        resolution: 0.0,
        speed_margin: SIM_SPEED_MARGIN,
        clock: Clock::Simulated,
    };
    let mut sim = hubo_sim::SimBackend::new(
        &Robot::drchubo(),
        &table,
        &Scene::default(),
        hubo_sim::SimConfig::default(),
    )
    .expect("the default scene");
    let r = check(&mut sim, &spec).unwrap_or_else(|e| panic!("{e}"));
    println!("sim: {r:?}");
}
