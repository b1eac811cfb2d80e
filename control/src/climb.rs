//! The climbing executor: it plays a planned climb ([`hubo_model::climb`]) on the robot, one
//! primitive at a time, and lets the stability estimate decide every change of stance.
//!
//! Per primitive:
//! 1. **Gate.** Each limb that will leave a hold: the exact method on the measured stance without
//!    that limb ([`Gate::may_leave`]). A refusal ends the climb there, holding the stance: the
//!    change is never attempted.
//! 2. A hand that leaves a rung opens its fingers first.
//! 3. The path, pose by pose, each at the pace of the slowest joint ([`ExecSettings::joint_speed`]).
//!    Meanwhile the live stance is watched: if it no longer balances the robot within its limits
//!    (s* above [`ExecSettings::watch_scale`]) or a limb that should hold has lost every contact,
//!    the climber stops and holds where it is, and says why.
//! 4. A hand placed on a rung closes its fingers until the rung stops them (their torque limit).
//! 5. A settling pause, then the next primitive.
//!
//! It runs beside hubod's loop, not in it (a client, or the lock-step experiments): the gate solves
//! an LP and the stance is built anew each check. Its output is joint references for the cycle.

use hubo_ipc::slot_of;
use hubo_ipc::wire::{NUM_SLOTS, StateFrame};
use hubo_model::climb::{Hold, Limb, Planned};
use hubo_stability::gate::{Gate, GateSettings, Verdict};
use hubo_stability::robot::{RobotStance, StanceSettings};
use hubo_stability::{Caps, Exact};

/// The executor's settings (`[climb.exec]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecSettings {
    /// Fastest joint along a path, rad/s [0.4].
    pub joint_speed: f64,
    /// Finger speed, opening and closing, rad/s [2.0].
    pub finger_speed: f64,
    /// Longest a grip may take to close or open, s [1.5].
    pub grip_s: f64,
    /// Pause after each primitive, s [0.5].
    pub settle_s: f64,
    /// Period of the live watch, cycles [10].
    pub watch_every: u32,
    /// The live stance's s* above which the climber stops and holds [1.0: beyond its limits].
    pub watch_scale: f64,
    /// Checks in a row the live stance must fail before the climber stops [3]: a sole rocking
    /// onto its heel for a moment as the arms start is not a lost stance.
    pub watch_checks: u32,
    /// Time over which a path's pace rises from zero to full, s [0.5].
    pub ramp_s: f64,
    /// Whether the gate decides (false: every change goes ahead; for measuring the gate's worth).
    pub gate: bool,
}

impl Default for ExecSettings {
    fn default() -> Self {
        Self {
            joint_speed: 0.4,
            finger_speed: 2.0,
            grip_s: 1.5,
            settle_s: 0.5,
            watch_every: 10,
            watch_scale: 1.0,
            watch_checks: 3,
            ramp_s: 0.5,
            gate: true,
        }
    }
}

/// What the climber is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Opening the moving hand's fingers.
    Open,
    /// Along the path; the pose it is heading for.
    Path(usize),
    /// Closing the placed hands' fingers.
    Close,
    /// Pausing after the primitive.
    Settle,
}

/// The climber's state after a cycle.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Climbing: primitive `index`, in `phase`.
    Running {
        /// Which primitive.
        index: usize,
        /// Where in it.
        phase: Phase,
    },
    /// Every primitive done.
    Done,
    /// Stopped and holding, before primitive `index` (gate) or during it (watch).
    Stopped {
        /// Which primitive.
        index: usize,
        /// Why, with the numbers.
        reason: String,
    },
}

impl Status {
    /// `running`, `done` or `stopped`.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Running { .. } => "running",
            Status::Done => "done",
            Status::Stopped { .. } => "stopped",
        }
    }

    /// Why it stopped, if it did.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Status::Stopped { reason, .. } => Some(reason),
            _ => None,
        }
    }
}

/// One thing that happened, for the log and the recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Time since the climb started, s.
    pub time: f64,
    /// Which primitive.
    pub index: usize,
    /// Its name.
    pub primitive: &'static str,
    /// What happened.
    pub what: What,
}

/// See [`Event`].
#[derive(Debug, Clone, PartialEq)]
pub enum What {
    /// The gate's verdict on a limb leaving.
    Gate {
        /// The leaving limb.
        limb: Limb,
        /// Its verdict.
        verdict: Verdict,
        /// Whether it was obeyed (false with the gate off).
        obeyed: bool,
    },
    /// The primitive began moving (after its gate).
    Started,
    /// The primitive is done; the live stance's s* then.
    Done {
        /// s* of the stance now, if it balances.
        s_star: Option<f64>,
    },
    /// The climb stopped here.
    Stopped(String),
}

const FINGERS: [[&str; 2]; 2] = [["RF1", "RF2"], ["LF1", "LF2"]];
/// Fully closed, rad (the fingers stop on the rung before).
const CLOSED: f64 = 1.6;

/// See the module docs.
pub struct Climber {
    plan: Vec<Planned>,
    settings: ExecSettings,
    stance_settings: StanceSettings,
    stance: RobotStance,
    gate: Gate,
    exact: Exact,
    fingers: [[usize; 2]; 2],
    /// The references, as last sent.
    reference: [f64; NUM_SLOTS],
    index: usize,
    phase: Phase,
    /// Time in the phase, s.
    in_phase: f64,
    time: f64,
    cycle: u64,
    /// Live checks failed in a row.
    failed_checks: u32,
    status: Status,
    events: Vec<Event>,
}

impl Climber {
    /// A climber for `plan`, starting from references `start` (the robot's pose now).
    pub fn new(
        robot: hubo_model::Robot,
        plan: Vec<Planned>,
        settings: ExecSettings,
        stance_settings: StanceSettings,
        gate: GateSettings,
        start: &[f64; NUM_SLOTS],
    ) -> Result<Self, String> {
        let fingers = FINGERS.map(|h| h.map(|f| slot_of(f).expect("Hubo-ACH finger names")));
        Ok(Self {
            plan,
            settings,
            stance_settings,
            stance: RobotStance::new(robot)?,
            gate: Gate::new(gate),
            exact: Exact::new(),
            fingers,
            reference: *start,
            index: 0,
            phase: Phase::Settle,
            in_phase: 0.0,
            time: 0.0,
            cycle: 0,
            failed_checks: 0,
            status: Status::Running {
                index: 0,
                phase: Phase::Settle,
            },
            events: Vec::new(),
        })
    }

    /// What happened so far.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Primitives done so far.
    pub fn completed(&self) -> usize {
        self.events
            .iter()
            .filter(|e| matches!(e.what, What::Done { .. }))
            .count()
    }

    /// The status after the last update.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// The references of every slot for this cycle.
    pub fn reference(&self) -> &[f64; NUM_SLOTS] {
        &self.reference
    }

    /// One cycle of `dt` s with the measured `state`.
    pub fn update(&mut self, state: &StateFrame, dt: f64) -> &Status {
        self.time += dt;
        self.in_phase += dt;
        self.cycle += 1;
        if !matches!(self.status, Status::Running { .. }) {
            return &self.status;
        }
        if matches!(self.phase, Phase::Path(_))
            && self
                .cycle
                .is_multiple_of(u64::from(self.settings.watch_every.max(1)))
        {
            match self.watch(state) {
                None => self.failed_checks = 0,
                Some(why) => {
                    self.failed_checks += 1;
                    if self.failed_checks >= self.settings.watch_checks.max(1) {
                        self.stop(why);
                        return &self.status;
                    }
                }
            }
        }
        match self.phase {
            Phase::Settle => {
                if self.in_phase >= self.settings.settle_s {
                    self.begin_next(state);
                }
            }
            Phase::Open => {
                let hands = self.moving_hands();
                let mut open = true;
                for h in hands.into_iter().flatten() {
                    open &= self.slew_fingers(h, 0.0, dt);
                }
                if open || self.in_phase >= self.settings.grip_s {
                    self.enter(Phase::Path(0));
                    self.log(What::Started);
                }
            }
            Phase::Path(k) => {
                let path = &self.plan[self.index].path;
                let goal = path[k].q;
                let largest = (0..NUM_SLOTS)
                    .filter(|s| !self.is_finger(*s))
                    .map(|s| (goal[s] - self.reference[s]).abs())
                    .fold(0.0, f64::max);
                let ramp = (self.in_phase / self.settings.ramp_s.max(dt)).min(1.0);
                let step = self.settings.joint_speed * ramp * dt;
                let t = if largest <= step { 1.0 } else { step / largest };
                for s in 0..NUM_SLOTS {
                    if !self.is_finger(s) {
                        self.reference[s] += (goal[s] - self.reference[s]) * t;
                    }
                }
                if t >= 1.0 {
                    if k + 1 < path.len() {
                        self.phase = Phase::Path(k + 1);
                    } else {
                        self.enter(Phase::Close);
                    }
                }
            }
            Phase::Close => {
                let placed = self.placed_hands();
                let mut closed = true;
                for h in placed.into_iter().flatten() {
                    closed &= self.slew_fingers(h, CLOSED, dt);
                }
                if closed || self.in_phase >= self.settings.grip_s {
                    let s_star = self.live_scale(state);
                    self.log(What::Done { s_star });
                    self.index += 1;
                    self.enter(Phase::Settle);
                }
            }
        }
        if !matches!(self.status, Status::Running { .. }) {
            return &self.status; // stopped in this cycle
        }
        self.status = if self.index >= self.plan.len() {
            Status::Done
        } else {
            Status::Running {
                index: self.index,
                phase: self.phase,
            }
        };
        &self.status
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.in_phase = 0.0;
    }

    fn is_finger(&self, slot: usize) -> bool {
        self.fingers.iter().flatten().any(|f| *f == slot)
    }

    /// Moves hand `h`'s finger references toward `target`; whether they are there.
    fn slew_fingers(&mut self, h: usize, target: f64, dt: f64) -> bool {
        let step = self.settings.finger_speed * dt;
        let mut there = true;
        for s in self.fingers[h] {
            let d = (target - self.reference[s]).clamp(-step, step);
            self.reference[s] += d;
            there &= (self.reference[s] - target).abs() < 1e-9;
        }
        there
    }

    /// The hands (0 right, 1 left) that leave a rung in the current primitive.
    fn moving_hands(&self) -> [Option<usize>; 2] {
        let p = &self.plan[self.index].primitive;
        [Limb::RightHand, Limb::LeftHand].map(|l| {
            (p.kind.moving().contains(&l) && matches!(p.from.hold(l), Hold::Rung(_)))
                .then_some(if l == Limb::RightHand { 0 } else { 1 })
        })
    }

    /// The hands that take a rung in the current primitive.
    fn placed_hands(&self) -> [Option<usize>; 2] {
        let p = &self.plan[self.index].primitive;
        [Limb::RightHand, Limb::LeftHand].map(|l| {
            (p.kind.moving().contains(&l) && matches!(p.to.hold(l), Hold::Rung(_)))
                .then_some(if l == Limb::RightHand { 0 } else { 1 })
        })
    }

    /// The gate on every limb that leaves a hold in the next primitive, then its first phase.
    fn begin_next(&mut self, state: &StateFrame) {
        if self.index >= self.plan.len() {
            return;
        }
        let p = self.plan[self.index].primitive;
        let leaving: Vec<Limb> = p
            .kind
            .moving()
            .iter()
            .copied()
            .filter(|l| p.from.hold(*l) != Hold::Free)
            .collect();
        if !leaving.is_empty() {
            let e = self.stance.evaluate(state, &self.stance_settings);
            for limb in leaving {
                let verdict = self.gate.may_leave(&e.stance, &e.required, limb);
                let obeyed = self.settings.gate;
                self.log(What::Gate {
                    limb,
                    verdict,
                    obeyed,
                });
                if let Verdict::Refuse { s_star, reason } = verdict
                    && obeyed
                {
                    let s = s_star.map_or("none".into(), |k| format!("{k:.2}"));
                    self.stop(format!(
                        "the gate refused {} leaving: {reason} (s* {s}, margin {:.2})",
                        limb.name(),
                        self.gate_margin()
                    ));
                    return;
                }
            }
        }
        if self.moving_hands().iter().any(Option::is_some) {
            self.enter(Phase::Open);
        } else {
            self.enter(Phase::Path(0));
            self.log(What::Started);
        }
    }

    fn gate_margin(&self) -> f64 {
        self.gate.settings().max_scale
    }

    /// s* of the live stance (nothing leaving), if it balances at all.
    fn live_scale(&mut self, state: &StateFrame) -> Option<f64> {
        let e = self.stance.evaluate(state, &self.stance_settings);
        if e.stance.contacts.is_empty() {
            return None;
        }
        self.exact
            .check(&e.stance, &e.required, Caps::PerBody)
            .scale
    }

    /// Why to stop now, if the live stance no longer holds or a holding limb has lost its hold.
    fn watch(&mut self, state: &StateFrame) -> Option<String> {
        if !self.settings.gate {
            return None;
        }
        let p = self.plan[self.index].primitive;
        let e = self.stance.evaluate(state, &self.stance_settings);
        for limb in Limb::ALL {
            let holds = p.from.hold(limb) != Hold::Free && !p.kind.moving().contains(&limb);
            // Lost: no touch point left and its FT sensor (FT slots are in limb order) unloaded.
            // A sole on a round rung touches along a line, whose points can flicker.
            let load = nalgebra::Vector3::from(state.ft[limb.index()].force).norm();
            if holds
                && !e.stance.bodies.iter().any(|b| limb.owns(&b.name))
                && load < self.stance_settings.load_threshold_n
            {
                return Some(format!(
                    "{} lost its hold (no contact left, {load:.0} N on its FT sensor)",
                    limb.name()
                ));
            }
        }
        let s = if e.stance.contacts.is_empty() {
            None
        } else {
            self.exact
                .check(&e.stance, &e.required, Caps::PerBody)
                .scale
        };
        match s {
            Some(k) if k <= self.settings.watch_scale => None,
            Some(k) => Some(format!(
                "the live stance is too weak: s* {k:.2} above {:.2}",
                self.settings.watch_scale
            )),
            None => Some("the live stance cannot balance the robot at any strength".into()),
        }
    }

    fn stop(&mut self, reason: String) {
        self.log(What::Stopped(reason.clone()));
        self.status = Status::Stopped {
            index: self.index,
            reason,
        };
    }

    fn log(&mut self, what: What) {
        let primitive = self
            .plan
            .get(self.index)
            .map_or("", |p| p.primitive.kind.name());
        self.events.push(Event {
            time: self.time,
            index: self.index,
            primitive,
            what,
        });
    }
}

impl std::fmt::Display for Event {
    /// `  12.30 s  placeLFoot  gate: the left foot may leave (s* 0.40)`
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:7.2} s  {:11} ", self.time, self.primitive)?;
        let s = |k: Option<f64>| k.map_or("none".to_owned(), |k| format!("{k:.2}"));
        match &self.what {
            What::Gate {
                limb,
                verdict,
                obeyed,
            } => {
                let ignored = if *obeyed {
                    ""
                } else {
                    " — gate off, going ahead"
                };
                match verdict {
                    Verdict::Go { s_star } => {
                        write!(f, "gate: {} may leave (s* {s_star:.2})", limb.name())
                    }
                    Verdict::Refuse { s_star, reason } => write!(
                        f,
                        "gate: {} must stay: {reason} (s* {}){ignored}",
                        limb.name(),
                        s(*s_star)
                    ),
                }
            }
            What::Started => write!(f, "moving"),
            What::Done { s_star } => write!(f, "done (the stance now: s* {})", s(*s_star)),
            What::Stopped(why) => write!(f, "stopped, holding: {why}"),
        }
    }
}
