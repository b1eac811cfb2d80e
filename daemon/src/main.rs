//! `hubod`: see `hubod --help`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Parser;
use hubo_drivers::{Backend, KinematicBackend};
use hubo_model::JointTable;
#[cfg(feature = "sim")]
use hubo_model::{Robot, Scene};
use hubod::config::{BackendChoice, ClockMode, Config};
use hubod::logq::LogQueue;
use hubod::{Daemon, rt};

const AFTER_HELP: &str = "\
CONFIGURATION
  Settings come from the TOML file given with --config (every key is optional; unknown keys are
  refused by name), then from the flags above, which override the file. `hubod --print-config`
  prints the effective configuration; daemon/hubod.example.toml documents every key:

    instance              service prefix (default \"hubo\"; also HUBO_INSTANCE)
    period_s              loop period, s (default 0.01 = 100 Hz; 0.005 = Hubo-ACH's 200 Hz)
    backend               \"kinematic\", \"sim\" or \"can\"
    duration_s            stop after this much robot time (default 0 = never)
    scene_file            scene TOML (floor, stairs, ladder, start): the sim backend's world;
                          every backend publishes it on <instance>/scene for viewers
    [sim]      dt, solver_iterations, motor gains, finger_torque_limit, [sim.gains], [sim.joint_gains.X]
    limits_file           joint table TOML (default: the shipped table of the CAN table's robot,
                          drchubo or huboplus; DRC-Hubo's for the other backends)
    can_table             CAN table: \"drchubo\", \"huboplus\" or a file (drivers/data/*-can.toml)
    [can]      buses ([\"can0\", \"can1\"]), reply_timeout_s (≤ period_s / 2), fault_after_cycles,
               reopen_every_cycles, drc_finger_gain_a_per_rad,
               huboplus_finger_gain_duty_per_rad, read_board_params, board_param_timeout_s,
               [can.gains.JOINT], [can.current_gains.JOINT]
    clock                 \"realtime\" (sleep to deadlines) or \"lockstep\" (no sleeping)
    [lockstep] clients (0), join_timeout_s (60), answer_timeout_s (2): external controllers
               hubod waits for, one state at a time (`hubo.connect().lockstep()` in Python)
    [filter]   time_constant_s   reference filter time constant, s (default 0.2)
    [safety]   ref_timeout_s     a silent stream is held after this, s (default 0.5)
    [realtime] sched_fifo, priority (49), lock_memory, cpu_dma_latency, required (false)

CHANNELS (iceoryx2, served by a second hubod process that hubod starts and restarts)
  <instance>/state  (+ /state/event)  latest state, one frame per cycle
  <instance>/ref                      masked joint references from clients
  <instance>/cmd                      commands (estop, release), one reply each

SIGNALS
  SIGINT / SIGTERM stop the loop at a cycle boundary; the last state frame is marked STOPPING and
  the shared memory is released.

EXAMPLES
  hubod                                   kinematic robot, 100 Hz
  hubod --period 0.005 --filter-tau 0.1   200 Hz, faster filter
  hubod --backend sim                     simulated robot standing on a floor
  hubod --backend sim --clock lockstep --duration 20   20 s simulated, as fast as possible
  hubod --backend can --table drchubo --bus vcan0,vcan1   the boards of hubo-vboards on vcan
  hubod --config /etc/hubo/hubod.toml";

/// The hubo-rs daemon: runs the robot's soft-real-time loop and serves its state, references and
/// commands over iceoryx2 shared memory.
#[derive(Parser, Debug)]
#[command(name = "hubod", version, after_long_help = AFTER_HELP, after_help = "Run `hubod --help` for the configuration keys, channels and examples.")]
struct Args {
    /// TOML configuration file.
    #[arg(long, short = 'c', value_name = "FILE")]
    config: Option<PathBuf>,
    /// Instance name (prefix of every service) [config: instance].
    #[arg(long, env = "HUBO_INSTANCE")]
    instance: Option<String>,
    /// Loop period in seconds [config: period_s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    period: Option<f64>,
    /// Backend [config: backend].
    #[arg(long, value_enum)]
    backend: Option<BackendChoice>,
    /// Joint table file [config: limits_file].
    #[arg(long, value_name = "FILE")]
    limits: Option<PathBuf>,
    /// Clock mode [config: clock].
    #[arg(long, value_enum)]
    clock: Option<ClockMode>,
    /// Lock-step clients to wait for before the first cycle [config: lockstep.clients].
    #[arg(long, value_name = "N")]
    lockstep_clients: Option<u32>,
    /// Stop after this much robot time, s [config: duration_s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,
    /// CAN table of the can backend: drchubo, huboplus or a file [config: can_table].
    #[arg(long, value_name = "TABLE")]
    table: Option<String>,
    /// CAN interfaces of bus 0 and bus 1 [config: can.buses].
    #[arg(long, value_name = "IF0,IF1", value_delimiter = ',')]
    bus: Option<Vec<String>>,
    /// Do not read the boards' parameters at start [config: can.read_board_params = false].
    #[arg(long)]
    skip_board_params: bool,
    /// How long the can backend waits for the boards' replies each cycle, s [config: can.reply_timeout_s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    reply_timeout: Option<f64>,
    /// Scene file: the sim backend's world, published to viewers by every backend [config: scene_file].
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// Reference filter time constant, s [config: filter.time_constant_s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    filter_tau: Option<f64>,
    /// Hold a silent stream's joints after this many seconds [config: safety.ref_timeout_s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    ref_timeout: Option<f64>,
    /// Skip all real-time set-up (SCHED_FIFO, mlockall, cpu_dma_latency).
    #[arg(long)]
    no_rt: bool,
    /// Stop after this many cycles (tests, benchmarks).
    #[arg(long, value_name = "N")]
    cycles: Option<u64>,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

fn effective_config(args: &Args) -> Result<Config> {
    let mut cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    if let Some(v) = &args.instance {
        cfg.instance = v.clone();
    }
    if let Some(v) = args.period {
        cfg.period_s = v;
    }
    if let Some(v) = args.backend {
        cfg.backend = v;
    }
    if let Some(v) = &args.table {
        cfg.can_table = v.clone();
    }
    if let Some(v) = args.reply_timeout {
        cfg.can.reply_timeout_s = v;
    }
    if let Some(v) = &args.bus {
        let [a, b] = v.as_slice() else {
            anyhow::bail!(
                "--bus takes two interfaces (bus 0, bus 1), e.g. vcan0,vcan1; got {}",
                v.len()
            )
        };
        cfg.can.buses = [a.clone(), b.clone()];
    }
    if args.skip_board_params {
        cfg.can.read_board_params = false;
    }
    if let Some(v) = &args.limits {
        cfg.limits_file = v.display().to_string();
    }
    if let Some(v) = args.clock {
        cfg.clock = v;
    }
    if let Some(v) = args.lockstep_clients {
        cfg.lockstep.clients = v;
    }
    if let Some(v) = args.duration {
        cfg.duration_s = v;
    }
    if let Some(v) = &args.scene {
        cfg.scene_file = v.display().to_string();
    }
    if let Some(v) = args.filter_tau {
        cfg.filter.time_constant_s = v;
    }
    if let Some(v) = args.ref_timeout {
        cfg.safety.ref_timeout_s = v;
    }
    if args.no_rt {
        cfg.realtime.sched_fifo = false;
        cfg.realtime.lock_memory = false;
        cfg.realtime.cpu_dma_latency = false;
    }
    if cfg.clock == ClockMode::Lockstep {
        // A loop that never sleeps must not run above every normal process: it would starve them.
        cfg.realtime.sched_fifo = false;
    }
    // Flags are checked by the same rules as the file ("--period -1" names period_s).
    cfg.validate()?;
    Ok(cfg)
}

fn run(args: Args) -> Result<()> {
    let cfg = effective_config(&args)?;
    if args.print_config {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let can_table = match cfg.backend {
        BackendChoice::Can => Some(match hubo_drivers::can::CanTable::builtin(&cfg.can_table) {
            Some(t) => t,
            None => hubo_drivers::can::CanTable::load(std::path::Path::new(&cfg.can_table))?,
        }),
        _ => None,
    };
    // The joint limits: the file, else the shipped table of the robot the CAN table drives.
    let table = match (cfg.limits_path(), &can_table) {
        (Some(p), _) => JointTable::load(&p)?,
        (None, Some(t)) => JointTable::builtin(&t.variant).ok_or_else(|| {
            anyhow::anyhow!(
                "CAN table '{}' is for variant '{}', which has no shipped joint table (built in: {}): give its limits with --limits",
                cfg.can_table,
                t.variant,
                hubo_model::joint_table::BUILTIN_VARIANTS.join(", ")
            )
        })?,
        (None, None) => JointTable::drchubo(),
    };
    // The simulator's world; for the other backends, the world the scene channel describes.
    let scene = match cfg.scene_path() {
        Some(p) => Scene::load(&p)?,
        None => Scene::default(),
    };
    let backend: Box<dyn Backend> = match cfg.backend {
        BackendChoice::Kinematic => Box::new(KinematicBackend::new(&table)),
        #[cfg(feature = "sim")]
        BackendChoice::Sim => Box::new(hubo_sim::SimBackend::new(
            &Robot::drchubo(),
            &table,
            &scene,
            cfg.sim.clone(),
        )?),
        #[cfg(not(feature = "sim"))]
        BackendChoice::Sim => {
            anyhow::bail!(
                "backend 'sim': this hubod was built without the simulator (feature 'sim')"
            )
        }
        BackendChoice::Can => {
            let can_table = can_table.expect("loaded above for the can backend");
            // Every joint the safety layer knows must have a board, and the other way round.
            for slot in 0..hubo_ipc::NUM_SLOTS {
                let (limits, board) = (
                    table.limits(slot).is_some(),
                    can_table.joint(slot).is_some_and(|j| j.active),
                );
                if limits != board {
                    anyhow::bail!(
                        "joint {}: {} in the joint table but {} in the CAN table '{}'",
                        hubo_ipc::JOINT_NAMES[slot],
                        if limits {
                            "has limits"
                        } else {
                            "has no limits"
                        },
                        if board { "active" } else { "not active" },
                        cfg.can_table
                    );
                }
            }
            Box::new(hubo_drivers::can::CanBackend::new(
                &table,
                can_table,
                cfg.can.clone(),
            ))
        }
    };

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }

    let health = Arc::new(hubod::notify::Health::default());
    let notifier = hubod::notify::spawn(health.clone(), stop.clone());
    let stall_after: Option<u64> = match std::env::var("HUBOD_TEST_STALL_AFTER_CYCLES") {
        Ok(v) => Some(
            v.parse()
                .context("HUBOD_TEST_STALL_AFTER_CYCLES must be a number of cycles")?,
        ),
        Err(_) => None,
    };
    let backend: Box<dyn Backend> = match stall_after {
        Some(n) => {
            tracing::warn!("test fault switch: the loop stalls after cycle {n}");
            Box::new(hubod::stall::StallAfter::new(backend, n, stop.clone()))
        }
        None => backend,
    };
    let rt_state = rt::setup_process(&cfg.realtime);
    let log = LogQueue::new(1024);
    let log_stop = Arc::new(AtomicBool::new(false));
    let log_thread = log.spawn_drain(log_stop.clone());

    // The loop runs on its own thread so that SCHED_FIFO applies to it alone. iceoryx2 ports are
    // single-threaded, so the daemon is built, run and dropped on that thread.
    let mut warnings = rt_state.warnings.clone();
    let (locked, dma) = (rt_state.memory_locked, rt_state.dma_latency());
    let loop_thread = std::thread::Builder::new()
        .name("hubod-loop".into())
        .stack_size(4 << 20)
        .spawn({
            let stop = stop.clone();
            let log = log.clone();
            move || -> Result<()> {
                let fifo = match rt::setup_loop_thread(&cfg.realtime) {
                    Ok(()) => cfg.realtime.sched_fifo,
                    Err(w) => {
                        warnings.push(w);
                        false
                    }
                };
                for w in &warnings {
                    tracing::warn!("{w}");
                }
                if cfg.realtime.required && !warnings.is_empty() {
                    anyhow::bail!("real-time set-up incomplete and realtime.required = true");
                }
                // Its channel process is this very binary, even if the file was replaced since.
                let me = std::path::Path::new("/proc/self/exe");
                let mut daemon = Daemon::new(&cfg, table.clone(), backend, &scene, log, me)?;
                rt::prefault_stack(1 << 20);
                daemon.set_realtime_flags(fifo, locked, dma);
                daemon.set_health(health);
                tracing::info!(
                    instance = daemon.instance().name(),
                    "hubod running: {}, {} joints, {:?} backend, {:.0} Hz, {:?} clock, SCHED_FIFO {}",
                    table.variant(),
                    table.active_count(),
                    cfg.backend,
                    1.0 / cfg.period_s,
                    cfg.clock,
                    if fifo { "on" } else { "off" }
                );
                let robot_time = (cfg.duration_s > 0.0).then_some((cfg.duration_s * 1e9) as u64);
                let wall = std::time::Instant::now();
                daemon.run(&stop, args.cycles, robot_time);
                let (wall, robot) = (wall.elapsed().as_secs_f64(), daemon.robot_time_s());
                tracing::info!(
                    cycles = daemon.cycles(),
                    robot_time_s = robot,
                    wall_s = wall,
                    real_time_factor = robot / wall.max(1e-9),
                    "ran {} cycles: {robot:.2} s of robot time in {wall:.2} s",
                    daemon.cycles()
                );
                daemon.shutdown()
            }
        })?;
    let outcome = loop_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))?;
    stop.store(true, Ordering::Relaxed); // also when the loop ended by itself: STOPPING=1
    if let Some(n) = notifier {
        let _ = n.join();
    }
    log_stop.store(true, Ordering::Relaxed);
    let _ = log_thread.join();
    drop(rt_state);
    if outcome.is_ok() {
        tracing::info!("hubod stopped");
    }
    outcome
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("HUBO_LOG")
                .unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    // hubod's own channel process (daemon/src/host.rs), started by hubod with the link at
    // descriptors 3 and 4; not for people, so not in --help.
    if std::env::args_os()
        .nth(1)
        .is_some_and(|a| a == "--channel-process")
    {
        return match hubod::host::main() {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("hubod channel process: {e:#}");
                ExitCode::from(2)
            }
        };
    }
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hubod: {e:#}");
            ExitCode::from(2)
        }
    }
}
