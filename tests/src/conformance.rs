//! The contract every [`Backend`] keeps, as one test body run against each of them: the
//! kinematic and simulated robots (`tests/tests/conformance.rs`) and the CAN driver against
//! `hubo-vboards` on vcan (`tests/tests/vcan.rs`, in the guest here). A new backend passes
//! [`check`] before hubod may drive it (CONTRIBUTING.md, "Adding a backend").
//!
//! The contract:
//! 1. `read` and `write` are refused (`NotStarted`) before `start`;
//! 2. after `start`, every measurement is finite (positions and velocities of the table's joints,
//!    every FT, IMU and base reading marked available);
//! 3. `read(0)` moves nothing, even while the joints are on their way to a command;
//! 4. following commands that move at their velocity limit (as hubod's safety layer sends them),
//!    no joint moves faster than its limit (plus the backend's declared margin) in any step, and
//!    the joints do follow;
//! 5. a non-finite command, one outside the limits, or one for a joint the robot does not have is
//!    refused with `InvalidCommand` naming the slot and the fault, and changes nothing;
//! 6. after warm-up, `read` + `write` allocate at most the backend's budget per cycle (0 for the
//!    kinematic and CAN backends; the simulator's measured figure, so that a regression shows);
//! 7. after `stop`, `read` and `write` are refused again.
//!
//! Counting allocations needs [`crate::alloc::Counting`] as the test binary's global allocator;
//! without it [`check`] fails rather than pass a count it could not take.

use hubo_drivers::{Backend, BackendError, Command, CommandFault, Measured};
use hubo_ipc::{JOINT_NAMES, NUM_SLOTS};
use hubo_model::{JointLimits, JointTable};

/// What the suite needs to know of the backend under test.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The joint table the backend was made with.
    pub table: JointTable,
    /// Control period to step with, s.
    pub dt: f64,
    /// The joints to move in the velocity test (a standing simulated robot should move its arms,
    /// not its legs, or it falls and the contract is about the fall).
    pub moving: Vec<usize>,
    /// Allowed allocations per `read` + `write` cycle after warm-up.
    pub alloc_budget_per_cycle: f64,
    /// Positions may differ from exact by this much (rad) where a backend quantises them
    /// (encoder counts); 0 elsewhere.
    pub resolution: f64,
    /// Whether robot time passes only by `read`'s `dt` (the kinematic and simulated robots) or
    /// in real time (hardware, the virtual boards): then the suite paces its cycles to `dt` of
    /// wall time, and checks `read(0)` only with the joints at rest.
    pub clock: Clock,
    /// How much faster than its limit a joint may move in one step, as a fraction (0 for a
    /// backend that follows its command ideally; a servo with dynamics lags and catches up).
    pub speed_margin: f64,
}

/// How robot time passes for a backend: see [`Spec::clock`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Only by `read`'s `dt`.
    Simulated,
    /// In real time.
    Real,
}

/// A broken contract: which one (numbered as in the module docs) and what was seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Broken {
    /// The contract, in words.
    pub contract: &'static str,
    /// What the backend did.
    pub detail: String,
}

impl std::fmt::Display for Broken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "broken contract '{}': {}", self.contract, self.detail)
    }
}

/// What a passing backend measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Allocations per `read` + `write` cycle after warm-up.
    pub allocations_per_cycle: f64,
    /// The fastest step of a moving joint, as a fraction of its velocity limit.
    pub fastest_step: f64,
}

const NOT_STARTED: &str = "1. refused before start";
const FINITE: &str = "2. finite measurements after start";
const READ_ZERO: &str = "3. read(0) moves nothing";
const VELOCITY: &str = "4. no joint faster than its velocity limit";
const REFUSE: &str = "5. a bad command is refused the same way and changes nothing";
const ALLOC: &str = "6. allocations per cycle within the budget";
const STOPPED: &str = "7. refused after stop";

fn broken(contract: &'static str, detail: String) -> Result<(), Broken> {
    Err(Broken { contract, detail })
}

/// Runs the whole contract on a backend that has not been started yet; stops it at the end.
pub fn check(backend: &mut dyn Backend, spec: &Spec) -> Result<Report, Broken> {
    let limits = *spec.table.slots();
    let joints: Vec<usize> = (0..NUM_SLOTS).filter(|s| limits[*s].is_some()).collect();
    let mut m = Measured::default();

    // 1. Refused before start.
    let hold = Command::for_table(&spec.table, &[0.0; NUM_SLOTS]);
    match (backend.read(spec.dt, &mut m), backend.write(&hold)) {
        (Err(BackendError::NotStarted), Err(BackendError::NotStarted)) => {}
        other => broken(NOT_STARTED, format!("read, write gave {other:?}"))?,
    }

    // 2. Finite measurements after start.
    backend.start(&mut m).map_err(|e| Broken {
        contract: FINITE,
        detail: format!("start failed: {e}"),
    })?;
    finite(&m, &joints, "after start")?;
    let mut command = Command::for_table(&spec.table, &m.position);
    for s in &joints {
        command.position[*s] = limits[*s].expect("a joint").clamp(m.position[*s]);
    }
    write(backend, &command, VELOCITY)?;
    read(backend, spec.dt, &mut m, VELOCITY)?;
    finite(&m, &joints, "after the first cycle")?;

    // 4. Velocity limits, on commands that ramp at the limit as hubod's safety layer sends them.
    let start = m.position;
    let goal = goals(&start, &limits, &spec.moving);
    let steps = ramp_steps(&command, &goal, &limits, spec.dt) + 10;
    let mut fastest: f64 = 0.0;
    let mut pace = Pace::new(spec);
    for k in 0..steps {
        for &s in &spec.moving {
            let l = limits[s].expect("a joint");
            let step = l.velocity * spec.dt;
            command.position[s] += (goal[s] - command.position[s]).clamp(-step, step);
        }
        write(backend, &command, VELOCITY)?;
        pace.wait();
        let before = m.position;
        if k == 2 && spec.clock == Clock::Simulated {
            // 3. read(0) moves nothing, even with the joints on their way to a command.
            read(backend, 0.0, &mut m, READ_ZERO)?;
            if let Some((s, d)) = largest_change(&before, &m.position, &joints, spec.resolution) {
                broken(READ_ZERO, format!("{} moved {d:e} rad", JOINT_NAMES[s]))?;
            }
        }
        read(backend, spec.dt, &mut m, VELOCITY)?;
        finite(&m, &joints, "while moving")?;
        for &s in &joints {
            let l = limits[s].expect("a joint");
            let moved = (m.position[s] - before[s]).abs();
            let allowed = l.velocity * spec.dt * (1.0 + spec.speed_margin) + spec.resolution + 1e-9;
            fastest = fastest.max(moved / (l.velocity * spec.dt));
            if moved > allowed {
                broken(
                    VELOCITY,
                    format!(
                        "{} moved {moved:.5} rad in {} s; its limit allows {:.5}",
                        JOINT_NAMES[s],
                        spec.dt,
                        l.velocity * spec.dt
                    ),
                )?;
            }
        }
    }
    // A backend that never moves would pass the speed check: each moving joint must have gone
    // at least half-way to its goal.
    if let Some(&s) = spec
        .moving
        .iter()
        .find(|&&s| (m.position[s] - goal[s]).abs() > 0.5 * (goal[s] - start[s]).abs())
    {
        broken(
            VELOCITY,
            format!(
                "{} did not follow its command: from {:.4} toward {:.4}, now {:.4} rad",
                JOINT_NAMES[s], start[s], goal[s], m.position[s]
            ),
        )?;
    }

    // 5. Bad commands: each refused with its slot and fault; none changes anything.
    let s = joints[joints.len() / 2];
    let l = limits[s].expect("a joint");
    let unused = (0..NUM_SLOTS).find(|s| limits[*s].is_none());
    let mut bad: Vec<(Command, usize, CommandFault)> = vec![];
    for (v, why) in [
        (f64::NAN, CommandFault::NotFinite),
        (f64::INFINITY, CommandFault::NotFinite),
        (l.upper + 0.1, CommandFault::OutOfLimits),
        (l.lower - 0.1, CommandFault::OutOfLimits),
    ] {
        let mut c = command;
        c.position[s] = v;
        bad.push((c, s, why));
    }
    if let Some(u) = unused {
        let mut c = command;
        c.active[u] = true;
        bad.push((c, u, CommandFault::NotAJoint));
    }
    // Let the joints settle where the last good command holds them, then nothing may move.
    for _ in 0..((1.0 / spec.dt).ceil() as usize) {
        write(backend, &command, REFUSE)?;
        pace.wait();
        read(backend, spec.dt, &mut m, REFUSE)?;
    }
    let before = m.position;
    read(backend, 0.0, &mut m, READ_ZERO)?;
    if let Some((s, d)) = largest_change(&before, &m.position, &joints, spec.resolution) {
        broken(
            READ_ZERO,
            format!("at rest, {} moved {d:e} rad", JOINT_NAMES[s]),
        )?;
    }
    for (c, slot, why) in &bad {
        let settled = m.position;
        match backend.write(c) {
            Err(BackendError::InvalidCommand { slot: got, why: w })
                if usize::from(got) == *slot && w == *why => {}
            other => broken(
                REFUSE,
                format!(
                    "{} = {} gave {other:?}, not InvalidCommand {{ slot: {slot}, why: {why:?} }}",
                    JOINT_NAMES[*slot], c.position[*slot]
                ),
            )?,
        }
        pace.wait();
        read(backend, spec.dt, &mut m, REFUSE)?;
        if let Some((j, d)) =
            largest_change(&settled, &m.position, &joints, spec.resolution * 2.0 + 1e-4)
        {
            broken(
                REFUSE,
                format!("after a refused command {} moved {d:e} rad", JOINT_NAMES[j]),
            )?;
        }
    }

    // 6. Allocations per cycle after warm-up.
    if !crate::alloc::installed() {
        broken(
            ALLOC,
            "the counting allocator is not this binary's global allocator".into(),
        )?;
    }
    const CYCLES: usize = 50;
    let ((), counts) = crate::alloc::count(|| {
        for _ in 0..CYCLES {
            let _ = backend.read(spec.dt, &mut m);
            let _ = backend.write(&command);
        }
    });
    let per_cycle = counts.allocations as f64 / CYCLES as f64;
    if per_cycle > spec.alloc_budget_per_cycle {
        broken(
            ALLOC,
            format!(
                "{per_cycle} allocations per cycle; the budget is {}",
                spec.alloc_budget_per_cycle
            ),
        )?;
    }

    // 7. Refused after stop.
    backend.stop().map_err(|e| Broken {
        contract: STOPPED,
        detail: format!("stop failed: {e}"),
    })?;
    match (backend.read(spec.dt, &mut m), backend.write(&command)) {
        (Err(BackendError::NotStarted), Err(BackendError::NotStarted)) => {}
        other => broken(STOPPED, format!("read, write gave {other:?}"))?,
    }
    Ok(Report {
        allocations_per_cycle: per_cycle,
        fastest_step: fastest,
    })
}

/// Keeps a real-time backend's cycles `dt` apart in wall time (a simulated one needs nothing).
struct Pace {
    period: Option<std::time::Duration>,
    next: std::time::Instant,
}

impl Pace {
    fn new(spec: &Spec) -> Self {
        let period =
            (spec.clock == Clock::Real).then(|| std::time::Duration::from_secs_f64(spec.dt));
        Self {
            period,
            next: std::time::Instant::now(),
        }
    }

    fn wait(&mut self) {
        if let Some(p) = self.period {
            self.next += p;
            std::thread::sleep(
                self.next
                    .saturating_duration_since(std::time::Instant::now()),
            );
        }
    }
}

fn read(
    b: &mut dyn Backend,
    dt: f64,
    m: &mut Measured,
    contract: &'static str,
) -> Result<(), Broken> {
    b.read(dt, m).map_err(|e| Broken {
        contract,
        detail: format!("read({dt}) failed: {e}"),
    })
}

fn write(b: &mut dyn Backend, c: &Command, contract: &'static str) -> Result<(), Broken> {
    b.write(c).map_err(|e| Broken {
        contract,
        detail: format!("a valid command was refused: {e}"),
    })
}

fn finite(m: &Measured, joints: &[usize], when: &str) -> Result<(), Broken> {
    for &s in joints {
        if !(m.position[s].is_finite() && m.velocity[s].is_finite()) {
            broken(
                FINITE,
                format!(
                    "{when}: {} position {} velocity {}",
                    JOINT_NAMES[s], m.position[s], m.velocity[s]
                ),
            )?;
        }
    }
    let ft =
        m.ft.iter()
            .filter(|f| f.available != 0)
            .flat_map(|f| f.force.iter().chain(&f.torque));
    let imu = m
        .imu
        .iter()
        .filter(|i| i.available != 0)
        .flat_map(|i| i.accel.iter().chain(&i.gyro));
    let base = (m.base.available != 0)
        .then_some(m.base.position.iter().chain(&m.base.orientation))
        .into_iter()
        .flatten();
    if let Some(v) = ft.chain(imu).chain(base).find(|v| !v.is_finite()) {
        broken(
            FINITE,
            format!("{when}: an available FT, IMU or base reading is {v}"),
        )?;
    }
    Ok(())
}

/// The joint that moved most, if any moved more than `tolerance`.
fn largest_change(
    a: &[f64; NUM_SLOTS],
    b: &[f64; NUM_SLOTS],
    joints: &[usize],
    tolerance: f64,
) -> Option<(usize, f64)> {
    joints
        .iter()
        .map(|&s| (s, (a[s] - b[s]).abs()))
        .filter(|(_, d)| *d > tolerance)
        .max_by(|x, y| x.1.total_cmp(&y.1))
}

/// A goal 0.3 rad (or 40 % of the range, if less) from where each moving joint is, toward the
/// middle of its range.
fn goals(
    position: &[f64; NUM_SLOTS],
    limits: &[Option<JointLimits>; NUM_SLOTS],
    moving: &[usize],
) -> [f64; NUM_SLOTS] {
    let mut goal = *position;
    for &s in moving {
        let l = limits[s].expect("a moving joint has limits");
        let p = l.clamp(position[s]);
        let mid = 0.5 * (l.lower + l.upper);
        let dist = (0.3f64).min(0.4 * (l.upper - l.lower));
        let dir = if mid >= p { 1.0 } else { -1.0 };
        goal[s] = l.clamp(p + dir * dist);
    }
    goal
}

fn ramp_steps(
    command: &Command,
    goal: &[f64; NUM_SLOTS],
    limits: &[Option<JointLimits>; NUM_SLOTS],
    dt: f64,
) -> usize {
    (0..NUM_SLOTS)
        .filter_map(|s| {
            limits[s].map(|l| {
                ((goal[s] - command.position[s]).abs() / (l.velocity * dt)).ceil() as usize
            })
        })
        .max()
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    //! The suite fails on a deliberately broken backend, for each contract: a kinematic robot
    //! with one flaw at a time.

    use super::*;
    use hubo_drivers::KinematicBackend;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Flaw {
        ReadsBeforeStart,
        NanVelocity,
        MovesOnReadZero,
        Overshoots,
        AcceptsNan,
        Allocates,
        ReadsAfterStop,
    }

    struct Flawed {
        inner: KinematicBackend,
        flaw: Flaw,
        started: bool,
        stopped: bool,
        junk: Vec<Vec<u8>>,
    }

    impl Flawed {
        /// Whether the flaw lets a call through that a stopped backend must refuse.
        fn lets_through(&self) -> bool {
            !self.started
                && match self.flaw {
                    Flaw::ReadsBeforeStart => true,
                    Flaw::ReadsAfterStop => self.stopped,
                    _ => false,
                }
        }
    }

    impl Backend for Flawed {
        fn kind(&self) -> u32 {
            self.inner.kind()
        }
        fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
            self.started = true;
            self.inner.start(out)
        }
        fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
            let before = out.position;
            if self.lets_through() {
                return Ok(());
            }
            match self.flaw {
                Flaw::MovesOnReadZero if dt == 0.0 => return self.inner.read(0.01, out),
                Flaw::Allocates => self.junk.push(vec![0; 64]),
                _ => {}
            }
            self.inner.read(dt, out)?;
            match self.flaw {
                Flaw::NanVelocity => out.velocity[14] = f64::NAN,
                Flaw::Overshoots => {
                    for s in 0..NUM_SLOTS {
                        out.position[s] = before[s] + 2.5 * (out.position[s] - before[s]);
                    }
                }
                _ => {}
            }
            Ok(())
        }
        fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
            if self.flaw == Flaw::AcceptsNan && cmd.position.iter().any(|v| v.is_nan()) {
                return Ok(());
            }
            if self.lets_through() {
                return Ok(());
            }
            self.inner.write(cmd)
        }
        fn stop(&mut self) -> Result<(), BackendError> {
            self.started = false;
            self.stopped = true;
            if self.flaw == Flaw::ReadsAfterStop {
                return Ok(()); // forgets to stop the robot
            }
            self.inner.stop()
        }
    }

    fn spec() -> Spec {
        let table = JointTable::drchubo();
        Spec {
            moving: (0..NUM_SLOTS)
                .filter(|s| table.limits(*s).is_some())
                .collect(),
            table,
            dt: 0.01,
            alloc_budget_per_cycle: 0.0,
            resolution: 0.0,
            speed_margin: 0.0,
            clock: Clock::Simulated,
        }
    }

    fn contract_broken_by(flaw: Flaw) -> &'static str {
        let table = JointTable::drchubo();
        let mut b = Flawed {
            inner: KinematicBackend::new(&table),
            flaw,
            started: false,
            stopped: false,
            junk: vec![],
        };
        match check(&mut b, &spec()) {
            Ok(r) => panic!("{flaw:?} passed the suite: {r:?}"),
            Err(e) => {
                println!("{flaw:?}: {e}");
                e.contract
            }
        }
    }

    #[test]
    fn each_flaw_breaks_its_own_contract() {
        assert_eq!(contract_broken_by(Flaw::ReadsBeforeStart), NOT_STARTED);
        assert_eq!(contract_broken_by(Flaw::NanVelocity), FINITE);
        assert_eq!(contract_broken_by(Flaw::MovesOnReadZero), READ_ZERO);
        assert_eq!(contract_broken_by(Flaw::Overshoots), VELOCITY);
        assert_eq!(contract_broken_by(Flaw::AcceptsNan), REFUSE);
        assert_eq!(contract_broken_by(Flaw::Allocates), ALLOC);
        assert_eq!(contract_broken_by(Flaw::ReadsAfterStop), STOPPED);
    }
}
