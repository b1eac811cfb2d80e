//! hubod's channel process: every iceoryx2 port hubod serves (state, references, commands,
//! trajectories), in a process of its own — `hubod --channel-process`, started and restarted by
//! [`crate::supervisor`] — so that shared memory other processes of the group can write into is
//! never mapped in the process that runs the loop. iceoryx2 trusts that memory; if scribbling on it
//! crashes or hangs this process, the loop keeps cycling (references hold, e-stop by signal or
//! socket still works) and a new channel process is started.
//!
//! One thread does everything, woken by each state frame and at least every millisecond: publish
//! the queued state frames, hand reference frames to the loop, and relay requests — every waiting
//! one at once, e-stops first, answered as the loop (or the trajectory worker) replies, or refused
//! after the request timeout.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bytemuck::Pod;
use hubo_ipc::channels::{Endpoint, Instance, Leftovers, Pending, Request, RequestServer};
use hubo_ipc::wire::{CommandCode, CommandReply, CommandRequest, CommandStatus};

use crate::link::{Link, Ring, SourcedRef, Text, phase};

/// Runs the channel process on the link it inherited until the loop process asks it to stop.
pub fn main() -> Result<()> {
    let link = Link::inherited()?;
    // Its life is the loop process's to end (stop flag, or PR_SET_PDEATHSIG): a Ctrl-C in the
    // terminal or `systemctl kill -s SIGUSR1` (e-stop, meant for the loop process) must not.
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGUSR1, libc::SIGHUP] {
        // SAFETY: installs SIG_IGN; no handler code runs.
        unsafe { libc::signal(sig, libc::SIG_IGN) };
    }
    crate::rt::normal_scheduling();
    let ports = match Ports::open(&link) {
        Ok(p) => p,
        Err(e) => {
            let _ = link.shared().errors.push(&Text::new(&format!("{e:#}")));
            link.shared().phase.store(phase::FAILED, Ordering::Release);
            return Err(e);
        }
    };
    link.shared().phase.store(phase::SERVING, Ordering::Release);
    ports.serve(&link);
    Ok(())
}

/// Everything hubod serves, on one node.
struct Ports {
    state: hubo_ipc::StatePublisher,
    /// Published once; connecting a new reader hands it the frame as history.
    scene: hubo_ipc::ScenePublisher,
    /// The boards' parameters (CAN): published when the loop hands over a new generation.
    board_params: hubo_ipc::BoardParamsPublisher,
    refs: hubo_ipc::RefReceiver,
    commands: RequestServer<CommandRequest>,
    trajs: hubo_ipc::TrajServer,
    limits: crate::link::Params,
    // Dropped last: ports before their node.
    _endpoint: Endpoint,
}

impl Ports {
    fn open(link: &Link) -> Result<Self> {
        let p = link.params();
        let instance = p.instance()?;
        let name = instance.name();
        // What dead processes left of this instance goes, however damaged: a crash never bricks.
        let in_use = match hubo_ipc::channels::clear_leftovers(&instance)? {
            Leftovers::Removed(0) => None,
            Leftovers::Removed(n) => {
                tracing::info!(
                    "removed {n} shared-memory file(s) that dead processes left on instance '{name}'"
                );
                None
            }
            Leftovers::InUse(holders) => Some(holders),
        };
        hubo_ipc::access::prepare_instance_dir(&instance)?;
        Self::open_ports(&instance, p).map_err(|e| match in_use {
            Some(holders) => e.context(format!(
                "instance '{name}' is in use by {holders}, so hubod keeps its shared memory"
            )),
            None => e,
        })
    }

    fn open_ports(instance: &Instance, p: crate::link::Params) -> Result<Self> {
        let endpoint = Endpoint::new(instance, "hubod")?;
        let cleaned = endpoint.clean_dead_nodes();
        if cleaned > 0 {
            tracing::info!("removed shared-memory resources of {cleaned} dead process(es)");
        }
        let state = endpoint
            .state_publisher(p.max_state_readers as usize)
            .context("opening the state channel")?;
        let scene = endpoint
            .scene_publisher(p.max_state_readers as usize)
            .context("opening the scene channel")?;
        // Its bytes came through the link: publish it only if it still reads as text.
        if p.scene.text().is_some() && p.scene.file().is_some() {
            if scene.publish(&p.scene).is_err() {
                tracing::error!("publishing the scene failed");
            }
        } else {
            tracing::error!("the scene in the link is damaged; the scene channel stays empty");
        }
        let board_params = endpoint
            .board_params_publisher(p.max_state_readers as usize)
            .context("opening the board parameters channel")?;
        Ok(Self {
            state,
            scene,
            board_params,
            refs: endpoint.ref_receiver(p.max_ref_senders as usize)?,
            commands: endpoint.command_server(p.max_command_clients as usize)?,
            trajs: endpoint.traj_server(p.max_traj_clients as usize)?,
            limits: p,
            _endpoint: endpoint,
        })
    }

    fn serve(self, link: &Link) {
        let sh = link.shared();
        // What a channel process before this one left in the rings it reads: replies to requests
        // it alone knew, and state frames older than the next one.
        while sh.replies.pop(&link.corrupt).is_some() {}
        while sh.traj_replies.pop(&link.corrupt).is_some() {}
        while sh.state.pop(&link.corrupt).is_some() {}
        let timeout = Duration::from_nanos(self.limits.request_timeout_ns);
        let mut commands = Relay::new(timeout, 2 * self.limits.max_command_clients as usize);
        let mut trajs = Relay::new(timeout, 2 * self.limits.max_traj_clients as usize);
        let mut board_params_seq = 0;
        loop {
            let stopping = sh.stop.load(Ordering::Acquire) != 0;
            sh.heartbeat.fetch_add(1, Ordering::Relaxed);
            if let Some((seq, frame)) = sh.board_params.read()
                && seq != board_params_seq
            {
                board_params_seq = seq;
                // It came through memory: published only if it still carries this build's header.
                self.board_params.update_connections();
                if frame.header.check().is_err() || self.board_params.publish(&frame).is_err() {
                    tracing::error!("publishing the board parameters failed");
                }
            }
            while let Some(frame) = sh.state.pop(&link.corrupt) {
                // Connect readers that appeared meanwhile, so they get the history frame.
                self.state.update_connections();
                self.scene.update_connections();
                self.board_params.update_connections();
                if self.state.publish(&frame).is_err() {
                    tracing::error!(cycle = frame.header.seq, "publishing state failed");
                }
            }
            if stopping {
                // iceoryx2 drops samples a reader has not taken yet when their publisher goes
                // away: give readers a moment to take the STOPPING frame.
                std::thread::sleep(Duration::from_millis(200));
                return;
            }
            self.refs.drain(sh.refs.space(), |source, frame| {
                let _ = sh.refs.push(&SourcedRef::new(source.value(), *frame));
                // After the push: when the loop sees the answer, the frame is in its ring.
                if frame.lockstep_token != 0 {
                    lockstep_answer(sh, frame.lockstep_token, frame.answers_seq);
                }
            });
            let lockstep = self.limits.lockstep != 0;
            commands.poll(
                &self.commands,
                &sh.commands,
                &sh.replies,
                link,
                |r| r.code == CommandCode::EStop as u32,
                |r| {
                    (r.code == CommandCode::Lockstep as u32).then(|| lockstep_join(sh, r, lockstep))
                },
            );
            trajs.poll(
                &self.trajs,
                &sh.trajs,
                &sh.traj_replies,
                link,
                |_| false,
                |_| None,
            );
            link.wait(1);
        }
    }
}

/// The largest token a lock-step client may choose (it travels as an f64 in a command).
const MAX_LOCKSTEP_TOKEN: f64 = 9_007_199_254_740_992.0; // 2^53

/// A lock-step join or leave, answered here: the loop may be waiting for its clients and take no
/// commands meanwhile.
fn lockstep_join(sh: &crate::link::Shared, r: &CommandRequest, lockstep: bool) -> CommandReply {
    let reply = |status, msg: &str| CommandReply::new(r.id, status, msg);
    let (join, token) = (r.args[0], r.args[1]);
    if r.header.check().is_err() {
        return reply(
            CommandStatus::Invalid,
            "wrong wire version: rebuild the client from hubod's source",
        );
    }
    if !(token.fract() == 0.0 && (1.0..=MAX_LOCKSTEP_TOKEN).contains(&token)) {
        return reply(
            CommandStatus::Invalid,
            &format!("lock-step token = {token}: must be a whole number 1-2^53"),
        );
    }
    let token = token as u64;
    let mine = sh
        .lockstep
        .iter()
        .find(|s| s.token.load(Ordering::Acquire) == token);
    let answer = match join {
        1.0 if !lockstep => reply(
            CommandStatus::Refused,
            "hubod runs a real-time clock: lock-step clients need `hubod --clock lockstep`",
        ),
        1.0 if mine.is_some() => reply(CommandStatus::Ok, "lock-step client already joined"),
        1.0 => match sh
            .lockstep
            .iter()
            .find(|s| s.token.load(Ordering::Acquire) == 0)
        {
            Some(slot) => {
                slot.answered.store(0, Ordering::Release);
                slot.token.store(token, Ordering::Release);
                reply(
                    CommandStatus::Ok,
                    "lock-step client joined: hubod begins each cycle when it answered the last state",
                )
            }
            None => reply(
                CommandStatus::Refused,
                &format!(
                    "every lock-step slot is taken (hubod waits for at most {} clients)",
                    hubo_ipc::wire::MAX_LOCKSTEP_CLIENTS
                ),
            ),
        },
        0.0 => {
            if let Some(slot) = mine {
                slot.token.store(0, Ordering::Release);
            }
            reply(CommandStatus::Ok, "lock-step client left")
        }
        v => {
            return reply(
                CommandStatus::Invalid,
                &format!("lock-step join = {v}: must be 1 (join) or 0 (leave)"),
            );
        }
    };
    ring_bell(sh);
    answer
}

/// A joined client answered state `seq`.
fn lockstep_answer(sh: &crate::link::Shared, token: u64, seq: u64) {
    if let Some(slot) = sh
        .lockstep
        .iter()
        .find(|s| s.token.load(Ordering::Acquire) == token)
    {
        slot.answered.fetch_max(seq, Ordering::AcqRel);
        ring_bell(sh);
    }
}

fn ring_bell(sh: &crate::link::Shared) {
    sh.lockstep_bell.fetch_add(1, Ordering::AcqRel);
    crate::link::futex_wake(&sh.lockstep_bell);
}

/// Requests taken from a server, waiting to be handed over or answered. Every waiting request is
/// taken at once (iceoryx2 hands them out client by client in a fixed order, so taking one at a
/// time would let a busy client starve the others), urgent ones to the front.
struct Relay<Q: Request + Pod> {
    /// Taken, not yet handed over, with when they were taken.
    waiting: VecDeque<(Instant, Pending<Q>)>,
    /// Handed over, with their token.
    open: Vec<(u64, Instant, Pending<Q>)>,
    token: u64,
    timeout: Duration,
    /// Most requests in flight: each client has at most two.
    max: usize,
}

impl<Q: Request + Pod> Relay<Q> {
    fn new(timeout: Duration, max: usize) -> Self {
        Self {
            waiting: VecDeque::new(),
            open: Vec::new(),
            // Never a token of an earlier channel process, whose requests may still be in the
            // loop's hands.
            token: hubo_ipc::channels::monotonic_ns(),
            timeout,
            max,
        }
    }

    fn poll<const N: usize, const M: usize>(
        &mut self,
        server: &RequestServer<Q>,
        to_loop: &Ring<Q, N>,
        replies: &Ring<CommandReply, M>,
        link: &Link,
        urgent: impl Fn(&Q) -> bool,
        mut here: impl FnMut(&Q) -> Option<CommandReply>,
    ) {
        let now = Instant::now();
        let room = self
            .max
            .saturating_sub(self.waiting.len() + self.open.len());
        for p in server.take(room) {
            if let Some(reply) = here(p.request()) {
                p.answer(reply);
            } else if urgent(p.request()) {
                self.waiting.push_front((now, p));
            } else {
                self.waiting.push_back((now, p));
            }
        }
        while to_loop.space() > 0
            && let Some((taken, p)) = self.waiting.pop_front()
        {
            self.token += 1;
            let mut forwarded = *p.request();
            forwarded.header_mut().seq = self.token;
            let _ = to_loop.push(&forwarded);
            self.open.push((self.token, taken, p));
        }
        while let Some(mut r) = replies.pop(&link.corrupt) {
            // A reply to a request that timed out earlier has nobody waiting for it any more.
            if let Some(i) = self.open.iter().position(|(t, ..)| *t == r.header.seq) {
                let (_, _, p) = self.open.swap_remove(i);
                r.id = p.request().id();
                p.answer(r);
            }
        }
        let late = |taken: &Instant| now.duration_since(*taken) > self.timeout;
        let refuse = |p: Pending<Q>| {
            let id = p.request().id();
            p.answer(CommandReply::new(
                id,
                CommandStatus::Refused,
                &format!(
                    "hubod's loop did not answer within {} s (command_timeout_s)",
                    self.timeout.as_secs_f64()
                ),
            ));
        };
        if self.waiting.iter().any(|(t, _)| late(t)) {
            let (expired, kept): (VecDeque<_>, VecDeque<_>) =
                self.waiting.drain(..).partition(|(t, _)| late(t));
            self.waiting = kept;
            for (_, p) in expired {
                refuse(p);
            }
        }
        let mut i = 0;
        while i < self.open.len() {
            if late(&self.open[i].1) {
                let (_, _, p) = self.open.swap_remove(i);
                refuse(p);
            } else {
                i += 1;
            }
        }
    }
}
