//! The loop: wait for the deadline → read (the backend) → estimate (filtered velocity and FT,
//! attitude, ZMP, support phase) → update (the control core: references, commands,
//! trajectories, the controllers — the walker —, safety, filter) → write (the command, then
//! board commands) → publish state. Everything it needs is allocated in [`Daemon::new`]; the cycle
//! allocates nothing (a test counts it), blocks on nothing but the deadline, and shares no lock
//! with a client.

use std::sync::atomic::{AtomicBool, Ordering};

use std::path::Path;

use anyhow::{Context, Result};
use hubo_control::estimate::{Estimator, ImuKind};
use hubo_control::walk::Walker;
use hubo_drivers::{Backend, Command, Measured};
use hubo_ipc::channels::Instance;
use hubo_ipc::wire::backend_kind;
use hubo_ipc::wire::{
    Header, LoopTiming, NUM_SLOTS, SceneFrame, StateFrame, daemon_flags, joint_flags,
};
use hubo_model::{JointTable, Robot, Scene};

use crate::commands::CommandInbox;
use crate::config::{ClockMode, Config};
use crate::control::{ControlSettings, Controller};
use crate::link::Params;
use crate::logq::{LogQueue, LogRecord};
use crate::publish::{BoardParamsOutbox, StateOutbox};
use crate::supervisor::Supervisor;
use crate::timing::{Schedule, monotonic_ns, sleep_until};
use crate::update::{ControlCore, Inputs, RefInbox, Tick};
use crate::worker::Worker;

/// hubod: the loop and everything it owns.
pub struct Daemon {
    inputs: Inputs,
    instance: Instance,
    state: StateOutbox,
    board_params: BoardParamsOutbox,
    _traj_worker: Worker,
    _estop: crate::estop::Listener,
    // Dropped last: the channel process publishes what is still queued (the STOPPING frame)
    // before it exits.
    channels: Supervisor,
    backend: Box<dyn Backend>,
    core: ControlCore,
    estimator: Estimator,
    measured: Measured,
    command: Command,
    frame: StateFrame,
    log: LogQueue,
    period_ns: u64,
    clock: ClockMode,
    /// SCHED_FIFO, MEMORY_LOCKED, DMA_LATENCY, LOCKSTEP bits set at start-up.
    static_flags: u32,
    seq: u64,
    robot_time_ns: u64,
    last_wake_ns: u64,
    backend_error: bool,
    /// Lock-step clients (with `clock = "lockstep"`).
    lockstep: crate::lockstep::Lockstep,
    /// For the systemd watchdog: when the loop last finished a cycle.
    health: Option<std::sync::Arc<crate::notify::Health>>,
}

impl Daemon {
    /// Sets everything up: starts the channel process `channel_process --channel-process` (it
    /// cleans what a crashed daemon left and opens the channels), starts the backend, and takes
    /// command = measured position.
    /// `scene` is what the scene channel tells clients (the simulator's world, or the world the
    /// config describes for the other backends).
    pub fn new(
        cfg: &Config,
        table: JointTable,
        mut backend: Box<dyn Backend>,
        scene: &Scene,
        log: LogQueue,
        channel_process: &Path,
    ) -> Result<Self> {
        let instance = Instance::new(&cfg.instance)?;
        // The group-only directory of all shared memory: made, or checked closed to others.
        hubo_ipc::access::prepare_dir(&hubo_ipc::access::ipc_dir())?;
        // Also the scene's stamp: a client pairs the scene with state frames of the same daemon.
        let started_ns = monotonic_ns();
        let scene_text = toml::to_string(scene).context("writing the scene as TOML")?;
        let scene = SceneFrame::new(backend.kind(), &scene_text, &cfg.scene_file, started_ns)
            .with_context(|| format!("scene '{}'", cfg.scene_file))?;
        let mut params = Params::new(&instance, &cfg.channels, cfg.command_timeout_s, scene);
        params.lockstep = u32::from(cfg.clock == ClockMode::Lockstep);
        let channels = Supervisor::start(channel_process, params)?;
        let link = channels.link().clone();
        let (traj_worker, trajs) = crate::traj::start(link.clone(), *table.slots())?;

        // After the state channel: it proved that no other hubod serves this instance.
        let (estop_listener, estop) = crate::estop::start(&instance)?;

        let mut measured = Measured::default();
        backend
            .start(&mut measured)
            .context("starting the backend")?;
        for w in backend.start_warnings() {
            tracing::warn!("{w}");
        }
        let mut board_params = BoardParamsOutbox::new(link.clone(), started_ns);
        board_params.update(backend.as_ref());
        for (slot, lim) in table.slots().iter().enumerate() {
            if let Some(l) = lim
                && !l.contains(measured.position[slot])
            {
                tracing::warn!(
                    joint = hubo_ipc::JOINT_NAMES[slot],
                    "measured position {:.4} is outside the limits [{}, {}]; commanding the nearest limit",
                    measured.position[slot],
                    l.lower,
                    l.upper
                );
            }
        }
        let settings = ControlSettings {
            filter_tau_s: cfg.filter.time_constant_s,
            ref_timeout_ns: (cfg.safety.ref_timeout_s * 1e9) as u64,
        };
        let ctl = Controller::new(&table, settings, &measured.position);
        // Hubo's IMU board reports angles; the simulator's IMU is an accelerometer. The model's
        // FK places the feet: DRC-Hubo's, the only model so far (a Hubo2+ model is issue 18's).
        let imu = if backend.kind() == backend_kind::CAN {
            ImuKind::Tilt
        } else {
            ImuKind::Accelerometer
        };
        let robot = Robot::drchubo();
        let estimator = Estimator::new(&robot, cfg.estimate, imu)?;
        let walker = Walker::new(&robot, cfg.walk).context("the walker")?;
        let command = Command::for_table(&table, ctl.command());

        let mut frame = StateFrame::zeroed();
        frame.started_ns = started_ns;
        frame.backend = backend.kind();
        frame.filter_tau_s = cfg.filter.time_constant_s;
        for (slot, lim) in table.slots().iter().enumerate() {
            if let Some(l) = lim {
                let j = &mut frame.joints[slot];
                j.lower = l.lower;
                j.upper = l.upper;
                j.max_velocity = l.velocity;
            }
        }
        let static_flags = if cfg.clock == ClockMode::Lockstep {
            daemon_flags::LOCKSTEP
        } else {
            0
        };
        Ok(Self {
            state: StateOutbox::new(link.clone()),
            board_params,
            inputs: Inputs {
                refs: RefInbox::new(link.clone()),
                commands: CommandInbox::new(link),
                trajs,
                estop,
            },
            _estop: estop_listener,
            instance,
            _traj_worker: traj_worker,
            channels,
            backend,
            core: ControlCore::new(ctl, walker),
            estimator,
            measured,
            command,
            frame,
            log,
            period_ns: (cfg.period_s * 1e9).round() as u64,
            clock: cfg.clock,
            static_flags,
            seq: 0,
            robot_time_ns: 0,
            last_wake_ns: 0,
            backend_error: false,
            lockstep: crate::lockstep::Lockstep::new(cfg.lockstep),
            health: None,
        })
    }

    /// Records what the real-time set-up achieved (shown in every state frame).
    pub fn set_realtime_flags(&mut self, sched_fifo: bool, memory_locked: bool, dma_latency: bool) {
        let mut f = self.static_flags & daemon_flags::LOCKSTEP;
        if sched_fifo {
            f |= daemon_flags::SCHED_FIFO;
        }
        if memory_locked {
            f |= daemon_flags::MEMORY_LOCKED;
        }
        if dma_latency {
            f |= daemon_flags::DMA_LATENCY;
        }
        self.static_flags = f;
    }

    /// Reports each cycle to `health` (the systemd watchdog's source).
    pub fn set_health(&mut self, health: std::sync::Arc<crate::notify::Health>) {
        self.health = Some(health);
    }

    /// Robot time so far, s.
    pub fn robot_time_s(&self) -> f64 {
        self.robot_time_ns as f64 * 1e-9
    }

    /// Cycles run so far.
    pub fn cycles(&self) -> u64 {
        self.seq
    }

    /// The instance served.
    pub fn instance(&self) -> &Instance {
        &self.instance
    }

    /// Runs cycles until `stop` is set, `max_cycles` ran or robot time reached `max_robot_time_ns`,
    /// then publishes a last frame marked STOPPING. Allocation-free with the kinematic and CAN
    /// backends; rapier 0.36, inside the sim backend's `read`, allocates about 32 times per
    /// physics step (the Backend conformance suite measures it: `tests/tests/conformance.rs`).
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        max_cycles: Option<u64>,
        max_robot_time_ns: Option<u64>,
    ) {
        let start = monotonic_ns();
        let mut schedule = Schedule::new(self.period_ns, start);
        self.last_wake_ns = start;
        let mut cycles = 0u64;
        while !stop.load(Ordering::Relaxed)
            && max_cycles.is_none_or(|m| cycles < m)
            && max_robot_time_ns.is_none_or(|t| self.robot_time_ns + self.period_ns <= t)
        {
            let (wake, latency, dt_ns) = match self.clock {
                ClockMode::Realtime => {
                    let deadline = schedule.deadline();
                    sleep_until(deadline);
                    let wake = monotonic_ns();
                    let dt = wake - self.last_wake_ns;
                    (wake, wake as i64 - deadline as i64, dt)
                }
                ClockMode::Lockstep => {
                    let was_held = self.lockstep.held();
                    let link = self.channels.link().clone();
                    self.lockstep.wait(link.shared(), self.seq, stop, &self.log);
                    if self.lockstep.held() {
                        // Fallen back: real-time deadlines, one period of robot time each.
                        if !was_held {
                            schedule = Schedule::new(self.period_ns, monotonic_ns());
                        }
                        let deadline = schedule.deadline();
                        sleep_until(deadline);
                        let wake = monotonic_ns();
                        (wake, wake as i64 - deadline as i64, self.period_ns)
                    } else {
                        (monotonic_ns(), 0, self.period_ns)
                    }
                }
            };
            let cycle_period = if cycles == 0 {
                0
            } else {
                wake - self.last_wake_ns
            };
            self.last_wake_ns = wake;
            // The backend advances at most two periods per cycle (so commands move gently after a
            // stall); robot time is the time it was advanced by.
            let dt_ns = dt_ns.min(2 * self.period_ns);
            self.robot_time_ns += dt_ns;
            self.cycle(latency, cycle_period, dt_ns, &schedule);
            if let Some(h) = &self.health {
                h.cycled(monotonic_ns());
            }
            if self.clock == ClockMode::Realtime || self.lockstep.held() {
                let skipped = schedule.advance(monotonic_ns());
                if skipped > 0 && is_power_of_two(schedule.overruns) {
                    self.log.push(LogRecord::Overrun {
                        seq: self.seq,
                        skipped,
                    });
                }
            }
            cycles += 1;
        }
        self.frame.daemon_flags =
            (self.frame.daemon_flags & !daemon_flags::RUNNING) | daemon_flags::STOPPING;
        self.frame.header = Header::new(self.seq + 1, monotonic_ns());
        self.state.send(&self.frame);
    }

    /// One cycle's work, after waking `latency_ns` after the deadline: read → update → write,
    /// each timed, then the state frame.
    fn cycle(&mut self, latency_ns: i64, cycle_period_ns: u64, dt_ns: u64, schedule: &Schedule) {
        self.seq += 1;
        let dt = dt_ns as f64 * 1e-9;

        let t0 = monotonic_ns();
        self.backend_error = false;
        if let Err(error) = self.backend.read(dt, &mut self.measured) {
            self.backend_error = true;
            self.log.push(LogRecord::Backend { op: "read", error });
        }
        let t1 = monotonic_ns();
        let m = &self.measured;
        self.estimator.update(&m.position, &m.ft, &m.imu, dt);
        let t1e = monotonic_ns();

        let tick = Tick {
            seq: self.seq,
            now_ns: t1,
            robot_time_ns: self.robot_time_ns,
            dt,
        };
        self.core.update(
            &self.inputs,
            &self.measured,
            self.estimator.estimate(),
            tick,
            &self.log,
        );
        // Before the write: the e-stop's first command is already a stiff hold.
        crate::commands::end_compliance_in_estop(
            &mut self.core.ctl,
            self.backend.as_mut(),
            &self.measured,
        );
        let t2 = monotonic_ns();

        self.command.position = *self.core.ctl.command();
        if let Err(error) = self.backend.write(&self.command) {
            self.backend_error = true;
            self.log.push(LogRecord::Backend { op: "write", error });
        }
        self.core.send_board_commands(
            self.backend.as_mut(),
            &self.measured.position,
            &self.inputs.commands,
        );
        // After a write of firmware limits or home parameters.
        self.board_params.update(self.backend.as_ref());
        let t3 = monotonic_ns();

        self.fill_frame(LoopTiming {
            period_ns: self.period_ns,
            wake_latency_ns: latency_ns,
            read_ns: t1 - t0,
            estimate_ns: t1e - t1,
            control_ns: self.core.control_ns,
            update_ns: t2 - t1e,
            write_ns: t3 - t2,
            cycle_period_ns,
            overruns: schedule.overruns,
            missed_deadlines: schedule.missed,
            log_dropped: self.log.dropped(),
            state_dropped: self.state.dropped(),
            channel_restarts: self.channels.restarts(),
            lockstep_wait_ns: self.lockstep.wait_ns,
            lockstep_timeouts: self.lockstep.timeouts,
        });
        self.state.send(&self.frame);
    }

    fn fill_frame(&mut self, timing: LoopTiming) {
        let f = &mut self.frame;
        f.header = Header::new(self.seq, monotonic_ns());
        f.robot_time_ns = self.robot_time_ns;
        f.timing = timing;
        f.rejections = *self.core.ctl.rejections();
        f.daemon_flags = daemon_flags::RUNNING | self.static_flags;
        if self.core.ctl.estopped() {
            f.daemon_flags |= daemon_flags::ESTOP;
        }
        if self.backend_error {
            f.daemon_flags |= daemon_flags::BACKEND_ERROR;
        }
        if self.lockstep.held() {
            f.daemon_flags |= daemon_flags::LOCKSTEP_HELD;
        }
        let goal = self.core.ctl.goal();
        let cmd = self.core.ctl.command();
        let flags = self.core.ctl.flags();
        for slot in 0..NUM_SLOTS {
            let j = &mut f.joints[slot];
            j.goal = goal[slot];
            j.command = cmd[slot];
            j.position = self.measured.position[slot];
            j.velocity = self.measured.velocity[slot];
            j.current = self.measured.current[slot];
            j.temperature = self.measured.temperature[slot];
            j.flags = flags[slot]
                | if self.measured.fault[slot] {
                    joint_flags::FAULT
                } else {
                    0
                }
                | (self.measured.board_flags[slot] & joint_flags::FROM_BACKEND);
        }
        f.ft = self.measured.ft;
        f.imu = self.measured.imu;
        f.base = self.measured.base;
        f.contacts = self.measured.contacts;
        f.bus = self.measured.bus;
        f.power = self.measured.power;
        f.traj = self.core.runner.state;
        f.estimate = self.estimator.estimate().to_wire();
        f.controller = self.core.walk_state;
    }

    /// Stops the backend. The channels are released when the daemon is dropped (the channel
    /// process publishes the STOPPING frame first).
    pub fn shutdown(mut self) -> Result<()> {
        self.backend.stop().context("stopping the backend")
    }
}

fn is_power_of_two(n: u64) -> bool {
    n != 0 && n & (n - 1) == 0
}
