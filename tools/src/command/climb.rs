//! `hubo climb`: mount a ladder and climb it, every change of stance gated by the stability
//! estimate (issue 17).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Result, bail};
use hubo_control::climb::{Climber, Event, ExecSettings, Status, What};
use hubo_experiments::climbing::{self, Progress};
use hubo_ipc::wire::{NUM_SLOTS, RefKind, RefMode, StateFrame, backend_kind};
use hubo_ipc::{Instance, JOINT_NAMES, Pose};
use hubo_model::climb::{ClimbSettings, Planned, Planner, sequence};
use hubo_model::scene::Ladder;
use hubo_model::{JointTable, Robot, Scene};
use hubo_stability::gate::{GateSettings, Verdict};
use hubo_stability::robot::StanceSettings;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde_json::{Value, json};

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

/// The ladder the arguments name, if they name one.
fn ladder_of(args: &Args) -> Result<Option<Ladder>> {
    if let Some(path) = &args.ladder {
        let scene = Scene::load(path)?;
        let Some(l) = scene.ladder else {
            bail!("--ladder {}: the scene has no [ladder]", path.display());
        };
        return Ok(Some(l));
    }
    if args.incline.is_none() && args.spacing.is_none() {
        return Ok(None);
    }
    let d = Ladder::default();
    let l = Ladder {
        incline_deg: args.incline.unwrap_or(d.incline_deg),
        rung_spacing: args.spacing.unwrap_or(d.rung_spacing),
        ..d
    };
    // The scene's own checks name the field, the value and the limit.
    Scene {
        ladder: Some(l.clone()),
        ..Scene::default()
    }
    .validate()?;
    Ok(Some(l))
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
    let (exec, gate, torque) = settings(&args)?;
    let ladder = ladder_of(&args)?;
    if args.lockstep {
        return lockstep(&args, ladder.unwrap_or_default(), exec, gate, torque);
    }
    through_hubod(instance, &args, ladder, exec, gate, torque)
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

fn event_json(e: &Event) -> Value {
    let mut v = json!({"time_s": e.time, "index": e.index, "primitive": e.primitive});
    match &e.what {
        What::Gate {
            limb,
            verdict,
            obeyed,
        } => {
            v["what"] = "gate".into();
            v["limb"] = limb.name().into();
            v["obeyed"] = (*obeyed).into();
            match verdict {
                Verdict::Go { s_star } => {
                    v["verdict"] = "go".into();
                    v["s_star"] = json!(s_star);
                }
                Verdict::Refuse { s_star, reason } => {
                    v["verdict"] = "refuse".into();
                    v["s_star"] = json!(s_star);
                    v["reason"] = (*reason).into();
                }
            }
        }
        What::Started => v["what"] = "moving".into(),
        What::Done { s_star } => {
            v["what"] = "done".into();
            v["s_star"] = json!(s_star);
        }
        What::Stopped(why) => {
            v["what"] = "stopped".into();
            v["reason"] = why.as_str().into();
        }
    }
    v
}

fn status_text(s: &Status) -> (&'static str, Option<String>) {
    match s {
        Status::Done => ("done", None),
        Status::Stopped { reason, .. } => ("stopped", Some(reason.clone())),
        Status::Running { .. } => ("running", None),
    }
}

fn lockstep(
    args: &Args,
    ladder: Ladder,
    exec: ExecSettings,
    gate: GateSettings,
    torque: f64,
) -> Result<ExitCode> {
    let scene = Scene {
        ladder: Some(ladder),
        ..Scene::default()
    };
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
    let (status, reason) = status_text(&c.status);
    if args.json {
        println!(
            "{}",
            json!({
                "status": status,
                "reason": reason,
                "climbed": c.climbed(),
                "ended": c.stop_reason(),
                "primitives": c.primitives,
                "planned": c.planned,
                "plan_error": c.plan_error,
                "completed": c.completed,
                "fell": c.fell,
                "worst_drop_m": c.worst_drop,
                "time_s": c.time,
                "events": c.events.iter().map(event_json).collect::<Vec<_>>(),
            })
        );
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

fn base_of(f: &StateFrame) -> Isometry3<f64> {
    let b = &f.base;
    let [x, y, z, w] = b.orientation;
    Isometry3::from_parts(
        Translation3::new(b.position[0], b.position[1], b.position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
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
        hubo_model::climb::standing_start(&robot, &ladder, hubo_model::climb::STAND_BACK)
            .map_err(anyhow::Error::msg)?
            .1
    } else {
        base_of(&first)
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
    let done = climber
        .events()
        .iter()
        .filter(|e| matches!(e.what, What::Done { .. }))
        .count();
    let (status, reason) = status_text(climber.status());
    if args.json {
        println!(
            "{}",
            json!({
                "status": status,
                "reason": reason,
                "primitives": count,
                "completed": done,
                "events": climber.events().iter().map(event_json).collect::<Vec<_>>(),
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
