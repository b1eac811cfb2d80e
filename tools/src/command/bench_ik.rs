//! `hubo bench ik`: the whole-body IK (`hubo_model::wbik`) beside the fixed-base
//! finite-difference IK (`hubo_model::ik`) on the same goals in the same run, and how often the
//! whole-body IK finds random reachable goal sets from the standing pose.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use hubo_ipc::slot_of;
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::drchubo_urdf::HOME_PELVIS_HEIGHT;
use hubo_model::ladder_pose::FourPoint;
use hubo_model::scene::Ladder;
use hubo_model::wbik::{RandomGoals, Solver, Tolerances, WbikError};
use hubo_model::{Robot, ik};
use hubo_tools::stats::Summary;
use nalgebra::Isometry3;
use serde_json::json;

/// Times `solve` `samples` times; returns the time summary (µs) and its last result.
fn timed<T>(samples: usize, mut solve: impl FnMut() -> T) -> (Summary, T) {
    let mut us = Vec::with_capacity(samples);
    let mut last = None;
    for _ in 0..samples {
        let t = Instant::now();
        let r = solve();
        us.push(t.elapsed().as_secs_f64() * 1e6);
        last = Some(r);
    }
    (
        Summary::of(&mut us).expect("at least one sample"),
        last.expect("at least one sample"),
    )
}

/// Runs the benchmark: `samples` timed solves of each IK, `sets` random goal sets.
pub fn run(samples: usize, sets: usize, as_json: bool) -> Result<ExitCode> {
    if samples == 0 || sets == 0 {
        bail!("--samples and --sets must be at least 1");
    }
    let robot = Robot::drchubo();
    let mut solver = Solver::new(&robot);
    let standing = [0.0; NUM_SLOTS];
    let home = Isometry3::translation(0.0, 0.0, HOME_PELVIS_HEIGHT);
    let fp = FourPoint::on(&robot, &Ladder::default(), 0, 4).map_err(anyhow::Error::msg)?;
    let goals = fp.goals();

    // 1. One four-point ladder pose from the standing pose, both solvers, one after the other.
    let (wb_time, wb) = timed(samples, || {
        solver.solve(&goals, &standing, &home, Tolerances::default())
    });
    let wb = wb.context("the whole-body IK did not reach the four-point pose")?;
    // The finite-difference IK moves the arm and leg joints with the pelvis held where the
    // four-point pose puts it upright (it has no floating base).
    let slots: Vec<usize> = [
        "HY", "HR", "HP", "KN", "AP", "AR", "SP", "SR", "SY", "EB", "WY", "WR", "WP",
    ]
    .iter()
    .flat_map(|j| ["R", "L"].map(|s| slot_of(&format!("{s}{j}"))))
    .collect::<Option<_>>()
    .context("a joint name")?;
    let fd_goals: Vec<ik::Goal> = goals
        .supports
        .iter()
        .map(|g| ik::Goal {
            link: g.link,
            pose: g.pose,
        })
        .collect();
    let (fd_time, fd) = timed(samples, || {
        ik::solve(&robot, &fp.pelvis, &standing, &slots, &fd_goals)
    });
    let fd_result = match &fd {
        Ok(_) => "reached".to_owned(),
        Err(e) => e.to_string(),
    };

    // 2. Random reachable goal sets from the standing pose: both feet, the COM (x, y), both
    // palms, made by forward kinematics of random joint vectors and pelvis poses.
    let mut sampler = RandomGoals::new(11);
    // One long attempt; then short attempts and many restarts, which find more for the time.
    let restarts = [(0usize, 200usize), (60, 40)];
    let mut converged = [0usize; 2];
    let mut random_time = [Vec::new(), Vec::new()];
    for k in 0..sets {
        let (set, ..) = sampler.next(&mut solver);
        for (i, (r, iterations)) in restarts.iter().enumerate() {
            let tol = Tolerances {
                max_iterations: *iterations,
                ..Tolerances::default()
            };
            let t = Instant::now();
            let out = solver.solve_with_restarts(&set, &standing, &home, tol, *r);
            random_time[i].push(t.elapsed().as_secs_f64() * 1e6);
            match out {
                Ok(_) => converged[i] += 1,
                Err(WbikError::NotConverged { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
        if !as_json {
            eprint!("\rrandom goal sets: {}/{sets}", k + 1);
        }
    }
    let random: Vec<_> = restarts
        .iter()
        .zip(converged)
        .zip(random_time.iter_mut())
        .map(|(((r, it), c), t)| {
            json!({"restarts": r, "iterations_per_attempt": it, "converged": c, "of": sets,
                "time_us": Summary::of(t).map(|s| s.json())})
        })
        .collect();
    let v = json!({
        "four_point_ladder": {
            "whole_body": {"time_us": wb_time.json(), "iterations": wb.iterations,
                "position_m": wb.position_m, "angle_rad": wb.angle_rad},
            "finite_difference_fixed_base": {"time_us": fd_time.json(), "result": fd_result},
            "samples": samples,
        },
        "random_from_standing": random,
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!();
    println!(
        "one four-point ladder pose from the standing pose, {samples} solves each, µs:\n{:<52} {:>9} {:>9} {:>9}",
        "", "p50", "p99", "max"
    );
    for (name, s) in [
        (
            "whole-body IK (floating pelvis, priorities, SDLS)",
            &wb_time,
        ),
        (
            "finite-difference IK (pelvis fixed where it belongs)",
            &fd_time,
        ),
    ] {
        println!("{name:<52} {:>9.0} {:>9.0} {:>9.0}", s.p50, s.p99, s.max);
    }
    println!(
        "whole-body IK: {} iterations, {:.2e} m, {:.2e} rad; finite-difference IK: {fd_result}",
        wb.iterations, wb.position_m, wb.angle_rad
    );
    println!("random reachable goal sets (feet, COM x/y, palms) from the standing pose:");
    for ((r, it), (c, t)) in restarts.iter().zip(converged.iter().zip(&mut random_time)) {
        let s = Summary::of(t).context("no sets")?;
        println!(
            "  {r:>2} restarts of {it:>3} iterations: {c}/{sets} converged ({:.1} %), time per set p50 {:.1} ms, max {:.0} ms",
            100.0 * *c as f64 / sets as f64,
            s.p50 * 1e-3,
            s.max * 1e-3
        );
    }
    Ok(ExitCode::SUCCESS)
}
