//! `hubo walk`

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use hubo_ipc::wire::{
    ALL_JOINTS, CommandCode, CommandRequest, CommandStatus, StateFrame, backend_kind,
    controller_kind, controller_status as st, walk_args,
};
use hubo_ipc::{Endpoint, Instance};
use serde_json::json;

use hubo_tools::connect::Client;

/// `hubo walk [--steps N --length M ...] | hubo walk stop`
#[derive(clap::Args, Debug)]
#[command(
    args_conflicts_with_subcommands = true,
    after_help = "The walker runs inside hubod's loop: footsteps planned ahead as it walks, the whole robot's\n\
centre of mass by ZMP preview control, the legs by inverse kinematics; the safety layer still\n\
bounds every command. It starts from the posture the legs are commanded to (the feet level,\n\
side by side) and ends standing on both feet, knees bent.\n\
\n\
E-stop during a walk holds every joint where it is, as everywhere else: on a real robot and in\n\
the simulator the robot may then fall, a foot in the air. `hubo walk stop` is the gentle way:\n\
the step in the air lands, then the feet come together.\n\
\n\
Stairs: `--stairs up|down` climbs one tread per pair of steps (the leading foot steps on, the\n\
other closes beside it; the feet take turns at leading), the rise and tread those of the stairs\n\
in hubod's scene unless --rise and --tread give them. The robot stands square to the stair, its\n\
toes 2 cm before the first riser going up, or 2 cm over the nosing going down (the shipped\n\
scenes stairs.toml and stairs-top.toml start it so).\n\
\n\
Examples: hubo walk --steps 10 --length 0.2 --period 0.9\n\
          hubo walk --steps 8 --length 0 --turn 12      (about 90° to the left, in place)\n\
          hubo walk --steps 10 --length 0 --side 0.05   (0.5 m to the left)\n\
          hubo walk --stairs up --steps 4               (4 treads: 8 steps of 2 s; down 2.5 s)"
)]
pub struct Args {
    #[command(subcommand)]
    what: Option<What>,
    /// Footsteps (the last brings the trailing foot alongside); with --stairs, treads.
    #[arg(long, default_value_t = 4, value_name = "N")]
    steps: u32,
    /// Forward travel per step, m (negative: backwards).
    #[arg(
        long,
        default_value_t = 0.1,
        value_name = "M",
        allow_negative_numbers = true
    )]
    length: f64,
    /// Sideways travel per step, m (positive: left).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "M",
        allow_negative_numbers = true
    )]
    side: f64,
    /// Turn per step, degrees (positive: left).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "DEG",
        allow_negative_numbers = true
    )]
    turn: f64,
    /// Time per step, s [1; with --stairs 2 up, 2.5 down].
    #[arg(long, value_name = "S")]
    period: Option<f64>,
    /// Swing-foot lift, m.
    #[arg(long, default_value_t = 0.04, value_name = "M")]
    lift: f64,
    /// Height gained per step, m (negative: down); with --stairs, the stair's rise (positive).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    rise: Option<f64>,
    /// Up or down the stairs: one tread per pair of steps.
    #[arg(long, value_enum, value_name = "WAY", conflicts_with_all = ["length", "side", "turn"])]
    stairs: Option<Way>,
    /// With --stairs: the tread's depth, m [the scene's].
    #[arg(long, value_name = "M", requires = "stairs")]
    tread: Option<f64>,
    /// Start the walk and return at once (else: follow it to its end, exit 1 if it fails).
    #[arg(long)]
    no_wait: bool,
    /// The outcome as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Way {
    Up,
    Down,
}

#[derive(clap::Subcommand, Debug, Clone)]
enum What {
    /// Stop the walk: the step in the air lands, then the feet come together.
    Stop,
}

fn send(instance: &Instance, req: CommandRequest) -> Result<(bool, String)> {
    let endpoint = Endpoint::new(instance, &format!("walk-{}", std::process::id()))?;
    let mut client = endpoint.command_client()?;
    let reply = client.call(req, Duration::from_secs(2))?;
    Ok((
        reply.status() == Some(CommandStatus::Ok),
        reply.message().to_owned(),
    ))
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    if let Some(What::Stop) = args.what {
        let (ok, text) = send(
            instance,
            CommandRequest::new(0, CommandCode::WalkStop, ALL_JOINTS),
        )?;
        println!("{text}");
        return Ok(if ok {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    let client = Client::connect(instance, "walk")?;
    let before = client.current(Duration::from_secs(2))?;
    let mut req = CommandRequest::new(0, CommandCode::Walk, ALL_JOINTS);
    req.args[walk_args::STEPS] = f64::from(args.steps);
    req.args[walk_args::LENGTH] = args.length;
    req.args[walk_args::SIDE] = args.side;
    req.args[walk_args::TURN] = args.turn.to_radians();
    req.args[walk_args::PERIOD] = args.period.unwrap_or(1.0);
    req.args[walk_args::LIFT] = args.lift;
    req.args[walk_args::RISE] = args.rise.unwrap_or(0.0);
    if let Some(way) = args.stairs {
        let (rise, tread) = stair_of(&client, args.rise, args.tread)?;
        // Each tread takes two footsteps: hubod counts (and checks) footsteps.
        req.args[walk_args::STEPS] = 2.0 * f64::from(args.steps);
        req.args[walk_args::LENGTH] = tread;
        req.args[walk_args::RISE] = if way == Way::Up { rise } else { -rise };
        // Measured in the simulator (experiments/tests/walk.rs): 4 treads of 19.5 cm stood at
        // 2 s a step up; down, 2 s fell at the 7th step and 2.5 s stood.
        let default = if way == Way::Up { 2.0 } else { 2.5 };
        req.args[walk_args::PERIOD] = args.period.unwrap_or(default);
        req.args[walk_args::GAIT] = 1.0;
    }
    let (ok, text) = send(instance, req)?;
    if !ok {
        eprintln!("{text}");
        return Ok(ExitCode::from(1));
    }
    if !args.json {
        println!("{text}");
    }
    if args.no_wait {
        return Ok(ExitCode::SUCCESS);
    }
    follow(&client, &before, args.json)
}

/// The stair's rise and tread: as given, else from the stairs of hubod's scene.
fn stair_of(client: &Client, rise: Option<f64>, tread: Option<f64>) -> Result<(f64, f64)> {
    if let Some(r) = rise
        && r <= 0.0
    {
        bail!(
            "--rise = {r}: with --stairs it is the stair's rise, above 0 (say up or down by --stairs)"
        );
    }
    let (rise, tread) = match (rise, tread) {
        (Some(r), Some(t)) => (r, t),
        _ => {
            let scene = client.scene(Duration::from_secs(2))?;
            let Some(s) = scene.scene.stairs else {
                bail!(
                    "hubod's scene ({}) has no stairs: give the stair's --rise and --tread",
                    scene.file
                );
            };
            (rise.unwrap_or(s.rise), tread.unwrap_or(s.tread))
        }
    };
    Ok((rise, tread))
}

/// A ZMP error as text (NaN: the feet measure no ZMP, as on the kinematic robot).
fn zmp_text(e: f64) -> String {
    if e.is_nan() {
        "ZMP not measured".to_owned()
    } else {
        format!("ZMP error {:.0} mm", e * 1e3)
    }
}

/// Follows the walk started after `before` to its end.
fn follow(client: &Client, before: &StateFrame, as_json: bool) -> Result<ExitCode> {
    let run = before.controller.run + 1;
    let mut seq = before.header.seq;
    let started = Instant::now();
    let (mut first, mut last_landed) = (None::<StateFrame>, u32::MAX);
    let mut worst_zmp = f64::NAN;
    // The mean over the frames that measured one (the worst is a touchdown's moment).
    let (mut zmp_sum, mut zmp_frames) = (0.0, 0u32);
    let mut lowest_base = f64::INFINITY;
    let shown = !as_json;
    loop {
        let f = client.next(seq, Duration::from_secs(2))?;
        seq = f.header.seq;
        let c = f.controller;
        if c.kind != controller_kind::WALK || c.run < run {
            if started.elapsed() > Duration::from_secs(5) {
                bail!("hubod accepted the walk but did not start it within 5 s");
            }
            continue;
        }
        if c.run > run {
            bail!("another walk (run {}) replaced this one", c.run);
        }
        let first = *first.get_or_insert(f);
        worst_zmp = worst_zmp.max(c.zmp_error_m);
        if c.zmp_error_m.is_finite() {
            zmp_sum += c.zmp_error_m;
            zmp_frames += 1;
        }
        if f.backend == backend_kind::SIM {
            lowest_base = lowest_base.min(f.base.position[2]);
        }
        if shown && c.landed != last_landed {
            last_landed = c.landed;
            eprintln!(
                "step {}/{}  {:.2} m  {}  {:.1} s{}",
                c.landed,
                c.steps,
                c.distance_m,
                zmp_text(c.zmp_error_m),
                c.time_s,
                if c.stopping != 0 { "  (stopping)" } else { "" }
            );
        }
        if c.status == st::RUNNING {
            continue;
        }
        let mean_zmp = if zmp_frames > 0 {
            zmp_sum / f64::from(zmp_frames)
        } else {
            f64::NAN
        };
        let status = match c.status {
            st::DONE => "done",
            st::FAILED => "failed",
            _ => "idle",
        };
        // In the simulator the truth is known: where the pelvis went and whether it fell.
        let sim = (f.backend == backend_kind::SIM).then(|| {
            let (a, b) = (first.base.position, f.base.position);
            json!({
                "travel_m": [b[0] - a[0], b[1] - a[1]],
                "pelvis_end_m": b,
                "lowest_pelvis_m": lowest_base,
            })
        });
        if as_json {
            println!(
                "{}",
                json!({
                    "status": status,
                    "steps": c.steps,
                    "landed": c.landed,
                    "distance_m": c.distance_m,
                    "time_s": c.time_s,
                    "worst_zmp_error_m": worst_zmp,
                    "mean_zmp_error_m": mean_zmp,
                    "failure": (c.status == st::FAILED).then(|| c.failure()),
                    "sim": sim,
                })
            );
        } else if c.status == st::FAILED {
            println!(
                "walk failed after {} of {} steps: {}; the legs hold",
                c.landed,
                c.steps,
                c.failure()
            );
        } else {
            let zmp = if mean_zmp.is_nan() {
                "ZMP not measured".to_owned()
            } else {
                format!(
                    "ZMP error mean {:.0} mm, worst {:.0} mm",
                    mean_zmp * 1e3,
                    worst_zmp * 1e3
                )
            };
            println!(
                "walk {status}: {} steps, {:.2} m in {:.1} s ({zmp})",
                c.landed, c.distance_m, c.time_s
            );
        }
        return Ok(if c.status == st::DONE {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
}
