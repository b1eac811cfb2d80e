//! The cycle's update stage as one call: [`ControlCore::update`] takes what clients sent
//! (references, commands, trajectories) and the measured state, runs the safety layer and the
//! filter, and leaves the command to write; board commands it accepted wait for the write stage
//! ([`ControlCore::send_board_commands`]). It touches no backend. Allocation-free.

use hubo_drivers::{Backend, Measured};
use std::sync::Arc;

use hubo_control::Estimate;
use hubo_control::controller::{Input, LoopController, Output, Status};
use hubo_control::walk::Walker;
use hubo_ipc::wire::{
    CommandReply, CommandStatus, ControllerState, NUM_SLOTS, Rejection, controller_kind,
    controller_status,
};

use crate::commands::{self, BoardRequest, CommandInbox, Decision, WalkRequest, reply_with};
use crate::control::Controller;
use crate::control::Slots;
use crate::link::{Link, SourcedRef};
use crate::logq::{LogQueue, LogRecord};
use crate::timing::monotonic_ns;
use crate::traj::{Runner, TrajInbox};

/// Most reference frames taken per cycle (bounded work: 16 publishers × 4 buffered).
pub const MAX_REFS_PER_CYCLE: usize = 64;
/// Most commands taken per cycle.
pub const MAX_COMMANDS_PER_CYCLE: usize = 8;

/// A reference sender, as the loop tells them apart: iceoryx2's unique publisher id.
pub type SourceId = u128;

/// Reference frames from every sender, relayed by the channel process.
pub struct RefInbox {
    link: Arc<Link>,
}

impl RefInbox {
    /// The inbox of `link`.
    pub fn new(link: Arc<Link>) -> Self {
        Self { link }
    }

    /// Hands at most `limit` waiting frames, oldest first, to `f` with their sender. Real-time
    /// safe.
    pub fn drain(&self, limit: usize, mut f: impl FnMut(SourceId, &hubo_ipc::wire::RefFrame)) {
        let ring = &self.link.shared().refs;
        let mut r = <SourcedRef as bytemuck::Zeroable>::zeroed();
        for _ in 0..limit {
            if !ring.pop_into(&mut r, &self.link.corrupt) {
                break;
            }
            f(r.source(), &r.frame);
        }
    }
}

/// Where clients' requests wait for the loop: references and commands from the channel process,
/// trajectories from their worker, and e-stops by signal or socket.
pub struct Inputs {
    /// Reference frames from every publisher.
    pub refs: RefInbox,
    /// Commands, through the channel process.
    pub commands: CommandInbox,
    /// Validated trajectories, from their worker.
    pub trajs: TrajInbox,
    /// E-stop requests by signal or socket (no iceoryx2).
    pub estop: crate::estop::Requests,
}

/// When the update stage runs.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// The cycle's number (the state frame's `seq`).
    pub seq: u64,
    /// Monotonic time after the read stage, ns.
    pub now_ns: u64,
    /// Robot time, ns (the trajectories' clock).
    pub robot_time_ns: u64,
    /// The period the backend was advanced by, s.
    pub dt: f64,
}

/// The control core: the safety layer and filter, the running trajectories, the walker, and the
/// board commands accepted this cycle.
pub struct ControlCore {
    /// References, safety, filter.
    pub ctl: Controller<SourceId>,
    /// Trajectories running inside the loop.
    pub runner: Runner,
    /// The walking controller (idle until `hubo walk`).
    pub walker: Walker,
    /// The walker's progress, for the state frame.
    pub walk_state: ControllerState,
    /// Time in the walker's update this cycle, ns.
    pub control_ns: u64,
    board: [Option<BoardRequest>; MAX_COMMANDS_PER_CYCLE],
}

impl ControlCore {
    /// A core around `ctl` and `walker`, running no trajectory and no walk.
    pub fn new(ctl: Controller<SourceId>, walker: Walker) -> Self {
        Self {
            ctl,
            runner: Runner::default(),
            walker,
            walk_state: ControllerState::default(),
            control_ns: 0,
            board: [None; MAX_COMMANDS_PER_CYCLE],
        }
    }

    /// Answers a walk request: started, or refused with the reason.
    fn start_walk(&mut self, w: &WalkRequest, input: &Input<'_>) -> CommandReply {
        if let Some(slot) = self.runner.driven(self.walker.joints()) {
            return reply_with(
                w.id,
                CommandStatus::Refused,
                format_args!(
                    "walk refused: a trajectory drives {}; wait for it or `hubo traj cancel`",
                    hubo_ipc::JOINT_NAMES[slot]
                ),
            );
        }
        match self.walker.start(w.params, input) {
            Ok(()) => {
                self.walk_state = ControllerState {
                    kind: controller_kind::WALK,
                    status: controller_status::RUNNING,
                    run: self.walk_state.run + 1,
                    steps: w.params.steps,
                    ..ControllerState::default()
                };
                reply_with(
                    w.id,
                    CommandStatus::Ok,
                    format_args!(
                        "walking: {} steps of {} m, {} m sideways, {:.1}° turn, {} s each",
                        w.params.steps,
                        w.params.length,
                        w.params.side,
                        w.params.turn.to_degrees(),
                        w.params.period
                    ),
                )
            }
            Err(r) => {
                self.ctl.count(Rejection::BadCommand);
                reply_with(
                    w.id,
                    CommandStatus::Refused,
                    format_args!("walk refused: {r}"),
                )
            }
        }
    }

    /// The walker's cycle: its positions go to the safety layer like a trajectory's.
    fn run_walker(&mut self, input: &Input<'_>) {
        let before = self.walker.status();
        if self.ctl.estopped() {
            self.walker.abort();
        }
        let mut out = Output::default();
        let status = self.walker.update(input, &mut out);
        if status == Status::Running && !self.ctl.estopped() {
            for slot in Slots(out.mask) {
                self.ctl.drive(slot, out.position[slot]);
            }
        }
        let now = self.walker.status();
        if before == Status::Idle && now == Status::Idle {
            return;
        }
        let p = self.walker.progress();
        let w = &mut self.walk_state;
        w.landed = p.landed;
        w.steps = p.steps;
        w.time_s = p.time;
        w.distance_m = p.distance;
        w.zmp_error_m = p.zmp_error;
        w.status = match now {
            Status::Idle => controller_status::IDLE,
            Status::Running => controller_status::RUNNING,
            Status::Done => controller_status::DONE,
            Status::Failed => controller_status::FAILED,
        };
        if before == Status::Running && now == Status::Failed {
            w.set_failure(p.failure.unwrap_or("failed"));
        }
        if now != Status::Running {
            w.stopping = 0;
        }
    }

    /// The update stage: an out-of-band e-stop first, then at most [`MAX_REFS_PER_CYCLE`]
    /// references and [`MAX_COMMANDS_PER_CYCLE`] commands taken, trajectories sampled at robot
    /// time, then the safety layer and filter; refusals logged at 1, 2, 4, 8, ... of each kind.
    pub fn update(
        &mut self,
        inputs: &Inputs,
        measured: &Measured,
        estimate: &Estimate,
        tick: Tick,
        log: &LogQueue,
    ) {
        let Tick {
            seq,
            now_ns,
            robot_time_ns,
            dt,
        } = tick;
        let before = *self.ctl.rejections();
        let ctl = &mut self.ctl;
        if let Some(via) = inputs.estop.take(seq) {
            ctl.estop(&measured.position);
            log.push(LogRecord::EStopOutOfBand { via });
        }
        inputs.refs.drain(MAX_REFS_PER_CYCLE, |id, frame| {
            ctl.accept(id, now_ns, frame);
        });
        // The walker reads last cycle's command: this cycle's is made below.
        let last_command = *ctl.command();
        let input = Input {
            dt,
            position: &measured.position,
            command: &last_command,
            estimate,
        };
        // The board queue is empty here: the write stage empties it every cycle.
        let mut k = 0;
        while k < MAX_COMMANDS_PER_CYCLE {
            let Some(req) = inputs.commands.take() else {
                break;
            };
            match commands::decide(&mut self.ctl, log, &measured.position, &req) {
                Decision::Reply(reply) => inputs.commands.answer(req.header.seq, reply),
                Decision::Board(b) => {
                    self.board[k] = Some(b);
                }
                Decision::Walk(w) => {
                    let reply = self.start_walk(&w, &input);
                    inputs.commands.answer(req.header.seq, reply);
                }
                Decision::WalkStop => {
                    let running = self.walker.status() == Status::Running;
                    if running {
                        self.walker.stop();
                        self.walk_state.stopping = 1;
                    }
                    let text = if running {
                        "stopping: the step in the air lands, then the feet come together"
                    } else {
                        "no walk is running; nothing to stop"
                    };
                    inputs.commands.answer(
                        req.header.seq,
                        CommandReply::new(req.id, CommandStatus::Ok, text),
                    );
                }
            }
            k += 1;
        }
        self.runner.cycle(
            &inputs.trajs,
            &mut self.ctl,
            &measured.position,
            robot_time_ns,
        );
        let t0 = monotonic_ns();
        self.run_walker(&input);
        self.control_ns = monotonic_ns() - t0;
        let ctl = &mut self.ctl;
        ctl.update(now_ns, dt);
        for why in Rejection::ALL {
            let (was, now) = (before[why as usize], self.ctl.rejections()[why as usize]);
            if first_crossing(was, now) {
                log.push(LogRecord::Rejected { why, total: now });
            }
        }
    }

    /// The write stage's second half, after the cycle's command was written: sends the board
    /// commands accepted by [`Self::update`], in order, and answers them. Holds the backend asks
    /// for take effect in the next cycle's command.
    pub fn send_board_commands(
        &mut self,
        backend: &mut dyn Backend,
        measured: &[f64; NUM_SLOTS],
        commands: &CommandInbox,
    ) {
        for waiting in &mut self.board {
            let Some(b) = waiting.take() else {
                continue;
            };
            let reply = commands::send_board(&mut self.ctl, backend, measured, &b);
            commands.answer(b.token, reply);
        }
    }
}

/// Whether a counter going from `was` to `now` passed a power of two (log at 1, 2, 4, 8, ...).
fn first_crossing(was: u64, now: u64) -> bool {
    now > was && (64 - now.leading_zeros()) > (64 - was.leading_zeros())
}

#[cfg(test)]
mod tests {
    use super::first_crossing;

    #[test]
    fn refusals_are_logged_at_powers_of_two() {
        let logged: Vec<u64> = (0..40u64).filter(|n| first_crossing(*n, n + 1)).collect();
        assert_eq!(logged, [0, 1, 3, 7, 15, 31]);
    }
}
