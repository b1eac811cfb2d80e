//! `hubo traj run FILE [--wait]`, `hubo traj cancel`, `hubo traj check FILE`: trajectories that
//! hubod runs inside its loop (so their timing does not depend on this client).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use hubo_ipc::wire::{TrajRequest, traj_op};
use hubo_ipc::{Instance, JOINT_NAMES, NUM_SLOTS};
use hubo_model::{JointLimits, JointTable, Trajectory};
use hubo_tools::connect::Client;
use serde_json::json;

/// `hubo traj run|cancel|check`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "File formats (CSV `t,JOINT,...`, TOML, JSON): see the model crate's `trajectory` module.\nWith hubod running, the limits and the start (current) position are its own; without, the\nbuilt-in DRC-Hubo table (or --limits FILE) and the home position."
)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand, Debug)]
enum What {
    /// Send a trajectory file to hubod to run (it validates it first; nothing moves if invalid).
    Run {
        /// The trajectory (.csv, .toml or .json).
        file: PathBuf,
        /// Wait until it ends, with a progress bar; exit 1 if it aborts.
        #[arg(long)]
        wait: bool,
        /// Path tolerance for every joint, rad (overrides the file's).
        #[arg(long, value_name = "RAD")]
        path_tolerance: Option<f64>,
        /// Goal tolerance for every joint, rad (overrides the file's).
        #[arg(long, value_name = "RAD")]
        goal_tolerance: Option<f64>,
        /// How long after its end the goal may still be reached, s.
        #[arg(long, default_value_t = 1.0, value_name = "S")]
        goal_time: f64,
        /// JSON result (with --wait) instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Cancel the running trajectory: its joints hold where they are.
    Cancel,
    /// A walking pattern (thesis §3.1.1: LIPM/ZMP, cycloidal swing, leg IK): run it, or --out FILE.
    Walk {
        /// Steps (the last brings the trailing foot alongside).
        #[arg(long, default_value_t = 4)]
        steps: usize,
        /// Step length, m.
        #[arg(long, default_value_t = 0.1)]
        length: f64,
        /// Swing-foot lift, m.
        #[arg(long, default_value_t = 0.04)]
        height: f64,
        /// Pelvis height while walking, m (straight legs: 0.89).
        #[arg(long, default_value_t = 0.84)]
        hip_height: f64,
        /// Write the trajectory as CSV instead of running it.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// Wait until it ends, with a progress bar.
        #[arg(long)]
        wait: bool,
        /// JSON result.
        #[arg(long)]
        json: bool,
    },
    /// Validate a trajectory file: times, joints, limits, and the speed of the interpolated path.
    Check {
        /// The trajectory (.csv, .toml or .json).
        file: PathBuf,
        /// Without hubod: check against this joint table (default: the built-in DRC-Hubo one).
        #[arg(long)]
        limits: Option<PathBuf>,
        /// JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let (file, limits, as_json) = match args.what {
        What::Check { file, limits, json } => (file, limits, json),
        What::Cancel => {
            return send(instance, cancel_request()).map(|(ok, msg)| {
                println!("{msg}");
                if ok {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            });
        }
        What::Run {
            file,
            wait,
            path_tolerance,
            goal_tolerance,
            goal_time,
            json,
        } => {
            return run_file(
                instance,
                &file,
                wait,
                path_tolerance,
                goal_tolerance,
                goal_time,
                json,
            );
        }
        What::Walk {
            steps,
            length,
            height,
            hip_height,
            out,
            wait,
            json,
        } => {
            let params = hubo_model::walk::WalkParams {
                steps,
                length,
                height,
                hip_height,
                ..hubo_model::walk::WalkParams::default()
            };
            let w = hubo_model::walk::plan(&params).map_err(|e| anyhow::anyhow!("{e}"))?;
            let t = w.trajectory;
            if let Some(path) = out {
                std::fs::write(&path, csv_of(&t))
                    .with_context(|| format!("writing {}", path.display()))?;
                println!(
                    "wrote {}: {} steps, {} waypoints, {:.2} s",
                    path.display(),
                    steps,
                    t.times.len(),
                    t.duration()
                );
                return Ok(ExitCode::SUCCESS);
            }
            return run_trajectory(instance, "walk", t, wait, 1.0, json);
        }
    };
    let name = file.display().to_string();
    let text = std::fs::read_to_string(&file).with_context(|| format!("reading {name}"))?;
    // The daemon's limits and position when it runs; else a table and home.
    let (table, start, against) = match Client::connect(instance, "traj-check")
        .and_then(|c| c.current(Duration::from_secs(1)))
    {
        Ok(f) if limits.is_none() => {
            let mut t = [None; NUM_SLOTS];
            let mut q = [0.0; NUM_SLOTS];
            for s in 0..NUM_SLOTS {
                let j = &f.joints[s];
                if j.flags & hubo_ipc::wire::joint_flags::ACTIVE != 0 {
                    t[s] = Some(JointLimits {
                        lower: j.lower,
                        upper: j.upper,
                        velocity: j.max_velocity,
                        torque: f64::NAN,
                    });
                }
                q[s] = j.position;
            }
            (
                t,
                q,
                format!(
                    "hubod '{}' (its limits, from its current position)",
                    instance.name()
                ),
            )
        }
        _ => {
            let table = match &limits {
                Some(p) => JointTable::load(p)?,
                None => JointTable::drchubo(),
            };
            (
                *table.slots(),
                [0.0; NUM_SLOTS],
                format!(
                    "the {} joint table, from home (no hubod running)",
                    table.variant()
                ),
            )
        }
    };
    let result =
        Trajectory::parse(&text, &name).and_then(|t| t.validate(&table, &start, &name).map(|_| t));
    match result {
        Ok(t) => {
            let joints: Vec<&str> = t.joints.iter().map(|s| JOINT_NAMES[*s]).collect();
            if as_json {
                println!(
                    "{}",
                    json!({"file": name, "valid": true, "against": against, "points": t.times.len(), "joints": joints, "duration_s": t.duration(), "interpolation": format!("{:?}", t.interpolation).to_lowercase()})
                );
            } else {
                println!(
                    "{name}: valid against {against}: {} points, {} joints ({}), {:.2} s, {:?} interpolation",
                    t.times.len(),
                    joints.len(),
                    joints.join(" "),
                    t.duration(),
                    t.interpolation
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            if as_json {
                println!(
                    "{}",
                    json!({"file": name, "valid": false, "against": against, "line": e.line, "column": e.column, "reason": e.reason})
                );
            } else {
                eprintln!("{e}");
            }
            Ok(ExitCode::from(1))
        }
    }
}

fn cancel_request() -> Box<TrajRequest> {
    TrajRequest::boxed(traj_op::CANCEL)
}

/// Sends `req`; (taken, hubod's message) and the id it went with.
fn send(instance: &Instance, req: Box<TrajRequest>) -> Result<(bool, String)> {
    send_with_id(instance, req).map(|(ok, msg, _)| (ok, msg))
}

fn send_with_id(instance: &Instance, req: Box<TrajRequest>) -> Result<(bool, String, u64)> {
    let endpoint = hubo_ipc::Endpoint::new(instance, &format!("traj-{}", std::process::id()))?;
    let mut client = endpoint.traj_client()?;
    let reply = client.call(*req, Duration::from_secs(3))?;
    Ok((
        reply.status() == Some(hubo_ipc::wire::CommandStatus::Ok),
        reply.message().to_owned(),
        reply.id,
    ))
}

fn run_file(
    instance: &Instance,
    file: &Path,
    wait: bool,
    path_tol: Option<f64>,
    goal_tol: Option<f64>,
    goal_time: f64,
    as_json: bool,
) -> Result<ExitCode> {
    let name = file.display().to_string();
    let text = std::fs::read_to_string(file).with_context(|| format!("reading {name}"))?;
    let mut t = match Trajectory::parse(&text, &name) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return Ok(ExitCode::from(1));
        }
    };
    for (v, out) in [
        (path_tol, &mut t.path_tolerance),
        (goal_tol, &mut t.goal_tolerance),
    ] {
        if let Some(x) = v {
            anyhow::ensure!(x.is_finite() && x > 0.0, "tolerance {x}: must be > 0 rad");
            out.iter_mut().for_each(|o| *o = x);
        }
    }
    run_trajectory(instance, &name, t, wait, goal_time, as_json)
}

/// A trajectory as CSV (`t,JOINT,...,JOINT:v,...`).
fn csv_of(t: &Trajectory) -> String {
    let names: Vec<&str> = t.joints.iter().map(|s| JOINT_NAMES[*s]).collect();
    let mut out = format!(
        "t,{},{}\n",
        names.join(","),
        names
            .iter()
            .map(|n| format!("{n}:v"))
            .collect::<Vec<_>>()
            .join(",")
    );
    for k in 0..t.times.len() {
        let row: Vec<String> = std::iter::once(format!("{:.4}", t.times[k]))
            .chain(t.positions[k].iter().map(|v| format!("{v:.6}")))
            .chain(t.velocities[k].iter().map(|v| format!("{v:.6}")))
            .collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// Sends `t` to hubod and, with `wait`, follows it to its end.
fn run_trajectory(
    instance: &Instance,
    name: &str,
    t: Trajectory,
    wait: bool,
    goal_time: f64,
    as_json: bool,
) -> Result<ExitCode> {
    anyhow::ensure!(
        goal_time.is_finite() && (0.0..=60.0).contains(&goal_time),
        "--goal-time {goal_time}: must be 0-60 s"
    );
    let client = Client::connect(instance, "traj-run")?;
    let (ok, msg, id) = send_with_id(
        instance,
        t.to_request(goal_time)
            .map_err(|e| anyhow::anyhow!(e.reason))?,
    )?;
    if !ok {
        // hubod names the point; show the file's line for it.
        let point: Option<usize> = msg
            .strip_prefix("point ")
            .and_then(|r| r.split(':').next())
            .and_then(|n| n.trim().parse().ok());
        let line = point.and_then(|p| t.lines.get(p.wrapping_sub(1))).copied();
        eprintln!(
            "{name}{}: refused by hubod: {msg}",
            line.map(|l| format!(":{l}")).unwrap_or_default()
        );
        return Ok(ExitCode::from(1));
    }
    if !as_json {
        println!("{msg}");
    }
    if !wait {
        return Ok(ExitCode::SUCCESS);
    }
    use hubo_ipc::wire::traj_status as st;
    let mut seq = client.current(Duration::from_secs(1))?.header.seq;
    let started = std::time::Instant::now();
    // A progress bar on a terminal, redrawn ten times a second.
    let bar_shown = !as_json && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut drawn = std::time::Instant::now() - Duration::from_secs(1);
    let mut seen = false;
    loop {
        let f = client.next(seq, Duration::from_secs(2))?;
        seq = f.header.seq;
        let Some(p) = f.traj.iter().find(|t| t.id == id).copied() else {
            anyhow::ensure!(
                !seen,
                "trajectory {id} was replaced, and its record with it"
            );
            anyhow::ensure!(
                started.elapsed() < Duration::from_secs(5),
                "hubod did not start trajectory {id}"
            );
            continue;
        };
        seen = true;
        if bar_shown && (drawn.elapsed() >= Duration::from_millis(100) || p.status != st::RUNNING) {
            drawn = std::time::Instant::now();
            let frac = if p.duration_s > 0.0 {
                (p.time_s / p.duration_s).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let bar = (frac * 30.0).round() as usize;
            eprint!(
                "\r[{}{}] {:5.2}/{:.2} s  point {}/{}  {}   ",
                "=".repeat(bar),
                " ".repeat(30 - bar),
                p.time_s.min(p.duration_s),
                p.duration_s,
                p.point,
                t.times.len(),
                st::NAMES.get(p.status as usize).unwrap_or(&"?")
            );
        }
        if p.status != st::RUNNING {
            if bar_shown {
                eprintln!();
            }
            let joint = (p.error_slot >= 0).then(|| JOINT_NAMES[p.error_slot as usize]);
            let status = st::NAMES.get(p.status as usize).copied().unwrap_or("?");
            if as_json {
                println!(
                    "{}",
                    json!({"id": id, "status": status, "time_s": p.time_s, "duration_s": p.duration_s, "points_passed": p.point, "error_joint": joint, "error_rad": joint.map(|_| p.error)})
                );
            } else if let Some(j) = joint {
                println!(
                    "trajectory {status}: {j} was {:.4} rad from where it should be (tolerance broken); the joints hold",
                    p.error
                );
            } else {
                println!("trajectory {status} after {:.2} s", p.time_s);
            }
            return Ok(if p.status == st::SUCCEEDED {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            });
        }
    }
}
