//! Runs one climb in the simulator and prints its events and outcome; the per-cycle trace goes to
//! the file given.
//!
//!     cargo run --release -p hubo-experiments --example climb_trace -- INCLINE SPACING RUNGS [TRACE] [FINGER_NM] [gate-off]

use hubo_experiments::climbing::{Run, climb};
use hubo_model::Scene;
use hubo_model::scene::Ladder;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize| args[i].parse::<f64>().expect("a number");
    let scene = Scene {
        ladder: Some(Ladder {
            incline_deg: num(0),
            rung_spacing: num(1),
            ..Ladder::default()
        }),
        ..Scene::default()
    };
    let mut run = Run::new(scene, num(2) as u32);
    if let Some(t) = args.get(4) {
        run.finger_torque = t.parse().expect("N·m");
    }
    if args.get(5).is_some_and(|a| a == "gate-off") {
        run.exec.gate = false;
    }
    let mut file = args
        .get(3)
        .map(|p| std::fs::File::create(p).expect("trace file"));
    let c = climb(
        &run,
        file.as_mut().map(|f| f as &mut dyn std::io::Write),
        &mut |_| {},
    )
    .expect("a climb");
    for e in &c.events {
        println!("{e}");
    }
    println!(
        "planned {}/{} ({:?}); completed {}; {:?}; fell {} (worst drop {:.3} m); {:.1} s; {}",
        c.planned,
        c.primitives,
        c.plan_error,
        c.completed,
        c.status,
        c.fell,
        c.worst_drop,
        c.time,
        c.stop_reason()
    );
}
