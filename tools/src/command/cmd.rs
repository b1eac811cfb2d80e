//! `hubo cmd`

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use hubo_ipc::wire::{ALL_JOINTS, CommandCode, CommandRequest, CommandStatus};
use hubo_ipc::{Endpoint, Instance};

/// `hubo cmd estop|release|home|ctrl|zero|null-ft|null-imu|null-tilt|init|fet|beep|alarm|gains|comply|status|push`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Board commands (home, ctrl, zero, null-ft, null-imu, null-tilt, init, fet, beep, alarm, gains,\n\
comply) go to the Hubo boards through the can backend; other backends refuse them. Joints by Hubo-ACH\n\
name (or `all`); FT sensors RHFT, LHFT, RFFT, LFFT (or `all`); foot tilt sensors TILT_R, TILT_L\n\
(or `all`). `push` pushes the simulated robot (sim backend only). hubod checks every value and\n\
names the one it refuses. Each prints hubod's reply; exit 1 if refused.\n\
Examples: hubo cmd home all; hubo cmd ctrl RKN on; hubo cmd null-ft RFFT; hubo cmd beep LSP;\n\
hubo cmd gains RKN --kp 900 --ki 0 --kd 30"
)]
pub struct Args {
    #[command(subcommand)]
    what: What,
    /// How long to wait for hubod's reply, s.
    #[arg(long, default_value_t = 2.0, global = true, value_name = "S", value_parser = hubo_tools::args::seconds(0.01, 60.0))]
    timeout: f64,
}

#[derive(clap::Subcommand, Debug, Clone)]
pub enum What {
    /// Hold the measured position of every joint and refuse references until release.
    Estop,
    /// Leave e-stop (joints keep holding until a new reference arrives).
    Release,
    /// Find a joint's home switch (or all); its reference becomes 0.
    Home { joint: String },
    /// Position control on or off (on: homed joints only).
    Ctrl { joint: String, state: OnOff },
    /// Zero a faulted joint's encoder and reset its faults.
    Zero { joint: String },
    /// Null an FT sensor's offsets (RHFT, LHFT, RFFT, LFFT or all).
    NullFt { sensor: String },
    /// Null the IMU.
    NullImu,
    /// Null a foot tilt sensor's offsets (TILT_R, TILT_L or all).
    NullTilt { sensor: String },
    /// Beep a joint's board.
    Beep {
        joint: String,
        /// How long, s (0.1-25.5, in 0.1 s steps).
        #[arg(long, default_value_t = 0.5, value_name = "S")]
        seconds: f64,
    },
    /// Compliance on or off: the joint's board runs open-loop PWM from a PD on the PC (duty % =
    /// kp·(ref − pos) − kd·vel, at most max-pwm %), so a person can push it; its board-mates
    /// comply with it. Gains from the CAN table unless given. Entered only at rest, never in
    /// e-stop; off takes the reference from where the joint is (no jump).
    Comply {
        joint: String,
        state: OnOff,
        /// Proportional gain, %/rad.
        #[arg(long, value_name = "N", allow_negative_numbers = true, requires_all = ["kd", "max_pwm"])]
        kp: Option<f64>,
        /// Derivative gain, %/(rad/s).
        #[arg(long, value_name = "N", allow_negative_numbers = true, requires_all = ["kp", "max_pwm"])]
        kd: Option<f64>,
        /// The largest duty, %.
        #[arg(long, value_name = "PCT", allow_negative_numbers = true, requires_all = ["kp", "kd"])]
        max_pwm: Option<f64>,
    },
    /// Sound one of a joint's board's four alarms, or silence it.
    Alarm { joint: String, sound: AlarmSound },
    /// Set a joint's position-loop gains on its board (or its current loop's, --current): the
    /// board's own integers, 0-65535. Refused in e-stop and for boards without gains (fingers,
    /// the DRC neck).
    Gains {
        joint: String,
        /// Proportional gain.
        #[arg(long, value_name = "N", allow_negative_numbers = true)]
        kp: f64,
        /// Integral gain.
        #[arg(long, value_name = "N", allow_negative_numbers = true)]
        ki: f64,
        /// Derivative gain.
        #[arg(long, value_name = "N", allow_negative_numbers = true)]
        kd: f64,
        /// The current loop's gains instead of the position loop's.
        #[arg(long)]
        current: bool,
    },
    /// Initialise a joint's board (or all boards).
    Init { joint: String },
    /// Motor driver (FET) of a joint's board on or off.
    Fet { joint: String, state: OnOff },
    /// A joint's (or every joint's) board status as hubod last read it: position, current, flags.
    Status { joint: String },
    /// Push the simulated robot's torso (sim backend only): an impulse along the world's x
    /// (forward at the start), y (left) and z, N·s, delivered within one 1 ms physics step.
    /// Example: hubo cmd push --x 20 (from behind; the robot weighs about 50 kg).
    Push {
        /// Impulse along x, N·s.
        #[arg(
            long,
            default_value_t = 0.0,
            allow_negative_numbers = true,
            value_name = "NS"
        )]
        x: f64,
        /// Impulse along y, N·s.
        #[arg(
            long,
            default_value_t = 0.0,
            allow_negative_numbers = true,
            value_name = "NS"
        )]
        y: f64,
        /// Impulse along z, N·s.
        #[arg(
            long,
            default_value_t = 0.0,
            allow_negative_numbers = true,
            value_name = "NS"
        )]
        z: f64,
    },
}

#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum OnOff {
    On,
    Off,
}

/// Hubo-ACH's four alarm sounds, or off.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum AlarmSound {
    #[value(name = "1")]
    One,
    #[value(name = "2")]
    Two,
    #[value(name = "3")]
    Three,
    #[value(name = "4")]
    Four,
    Off,
}

fn tilt_arg(name: &str) -> Result<i32> {
    if name.eq_ignore_ascii_case("all") {
        return Ok(ALL_JOINTS);
    }
    hubo_ipc::wire::IMU_NAMES[..2]
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name))
        .map(|i| i as i32)
        .ok_or_else(|| {
            anyhow::anyhow!("'{name}' is not a foot tilt sensor (TILT_R, TILT_L or all)")
        })
}

/// A joint name (or `all`) as the request's joint field.
fn joint_arg(name: &str) -> Result<i32> {
    if name.eq_ignore_ascii_case("all") {
        return Ok(ALL_JOINTS);
    }
    Ok(hubo_ipc::joint_slot(name)? as i32)
}

fn sensor_arg(name: &str) -> Result<i32> {
    if name.eq_ignore_ascii_case("all") {
        return Ok(ALL_JOINTS);
    }
    hubo_ipc::wire::FT_NAMES
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name))
        .map(|i| i as i32)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "'{name}' is not an FT sensor ({} or all)",
                hubo_ipc::wire::FT_NAMES.join(", ")
            )
        })
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    run_with(Session::new(instance), args)
}

/// `hubo --remote E cmd ...`
pub fn run_remote(
    instance: &Instance,
    remote: hubo_remote::Remote,
    args: Args,
) -> Result<ExitCode> {
    run_with(Session::through(instance, remote), args)
}

fn run_with(mut session: Session<'_>, args: Args) -> Result<ExitCode> {
    let (ok, text) = session.execute(&args.what, Duration::from_secs_f64(args.timeout))?;
    println!("{text}");
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// A connection for console commands: one command client, kept (the console sends many).
pub struct Session<'a> {
    instance: &'a Instance,
    // The port first: it must drop before its node.
    client: Option<hubo_ipc::CommandClient>,
    endpoint: Option<Endpoint>,
    /// With `--remote`: every command goes through the bridge instead.
    remote: Option<hubo_remote::Remote>,
}

impl<'a> Session<'a> {
    /// Connects lazily: the first command opens the channel (so that an e-stop can still take
    /// the out-of-band path when the shared memory cannot be used at all).
    pub fn new(instance: &'a Instance) -> Self {
        Self {
            instance,
            client: None,
            endpoint: None,
            remote: None,
        }
    }

    /// Commands through a remote hubod's bridge (`hubo --remote`).
    pub fn through(instance: &'a Instance, remote: hubo_remote::Remote) -> Self {
        Self {
            remote: Some(remote),
            ..Self::new(instance)
        }
    }

    /// Sends `req` through the command channel, opening it on first use; whether hubod took
    /// it, and its reply.
    pub fn send(&mut self, req: CommandRequest, timeout: Duration) -> Result<(bool, String)> {
        self.call(req, timeout)
    }

    /// Sends `req` through the command channel, opening it on first use.
    fn call(&mut self, req: CommandRequest, timeout: Duration) -> Result<(bool, String)> {
        if let Some(r) = &self.remote {
            let reply = r.command(&req, timeout)?;
            return Ok((
                reply.status() == Some(CommandStatus::Ok),
                reply.message().to_owned(),
            ));
        }
        if self.client.is_none() {
            let name = format!("cmd-{}", std::process::id());
            let endpoint = match &self.endpoint {
                Some(e) => e,
                None => self.endpoint.insert(Endpoint::new(self.instance, &name)?),
            };
            self.client = Some(endpoint.command_client()?);
        }
        let reply = self.client.as_mut().expect("opened").call(req, timeout)?;
        Ok((
            reply.status() == Some(CommandStatus::Ok),
            reply.message().to_owned(),
        ))
    }

    /// E-stop through the command channel; if that fails in any way (every client slot taken,
    /// the shared memory unusable, no reply in time), through the out-of-band socket, which
    /// needs no iceoryx2 at all.
    fn estop(&mut self, timeout: Duration) -> Result<(bool, String)> {
        use hubo_ipc::estop::EStopError;
        let req = CommandRequest::new(0, CommandCode::EStop, ALL_JOINTS);
        if self.remote.is_some() {
            // The bridge falls back to hubod's out-of-band socket itself.
            return self.call(req, timeout);
        }
        let channel_error = match self.call(req, timeout) {
            Ok((true, text)) => return Ok((true, text)),
            Ok((false, text)) => text,
            Err(e) => format!("{e:#}"),
        };
        match hubo_ipc::estop::send(self.instance, timeout) {
            Ok(e) => Ok((
                true,
                format!(
                    "e-stop engaged in cycle {} (requested after cycle {}), through the \
                     out-of-band socket: the command channel failed: {channel_error}. Holding \
                     position; references are refused until `hubo cmd release`",
                    e.cycle, e.requested_at
                ),
            )),
            // hubod is there and has the request, but its loop does not run: not engaged yet.
            Err(e @ (EStopError::Stalled { .. } | EStopError::Unconfirmed { .. })) => Ok((
                false,
                format!("{channel_error}; e-stop requested, not engaged: {e}"),
            )),
            Err(socket_error) => Err(anyhow::anyhow!(
                "e-stop did not get through. Command channel: {channel_error}. Out-of-band: \
                 {socket_error}. As root: `systemctl kill -s SIGUSR1 hubod` (or `kill -USR1` \
                 its pid)"
            )),
        }
    }

    /// Runs one console command; returns whether hubod took it and the text to show (its reply,
    /// or the status table).
    pub fn execute(&mut self, what: &What, timeout: Duration) -> Result<(bool, String)> {
        let mut req = match what {
            What::Status { joint } => {
                let frame = match &mut self.remote {
                    Some(r) => r
                        .next_state(Duration::from_secs(3))?
                        .context("no state through the bridge within 3 s")?,
                    None => Box::new(
                        hubo_tools::connect::Client::connect(self.instance, "status")?
                            .current(Duration::from_secs(1))?,
                    ),
                };
                return status(&frame, joint);
            }
            What::Estop => return self.estop(timeout),
            What::Release => CommandRequest::new(0, CommandCode::Release, ALL_JOINTS),
            What::Home { joint } => CommandRequest::new(0, CommandCode::Home, joint_arg(joint)?),
            What::Ctrl { joint, state } => CommandRequest::new(
                0,
                if matches!(state, OnOff::On) {
                    CommandCode::CtrlOn
                } else {
                    CommandCode::CtrlOff
                },
                joint_arg(joint)?,
            ),
            What::Zero { joint } => {
                CommandRequest::new(0, CommandCode::ZeroEncoder, joint_arg(joint)?)
            }
            What::NullFt { sensor } => {
                CommandRequest::new(0, CommandCode::NullFt, sensor_arg(sensor)?)
            }
            What::NullImu => CommandRequest::new(0, CommandCode::NullImu, ALL_JOINTS),
            What::NullTilt { sensor } => {
                CommandRequest::new(0, CommandCode::NullTilt, tilt_arg(sensor)?)
            }
            What::Beep { joint, seconds } => {
                let mut r = CommandRequest::new(0, CommandCode::Beep, joint_arg(joint)?);
                r.args[0] = *seconds;
                r
            }
            What::Comply {
                joint,
                state,
                kp,
                kd,
                max_pwm,
            } => {
                let mut r = CommandRequest::new(0, CommandCode::Comply, joint_arg(joint)?);
                r.args[0] = f64::from(u8::from(matches!(state, OnOff::On)));
                if let (Some(kp), Some(kd), Some(m)) = (kp, kd, max_pwm) {
                    r.args[1..5].copy_from_slice(&[*kp, *kd, *m, 1.0]);
                }
                r
            }
            What::Alarm { joint, sound } => {
                let mut r = CommandRequest::new(0, CommandCode::Alarm, joint_arg(joint)?);
                r.args[0] = match sound {
                    AlarmSound::One => 1.0,
                    AlarmSound::Two => 2.0,
                    AlarmSound::Three => 3.0,
                    AlarmSound::Four => 4.0,
                    AlarmSound::Off => 0.0,
                };
                r
            }
            What::Gains {
                joint,
                kp,
                ki,
                kd,
                current,
            } => {
                let mut r = CommandRequest::new(0, CommandCode::Gains, joint_arg(joint)?);
                r.args[..4].copy_from_slice(&[*kp, *ki, *kd, f64::from(u8::from(*current))]);
                r
            }
            What::Init { joint } => {
                CommandRequest::new(0, CommandCode::InitBoard, joint_arg(joint)?)
            }
            What::Fet { joint, .. } => CommandRequest::new(0, CommandCode::Fet, joint_arg(joint)?),
            What::Push { x, y, z } => {
                let mut r = CommandRequest::new(0, CommandCode::Push, ALL_JOINTS);
                r.args[..3].copy_from_slice(&[*x, *y, *z]);
                r
            }
        };
        if let What::Fet {
            state: OnOff::On, ..
        } = what
        {
            req.args[0] = 1.0;
        }
        self.call(req, timeout)
    }
}

/// The status lines of `joint` (or all active joints) from the current state.
fn status(frame: &hubo_ipc::wire::StateFrame, joint: &str) -> Result<(bool, String)> {
    use hubo_ipc::wire::joint_flags as f;
    let slot = joint_arg(joint)?;
    let mut out = format!(
        "{:<5} {:>9} {:>9} {:>7}  flags",
        "joint", "position", "goal", "amps"
    );
    for (s, j) in frame.joints.iter().enumerate() {
        let picked = if slot == ALL_JOINTS {
            j.flags & f::ACTIVE != 0
        } else {
            s as i32 == slot
        };
        if !picked {
            continue;
        }
        let amps = if j.flags & f::CURRENT != 0 {
            format!("{:.2}", j.current)
        } else {
            "-".into()
        };
        let flags: Vec<&str> = hubo_tools::show::joint_flag_names(j.flags)
            .into_iter()
            .filter(|n| *n != "current")
            .collect();
        out.push_str(&format!(
            "\n{:<5} {:>9.4} {:>9.4} {:>7}  {}",
            hubo_ipc::JOINT_NAMES[s],
            j.position + 0.0,
            j.goal + 0.0,
            amps,
            flags.join(" ")
        ));
    }
    Ok((true, out))
}
