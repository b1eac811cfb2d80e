//! The thesis's hull methods on the ladder's simulated stances, two ways: qhull's 6-D hull of the
//! enumerated partial Minkowski sums (as the stability process runs them) and the LP that decides
//! membership in the same set (`Exact::within_partial_sum`, what the ladder experiments use).
//! Over Table 6.4's grid (hand scales 1–9 × foot scales 0.1–10), it counts where they disagree
//! and where qhull could not build the hull at all. What EXPERIMENTS.md's account of Table 6.4's
//! once non-monotone depth-2 rows comes from.
//!
//! `cargo run --example hull_vs_lp -- [TORSO_M]...` (default 0.35;
//! Table 6.4's are 0.25 0.35 0.45 0.55; a few minutes each: qhull builds 378 hulls).

use hubo_experiments::ladder::{self, close_grip, scaled, settings};
use hubo_model::{JointTable, Robot};
use hubo_stability::Exact;
use hubo_stability::hull::{Hull, linear_points, minkowski_points, minkowski_size};
use hubo_stability::robot::RobotStance;

fn main() -> Result<(), String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let judge = RobotStance::new(robot.clone())?;
    let mut lp = Exact::new();
    // Table 6.4's distances and the grip that barely held at each (EXPERIMENTS.md).
    let grips = [(0.25, 1.337), (0.35, 0.773), (0.45, 1.166), (0.55, 0.887)];
    let mut asked: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .map_err(|_| format!("'{a}' is not a torso distance in m"))
        })
        .collect::<Result<_, _>>()?;
    if asked.is_empty() {
        asked.push(0.35);
    }
    for torso in asked {
        let Some(&(_, grip)) = grips.iter().find(|g| (g.0 - torso).abs() < 1e-9) else {
            return Err(format!(
                "torso {torso} m: must be one of 0.25, 0.35, 0.45, 0.55"
            ));
        };
        let pose = ladder::pose(&robot, &ladder::ladder(), torso)?;
        let mut sim = ladder::start(&robot, &table, &ladder::ladder(), &pose.0, pose.1, grip)?;
        for _ in 0..10 {
            close_grip(&mut sim);
        }
        let e = judge.evaluate(&sim.state(), &settings(grip));
        println!(
            "torso {torso} m: partial sums of depth 2, 3, 4 have {} points",
            [2, 3, 4]
                .map(|k| minkowski_size(&e.stance, k).to_string())
                .join(", ")
        );
        let (mut compared, mut disagree, mut failed) = ([0; 2], [0; 2], [0; 2]);
        for hands in 1..=9 {
            for k in 0..=20 {
                let feet = 0.1 * 100f64.powf(k as f64 / 20.0);
                let s = scaled(&e.stance, feet, hands as f64);
                for depth in 1..=2 {
                    let points = if depth == 1 {
                        linear_points(&s)
                    } else {
                        minkowski_points(&s, 2, usize::MAX).map(|(p, _)| p)
                    };
                    let hull = match points
                        .map_err(|e| e.to_string())
                        .and_then(|p| Hull::new(&p).map_err(|e| e.to_string()))
                    {
                        Ok(h) => h,
                        Err(why) => {
                            failed[depth - 1] += 1;
                            if failed[depth - 1] <= 3 {
                                println!(
                                    "  torso {torso} m, depth {depth}, hands ×{hands}, feet ×{feet:.2}: qhull failed: {why}"
                                );
                            }
                            continue;
                        }
                    };
                    let by_lp = lp.within_partial_sum(&s, &e.required, depth);
                    let margin = hull.margin(&e.required);
                    compared[depth - 1] += 1;
                    if by_lp != Some(margin > 0.0) {
                        disagree[depth - 1] += 1;
                        if disagree[depth - 1] <= 3 {
                            println!(
                                "  torso {torso} m, depth {depth}, hands ×{hands}, feet ×{feet:.2}: LP {by_lp:?}, qhull margin {margin:.3e} ({} points, {} facets)",
                                hull.points,
                                hull.facets()
                            );
                        }
                    }
                }
            }
        }
        println!(
            "torso {torso} m, grip {grip} N·m ({} contacts, {} bodies): LP and qhull disagree at depth 1 on {} of {}, at depth 2 on {} of {}; qhull failed on {} and {} more",
            e.stance.contacts.len(),
            e.stance.bodies.len(),
            disagree[0],
            compared[0],
            disagree[1],
            compared[1],
            failed[0],
            failed[1]
        );
    }
    Ok(())
}
