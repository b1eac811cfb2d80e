//! `hubo climb`: mount a ladder and climb it, every change of stance gated by the stability
//! estimate (issue 17).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use hubo_control::climb::{Climber, ExecSettings, Status};
use hubo_experiments::climb_map;
use hubo_experiments::climbing::{self, Progress};
use hubo_ipc::wire::{NUM_SLOTS, RefKind, RefMode, backend_kind};
use hubo_ipc::{Instance, JOINT_NAMES, Pose};
use hubo_model::climb::{ClimbSettings, Planned, Planner, sequence};
use hubo_model::scene::Ladder;
use hubo_model::{JointTable, Robot, Scene};
use hubo_stability::gate::GateSettings;
use hubo_stability::robot::StanceSettings;
use serde_json::json;

use hubo_tools::connect::Client;

/// The most robot time one update of the climber covers, s (two of hubod's periods).
const MAX_STEP_S: f64 = 0.02;

/// `hubo climb [--rungs N] [--ladder FILE | --incline DEG --spacing M] [--lockstep] ...`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "The climb is the thesis's (§5.2): placeHands, placeLFoot, placeRFoot mount the ladder, then\n\
moveLHand, moveRHand, moveLFoot, moveRFoot climb each rung. Each is planned as whole-body IK\n\
poses a centimetre apart that keep the other limbs on their rungs and every link 1 cm clear of\n\
the ladder. Before a limb leaves a hold, the exact stability method judges the stance that\n\
remains; the limb goes only if s* is within the margin. On the way the live stance is watched,\n\
and the climb stops and holds if it fails. A refused change is never attempted.\n\
\n\
Through hubod (the default) it climbs the ladder of hubod's scene, in real time, from where the\n\
robot stands: the scenes of `hubo ladder grid` start the robot 15 cm before the ladder, ready.\n\
The references are streamed: if `hubo climb` dies, hubod holds the joints where they were.\n\
--lockstep runs its own simulator instead (no hubod), as fast as the CPU allows.\n\
\n\
On the CAN backend it refuses unless --i-mean-the-robot: climbing has only ever run in the\n\
simulator; hardware climbing is for a later day.\n\
\n\
Examples: hubo ladder grid --out ladders\n\
          hubod --backend sim --scene ladders/ladder-70deg-20cm.toml &   hubo climb --rungs 2\n\
          hubo climb --lockstep --incline 70 --spacing 0.2 --rungs 2 --finger-torque 1"
)]
pub struct Args {
    #[command(subcommand)]
    what: Option<Sub>,
    /// Rungs to climb after mounting.
    #[arg(long, default_value_t = 2, value_name = "N")]
    rungs: u32,
    /// The ladder: a scene file with a [ladder] (with hubod: must be hubod's).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["incline", "spacing"])]
    ladder: Option<PathBuf>,
    /// The ladder's incline from the floor, degrees (the other values: the default ladder's).
    #[arg(long, value_name = "DEG")]
    incline: Option<f64>,
    /// The ladder's rung spacing, m.
    #[arg(long, value_name = "M")]
    spacing: Option<f64>,
    /// Run in a simulator of its own, in lock-step (no hubod).
    #[arg(long)]
    lockstep: bool,
    /// The fingers' torque limit, N·m: what the gate takes each phalanx to hold, and with
    /// --lockstep the simulated motors' [the joint table's: 4].
    #[arg(long, value_name = "NM")]
    finger_torque: Option<f64>,
    /// The gate's margin: a limb may leave if s* of the stance that remains is at most this.
    #[arg(long, default_value_t = GateSettings::default().max_scale, value_name = "S")]
    margin: f64,
    /// `off`: every change goes ahead whatever the gate says (to measure the gate; not on CAN).
    #[arg(long, value_enum, default_value = "on", value_name = "ON_OFF")]
    gate: OnOff,
    /// Climb on the CAN backend (never tried on hardware).
    #[arg(long)]
    i_mean_the_robot: bool,
    /// The outcome (and every event) as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum OnOff {
    On,
    Off,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Gates {
    On,
    Off,
    Both,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Emit {
    /// A GNU parallel command line over ssh (hosts in hosts.txt).
    Parallel,
    /// A Slurm job-array script.
    Slurm,
}

#[derive(clap::Subcommand, Debug)]
enum Sub {
    /// Climb every ladder of a grid folder in lock-step over this machine's cores, then draw the
    /// success map; resumable (ladders with a result are not run again).
    #[command(
        after_help = "Each ladder's result is a JSON file of its own (RESULTS/gate-on/STEM.json), written whole or\n\
not at all, so an interrupted sweep goes on where it stopped when run again. --emit prints the\n\
same sweep as a GNU parallel command over ssh or a Slurm job-array script instead of running it;\n\
their results land in the same folders, and `hubo climb map` draws them.\n\
\n\
The thesis's planner counted a ladder solved when all 7 primitives were found (the mount and one\n\
rung), hence --rungs 1.\n\
\n\
Example: hubo ladder grid --out ladders && hubo climb sweep --grid ladders --results climb-results"
    )]
    Sweep {
        /// The grid's scene files (`hubo ladder grid --out DIR`).
        #[arg(long, value_name = "DIR", default_value = "ladders")]
        grid: PathBuf,
        /// Where each ladder's result goes, and the map.
        #[arg(long, value_name = "DIR", default_value = "climb-results")]
        results: PathBuf,
        /// The gate on, off (to measure its worth), or both sweeps.
        #[arg(long, value_enum, default_value = "both")]
        gate: Gates,
        /// Rungs after mounting.
        #[arg(long, default_value_t = 1, value_name = "N")]
        rungs: u32,
        /// Climbs at once [every core].
        #[arg(long, value_name = "N")]
        jobs: Option<u16>,
        /// Print the sweep for a scheduler instead of running it.
        #[arg(long, value_enum)]
        emit: Option<Emit>,
    },
    /// Draw the success map (SVG, Markdown, CSV, JSON) of the results in a folder.
    Map {
        /// The results folder (of `hubo climb sweep`, or of runs made elsewhere).
        #[arg(long, value_name = "DIR", default_value = "climb-results")]
        results: PathBuf,
    },
}

/// The scene with the ladder the arguments name, if they name one: a scene file whole (its
/// floor too), or the default ladder with the incline and spacing given.
fn ladder_of(args: &Args) -> Result<Option<Scene>> {
    if let Some(path) = &args.ladder {
        let scene = Scene::load(path)?;
        if scene.ladder.is_none() {
            bail!("--ladder {}: the scene has no [ladder]", path.display());
        }
        return Ok(Some(scene));
    }
    if args.incline.is_none() && args.spacing.is_none() {
        return Ok(None);
    }
    let d = Ladder::default();
    let scene = Scene {
        ladder: Some(Ladder {
            incline_deg: args.incline.unwrap_or(d.incline_deg),
            rung_spacing: args.spacing.unwrap_or(d.rung_spacing),
            ..d
        }),
        ..Scene::default()
    };
    // The scene's own checks name the field, the value and the limit.
    scene.validate()?;
    Ok(Some(scene))
}

fn settings(args: &Args) -> Result<(ExecSettings, GateSettings, f64)> {
    let gate = GateSettings {
        max_scale: args.margin,
    };
    if let Err((key, value, limit)) = gate.validate() {
        bail!("--margin = {value}: {limit} ({key})");
    }
    let torque = args.finger_torque.unwrap_or(climbing::FINGER_TORQUE);
    if !(torque.is_finite() && torque > 0.0 && torque <= 100.0) {
        bail!("--finger-torque = {torque}: must be above 0 and at most 100 N·m");
    }
    let exec = ExecSettings {
        gate: args.gate == OnOff::On,
        ..ExecSettings::default()
    };
    Ok((exec, gate, torque))
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    match args.what {
        Some(Sub::Sweep {
            grid,
            results,
            gate,
            rungs,
            jobs,
            emit,
        }) => return sweep(&grid, &results, gate, rungs, jobs, emit),
        Some(Sub::Map { results }) => return map(&results, ""),
        None => {}
    }
    let (exec, gate, torque) = settings(&args)?;
    let ladder = ladder_of(&args)?;
    if args.lockstep {
        let scene = ladder.unwrap_or_else(|| Scene {
            ladder: Some(Ladder::default()),
            ..Scene::default()
        });
        return lockstep(&args, scene, exec, gate, torque);
    }
    through_hubod(
        instance,
        &args,
        ladder.and_then(|s| s.ladder),
        exec,
        gate,
        torque,
    )
}

fn planned_line(p: &Planned) -> String {
    format!(
        "planned {:11} {:3} poses ({} {})",
        p.primitive.kind.name(),
        p.path.len(),
        p.tries,
        if p.tries == 1 { "try" } else { "tries" }
    )
}

fn lockstep(
    args: &Args,
    scene: Scene,
    exec: ExecSettings,
    gate: GateSettings,
    torque: f64,
) -> Result<ExitCode> {
    let mut run = climbing::Run::new(scene, args.rungs);
    run.exec = exec;
    run.gate = gate;
    run.finger_torque = torque;
    let shown = !args.json;
    let c = climbing::climb(&run, None, &mut |p| {
        if shown {
            match p {
                Progress::Planned(p) => eprintln!("{}", planned_line(p)),
                Progress::Event(e) => eprintln!("{e}"),
            }
        }
    })
    .map_err(anyhow::Error::msg)?;
    if args.json {
        println!("{}", climbing::report(&run, &c));
    } else {
        if let Some(e) = &c.plan_error {
            println!("planning stopped: {e}");
        }
        println!(
            "{}: {} of {} primitives in {:.1} s of simulated time{}",
            c.stop_reason(),
            c.completed,
            c.primitives,
            c.time,
            if c.fell {
                format!("; the robot fell ({:.2} m below the plan)", c.worst_drop)
            } else {
                String::new()
            }
        );
    }
    Ok(if c.climbed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn same_ladder(a: &Ladder, b: &Ladder) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
    close(a.incline_deg, b.incline_deg)
        && close(a.rung_spacing, b.rung_spacing)
        && close(a.distance, b.distance)
        && close(a.rung_diameter, b.rung_diameter)
        && close(a.stringer_spacing, b.stringer_spacing)
        && a.rungs == b.rungs
}

fn through_hubod(
    instance: &Instance,
    args: &Args,
    asked: Option<Ladder>,
    exec: ExecSettings,
    gate: GateSettings,
    torque: f64,
) -> Result<ExitCode> {
    let client = Client::connect(instance, "climb")?;
    let first = client.current(Duration::from_secs(2))?;
    let daemon = client.scene(Duration::from_secs(2))?;
    let on_can = first.backend == backend_kind::CAN;
    match first.backend {
        backend_kind::SIM => {}
        backend_kind::CAN if args.i_mean_the_robot => {
            if !exec.gate {
                bail!(
                    "--gate off on the CAN backend: refused (the gate is what keeps a robot on a ladder)"
                );
            }
            eprintln!(
                "WARNING: climbing on the real robot. This has only ever run in the simulator; the pelvis pose is assumed, not measured."
            );
        }
        backend_kind::CAN => bail!(
            "hubod runs the CAN backend: climbing has only ever run in the simulator, and hardware climbing is for a later day (--i-mean-the-robot to try it anyway)"
        ),
        _ => bail!(
            "hubod runs the kinematic backend: it has no body to climb with (run hubod --backend sim with a ladder scene, or hubo climb --lockstep)"
        ),
    }
    let ladder = match (&daemon.scene.ladder, asked) {
        (Some(l), Some(a)) if !same_ladder(l, &a) => bail!(
            "hubod's scene ({}) has a ladder of {}° and {} m rung spacing; the one asked for is {}° and {} m (hubod climbs the ladder it simulates)",
            daemon.file,
            l.incline_deg,
            l.rung_spacing,
            a.incline_deg,
            a.rung_spacing
        ),
        (Some(l), _) => l.clone(),
        (None, Some(a)) if on_can => a,
        (None, _) => bail!(
            "hubod's scene ({}) has no ladder: start it on a ladder scene, e.g. `hubo ladder grid --out ladders` then `hubod --backend sim --scene ladders/ladder-70deg-20cm.toml`",
            if daemon.file.is_empty() {
                "the default floor"
            } else {
                daemon.file.as_str()
            }
        ),
    };
    let scene = Scene {
        ladder: Some(ladder.clone()),
        ..daemon.scene.clone()
    };
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let q: [f64; NUM_SLOTS] = std::array::from_fn(|s| first.joints[s].position);
    let base = if on_can {
        hubo_model::climb::start_before(&robot, &ladder, ClimbSettings::default().clearance)
            .map_err(anyhow::Error::msg)?
            .1
    } else {
        hubo_experiments::lockstep::base_pose(&first.base)
    };
    let plan_settings = ClimbSettings::default();
    let primitives = sequence(&ladder, &plan_settings, args.rungs).map_err(anyhow::Error::msg)?;
    let mut planner =
        Planner::new(&robot, &scene, plan_settings, &q, &base).map_err(anyhow::Error::msg)?;
    let shown = !args.json;
    let (plan, plan_error) = planner.plan(&primitives, &q, &base, &mut |p| {
        if shown {
            eprintln!("{}", planned_line(p));
        }
    });
    if let Some(e) = &plan_error {
        if args.json {
            println!(
                "{}",
                json!({"status": "not started", "planned": plan.len(), "primitives": primitives.len(), "plan_error": e.to_string()})
            );
        } else {
            println!(
                "planning stopped: {e}; nothing moved (the robot must stand before the ladder, as the scenes of `hubo ladder grid` start it)"
            );
        }
        return Ok(ExitCode::from(1));
    }
    let stance = StanceSettings {
        gravity: if on_can { "imu" } else { "base" }.into(),
        finger_torque_nm: torque,
        ..StanceSettings::default()
    };
    let count = plan.len();
    let mut climber =
        Climber::new(robot, plan, exec, stance, gate, &q).map_err(anyhow::Error::msg)?;
    let mut pose = Pose::connect_as(instance, RefKind::Stream)?;
    pose.set_mode(RefMode::Direct);
    let driven: Vec<usize> = (0..NUM_SLOTS)
        .filter(|s| table.limits(*s).is_some())
        .collect();
    // Robot time from now on (planning took seconds of it).
    let now = client.current(Duration::from_secs(2))?;
    let (mut seq, mut last_ns) = (now.header.seq, now.robot_time_ns);
    loop {
        let f = client.next(seq, Duration::from_secs(2))?;
        seq = f.header.seq;
        // A client that fell behind slows the climb, never jumps it: at most two periods a step.
        let dt = (f.robot_time_ns.saturating_sub(last_ns) as f64 * 1e-9).min(MAX_STEP_S);
        last_ns = f.robot_time_ns;
        if dt <= 0.0 {
            continue;
        }
        let seen = climber.events().len();
        let status = climber.update(&f, dt).clone();
        for e in &climber.events()[seen..] {
            if shown {
                eprintln!("{e}");
            }
        }
        for &s in &driven {
            pose.set(JOINT_NAMES[s], climber.reference()[s])?;
        }
        pose.send()?;
        if !matches!(status, Status::Running { .. }) {
            break;
        }
    }
    let done = climber.completed();
    let (status, reason) = (climber.status().name(), climber.status().reason());
    if args.json {
        println!(
            "{}",
            json!({
                "status": status,
                "reason": reason,
                "primitives": count,
                "completed": done,
                "events": climber.events().iter().map(climbing::event_json).collect::<Vec<_>>(),
            })
        );
    } else {
        println!("climb {status}: {done} of {count} primitives");
    }
    Ok(if *climber.status() == Status::Done {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The grid folder's ladders, by file stem, in name order.
fn grid_ladders(grid: &std::path::Path) -> Result<Vec<(String, Scene)>> {
    let list = std::fs::read_dir(grid).with_context(|| {
        format!(
            "--grid {}: no such folder (make it with `hubo ladder grid --out {}`)",
            grid.display(),
            grid.display()
        )
    })?;
    let mut files: Vec<PathBuf> = list
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("--grid {}: no scene files (*.toml) in it", grid.display());
    }
    files
        .iter()
        .map(|f| {
            let scene = Scene::load(f)?;
            if scene.ladder.is_none() {
                bail!("{}: the scene has no [ladder]", f.display());
            }
            let stem = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok((stem, scene))
        })
        .collect()
}

fn sweep(
    grid: &std::path::Path,
    results: &std::path::Path,
    gates: Gates,
    rungs: u32,
    jobs: Option<u16>,
    emit: Option<Emit>,
) -> Result<ExitCode> {
    let ladders = grid_ladders(grid)?;
    let settings: Vec<bool> = match gates {
        Gates::On => vec![true],
        Gates::Off => vec![false],
        Gates::Both => vec![true, false],
    };
    if let Some(emit) = emit {
        match emit {
            Emit::Parallel => {
                for &gate in &settings {
                    print!(
                        "{}",
                        climb_map::parallel_command(grid, results, gate, rungs)
                    );
                }
            }
            Emit::Slurm => print!(
                "{}",
                climb_map::slurm_script(grid, results, &settings, rungs, ladders.len())
            ),
        }
        return Ok(ExitCode::SUCCESS);
    }
    let jobs = jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    );
    if jobs == 0 {
        bail!("--jobs 0: must be at least 1");
    }
    let started = std::time::Instant::now();
    let mut ran = 0;
    for gate in settings {
        let bar = super::experiment::progress_bar(if gate { "gate on" } else { "gate off" });
        ran += climb_map::sweep(
            &ladders,
            results,
            gate,
            rungs,
            jobs,
            &super::experiment::Bar(bar.clone()),
        )
        .map_err(anyhow::Error::msg)?;
        bar.finish_and_clear();
    }
    let wall = format!(
        "`hubo climb sweep --grid {} --rungs {rungs}`: {ran} climbs run in {:.0} s on {jobs} threads (ladders with a result already were not run again).",
        grid.display(),
        started.elapsed().as_secs_f64()
    );
    map(results, &wall)
}

fn map(results: &std::path::Path, wall: &str) -> Result<ExitCode> {
    let on = climb_map::read(&climb_map::folder(results, true)).map_err(anyhow::Error::msg)?;
    let off = climb_map::read(&climb_map::folder(results, false)).map_err(anyhow::Error::msg)?;
    if on.is_empty() && off.is_empty() {
        bail!(
            "--results {}: no results in gate-on/ or gate-off/ (run `hubo climb sweep` first)",
            results.display()
        );
    }
    let o = climb_map::outcome(&on, &off);
    let written = super::experiment::write(results, &o, wall)?;
    println!("## {}\n\n{}", o.title, o.markdown);
    for p in &written {
        println!("wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
