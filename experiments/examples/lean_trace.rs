//! One run of `zmp-lean` traced each simulated second: the model's COM and the simulator's own,
//! the soles' toe edge, the sole tilt, the ankle's deflection and the CoP from the foot FT
//! sensors, all in the world's x (forward). What EXPERIMENTS.md's reasons for the gap between
//! the planned prediction and the simulated fall come from.
//!
//! `cargo run --release -p hubo-experiments --example lean_trace -- [LEAN_DEG] [ARMS_RAD]`
//! (defaults 9.1 and 0.40).

use hubo_experiments::lockstep::{Sim, standing_base, start_at};
use hubo_ipc::slot_of;
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use nalgebra::{Point3, Vector3};

fn main() {
    let arg = |i: usize, default: f64| {
        std::env::args()
            .nth(i)
            .map_or(default, |s| s.parse().expect("a number"))
    };
    let (lean, arms) = (arg(1, 9.1).to_radians(), arg(2, 0.40));
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let slot = |n: &str| slot_of(n).expect("a Hubo-ACH joint");
    let mut q = [0.0; hubo_ipc::wire::NUM_SLOTS];
    for (j, v) in [("RHP", lean), ("LHP", lean), ("RAP", -lean), ("LAP", -lean)] {
        q[slot(j)] = v;
    }
    let scene = start_at(Scene::default(), &table, &q, standing_base(&robot, &q));
    let mut sim = Sim::new(&robot, &table, &scene, SimConfig::default()).expect("the scene");
    let pad = robot.link("r_foot_pad").expect("soles");
    let shoulders = [slot("RSP"), slot("LSP")];
    println!("   t  arms   model COM  sim COM   toe edge  CoP (FT)  sole tilt  ankle − ref");
    for k in 1..=1500 {
        if k > 100 {
            sim.slew(&shoulders, -arms, 0.1);
        }
        sim.step();
        let tilt = sim.sole_tilt().to_degrees();
        if k % 100 != 0 && tilt < 10.0 {
            continue;
        }
        let m = sim.measured();
        let poses = robot.forward_kinematics(&m.position, &sim.base());
        let com = robot.center_of_mass(&poses);
        let (true_com, _) = sim.true_center_of_mass();
        let toe = poses[pad] * Point3::new(0.11, 0.0, -0.005);
        let (mut cop, mut load) = (0.0, 0.0);
        for (i, sensor) in [(2, "r_ankle_ft"), (3, "l_ankle_ft")] {
            let frame = poses[robot.link(sensor).expect("FT frames")];
            let (f, t) = (Vector3::from(m.ft[i].force), Vector3::from(m.ft[i].torque));
            if let Some(c) = hubo_stability::zmp::cop_from_ft(&f, &t, 0.14, 5.0) {
                let fz = (frame.rotation * f).z;
                cop += (frame * Point3::from(c)).x * fz;
                load += fz;
            }
        }
        println!(
            "{:5.2} {:5.3}  {:+.4}   {:+.4}   {:+.4}   {:+.4}   {:6.3}°   {:+.5}",
            sim.time(),
            -sim.reference(shoulders[0]),
            com.x,
            true_com[0],
            toe.x,
            cop / load.max(1.0),
            tilt,
            m.position[slot("RAP")] - sim.reference(slot("RAP")),
        );
        if tilt >= 10.0 {
            println!("fell: a sole turned past 10°");
            return;
        }
    }
    println!("stood");
}
