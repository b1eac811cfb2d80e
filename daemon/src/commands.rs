//! The command channel. Commands reach the loop through a relay: a normal thread owns the
//! iceoryx2 command server (request-response allocates per request in iceoryx2 0.10, which the
//! loop must not do) and passes each request to the loop through a bounded lock-free queue; the
//! loop answers through another. A client therefore waits at most about one cycle for its reply.
//! [`handle_command`] is how the loop answers one: validated, then applied, the reply text built
//! on the stack.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use crossbeam::queue::ArrayQueue;
use hubo_drivers::Backend;
use hubo_ipc::Endpoint;
use hubo_ipc::channels::Instance;
use hubo_ipc::wire::{
    CommandCode, CommandReply, CommandRequest, CommandStatus, NUM_SLOTS, Rejection,
};

use crate::control::Controller;
use crate::logq::{LogQueue, LogRecord};
use crate::worker::Worker;

const QUEUE: usize = 16;

/// The loop's end of the relay.
pub struct CommandInbox {
    requests: Arc<ArrayQueue<CommandRequest>>,
    replies: Arc<ArrayQueue<CommandReply>>,
}

impl CommandInbox {
    /// Answers at most `limit` waiting requests with `handle`. Real-time safe.
    pub fn serve(&self, limit: usize, mut handle: impl FnMut(&CommandRequest) -> CommandReply) {
        for _ in 0..limit {
            let Some(req) = self.requests.pop() else {
                return;
            };
            let mut reply = handle(&req);
            // The relay matches replies by its own token, carried in header.seq.
            reply.header.seq = req.header.seq;
            let _ = self.replies.push(reply);
        }
    }
}

/// Starts the relay thread with its own iceoryx2 node serving `<instance>/cmd`; returns once the
/// service exists. A request the loop has not answered within `timeout` is refused as unanswered.
/// The relay stops when the worker is dropped.
pub fn start(instance: &Instance, timeout: Duration) -> Result<(Worker, CommandInbox)> {
    let requests = Arc::new(ArrayQueue::new(QUEUE));
    let replies = Arc::new(ArrayQueue::new(QUEUE));
    let inbox = CommandInbox {
        requests: requests.clone(),
        replies: replies.clone(),
    };
    let setup = {
        let instance = instance.clone();
        move || {
            let ep = Endpoint::new(&instance, "hubod-cmd").map_err(|e| e.to_string())?;
            let server = ep.command_server().map_err(|e| e.to_string())?;
            Ok((ep, server, 0u64))
        }
    };
    let step = move |(_ep, server, token): &mut (Endpoint, hubo_ipc::CommandServer, u64)| {
        server.serve(1, |req| {
            *token += 1;
            let mut forwarded = *req;
            forwarded.header.seq = *token;
            relay_one(&requests, &replies, forwarded, *token, req.id, timeout)
        });
    };
    // Requests are polled every millisecond: replies come at the loop rate anyway.
    let (worker, _) = Worker::spawn("hubod-cmd", Duration::from_millis(1), setup, step)?;
    Ok((worker, inbox))
}

fn relay_one(
    requests: &ArrayQueue<CommandRequest>,
    replies: &ArrayQueue<CommandReply>,
    req: CommandRequest,
    token: u64,
    client_id: u64,
    timeout: Duration,
) -> CommandReply {
    if requests.push(req).is_err() {
        return CommandReply::new(
            client_id,
            CommandStatus::Refused,
            "hubod is busy: too many commands waiting; try again",
        );
    }
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        while let Some(mut r) = replies.pop() {
            if r.header.seq == token {
                r.id = client_id;
                return r;
            }
            // A reply to a request that timed out earlier: nobody waits for it any more.
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    // Not the loop: formatting may allocate here.
    CommandReply::new(
        client_id,
        CommandStatus::Refused,
        &format!(
            "hubod's loop did not answer within {} s (command_timeout_s)",
            timeout.as_secs_f64()
        ),
    )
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

fn reply_with(id: u64, status: CommandStatus, args: core::fmt::Arguments<'_>) -> CommandReply {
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

fn board_command<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    backend: &mut dyn Backend,
    measured: &[f64; NUM_SLOTS],
    req: &CommandRequest,
    code: CommandCode,
) -> CommandReply {
    use hubo_drivers::{BoardCommand, Hold};
    let all = req.joint == hubo_ipc::wire::ALL_JOINTS;
    let slot = if all {
        None
    } else {
        usize::try_from(req.joint).ok().filter(|s| *s < NUM_SLOTS)
    };
    let (what, needs_joint) = match code {
        CommandCode::NullFt => ("FT sensor", false),
        CommandCode::NullImu => ("", false),
        _ => ("joint", true),
    };
    if !all && slot.is_none() && code != CommandCode::NullImu {
        ctl.count(Rejection::BadCommand);
        return reply_with(
            req.id,
            CommandStatus::Invalid,
            format_args!(
                "{what} index {} is not valid (0-{} or all)",
                req.joint,
                if needs_joint { NUM_SLOTS - 1 } else { 3 }
            ),
        );
    }
    let cmd = match code {
        CommandCode::Home => BoardCommand::Home { slot },
        CommandCode::CtrlOn => BoardCommand::Ctrl { slot, on: true },
        CommandCode::CtrlOff => BoardCommand::Ctrl { slot, on: false },
        CommandCode::ZeroEncoder => match slot {
            Some(s) => BoardCommand::ZeroEncoder { slot: s },
            None => {
                return reply_with(
                    req.id,
                    CommandStatus::Invalid,
                    format_args!("zero takes one joint, not all"),
                );
            }
        },
        CommandCode::NullFt => match slot {
            Some(s) if s >= 4 => {
                return reply_with(
                    req.id,
                    CommandStatus::Invalid,
                    format_args!(
                        "FT sensor index {s} is not valid (0-3: RHFT LHFT RFFT LFFT, or all)"
                    ),
                );
            }
            s => BoardCommand::NullFt { sensor: s },
        },
        CommandCode::NullImu => BoardCommand::NullImu,
        CommandCode::InitBoard => BoardCommand::InitBoard { slot },
        CommandCode::Fet => BoardCommand::Fet {
            slot,
            on: req.args[0] != 0.0,
        },
        CommandCode::EStop | CommandCode::Release => unreachable!("not a board command"),
    };
    let name = |s: Option<usize>| s.map_or("all", |s| hubo_ipc::JOINT_NAMES[s]);
    match backend.board_command(cmd) {
        Ok(hold) => {
            for (s, h) in hold.iter().enumerate() {
                match h {
                    Hold::Keep => {}
                    Hold::Measured => ctl.hold_at(s, measured[s]),
                    Hold::At(v) => ctl.hold_at(s, *v),
                }
            }
            reply_with(
                req.id,
                CommandStatus::Ok,
                format_args!(
                    "{code:?} {}: sent",
                    if code == CommandCode::NullImu {
                        "IMU"
                    } else {
                        name(slot)
                    }
                ),
            )
        }
        Err(r) => reply_with(
            req.id,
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

/// One command from a client, validated (version, code, joint index, e-stop rules) before it
/// reaches the backend; the reply says what was done or why not. Called by the loop.
pub fn handle_command<S: Copy + Eq>(
    ctl: &mut Controller<S>,
    log: &LogQueue,
    backend: &mut dyn Backend,
    measured: &[f64; NUM_SLOTS],
    req: &CommandRequest,
) -> CommandReply {
    if req.header.check().is_err() {
        ctl.count(Rejection::WrongVersion);
        return CommandReply::new(
            req.id,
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
            CommandReply::new(
                req.id,
                CommandStatus::Ok,
                "e-stop engaged: holding position; references are refused until release",
            )
        }
        Some(CommandCode::Release) => {
            if ctl.release() {
                log.push(LogRecord::EStop { engaged: false });
                CommandReply::new(
                    req.id,
                    CommandStatus::Ok,
                    "e-stop released: joints hold until a new reference arrives",
                )
            } else {
                CommandReply::new(
                    req.id,
                    CommandStatus::Ok,
                    "e-stop was not engaged; nothing to release",
                )
            }
        }
        Some(code) => {
            if ctl.estopped()
                && matches!(
                    code,
                    CommandCode::Home
                        | CommandCode::CtrlOn
                        | CommandCode::ZeroEncoder
                        | CommandCode::Fet
                )
            {
                return CommandReply::new(
                    req.id,
                    CommandStatus::Refused,
                    "in e-stop: `hubo cmd release` first (only ctrl off, null and init are taken during e-stop)",
                );
            }
            board_command(ctl, backend, measured, req, code)
        }
        None => {
            ctl.count(Rejection::BadCommand);
            CommandReply::new(req.id, CommandStatus::Invalid, "unknown command code")
        }
    }
}
