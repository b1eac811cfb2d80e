//! The command channel. The channel process ([`crate::host`]) owns the iceoryx2 command server and
//! hands each request to the loop through the link (request-response allocates per request in
//! iceoryx2 0.10, which the loop must not do); the loop answers through the link. The channel
//! process takes every waiting request at once, e-stops first, so a client waits about one cycle
//! for its reply however busy the others are.
//! The loop answers in two stages: [`decide`], in the update stage, validates a request and
//! answers e-stop and release at once; a valid board command is sent by [`send_board`] in the
//! write stage, after the cycle's command. Reply texts are built on the stack.

use std::sync::Arc;

use hubo_drivers::{Backend, BoardCommand, Hold};
use hubo_ipc::wire::{
    CommandCode, CommandReply, CommandRequest, CommandStatus, NUM_SLOTS, Rejection,
};

use crate::control::Controller;
use crate::link::Link;
use crate::logq::{LogQueue, LogRecord};

/// The loop's end of the command channel.
pub struct CommandInbox {
    link: Arc<Link>,
}

impl CommandInbox {
    /// The inbox of `link`.
    pub fn new(link: Arc<Link>) -> Self {
        Self { link }
    }

    /// The oldest waiting request. Real-time safe.
    pub fn take(&self) -> Option<CommandRequest> {
        self.link.shared().commands.pop(&self.link.corrupt)
    }

    /// Hands the channel process the reply to the request that carried `token` (its
    /// `header.seq`). Real-time safe.
    pub fn answer(&self, token: u64, mut reply: CommandReply) {
        // The channel process matches replies by its own token, carried in header.seq.
        reply.header.seq = token;
        let _ = self.link.shared().replies.push(&reply);
    }
}

// ----- answering a command, in the loop ---------------------------------------------------

/// A reply text built on the stack: commands are handled inside the loop, which never allocates.
struct ReplyText {
    buf: [u8; hubo_ipc::wire::REPLY_MESSAGE_LEN],
    len: usize,
}

impl core::fmt::Write for ReplyText {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for c in s.chars() {
            let mut b = [0u8; 4];
            let e = c.encode_utf8(&mut b).as_bytes();
            if self.len + e.len() > self.buf.len() {
                return Ok(()); // cut, at a character boundary
            }
            self.buf[self.len..self.len + e.len()].copy_from_slice(e);
            self.len += e.len();
        }
        Ok(())
    }
}

pub(crate) fn reply_with(
    id: u64,
    status: CommandStatus,
    args: core::fmt::Arguments<'_>,
) -> CommandReply {
    let mut t = ReplyText {
        buf: [0; hubo_ipc::wire::REPLY_MESSAGE_LEN],
        len: 0,
    };
    let _ = core::fmt::write(&mut t, args);
    CommandReply::new(
        id,
        status,
        core::str::from_utf8(&t.buf[..t.len]).unwrap_or(""),
    )
}

/// A validated board command, waiting for the write stage.
#[derive(Debug, Clone, Copy)]
pub struct BoardRequest {
    /// The client's request id.
    pub id: u64,
    /// The relay's token for the reply ([`CommandInbox::answer`]).
    pub token: u64,
    code: CommandCode,
    /// The joint (or FT sensor) named; `None` = all.
    slot: Option<usize>,
    cmd: BoardCommand,
}

/// What the update stage makes of one request.
#[derive(Debug)]
// A reply lives on the stack (the loop does not allocate); copying 300 bytes per command is free.
#[allow(clippy::large_enum_variant)]
pub enum Decision {
    /// Answered now: e-stop, release, or refused.
    Reply(CommandReply),
    /// Valid: to send to the boards in the write stage.
    Board(BoardRequest),
    /// Start a walk with these parameters (the update stage asks the walker, and answers).
    Walk(WalkRequest),
    /// Stop the walk (answered by the update stage).
    WalkStop,
}

/// A walk asked for: its parameters as sent (the walker validates their ranges).
#[derive(Debug, Clone, Copy)]
pub struct WalkRequest {
    /// The client's request id.
    pub id: u64,
    /// The parameters.
    pub params: hubo_control::walk::WalkParams,
}

/// The largest push taken, N·s (the robot's momentum at about 7 m/s).
const MAX_PUSH: f64 = 1000.0;

/// The largest firmware limit or home offset taken, rad: a joint's range is within one turn.
const MAX_FIRMWARE_ANGLE: f64 = std::f64::consts::TAU;

/// Board commands taken during an e-stop: those that cannot move a joint (a push of the
/// simulated robot moves none).
fn allowed_in_estop(code: CommandCode) -> bool {
    !matches!(
        code,
        CommandCode::Home
            | CommandCode::CtrlOn
            | CommandCode::ZeroEncoder
            | CommandCode::Fet
            | CommandCode::Gains
            | CommandCode::SetLimits
            | CommandCode::SetHome
    )
}

const IN_ESTOP: &str = "in e-stop: `hubo cmd release` first (only ctrl off, comply off, null, init, beep and alarm are taken during e-stop)";

/// One request from a client, validated (version, code, joint index, e-stop rules): e-stop and
/// release take effect at once, a refusal is answered at once, a valid board command is handed
/// back to be sent by [`send_board`] in the write stage. Called by the loop's update stage.
pub fn decide<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    log: &LogQueue,
    measured: &[f64; NUM_SLOTS],
    req: &CommandRequest,
) -> Decision {
    let reply = |status, msg: &str| Decision::Reply(CommandReply::new(req.id, status, msg));
    if req.header.check().is_err() {
        ctl.count(Rejection::WrongVersion);
        return reply(
            CommandStatus::Invalid,
            "wrong wire version: rebuild the client from hubod's source",
        );
    }
    match CommandCode::from_wire(req.code) {
        Some(CommandCode::EStop) => {
            let already = ctl.estopped();
            ctl.estop(measured);
            if !already {
                log.push(LogRecord::EStop { engaged: true });
            }
            reply(
                CommandStatus::Ok,
                "e-stop engaged: holding position; references are refused until release",
            )
        }
        Some(CommandCode::Release) => {
            if ctl.release() {
                log.push(LogRecord::EStop { engaged: false });
                reply(
                    CommandStatus::Ok,
                    "e-stop released: joints hold until a new reference arrives",
                )
            } else {
                reply(
                    CommandStatus::Ok,
                    "e-stop was not engaged; nothing to release",
                )
            }
        }
        Some(CommandCode::Walk) => {
            if ctl.estopped() {
                return reply(CommandStatus::Refused, IN_ESTOP);
            }
            match walk_request(req) {
                Ok(w) => Decision::Walk(w),
                Err(r) => {
                    ctl.count(Rejection::BadCommand);
                    Decision::Reply(r)
                }
            }
        }
        Some(CommandCode::WalkStop) => Decision::WalkStop,
        // The channel process answers these itself (the loop may be waiting for its clients).
        Some(CommandCode::Lockstep) => reply(
            CommandStatus::Invalid,
            "lock-step joins are taken by hubod's channel process, not its loop",
        ),
        Some(code) => {
            // Compliance makes joints yield: never entered during an e-stop (left, it may be).
            let enters_compliance = code == CommandCode::Comply && req.args[0] != 0.0;
            if ctl.estopped() && (!allowed_in_estop(code) || enters_compliance) {
                return reply(CommandStatus::Refused, IN_ESTOP);
            }
            match board_request(req, code) {
                Ok(b) => Decision::Board(b),
                Err(r) => {
                    ctl.count(Rejection::BadCommand);
                    Decision::Reply(r)
                }
            }
        }
        None => {
            ctl.count(Rejection::BadCommand);
            reply(CommandStatus::Invalid, "unknown command code")
        }
    }
}

/// The board command `req` asks for, or why its joint index does not fit it.
#[allow(clippy::result_large_err)] // as for `Decision`: no box in the loop
fn walk_request(req: &CommandRequest) -> Result<WalkRequest, CommandReply> {
    use hubo_ipc::wire::walk_args as a;
    let steps = req.args[a::STEPS];
    if !(steps.is_finite() && steps.fract() == 0.0 && (1.0..=f64::from(u32::MAX)).contains(&steps))
    {
        return Err(reply_with(
            req.id,
            CommandStatus::Invalid,
            format_args!("walk: steps = {steps}: must be a whole number from 1"),
        ));
    }
    let code = req.args[a::GAIT];
    let Some(gait) = hubo_control::walk::Gait::from_code(code) else {
        return Err(reply_with(
            req.id,
            CommandStatus::Invalid,
            format_args!("walk: gait = {code}: must be 0 (step over) or 1 (step to, stairs)"),
        ));
    };
    Ok(WalkRequest {
        id: req.id,
        params: hubo_control::walk::WalkParams {
            steps: steps as u32,
            length: req.args[a::LENGTH],
            side: req.args[a::SIDE],
            turn: req.args[a::TURN],
            period: req.args[a::PERIOD],
            lift: req.args[a::LIFT],
            rise: req.args[a::RISE],
            gait,
        },
    })
}

#[allow(clippy::result_large_err)] // as for `Decision`: no box in the loop
fn board_request(req: &CommandRequest, code: CommandCode) -> Result<BoardRequest, CommandReply> {
    let invalid = |args| Err(reply_with(req.id, CommandStatus::Invalid, args));
    let all = req.joint == hubo_ipc::wire::ALL_JOINTS;
    let slot = if all {
        None
    } else {
        usize::try_from(req.joint).ok().filter(|s| *s < NUM_SLOTS)
    };
    if !all && slot.is_none() && code != CommandCode::NullImu {
        return match code {
            CommandCode::NullFt => invalid(format_args!(
                "FT sensor index {} is not valid (0-3 or all)",
                req.joint
            )),
            CommandCode::NullTilt => invalid(format_args!(
                "tilt sensor index {} is not valid (0-1 or all)",
                req.joint
            )),
            _ => invalid(format_args!(
                "joint index {} is not valid (0-{} or all)",
                req.joint,
                NUM_SLOTS - 1
            )),
        };
    }
    let cmd = match code {
        CommandCode::Home => BoardCommand::Home { slot },
        CommandCode::CtrlOn => BoardCommand::Ctrl { slot, on: true },
        CommandCode::CtrlOff => BoardCommand::Ctrl { slot, on: false },
        CommandCode::ZeroEncoder => match slot {
            Some(s) => BoardCommand::ZeroEncoder { slot: s },
            None => return invalid(format_args!("zero takes one joint, not all")),
        },
        CommandCode::NullFt => match slot {
            Some(s) if s >= 4 => {
                return invalid(format_args!(
                    "FT sensor index {s} is not valid (0-3: RHFT LHFT RFFT LFFT, or all)"
                ));
            }
            s => BoardCommand::NullFt { sensor: s },
        },
        CommandCode::NullImu => BoardCommand::NullImu,
        CommandCode::InitBoard => BoardCommand::InitBoard { slot },
        CommandCode::Fet => BoardCommand::Fet {
            slot,
            on: req.args[0] != 0.0,
        },
        CommandCode::Beep => {
            let Some(slot) = slot else {
                return invalid(format_args!("beep takes one joint, not all"));
            };
            let s = req.args[0];
            if !(s.is_finite() && (0.1..=25.5).contains(&s)) {
                return invalid(format_args!(
                    "beep seconds = {s}: must be 0.1-25.5 (the board counts tenths in a byte)"
                ));
            }
            // Hubo-ACH's floor(t / 0.1); the epsilon keeps 0.3 from becoming 2 tenths.
            let tenths = (s * 10.0 + 1e-9).floor() as u8;
            BoardCommand::Beep { slot, tenths }
        }
        CommandCode::Alarm => {
            let Some(slot) = slot else {
                return invalid(format_args!("alarm takes one joint, not all"));
            };
            let sound = req.args[0];
            if !(sound.fract() == 0.0 && (0.0..=4.0).contains(&sound)) {
                return invalid(format_args!(
                    "alarm sound = {sound}: must be 1, 2, 3, 4, or 0 (off)"
                ));
            }
            BoardCommand::Alarm {
                slot,
                sound: (sound > 0.0).then(|| sound as u8 - 1),
            }
        }
        CommandCode::Gains => {
            let Some(slot) = slot else {
                return invalid(format_args!("gains takes one joint, not all"));
            };
            let mut g = [0u16; 3];
            for (k, field) in ["kp", "ki", "kd"].into_iter().enumerate() {
                let v = req.args[k];
                if !(v.fract() == 0.0 && (0.0..=f64::from(u16::MAX)).contains(&v)) {
                    return invalid(format_args!(
                        "gains {field} = {v}: must be a whole number 0-65535 (the board's 16 bits)"
                    ));
                }
                g[k] = v as u16;
            }
            let current = match req.args[3] {
                0.0 => false,
                1.0 => true,
                v => {
                    return invalid(format_args!(
                        "gains loop = {v}: must be 0 (position) or 1 (current)"
                    ));
                }
            };
            BoardCommand::Gains {
                slot,
                current,
                kp: g[0],
                ki: g[1],
                kd: g[2],
            }
        }
        CommandCode::Comply => {
            let Some(slot) = slot else {
                return invalid(format_args!("comply takes one joint, not all"));
            };
            let on = match req.args[0] {
                0.0 => false,
                1.0 => true,
                v => return invalid(format_args!("comply on = {v}: must be 1 (on) or 0 (off)")),
            };
            let gains = match req.args[4] {
                0.0 => None,
                1.0 => {
                    let g = hubo_drivers::ComplyGains {
                        kp: req.args[1],
                        kd: req.args[2],
                        max_pwm: req.args[3],
                    };
                    if let Err((field, why)) = g.check() {
                        return invalid(format_args!("comply {field} = {why}"));
                    }
                    Some(g)
                }
                v => {
                    return invalid(format_args!(
                        "comply gains flag = {v}: must be 1 (given) or 0 (the table's)"
                    ));
                }
            };
            BoardCommand::Comply { slot, on, gains }
        }
        CommandCode::SetLimits => {
            let Some(slot) = slot else {
                return invalid(format_args!("set-limits takes one joint, not all"));
            };
            let (lower, upper) = (req.args[0], req.args[1]);
            for (field, v) in [("lower", lower), ("upper", upper)] {
                if !(v.is_finite() && v.abs() <= MAX_FIRMWARE_ANGLE) {
                    return invalid(format_args!(
                        "set-limits {field} = {v}: must be within ±{MAX_FIRMWARE_ANGLE:.3} rad (one turn)"
                    ));
                }
            }
            if lower >= upper {
                return invalid(format_args!(
                    "set-limits lower = {lower}: must be below upper = {upper}"
                ));
            }
            BoardCommand::SetLimits { slot, lower, upper }
        }
        CommandCode::SetHome => {
            let Some(slot) = slot else {
                return invalid(format_args!("set-home takes one joint, not all"));
            };
            let offset = req.args[0];
            if !(offset.is_finite() && offset.abs() <= MAX_FIRMWARE_ANGLE) {
                return invalid(format_args!(
                    "set-home offset = {offset}: must be within ±{MAX_FIRMWARE_ANGLE:.3} rad (one turn)"
                ));
            }
            let direction = req.args[1];
            if direction != 0.0 && direction != 1.0 {
                return invalid(format_args!(
                    "set-home search direction = {direction}: must be 0 or 1 (the firmware's byte)"
                ));
            }
            let limit = req.args[2];
            if !(limit.fract() == 0.0 && (0.0..=255.0).contains(&limit)) {
                return invalid(format_args!(
                    "set-home search limit = {limit}: must be a whole number 0-255 (the board's byte)"
                ));
            }
            BoardCommand::SetHome {
                slot,
                offset,
                search_direction: direction as u8,
                search_limit: limit as u8,
            }
        }
        CommandCode::NullTilt => match slot {
            Some(s) if s >= 2 => {
                return invalid(format_args!(
                    "tilt sensor index {s} is not valid (0-1: TILT_R TILT_L, or all)"
                ));
            }
            foot => BoardCommand::NullTilt { foot },
        },
        CommandCode::Push => {
            let impulse = [req.args[0], req.args[1], req.args[2]];
            for (field, v) in ["push.x", "push.y", "push.z"].into_iter().zip(impulse) {
                if !(v.is_finite() && v.abs() <= MAX_PUSH) {
                    return invalid(format_args!(
                        "{field} = {v}: must be within ±{MAX_PUSH} N·s"
                    ));
                }
            }
            BoardCommand::Push { impulse }
        }
        CommandCode::EStop
        | CommandCode::Release
        | CommandCode::Walk
        | CommandCode::WalkStop
        | CommandCode::Lockstep => {
            unreachable!("not a board command")
        }
    };
    Ok(BoardRequest {
        id: req.id,
        token: req.header.seq,
        code,
        slot,
        cmd,
    })
}

/// In e-stop every joint holds stiffly where it is: a joint that complies (its board's flags say
/// so) returns to position control there. Compliance is a PD of at most a few percent of duty,
/// which does not hold an arm against gravity, and an e-stop means "hold". Real-time; called
/// every cycle of an e-stop (a board-mate's command ends the others' compliance too).
pub fn end_compliance_in_estop<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    backend: &mut dyn Backend,
    measured: &hubo_drivers::Measured,
) {
    if !ctl.estopped() {
        return;
    }
    for slot in 0..NUM_SLOTS {
        if measured.board_flags[slot] & hubo_ipc::wire::joint_flags::COMPLIANT == 0 {
            continue;
        }
        let off = BoardCommand::Comply {
            slot,
            on: false,
            gains: None,
        };
        if let Ok(hold) = backend.board_command(off) {
            apply_holds(ctl, &hold, &measured.position);
        }
    }
}

/// The references a board command asks hubod to hold.
fn apply_holds<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    hold: &hubo_drivers::HoldAt,
    measured: &[f64; NUM_SLOTS],
) {
    for (s, h) in hold.iter().enumerate() {
        match h {
            Hold::Keep => {}
            Hold::Measured => ctl.hold_at(s, measured[s]),
            Hold::At(v) => ctl.hold_at(s, *v),
        }
    }
}

/// Sends a board command [`decide`] accepted, in the write stage; the holds the backend asks for
/// shape the next cycle's command. An e-stop engaged after [`decide`] (later in the same cycle)
/// still refuses what it refuses. Returns the reply.
pub fn send_board<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    backend: &mut dyn Backend,
    measured: &[f64; NUM_SLOTS],
    b: &BoardRequest,
) -> CommandReply {
    if ctl.estopped() && !allowed_in_estop(b.code) {
        return CommandReply::new(b.id, CommandStatus::Refused, IN_ESTOP);
    }
    let code = b.code;
    let name = |s: Option<usize>| s.map_or("all", |s| hubo_ipc::JOINT_NAMES[s]);
    match backend.board_command(b.cmd) {
        Ok(hold) => {
            apply_holds(ctl, &hold, measured);
            if let BoardCommand::Push { impulse: [x, y, z] } = b.cmd {
                return reply_with(
                    b.id,
                    CommandStatus::Ok,
                    format_args!("pushed the torso by ({x}, {y}, {z}) N·s"),
                );
            }
            let what = match (code, b.slot) {
                (CommandCode::NullImu, _) => "IMU",
                (CommandCode::NullTilt, Some(s)) => hubo_ipc::wire::IMU_NAMES[s],
                _ => name(b.slot),
            };
            reply_with(
                b.id,
                CommandStatus::Ok,
                format_args!("{code:?} {what}: sent"),
            )
        }
        Err(r) => reply_with(
            b.id,
            CommandStatus::Refused,
            format_args!(
                "{code:?} refused{}{}: {}",
                if r.slot.is_some() { " for " } else { "" },
                r.slot.map_or("", |s| hubo_ipc::JOINT_NAMES[s]),
                r.reason
            ),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControlSettings;
    use hubo_drivers::{BackendError, Command, HoldAt, KinematicBackend, Measured, Refusal};
    use hubo_ipc::wire::{ALL_JOINTS, CommandCode};
    use hubo_model::JointTable;

    /// A kinematic robot with boards that takes every board command and counts them.
    struct WithBoards(KinematicBackend, usize);

    impl Backend for WithBoards {
        fn kind(&self) -> u32 {
            self.0.kind()
        }
        fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
            self.0.start(out)
        }
        fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
            self.0.read(dt, out)
        }
        fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
            self.0.write(cmd)
        }
        fn stop(&mut self) -> Result<(), BackendError> {
            self.0.stop()
        }
        fn board_command(&mut self, _: BoardCommand) -> Result<HoldAt, Refusal> {
            self.1 += 1;
            Ok([Hold::Keep; NUM_SLOTS])
        }
    }

    fn setup() -> (Controller<u32>, LogQueue, WithBoards) {
        let table = JointTable::drchubo();
        let s = ControlSettings {
            filter_tau_s: 0.2,
            ref_timeout_ns: 500_000_000,
        };
        let ctl = Controller::new(&table, s, &[0.0; NUM_SLOTS]);
        (
            ctl,
            LogQueue::new(64),
            WithBoards(KinematicBackend::new(&table), 0),
        )
    }

    fn request(code: CommandCode, joint: i32) -> CommandRequest {
        let mut r = CommandRequest::new(7, code, joint);
        r.header.seq = 42;
        r
    }

    /// The board request `decide` makes of `code` for `joint` (panics if it answers at once).
    fn board(
        ctl: &mut Controller<u32>,
        log: &LogQueue,
        code: CommandCode,
        joint: i32,
    ) -> BoardRequest {
        match decide(ctl, log, &[0.0; NUM_SLOTS], &request(code, joint)) {
            Decision::Board(b) => b,
            Decision::Reply(r) => panic!("{code:?} answered at once: {}", r.message()),
            d => panic!("{code:?} is not a board command: {d:?}"),
        }
    }

    fn status(reply: &CommandReply) -> (Option<CommandStatus>, &str) {
        (reply.status(), reply.message())
    }

    #[test]
    fn a_valid_board_command_waits_for_the_write_stage_and_is_then_sent() {
        let (mut ctl, log, mut backend) = setup();
        let b = board(&mut ctl, &log, CommandCode::CtrlOn, 3);
        assert_eq!((b.id, b.token, backend.1), (7, 42, 0));
        let reply = send_board(&mut ctl, &mut backend, &[0.0; NUM_SLOTS], &b);
        assert_eq!(
            status(&reply),
            (Some(CommandStatus::Ok), "CtrlOn NK2: sent")
        );
        assert_eq!(backend.1, 1);
    }

    #[test]
    fn an_estop_later_in_the_same_cycle_still_refuses_a_waiting_board_command() {
        let (mut ctl, log, mut backend) = setup();
        let measured = [0.0; NUM_SLOTS];
        let home = board(&mut ctl, &log, CommandCode::Home, ALL_JOINTS);
        let off = board(&mut ctl, &log, CommandCode::CtrlOff, 3);
        let estop = request(CommandCode::EStop, ALL_JOINTS);
        assert!(matches!(
            decide(&mut ctl, &log, &measured, &estop),
            Decision::Reply(_)
        ));
        let reply = send_board(&mut ctl, &mut backend, &measured, &home);
        assert_eq!(status(&reply), (Some(CommandStatus::Refused), IN_ESTOP));
        assert_eq!(backend.1, 0, "homing reached the boards during an e-stop");
        // Control off cannot move a joint: it is taken.
        let reply = send_board(&mut ctl, &mut backend, &measured, &off);
        assert_eq!(
            status(&reply).0,
            Some(CommandStatus::Ok),
            "{}",
            reply.message()
        );
        assert_eq!(backend.1, 1);
    }

    #[test]
    fn beep_alarm_gains_and_null_tilt_are_checked_and_each_refusal_names_the_value() {
        let (mut ctl, log, _) = setup();
        let lsp = hubo_ipc::slot_of("LSP").unwrap() as i32;
        let ask = |ctl: &mut Controller<u32>, code, joint, args: &[f64]| {
            let mut r = request(code, joint);
            r.args[..args.len()].copy_from_slice(args);
            decide(ctl, &log, &[0.0; NUM_SLOTS], &r)
        };
        for (code, joint, args, says) in [
            (
                CommandCode::Beep,
                lsp,
                &[0.0][..],
                "beep seconds = 0: must be 0.1-25.5",
            ),
            (CommandCode::Beep, lsp, &[f64::NAN], "beep seconds = NaN"),
            (
                CommandCode::Beep,
                ALL_JOINTS,
                &[1.0],
                "beep takes one joint",
            ),
            (
                CommandCode::Alarm,
                lsp,
                &[5.0],
                "alarm sound = 5: must be 1, 2, 3, 4, or 0",
            ),
            (CommandCode::Alarm, lsp, &[1.5], "alarm sound = 1.5"),
            (
                CommandCode::Gains,
                lsp,
                &[70000.0, 0.0, 0.0],
                "gains kp = 70000: must be a whole number 0-65535",
            ),
            (CommandCode::Gains, lsp, &[1.0, -1.0, 0.0], "gains ki = -1"),
            (
                CommandCode::Gains,
                lsp,
                &[1.0, 1.0, f64::INFINITY],
                "gains kd = inf",
            ),
            (
                CommandCode::Gains,
                lsp,
                &[1.0, 1.0, 1.0, 2.0],
                "gains loop = 2",
            ),
            (
                CommandCode::Gains,
                ALL_JOINTS,
                &[1.0, 1.0, 1.0],
                "gains takes one joint",
            ),
            (
                CommandCode::NullTilt,
                2,
                &[],
                "tilt sensor index 2 is not valid",
            ),
            (CommandCode::Comply, lsp, &[2.0], "comply on = 2"),
            (
                CommandCode::Comply,
                ALL_JOINTS,
                &[1.0],
                "comply takes one joint",
            ),
            (
                CommandCode::Comply,
                lsp,
                &[1.0, -1.0, 0.0, 8.0, 1.0],
                "comply kp = -1 must be 0-1000",
            ),
            (
                CommandCode::Comply,
                lsp,
                &[1.0, 0.0, 0.0, 0.0, 3.0],
                "comply gains flag = 3",
            ),
            (
                CommandCode::SetLimits,
                lsp,
                &[1.0, -1.0],
                "set-limits lower = 1: must be below upper = -1",
            ),
            (
                CommandCode::SetLimits,
                lsp,
                &[f64::NAN, 1.0],
                "set-limits lower = NaN: must be within ±6.283 rad",
            ),
            (
                CommandCode::SetLimits,
                lsp,
                &[-1.0, 7.0],
                "set-limits upper = 7: must be within",
            ),
            (
                CommandCode::SetLimits,
                ALL_JOINTS,
                &[-1.0, 1.0],
                "set-limits takes one joint",
            ),
            (
                CommandCode::SetHome,
                lsp,
                &[f64::INFINITY],
                "set-home offset = inf",
            ),
            (
                CommandCode::SetHome,
                lsp,
                &[0.0, 0.5],
                "set-home search direction = 0.5: must be 0 or 1",
            ),
            (
                CommandCode::SetHome,
                lsp,
                &[0.0, 1.0, 256.0],
                "set-home search limit = 256: must be a whole number 0-255",
            ),
        ] {
            let Decision::Reply(r) = ask(&mut ctl, code, joint, args) else {
                panic!("{code:?} {args:?} was taken");
            };
            assert_eq!(
                r.status(),
                Some(CommandStatus::Invalid),
                "{code:?} {args:?}"
            );
            assert!(r.message().contains(says), "{code:?}: {}", r.message());
        }
        // Valid ones become the board commands they mean.
        let Decision::Board(b) = ask(&mut ctl, CommandCode::Beep, lsp, &[0.3]) else {
            panic!("beep refused");
        };
        assert_eq!(
            b.cmd,
            BoardCommand::Beep {
                slot: lsp as usize,
                tenths: 3
            }
        );
        let Decision::Board(b) = ask(&mut ctl, CommandCode::Alarm, lsp, &[1.0]) else {
            panic!("alarm refused");
        };
        assert_eq!(
            b.cmd,
            BoardCommand::Alarm {
                slot: lsp as usize,
                sound: Some(0)
            }
        );
        let Decision::Board(b) = ask(&mut ctl, CommandCode::Gains, lsp, &[900.0, 2.0, 30.0, 1.0])
        else {
            panic!("gains refused");
        };
        assert_eq!(
            b.cmd,
            BoardCommand::Gains {
                slot: lsp as usize,
                current: true,
                kp: 900,
                ki: 2,
                kd: 30
            }
        );
        let Decision::Board(b) = ask(&mut ctl, CommandCode::SetHome, lsp, &[0.5, 1.0, 20.0]) else {
            panic!("set-home refused");
        };
        assert_eq!(
            b.cmd,
            BoardCommand::SetHome {
                slot: lsp as usize,
                offset: 0.5,
                search_direction: 1,
                search_limit: 20
            }
        );
        // In e-stop new gains and firmware writes are refused; a beep or an alarm still gets
        // through.
        ctl.estop(&[0.0; NUM_SLOTS]);
        for (code, args) in [
            (CommandCode::SetLimits, &[-1.0, 1.0][..]),
            (CommandCode::SetHome, &[0.0, 0.0, 0.0][..]),
        ] {
            let Decision::Reply(r) = ask(&mut ctl, code, lsp, args) else {
                panic!("{code:?} taken in e-stop");
            };
            assert_eq!(r.status(), Some(CommandStatus::Refused));
        }
        let Decision::Reply(r) = ask(&mut ctl, CommandCode::Gains, lsp, &[1.0, 1.0, 1.0]) else {
            panic!("gains taken in e-stop");
        };
        assert_eq!(
            (r.status(), r.message()),
            (Some(CommandStatus::Refused), IN_ESTOP)
        );
        assert!(matches!(
            ask(&mut ctl, CommandCode::Beep, lsp, &[1.0]),
            Decision::Board(_)
        ));
        // Compliance: never entered in e-stop; left, it may be.
        let Decision::Reply(r) = ask(&mut ctl, CommandCode::Comply, lsp, &[1.0]) else {
            panic!("compliance entered in e-stop");
        };
        assert_eq!(r.status(), Some(CommandStatus::Refused));
        assert!(matches!(
            ask(&mut ctl, CommandCode::Comply, lsp, &[0.0]),
            Decision::Board(_)
        ));
    }

    #[test]
    fn bad_joint_indices_are_answered_at_once_and_counted() {
        let (mut ctl, log, _) = setup();
        for (code, joint, says) in [
            (CommandCode::Home, 99, "joint index 99 is not valid (0-"),
            (
                CommandCode::NullFt,
                7,
                "FT sensor index 7 is not valid (0-3",
            ),
            (CommandCode::ZeroEncoder, ALL_JOINTS, "zero takes one joint"),
        ] {
            let before = ctl.rejections()[Rejection::BadCommand as usize];
            let Decision::Reply(r) =
                decide(&mut ctl, &log, &[0.0; NUM_SLOTS], &request(code, joint))
            else {
                panic!("{code:?} {joint} was accepted");
            };
            assert_eq!(r.status(), Some(CommandStatus::Invalid));
            assert!(r.message().starts_with(says), "{}", r.message());
            assert_eq!(ctl.rejections()[Rejection::BadCommand as usize], before + 1);
        }
    }
}
