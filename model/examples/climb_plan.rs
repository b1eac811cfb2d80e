//! Plans the mount and a climb of N rungs on a ladder and prints each primitive's result.
//!
//!     cargo run --release -p hubo-model --example climb_plan -- INCLINE SPACING RUNGS

use hubo_model::climb::{ClimbSettings, Planner, sequence, start_before};
use hubo_model::scene::Ladder;
use hubo_model::{Robot, Scene};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("a number"))
        .collect();
    let (incline, spacing, rungs) = (a[0], a[1], a[2] as u32);
    let robot = Robot::drchubo();
    let scene = Scene {
        ladder: Some(Ladder {
            incline_deg: incline,
            rung_spacing: spacing,
            ..Ladder::default()
        }),
        ..Scene::default()
    };
    let ladder = scene.ladder.clone().expect("the scene has a ladder");
    let (q, base, back) = start_before(&robot, &ladder, 0.01).unwrap_or_else(|e| panic!("{e}"));
    println!("standing {back:.2} m before the ladder");
    let settings = ClimbSettings::default();
    let prims = sequence(&ladder, &settings, rungs).unwrap_or_else(|e| panic!("{e}"));
    let mut planner =
        Planner::new(&robot, &scene, settings, &q, &base).unwrap_or_else(|e| panic!("{e}"));
    let t = std::time::Instant::now();
    let (done, err) = planner.plan(&prims, &q, &base, &mut |_| {});
    for p in &done {
        let closest = p.clearance.map_or("nothing within 5 cm".into(), |c| {
            format!(
                "{} {:.1} mm from {:?}",
                robot.links[c.link].name,
                c.distance * 1e3,
                c.part
            )
        });
        println!(
            "{:11} {:4} poses, {} tries, closest: {closest}",
            p.primitive.kind.name(),
            p.path.len(),
            p.tries,
        );
    }
    if let Some(e) = err {
        println!("stopped: {e}");
    }
    println!(
        "{} of {} primitives in {:.2} s",
        done.len(),
        prims.len(),
        t.elapsed().as_secs_f64()
    );
}
