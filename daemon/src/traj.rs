//! Trajectories, executed inside the loop (so their timing does not depend on a client).
//!
//! A worker thread of the loop process takes the requests the channel process relays from
//! `<instance>/traj` over the link. It validates each against the joint limits and the current
//! position — work that grows with the trajectory, so not in the loop — and hands the loop a ready
//! [`Active`] through a lock-free queue. The loop samples it every cycle without
//! allocating, drives the joints through the safety layer, checks the path and goal tolerances,
//! and gives finished trajectories back to the worker to free.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use anyhow::Result;
use bytemuck::Zeroable;
use crossbeam::queue::ArrayQueue;
use hubo_ipc::JOINT_NAMES;
use hubo_ipc::wire::{
    CommandReply, CommandStatus, MAX_TRAJ_POINTS, MAX_TRAJS, NUM_SLOTS, TrajRequest, TrajState,
    traj_op, traj_status,
};
use hubo_model::trajectory::{DEFAULT_GOAL_TOLERANCE, DEFAULT_PATH_TOLERANCE};
use hubo_model::{Interpolation, JointLimits, Trajectory};

use crate::control::Controller;
use crate::link::Link;
use crate::worker::Worker;

/// A validated trajectory with its sampling buffers.
pub struct Active {
    id: u64,
    traj: Trajectory,
    goal_time_tolerance: f64,
    start: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    cursor: usize,
    started_ns: Option<u64>,
}

/// What the worker hands the loop.
pub enum ToLoop {
    /// Run this (replacing running ones that share a joint with it).
    Run(Box<Active>),
    /// Cancel every running one.
    Cancel,
}

/// The loop's end of the trajectory worker.
pub struct TrajInbox {
    to_loop: Arc<ArrayQueue<ToLoop>>,
    retired: Arc<ArrayQueue<Box<Active>>>,
    positions: Arc<[AtomicU64; NUM_SLOTS]>,
    /// Whether the loop is in e-stop (the worker refuses to run trajectories then).
    estopped: Arc<AtomicBool>,
}

/// A request as a trajectory, or why it is malformed.
pub fn from_request(r: &TrajRequest) -> Result<(Trajectory, f64), String> {
    let (points, joints) = (r.points as usize, r.joints as usize);
    if !(1..=MAX_TRAJ_POINTS).contains(&points) {
        return Err(format!("points = {points}: must be 1-{MAX_TRAJ_POINTS}"));
    }
    if !(1..=NUM_SLOTS).contains(&joints) {
        return Err(format!("joints = {joints}: must be 1-{NUM_SLOTS}"));
    }
    let mut slots = Vec::with_capacity(joints);
    for &s in &r.slots[..joints] {
        let s = s as usize;
        if s >= NUM_SLOTS || slots.contains(&s) {
            return Err(format!("slot {s}: not a slot, or twice"));
        }
        slots.push(s);
    }
    let interpolation = match r.interpolation {
        0 => Interpolation::Linear,
        1 => Interpolation::Cubic,
        2 => Interpolation::Quintic,
        v => {
            return Err(format!(
                "interpolation = {v}: must be 0 (linear), 1 (cubic) or 2 (quintic)"
            ));
        }
    };
    let tol = |v: &[f64], default: f64, what: &str| -> Result<Vec<f64>, String> {
        v[..joints]
            .iter()
            .enumerate()
            .map(|(j, x)| {
                if *x == 0.0 {
                    Ok(default)
                } else if x.is_finite() && *x > 0.0 {
                    Ok(*x)
                } else {
                    Err(format!(
                        "{what} of {} = {x}: must be > 0 rad",
                        JOINT_NAMES[slots[j]]
                    ))
                }
            })
            .collect()
    };
    let path_tolerance = tol(&r.path_tolerance, DEFAULT_PATH_TOLERANCE, "path tolerance")?;
    let goal_tolerance = tol(&r.goal_tolerance, DEFAULT_GOAL_TOLERANCE, "goal tolerance")?;
    if !(r.goal_time_tolerance.is_finite() && (0.0..=60.0).contains(&r.goal_time_tolerance)) {
        return Err(format!(
            "goal time tolerance = {}: must be 0-60 s",
            r.goal_time_tolerance
        ));
    }
    let mut times = Vec::with_capacity(points);
    let (mut positions, mut velocities) = (Vec::with_capacity(points), Vec::with_capacity(points));
    for k in 0..points {
        let (t, p, v) = (
            r.times[k],
            &r.positions[k][..joints],
            &r.velocities[k][..joints],
        );
        if !t.is_finite() || p.iter().chain(v).any(|x| !x.is_finite()) {
            return Err(format!("point {}: values must be finite", k + 1));
        }
        if t < 0.0 || (k > 0 && t <= times[k - 1]) {
            return Err(format!(
                "point {}: t = {t}: times must start at 0 or later and increase strictly",
                k + 1
            ));
        }
        times.push(t);
        positions.push(p.to_vec());
        velocities.push(v.to_vec());
    }
    let traj = Trajectory {
        joints: slots,
        times,
        positions,
        velocities,
        velocities_given: true,
        interpolation,
        path_tolerance,
        goal_tolerance,
        lines: (1..=points).collect(),
    };
    Ok((traj, r.goal_time_tolerance))
}

/// Starts the worker answering the trajectory requests that arrive over `link`, validating
/// against `limits`.
pub fn start(
    link: Arc<Link>,
    limits: [Option<JointLimits>; NUM_SLOTS],
) -> Result<(Worker, TrajInbox)> {
    let to_loop = Arc::new(ArrayQueue::new(2));
    let retired = Arc::new(ArrayQueue::new(2 * MAX_TRAJS));
    let positions: Arc<[AtomicU64; NUM_SLOTS]> =
        Arc::new(std::array::from_fn(|_| AtomicU64::new(0)));
    let estopped = Arc::new(AtomicBool::new(false));
    let inbox = TrajInbox {
        to_loop: to_loop.clone(),
        retired: retired.clone(),
        positions: positions.clone(),
        estopped: estopped.clone(),
    };
    // A request is about 350 KB: it is copied into this buffer, not onto the stack.
    let setup = || Ok::<_, String>(Box::new(TrajRequest::zeroed()));
    let step = move |req: &mut Box<TrajRequest>| {
        while let Some(done) = retired.pop() {
            drop(done); // freed here, not in the loop
        }
        let sh = link.shared();
        while sh.trajs.pop_into(req, &link.corrupt) {
            let token = req.header.seq;
            let mut reply = answer(req, &to_loop, &positions, &estopped, &limits);
            reply.header.seq = token;
            // A full ring means the channel process is gone; its client then times out.
            let _ = sh.traj_replies.push(&reply);
        }
    };
    let (worker, _) = Worker::spawn("hubod-traj", Duration::from_millis(1), setup, step)?;
    Ok((worker, inbox))
}

/// The reply to one request; a valid run goes to the loop through `to_loop`.
fn answer(
    req: &TrajRequest,
    to_loop: &ArrayQueue<ToLoop>,
    positions: &[AtomicU64; NUM_SLOTS],
    estopped: &AtomicBool,
    limits: &[Option<JointLimits>; NUM_SLOTS],
) -> CommandReply {
    let reply = |status, msg: &str| CommandReply::new(req.id, status, msg);
    if req.header.check().is_err() {
        return reply(CommandStatus::Invalid, "wrong wire version");
    }
    match req.op {
        traj_op::CANCEL => {
            if to_loop.push(ToLoop::Cancel).is_err() {
                return reply(CommandStatus::Refused, "busy: try again");
            }
            reply(
                CommandStatus::Ok,
                "cancelled: the joints hold where they are",
            )
        }
        traj_op::RUN | traj_op::CHECK => {
            let (traj, goal_time_tolerance) = match from_request(req) {
                Ok(t) => t,
                Err(e) => return reply(CommandStatus::Invalid, &e),
            };
            let start: [f64; NUM_SLOTS] =
                std::array::from_fn(|s| f64::from_bits(positions[s].load(Ordering::Relaxed)));
            if let Err(e) = traj.validate(limits, &start, "point") {
                return reply(
                    CommandStatus::Refused,
                    &format!("point {}: {}", e.line, e.reason),
                );
            }
            let summary = format!(
                "{} points, {} joints, {:.2} s",
                traj.times.len(),
                traj.joints.len(),
                traj.duration()
            );
            if req.op == traj_op::CHECK {
                return reply(CommandStatus::Ok, &format!("valid: {summary}"));
            }
            // Refused up front rather than accepted and aborted on its first cycle. (An
            // e-stop engaged after this check aborts it in the loop.)
            if estopped.load(Ordering::Relaxed) {
                return reply(
                    CommandStatus::Refused,
                    "in e-stop: `hubo cmd release` first",
                );
            }
            let n = traj.joints.len();
            let active = Box::new(Active {
                id: req.id,
                traj,
                goal_time_tolerance,
                start: vec![0.0; n],
                q: vec![0.0; n],
                qd: vec![0.0; n],
                cursor: 0,
                started_ns: None,
            });
            if to_loop.push(ToLoop::Run(active)).is_err() {
                return reply(
                    CommandStatus::Refused,
                    "busy: a trajectory is being handed over; try again",
                );
            }
            reply(
                CommandStatus::Ok,
                &format!("running trajectory {}: {summary}", req.id),
            )
        }
        op => reply(
            CommandStatus::Invalid,
            &format!("op = {op}: must be 1 (run), 2 (cancel) or 3 (check)"),
        ),
    }
}

/// The running trajectories (up to [`MAX_TRAJS`], on disjoint joints), inside the loop.
#[derive(Default)]
pub struct Runner {
    active: [Option<Box<Active>>; MAX_TRAJS],
    /// Progress per slot, for the state frame.
    pub state: [TrajState; MAX_TRAJS],
}

impl Runner {
    /// One cycle: takes what the worker sent, drives the joints toward each trajectory's
    /// positions at `now_ns` and checks the tolerances against `measured`. Allocation-free.
    pub fn cycle<S: Copy + Eq>(
        &mut self,
        inbox: &TrajInbox,
        ctl: &mut Controller<S>,
        measured: &[f64; NUM_SLOTS],
        now_ns: u64,
    ) {
        for (p, a) in measured.iter().zip(inbox.positions.iter()) {
            a.store(p.to_bits(), Ordering::Relaxed);
        }
        inbox.estopped.store(ctl.estopped(), Ordering::Relaxed);
        while let Some(msg) = inbox.to_loop.pop() {
            match msg {
                ToLoop::Run(mut next) => {
                    // Those sharing a joint with it are replaced; it takes a free slot (or the
                    // slot of the one that started first).
                    let mut replaced = [false; MAX_TRAJS];
                    for k in 0..MAX_TRAJS {
                        if self.active[k].as_ref().is_some_and(|a| {
                            a.traj.joints.iter().any(|j| next.traj.joints.contains(j))
                        }) {
                            self.finish(k, inbox, traj_status::REPLACED, None);
                            replaced[k] = true;
                        }
                    }
                    // A free slot, sparing those just replaced (their status stays readable).
                    let free = |spare: bool| {
                        (0..MAX_TRAJS)
                            .find(|k| self.active[*k].is_none() && !(spare && replaced[*k]))
                    };
                    let k = free(true).or_else(|| free(false)).unwrap_or_else(|| {
                        (0..MAX_TRAJS)
                            .min_by_key(|k| self.active[*k].as_ref().and_then(|a| a.started_ns))
                            .unwrap_or(0)
                    });
                    self.finish(k, inbox, traj_status::REPLACED, None);
                    // It starts from where the joints are commanded now.
                    for (j, slot) in next.traj.joints.iter().enumerate() {
                        next.start[j] = ctl.command()[*slot];
                    }
                    next.started_ns = Some(now_ns);
                    self.state[k] = TrajState {
                        id: next.id,
                        status: traj_status::RUNNING,
                        duration_s: next.traj.duration(),
                        error_slot: -1,
                        ..TrajState::default()
                    };
                    self.active[k] = Some(next);
                }
                ToLoop::Cancel => {
                    for k in 0..MAX_TRAJS {
                        if let Some(a) = &self.active[k] {
                            for slot in &a.traj.joints {
                                ctl.drive(*slot, measured[*slot]);
                            }
                        }
                        self.finish(k, inbox, traj_status::CANCELLED, None);
                    }
                }
            }
        }
        for k in 0..MAX_TRAJS {
            self.step(k, inbox, ctl, measured, now_ns);
        }
    }

    /// A joint in `mask` that a running trajectory drives, if one does.
    pub fn driven(&self, mask: u64) -> Option<usize> {
        self.active
            .iter()
            .flatten()
            .flat_map(|a| a.traj.joints.iter())
            .copied()
            .find(|s| mask & (1 << s) != 0)
    }

    fn step<S: Copy + Eq>(
        &mut self,
        k: usize,
        inbox: &TrajInbox,
        ctl: &mut Controller<S>,
        measured: &[f64; NUM_SLOTS],
        now_ns: u64,
    ) {
        let Some(a) = self.active[k].as_mut() else {
            return;
        };
        let t = now_ns.saturating_sub(a.started_ns.unwrap_or(now_ns)) as f64 * 1e-9;
        a.traj
            .sample(t, &a.start, &mut a.cursor, &mut a.q, &mut a.qd);
        self.state[k].time_s = t;
        // Waypoints passed: those before the cursor's segment, and its end once reached.
        self.state[k].point =
            (a.cursor + usize::from(a.traj.times.get(a.cursor).is_some_and(|x| *x <= t))) as u32;
        let duration = a.traj.duration();
        // Path tolerance while it runs (the measured position lags the command by about a cycle).
        let mut broken = None;
        for (j, slot) in a.traj.joints.iter().enumerate() {
            let e = (measured[*slot] - a.q[j]).abs();
            if t <= duration && e > a.traj.path_tolerance[j] {
                broken = Some((*slot, e));
                break;
            }
        }
        if let Some((slot, e)) = broken {
            for slot in &a.traj.joints {
                ctl.drive(*slot, measured[*slot]);
            }
            self.finish(k, inbox, traj_status::ABORTED, Some((slot, e)));
            return;
        }
        for (j, slot) in a.traj.joints.iter().enumerate() {
            ctl.drive(*slot, a.q[j]);
        }
        if t >= duration {
            // The goal: every joint within its tolerance of the last point, in time.
            let last = a.traj.positions.len() - 1;
            let worst = a
                .traj
                .joints
                .iter()
                .enumerate()
                .map(|(j, s)| {
                    (
                        *s,
                        (measured[*s] - a.traj.positions[last][j]).abs(),
                        a.traj.goal_tolerance[j],
                    )
                })
                .filter(|(_, e, tol)| e > tol)
                .fold(None, |w: Option<(usize, f64, f64)>, x| {
                    if w.is_none_or(|w| x.1 > w.1) {
                        Some(x)
                    } else {
                        w
                    }
                });
            match worst {
                None => self.finish(k, inbox, traj_status::SUCCEEDED, None),
                Some((slot, e, _)) if t > duration + a.goal_time_tolerance => {
                    self.finish(k, inbox, traj_status::ABORTED, Some((slot, e)))
                }
                Some(_) => {}
            }
        }
    }

    fn finish(&mut self, k: usize, inbox: &TrajInbox, status: u32, error: Option<(usize, f64)>) {
        if let Some(a) = self.active[k].take() {
            self.state[k].status = status;
            if let Some((slot, e)) = error {
                self.state[k].error_slot = slot as i32;
                self.state[k].error = e;
            }
            // Freed by the worker; if its queue is full (it is stuck), leak rather than free here.
            if let Err(a) = inbox.retired.push(a) {
                Box::leak(a);
            }
        }
    }
}
