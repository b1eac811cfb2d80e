//! One run of the ladder experiments traced every half second: the pelvis's drop, the exact
//! method's s* on the simulated state (its own contact points) and, per pad, the contacts by part
//! (0 the palm or sole, 1.. a phalanx: count × summed normal force). What EXPERIMENTS.md's account
//! of the ladder's false positives comes from: the stance judged 0.1 s in is not the one the
//! robot keeps.
//!
//! `cargo run --example ladder_trace -- [TORSO_M] [GRIP_NM] [SECONDS]`
//! (defaults 0.40, 1.125 and 21).

use hubo_experiments::ladder::{self, close_grip, settings};
use hubo_ipc::wire::PAD_NAMES;
use hubo_model::{JointTable, Robot};
use hubo_stability::robot::RobotStance;
use hubo_stability::{Caps, Exact};

fn main() -> Result<(), String> {
    let arg = |i: usize, default: f64| {
        std::env::args()
            .nth(i)
            .map_or(default, |s| s.parse().expect("a number"))
    };
    let (torso, grip, seconds) = (arg(1, 0.40), arg(2, 1.125), arg(3, 21.0));
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let pose = ladder::pose(&robot, &ladder::ladder(), torso)?;
    let mut sim = ladder::start(&robot, &table, &ladder::ladder(), &pose.0, pose.1, grip)?;
    let judge = RobotStance::new(robot.clone())?;
    let cfg = settings(grip);
    let mut lp = Exact::new();
    println!(
        "torso {torso} m, fingers {grip} N·m; per pad ({}): part:count×force",
        PAD_NAMES.join(", ")
    );
    println!("    t   drop (mm)   s*     contacts");
    for k in 0..(seconds * 100.0).round() as usize {
        if k < 100 {
            close_grip(&mut sim);
        } else {
            sim.step();
        }
        if k % 50 != 9 {
            continue;
        }
        let state = sim.state();
        let e = judge.evaluate(&state, &cfg);
        let s = lp.check(&e.stance, &e.required, Caps::PerBody).scale;
        let pads: Vec<String> = state
            .contacts
            .iter()
            .map(|c| {
                let (mut n, mut f) = ([0u32; 7], [0.0f64; 7]);
                for p in &c.points[..(c.count as usize).min(c.points.len())] {
                    let part = (p.part as usize).min(6);
                    n[part] += 1;
                    f[part] += p.force;
                }
                let parts: Vec<String> = (0..7)
                    .filter(|i| n[*i] > 0)
                    .map(|i| format!("{i}:{}×{:.0}N", n[i], f[i]))
                    .collect();
                if parts.is_empty() {
                    "–".into()
                } else {
                    parts.join(",")
                }
            })
            .collect();
        println!(
            "{:6.2} {:9.1}   {:>6}  {}",
            sim.time(),
            (pose.1[2] - sim.base().translation.z) * 1e3,
            s.map_or("none".into(), |s| format!("{s:.3}")),
            pads.join(" | ")
        );
    }
    Ok(())
}
