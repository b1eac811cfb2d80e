//! Whole-body inverse kinematics (thesis App. A): the pelvis floats (6 unknowns beside the
//! joints), and tasks are met in strict priority through null-space projection (eqs. A.2–A.6):
//!
//! 1. support positions (feet, hands that hold),
//! 2. support orientations,
//! 3. the centre of mass (x, y; z too if asked),
//! 4. reaching: links placed by position and, if asked, orientation,
//! 5. a posture the joints are drawn toward, in what freedom is left.
//!
//! Each level's step is the selectively damped least-squares step of Buss & Kim (2005) on its
//! Jacobian projected into the null space of the levels above. When that stops making progress
//! (a strict hierarchy has singularities of its own: a lower task can stall in a higher one's
//! null space), the fallback takes over: damped least squares on every task at once, which
//! converges from much farther away and keeps the priorities only as far as the goals conflict. Jacobians are analytic, from the
//! kinematic tree; the COM Jacobian is from the link masses. Joint limits hold at every step: a
//! joint a step would push past its limit is locked for that step and the step recomputed without
//! it (the clamping loop of Baerlocher & Boulic).
//!
//! [`Solver::new`] allocates everything; [`Solver::solve`] allocates nothing. The eigen-solver is
//! written here (cyclic Jacobi) because nalgebra's decompositions allocate for run-time sizes.

use hubo_ipc::wire::NUM_SLOTS;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::Robot;
use crate::robot::JointKind;

/// Most support links (two feet, two hands).
pub const MAX_SUPPORTS: usize = 4;
/// Most reaching links.
pub const MAX_REACH: usize = 4;
/// Unknowns: pelvis translation (3), pelvis rotation (3, world frame), one per slot.
const N: usize = 6 + NUM_SLOTS;
/// Most rows of one level: every task in one level, as the fallback solves them.
const ROWS: usize = 6 * MAX_SUPPORTS + 3 + 6 * MAX_REACH;
/// Largest joint step per iteration, rad (and m for the pelvis): Buss & Kim's γ_max.
const GAMMA_MAX: f64 = std::f64::consts::FRAC_PI_4;
/// Singular values below this are treated as zero.
const SIGMA_MIN: f64 = 1e-9;
/// The largest error one iteration aims to remove, m and rad (Buss & Kim's target clamping).
const MAX_POSITION_STEP: f64 = 1.0;
const MAX_ANGLE_STEP: f64 = 3.0;
/// A posture step smaller than this on every joint, rad: the posture has settled.
const POSTURE_SETTLED: f64 = 1e-6;
/// Iterations without progress after which the damped least-squares step takes over.
const STALL_ITERATIONS: usize = 5;
/// λ of the damped least-squares fallback.
const DAMPING: f64 = 0.01;

/// Where one link should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkGoal {
    /// Link index (see [`Robot::link`]).
    pub link: usize,
    /// Its pose in the world.
    pub pose: Isometry3<f64>,
    /// Whether its orientation is constrained too (not only its origin).
    pub orientation: bool,
}

/// Where the centre of mass should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComGoal {
    /// The point, world frame.
    pub position: Point3<f64>,
    /// Whether its height is constrained too (otherwise only x and y, the balance constraint).
    pub height: bool,
}

/// Everything asked of one solve.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Goals {
    /// Support links (at most [`MAX_SUPPORTS`]): positions first, then orientations.
    pub supports: Vec<LinkGoal>,
    /// The centre of mass.
    pub com: Option<ComGoal>,
    /// Reaching links (at most [`MAX_REACH`]).
    pub reach: Vec<LinkGoal>,
    /// A posture to draw the joints toward, with its gain per iteration (0–1).
    pub posture: Option<([f64; NUM_SLOTS], f64)>,
}

/// When a solve counts as converged, and how long it may try.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Position error, m.
    pub position_m: f64,
    /// Orientation error, rad.
    pub angle_rad: f64,
    /// Iterations.
    pub max_iterations: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            position_m: 1e-4,
            angle_rad: 1e-3,
            max_iterations: 200,
        }
    }
}

/// A pose the solver reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Slot values.
    pub q: [f64; NUM_SLOTS],
    /// Pelvis pose in the world.
    pub base: Isometry3<f64>,
    /// Iterations taken.
    pub iterations: usize,
    /// Iterations redone with damped least squares.
    pub damped_iterations: usize,
    /// Largest position error over every constrained link and the COM, m.
    pub position_m: f64,
    /// Largest orientation error, rad.
    pub angle_rad: f64,
}

/// Why a solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WbikError {
    /// A goal refers to something that does not exist, or too many goals.
    #[error("{0}")]
    BadGoal(String),
    /// The iterations ran out before every task was met (out of reach, against a limit, or in
    /// conflict with a task of higher priority). The best pose found is [`Solver::best`].
    #[error(
        "whole-body IK stopped {position_m:.5} m and {angle_rad:.5} rad from its goals after {iterations} iterations (out of reach, against a joint limit or in conflict with a higher-priority task)"
    )]
    NotConverged {
        /// Largest position error of the best pose, m.
        position_m: f64,
        /// Largest orientation error of the best pose, rad.
        angle_rad: f64,
        /// Iterations taken.
        iterations: usize,
    },
}

/// A point whose motion one row triple describes.
#[derive(Clone, Copy)]
enum Point {
    /// The origin of a link (position rows).
    Link(usize),
    /// A link's orientation (angular rows).
    Angle(usize),
    /// The centre of mass (position rows).
    Com,
}

/// The rows of one level: up to `ROWS` rows, in triples.
struct Level {
    j: [[f64; N]; ROWS],
    e: [f64; ROWS],
    rows: usize,
}

/// Scratch of one solve.
struct Work {
    level: Level,
    jbar: [[f64; N]; ROWS],
    gram: [[f64; ROWS]; ROWS],
    eigvec: [[f64; ROWS]; ROWS],
    v: [[f64; N]; ROWS],
    proj: [[f64; N]; N],
    dq: [f64; N],
}

/// The error of each priority level.
#[derive(Debug, Clone, Copy, Default)]
struct Levels {
    support_m: f64,
    support_rad: f64,
    com_m: f64,
    reach_m: f64,
    reach_rad: f64,
}

impl Levels {
    fn met(&self, tol: &Tolerances) -> bool {
        let (p, a) = self.worst();
        p <= tol.position_m && a <= tol.angle_rad
    }

    /// Largest position and orientation errors.
    fn worst(&self) -> (f64, f64) {
        (
            self.support_m.max(self.com_m).max(self.reach_m),
            self.support_rad.max(self.reach_rad),
        )
    }

    /// Lexicographic by priority; a level met by both within tolerance is a tie.
    fn better_than(&self, other: &Self, tol: &Tolerances) -> bool {
        let pairs = [
            (self.support_m, other.support_m, tol.position_m),
            (self.support_rad, other.support_rad, tol.angle_rad),
            (self.com_m, other.com_m, tol.position_m),
            (
                self.reach_m + 0.1 * self.reach_rad,
                other.reach_m + 0.1 * other.reach_rad,
                tol.position_m + 0.1 * tol.angle_rad,
            ),
        ];
        for (a, b, t) in pairs {
            if a <= t && b <= t {
                continue;
            }
            return a < b;
        }
        false
    }
}

/// The solver for one robot: its tables, built once, and its scratch.
pub struct Solver<'r> {
    robot: &'r Robot,
    /// Per link, the driven revolute joints between it and the root.
    chain: Vec<Vec<usize>>,
    limits: [(f64, f64); NUM_SLOTS],
    /// Unknowns that may move: the pelvis's six, then the slots of driven joints.
    movable: [bool; N],
    /// The indices of `movable`'s true entries (the columns every product runs over).
    active: [usize; N],
    n_active: usize,
    poses: Vec<Isometry3<f64>>,
    /// The best pose of the last solve that did not converge, and its errors.
    best: (Solution, Levels),
    /// Per link, mass and mass × world COM of its subtree.
    sub_mass: Vec<f64>,
    sub_moment: Vec<Vector3<f64>>,
    work: Box<Work>,
}

impl<'r> Solver<'r> {
    /// A solver moving every joint the robot drives (within its URDF limits) and the pelvis.
    pub fn new(robot: &'r Robot) -> Self {
        let mut chain = vec![Vec::new(); robot.links.len()];
        for (k, j) in robot.joints.iter().enumerate() {
            let mut c = chain[j.parent].clone();
            if j.kind == JointKind::Revolute && j.drive.is_some() {
                c.push(k);
            }
            chain[j.child] = c;
        }
        let mut limits = [(0.0, 0.0); NUM_SLOTS];
        let mut movable = [false; N];
        movable[..6].fill(true);
        for j in &robot.joints {
            if let (JointKind::Revolute, Some(d)) = (j.kind, j.drive) {
                // A mimic joint's range is its master's, scaled.
                if d.multiplier == 1.0 && d.offset == 0.0 || !movable[6 + d.slot] {
                    let (a, b) = (
                        (j.lower - d.offset) / d.multiplier,
                        (j.upper - d.offset) / d.multiplier,
                    );
                    limits[d.slot] = (a.min(b), a.max(b));
                }
                movable[6 + d.slot] = true;
            }
        }
        let zero = Work {
            level: Level {
                j: [[0.0; N]; ROWS],
                e: [0.0; ROWS],
                rows: 0,
            },
            jbar: [[0.0; N]; ROWS],
            gram: [[0.0; ROWS]; ROWS],
            eigvec: [[0.0; ROWS]; ROWS],
            v: [[0.0; N]; ROWS],
            proj: [[0.0; N]; N],
            dq: [0.0; N],
        };
        let mut solver = Self {
            robot,
            chain,
            limits,
            movable,
            active: [0; N],
            n_active: 0,
            poses: vec![Isometry3::identity(); robot.links.len()],
            best: (
                Solution {
                    q: [0.0; NUM_SLOTS],
                    base: Isometry3::identity(),
                    iterations: 0,
                    damped_iterations: 0,
                    position_m: f64::INFINITY,
                    angle_rad: f64::INFINITY,
                },
                Levels {
                    support_m: f64::INFINITY,
                    ..Levels::default()
                },
            ),
            sub_mass: vec![0.0; robot.links.len()],
            sub_moment: vec![Vector3::zeros(); robot.links.len()],
            work: Box::new(zero),
        };
        solver.index_active();
        solver
    }

    fn index_active(&mut self) {
        self.n_active = 0;
        for c in 0..N {
            if self.movable[c] {
                self.active[self.n_active] = c;
                self.n_active += 1;
            }
        }
    }

    /// The joint range the solver keeps `slot` in.
    pub fn limits(&self, slot: usize) -> (f64, f64) {
        self.limits[slot]
    }

    /// Solves `goals` from `q` with the pelvis at `base`. Allocation-free.
    pub fn solve(
        &mut self,
        goals: &Goals,
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
        tol: Tolerances,
    ) -> Result<Solution, WbikError> {
        self.check(goals)?;
        let mut q = *q;
        for (s, v) in q.iter_mut().enumerate() {
            if self.movable[6 + s] {
                *v = v.clamp(self.limits[s].0, self.limits[s].1);
            }
        }
        let mut base = *base;
        let mut damped_iterations = 0;
        // The best iterate so far, by priority: a lower level's error counts only between
        // iterates that meet the levels above equally well.
        let mut best: Option<(Levels, [f64; NUM_SLOTS], Isometry3<f64>)> = None;
        let mut stalled = 0;
        // With a posture, the tasks met are not the end: it is followed until it stops moving
        // the joints, and the last pose that meets the tasks is the answer.
        let mut met: Option<Solution> = None;
        for iteration in 0..tol.max_iterations {
            self.update(&q, &base);
            let here = self.levels(goals);
            if here.met(&tol) {
                let (position_m, angle_rad) = here.worst();
                let now = Solution {
                    q,
                    base,
                    iterations: iteration,
                    damped_iterations,
                    position_m,
                    angle_rad,
                };
                let settled = met.is_some_and(|m| {
                    m.q.iter()
                        .zip(&q)
                        .all(|(a, b)| (a - b).abs() < POSTURE_SETTLED)
                });
                if goals.posture.is_none() || settled {
                    return Ok(now);
                }
                met = Some(now);
            } else if let Some(m) = met.filter(|_| goals.posture.is_some()) {
                // The posture's step broke a task: the pose before it is the answer.
                return Ok(m);
            }
            // SDLS while it makes progress; damped least squares once it has not for a while.
            if best
                .as_ref()
                .is_none_or(|(b, ..)| here.better_than(b, &tol))
            {
                best = Some((here, q, base));
                stalled = 0;
            } else {
                stalled += 1;
            }
            let damped = stalled >= STALL_ITERATIONS;
            if damped {
                damped_iterations += 1;
            }
            self.step(goals, &q, damped, false);
            self.apply(&mut q, &mut base);
            // Put the supports back where a step of the lower levels moved them (second order):
            // so every iterate meets the supports as well as it can, and the lower levels'
            // progress is judged at equal support error.
            for _ in 0..3 {
                self.update(&q, &base);
                if self.levels(goals).support_m <= 0.1 * tol.position_m {
                    break;
                }
                self.step(goals, &q, false, true);
                self.apply(&mut q, &mut base);
            }
        }
        if let Some(m) = met {
            return Ok(m);
        }
        self.update(&q, &base);
        let last = self.levels(goals);
        let (levels, q, base) = match best {
            Some((b, bq, bbase)) if b.better_than(&last, &tol) => (b, bq, bbase),
            _ => (last, q, base),
        };
        let (position_m, angle_rad) = levels.worst();
        self.best = (
            Solution {
                q,
                base,
                iterations: tol.max_iterations,
                damped_iterations,
                position_m,
                angle_rad,
            },
            levels,
        );
        Err(WbikError::NotConverged {
            position_m,
            angle_rad,
            iterations: tol.max_iterations,
        })
    }

    /// The best pose the last solve that did not converge found: every task met as far as the
    /// ones above it allow.
    pub fn best(&self) -> &Solution {
        &self.best.0
    }

    /// The error of each level at the current pose.
    fn levels(&self, goals: &Goals) -> Levels {
        let mut l = Levels::default();
        let err = |g: &LinkGoal| {
            let p = &self.poses[g.link];
            (
                (g.pose.translation.vector - p.translation.vector).norm(),
                if g.orientation {
                    (g.pose.rotation * p.rotation.inverse()).angle()
                } else {
                    0.0
                },
            )
        };
        for g in &goals.supports {
            let (dp, da) = err(g);
            l.support_m = l.support_m.max(dp);
            l.support_rad = l.support_rad.max(da);
        }
        if let Some(c) = goals.com {
            let mut d = c.position.coords - self.com();
            if !c.height {
                d.z = 0.0;
            }
            l.com_m = d.norm();
        }
        for g in &goals.reach {
            let (dp, da) = err(g);
            l.reach_m = l.reach_m.max(dp);
            l.reach_rad = l.reach_rad.max(da);
        }
        l
    }

    /// [`Self::solve`], and if it does not converge, up to `restarts` more solves from random
    /// joint angles (deterministic: the same call gives the same answer). A local method from one
    /// start finds most poses; a pose that needs a joint to go the other way round needs another
    /// start. Short attempts and many restarts find more for the time than one long attempt
    /// (BENCHMARKS.md §9: 60 restarts of 40 iterations). Allocation-free.
    pub fn solve_with_restarts(
        &mut self,
        goals: &Goals,
        q: &[f64; NUM_SLOTS],
        base: &Isometry3<f64>,
        tol: Tolerances,
        restarts: usize,
    ) -> Result<Solution, WbikError> {
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut unit = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut result = self.solve(goals, q, base, tol);
        let mut total = 0;
        let mut overall = self.best;
        for _ in 0..restarts {
            if !matches!(result, Err(WbikError::NotConverged { .. })) {
                break;
            }
            let best = self.best.0;
            if self.best.1.better_than(&overall.1, &tol) {
                overall = self.best;
            }
            total += best.iterations;
            // Every joint anew, the legs too: a foot met on the wrong branch of its leg can
            // leave the other tasks out of reach.
            let mut seed = best.q;
            for (s, v) in seed.iter_mut().enumerate() {
                let (lo, hi) = self.limits[s];
                let r = unit();
                if self.movable[6 + s] {
                    *v = lo + (hi - lo) * r;
                }
            }
            result = self.solve(goals, &seed, &overall.0.base, tol);
        }
        match &mut result {
            Ok(s) => s.iterations += total,
            Err(WbikError::NotConverged { iterations, .. }) => {
                if !overall.1.better_than(&self.best.1, &tol) {
                    overall = self.best;
                }
                self.best = overall;
                self.best.0.iterations += total;
                let (position_m, angle_rad) = overall.1.worst();
                *iterations += total;
                result = Err(WbikError::NotConverged {
                    position_m,
                    angle_rad,
                    iterations: *iterations,
                });
            }
            Err(_) => {}
        }
        result
    }

    fn check(&self, goals: &Goals) -> Result<(), WbikError> {
        if goals.supports.len() > MAX_SUPPORTS {
            return Err(WbikError::BadGoal(format!(
                "{} support links: at most {MAX_SUPPORTS}",
                goals.supports.len()
            )));
        }
        if goals.reach.len() > MAX_REACH {
            return Err(WbikError::BadGoal(format!(
                "{} reaching links: at most {MAX_REACH}",
                goals.reach.len()
            )));
        }
        for g in goals.supports.iter().chain(&goals.reach) {
            if g.link >= self.robot.links.len() {
                return Err(WbikError::BadGoal(format!(
                    "link {}: the robot has {} links",
                    g.link,
                    self.robot.links.len()
                )));
            }
            let (t, r) = (g.pose.translation.vector, g.pose.rotation);
            if !t.iter().chain(r.coords.iter()).all(|x| x.is_finite()) {
                return Err(WbikError::BadGoal(format!(
                    "goal of link {}: its pose is not finite",
                    self.robot.links[g.link].name
                )));
            }
        }
        if let Some(c) = goals.com
            && !c.position.coords.iter().all(|x| x.is_finite())
        {
            return Err(WbikError::BadGoal("COM goal: not finite".into()));
        }
        if let Some((p, gain)) = &goals.posture
            && (!p.iter().all(|x| x.is_finite()) || !(0.0..=1.0).contains(gain))
        {
            return Err(WbikError::BadGoal(format!(
                "posture: values must be finite and the gain 0-1 (it is {gain})"
            )));
        }
        Ok(())
    }

    /// Link poses and subtree masses for `q`, `base`.
    fn update(&mut self, q: &[f64; NUM_SLOTS], base: &Isometry3<f64>) {
        let r = self.robot;
        r.forward_kinematics_into(q, base, &mut self.poses);
        for (l, link) in r.links.iter().enumerate() {
            self.sub_mass[l] = link.mass;
            self.sub_moment[l] = (self.poses[l] * link.com).coords * link.mass;
        }
        // Children come after their parents: one reverse pass sums every subtree.
        for j in r.joints.iter().rev() {
            self.sub_mass[j.parent] += self.sub_mass[j.child];
            let m = self.sub_moment[j.child];
            self.sub_moment[j.parent] += m;
        }
    }

    fn com(&self) -> Vector3<f64> {
        self.sub_moment[self.robot.root] / self.sub_mass[self.robot.root]
    }

    /// One iteration's step into `work.dq`, levels in priority order, joints at their limits
    /// locked where the step would push them past.
    /// `supports_only`: the support levels alone (putting the supports back after a step).
    fn step(&mut self, goals: &Goals, q: &[f64; NUM_SLOTS], damped: bool, supports_only: bool) {
        let mut free = self.movable;
        // Which levels have a level (or the posture) below them that needs their projector.
        let below = [
            goals.supports.iter().any(|g| g.orientation),
            goals.com.is_some() && !supports_only,
            !goals.reach.is_empty() && !supports_only,
            goals.posture.is_some() && !supports_only,
        ];
        let last = |level: usize| !below[level..].iter().any(|b| *b);
        for _ in 0..N {
            {
                let w = &mut *self.work;
                w.dq = [0.0; N];
                for (i, row) in w.proj.iter_mut().enumerate() {
                    *row = [0.0; N];
                    row[i] = if free[i] { 1.0 } else { 0.0 };
                }
            }
            // 1. support positions, 2. support orientations, 3. the COM, 4. reaching — each its
            // own level, or in the fallback (`damped`) all one level.
            self.begin_level();
            for g in &goals.supports {
                let d = g.pose.translation.vector - self.poses[g.link].translation.vector;
                self.add_rows(Point::Link(g.link), d);
            }
            if !damped {
                self.solve_level(damped, last(0));
                self.begin_level();
            }
            for g in goals.supports.iter().filter(|g| g.orientation) {
                let d = (g.pose.rotation * self.poses[g.link].rotation.inverse()).scaled_axis();
                self.add_rows(Point::Angle(g.link), d);
            }
            if !damped {
                self.solve_level(damped, last(1));
                // 3. the COM
                self.begin_level();
            }
            if let Some(c) = goals.com.filter(|_| !supports_only) {
                let mut d = c.position.coords - self.com();
                if !c.height {
                    d.z = 0.0;
                }
                self.add_rows(Point::Com, d);
                if !c.height {
                    // The z row carries no task: zero it, so it takes no freedom.
                    let l = &mut self.work.level;
                    l.j[l.rows - 1] = [0.0; N];
                }
            }
            if !damped {
                self.solve_level(damped, last(2));
                // 4. reaching
                self.begin_level();
            }
            for g in goals.reach.iter().filter(|_| !supports_only) {
                let d = g.pose.translation.vector - self.poses[g.link].translation.vector;
                self.add_rows(Point::Link(g.link), d);
                if g.orientation {
                    let d = (g.pose.rotation * self.poses[g.link].rotation.inverse()).scaled_axis();
                    self.add_rows(Point::Angle(g.link), d);
                }
            }
            self.solve_level(damped, last(3));
            // 5. the posture, in what is left
            if let Some((p, gain)) = goals.posture.as_ref().filter(|_| !supports_only) {
                let w = &mut *self.work;
                let mut want = [0.0; N];
                for s in 0..NUM_SLOTS {
                    want[6 + s] = gain * (p[s] - q[s]);
                }
                for (i, row) in w.proj.iter().enumerate() {
                    w.dq[i] += row.iter().zip(&want).map(|(a, b)| a * b).sum::<f64>();
                }
            }
            // A joint the step would push past its limit is locked and the step made again.
            let mut locked = false;
            for s in 0..NUM_SLOTS {
                let (lo, hi) = self.limits[s];
                let next = q[s] + self.work.dq[6 + s];
                if free[6 + s] && (next < lo - 1e-12 || next > hi + 1e-12) {
                    free[6 + s] = false;
                    locked = true;
                }
            }
            if !locked {
                return;
            }
        }
    }

    fn begin_level(&mut self) {
        self.work.level.rows = 0;
    }

    /// Appends the three rows of `point`'s motion, with error `d` (clamped: a far goal is
    /// approached in steps short enough that the levels above stay met).
    fn add_rows(&mut self, point: Point, d: Vector3<f64>) {
        let most = match point {
            Point::Angle(_) => MAX_ANGLE_STEP,
            _ => MAX_POSITION_STEP,
        };
        let d = if d.norm() > most {
            d * (most / d.norm())
        } else {
            d
        };
        let robot = self.robot;
        let base_origin = self.poses[robot.root].translation.vector;
        let com = self.com();
        let total = self.sub_mass[robot.root];
        let l = &mut self.work.level;
        let r0 = l.rows;
        l.rows += 3;
        for k in 0..3 {
            l.j[r0 + k] = [0.0; N];
            l.e[r0 + k] = d[k];
        }
        let mut put = |col: usize, v: Vector3<f64>| {
            for k in 0..3 {
                l.j[r0 + k][col] += v[k];
            }
        };
        let (x, angular) = match point {
            Point::Link(link) => (self.poses[link].translation.vector, false),
            Point::Angle(_) => (Vector3::zeros(), true),
            Point::Com => (com, false),
        };
        // The pelvis: translation, then rotation about its origin (world frame).
        for k in 0..3 {
            let e = Vector3::ith(k, 1.0);
            if angular {
                put(3 + k, e);
            } else {
                put(k, e);
                put(3 + k, e.cross(&(x - base_origin)));
            }
        }
        let joint_column = |j: &crate::robot::Joint| {
            let frame = &self.poses[j.child];
            let axis = frame.rotation * j.axis.into_inner();
            let d = j.drive.expect("only driven joints are in a chain");
            (6 + d.slot, d.multiplier, axis, frame.translation.vector)
        };
        match point {
            Point::Link(link) | Point::Angle(link) => {
                for &k in &self.chain[link] {
                    let (col, m, axis, at) = joint_column(&robot.joints[k]);
                    put(col, m * if angular { axis } else { axis.cross(&(x - at)) });
                }
            }
            Point::Com => {
                // A joint moves its subtree's mass: ∂COM/∂θ = (m_sub / M) a × (c_sub − p).
                for j in &robot.joints {
                    if j.kind != JointKind::Revolute || j.drive.is_none() {
                        continue;
                    }
                    let (col, m, axis, at) = joint_column(j);
                    let (ms, moment) = (self.sub_mass[j.child], self.sub_moment[j.child]);
                    if ms > 0.0 {
                        put(col, m / total * axis.cross(&(moment - at * ms)));
                    }
                }
            }
        }
    }

    /// The step of the current level (SDLS, or damped least squares) added to `dq`, and its
    /// row space taken out of the projector.
    /// `last`: no lower level (nor posture) will use the projector.
    fn solve_level(&mut self, damped: bool, last: bool) {
        let w = &mut *self.work;
        let r = w.level.rows;
        if r == 0 {
            return;
        }
        let cols = &self.active[..self.n_active];
        // The residual after the higher levels' step, and J̄ = J P (P is zero outside `cols`).
        let mut e = [0.0; ROWS];
        for i in 0..r {
            let row = &w.level.j[i];
            e[i] = w.level.e[i] - cols.iter().map(|&c| row[c] * w.dq[c]).sum::<f64>();
            // Rows are sparse (a link moves with its ancestors only): skip the zeros.
            let out = &mut w.jbar[i];
            *out = [0.0; N];
            for &k in cols {
                let x = row[k];
                if x == 0.0 {
                    continue;
                }
                let pk = &w.proj[k];
                for &c in cols {
                    out[c] += x * pk[c];
                }
            }
        }
        for a in 0..r {
            for b in a..r {
                let g: f64 = cols.iter().map(|&c| w.jbar[a][c] * w.jbar[b][c]).sum();
                w.gram[a][b] = g;
                w.gram[b][a] = g;
            }
        }
        jacobi_eigen(&mut w.gram, r, &mut w.eigvec);
        let sigma_max = (0..r)
            .map(|i| w.gram[i][i].max(0.0).sqrt())
            .fold(0.0, f64::max);
        // Buss & Kim's Σ_l ‖J_lj‖ per column j: the norms of each triple's part of the column.
        let triples = r / 3;
        let mut col_norms = [0.0; N];
        for &c in cols {
            col_norms[c] = (0..triples)
                .map(|t| {
                    (0..3)
                        .map(|k| w.jbar[3 * t + k][c].powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .sum();
        }
        let mut step = [0.0; N];
        let mut kept = 0;
        for i in 0..r {
            let sigma = w.gram[i][i].max(0.0).sqrt();
            if sigma <= SIGMA_MIN.max(1e-12 * sigma_max) {
                continue;
            }
            let u: [f64; ROWS] = std::array::from_fn(|a| if a < r { w.eigvec[a][i] } else { 0.0 });
            // v_i = J̄ᵀ u_i / σ_i
            let mut v = [0.0; N];
            for &c in cols {
                v[c] = (0..r).map(|a| w.jbar[a][c] * u[a]).sum::<f64>() / sigma;
            }
            let alpha: f64 = (0..r).map(|a| u[a] * e[a]).sum();
            if damped {
                let k = sigma / (sigma * sigma + DAMPING * DAMPING) * alpha;
                for &c in cols {
                    step[c] += k * v[c];
                }
            } else {
                // N_i: how much of u_i each triple takes; M_i: how far v_i moves the triples.
                let n_i: f64 = (0..triples)
                    .map(|t| (0..3).map(|k| u[3 * t + k].powi(2)).sum::<f64>().sqrt())
                    .sum();
                let m_i = cols.iter().map(|&c| v[c].abs() * col_norms[c]).sum::<f64>() / sigma;
                let gamma = if m_i > 0.0 {
                    (n_i / m_i).min(1.0) * GAMMA_MAX
                } else {
                    GAMMA_MAX
                };
                let mut phi = [0.0; N];
                for &c in cols {
                    phi[c] = alpha / sigma * v[c];
                }
                clamp_max_abs(&mut phi, gamma);
                for &c in cols {
                    step[c] += phi[c];
                }
            }
            w.v[kept] = v;
            kept += 1;
        }
        clamp_max_abs(&mut step, GAMMA_MAX);
        for &c in cols {
            w.dq[c] += step[c];
        }
        // P ← P − Σ v vᵀ: the lower levels move only where this one does not.
        if !last {
            for v in &w.v[..kept] {
                for &a in cols {
                    if v[a] == 0.0 {
                        continue;
                    }
                    let pa = &mut w.proj[a];
                    for &b in cols {
                        pa[b] -= v[a] * v[b];
                    }
                }
            }
        }
    }

    /// Applies `work.dq`, keeping every joint inside its limits.
    fn apply(&self, q: &mut [f64; NUM_SLOTS], base: &mut Isometry3<f64>) {
        let dq = &self.work.dq;
        base.translation.vector += Vector3::new(dq[0], dq[1], dq[2]);
        base.rotation =
            UnitQuaternion::from_scaled_axis(Vector3::new(dq[3], dq[4], dq[5])) * base.rotation;
        for s in 0..NUM_SLOTS {
            if self.movable[6 + s] {
                q[s] = (q[s] + dq[6 + s]).clamp(self.limits[s].0, self.limits[s].1);
            }
        }
    }
}

/// Scales `w` so that no element is larger than `d` in magnitude.
fn clamp_max_abs(w: &mut [f64; N], d: f64) {
    let m = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if m > d {
        let k = d / m;
        w.iter_mut().for_each(|x| *x *= k);
    }
}

/// Eigen-decomposition of the symmetric top-left `r`×`r` block of `a` by cyclic Jacobi rotations:
/// afterwards `a`'s diagonal holds the eigenvalues and the columns of `v` the eigenvectors.
fn jacobi_eigen(a: &mut [[f64; ROWS]; ROWS], r: usize, v: &mut [[f64; ROWS]; ROWS]) {
    for (i, row) in v.iter_mut().enumerate() {
        *row = [0.0; ROWS];
        row[i] = 1.0;
    }
    let scale: f64 = (0..r).map(|i| a[i][i].abs()).sum::<f64>().max(1e-300);
    for _sweep in 0..60 {
        let off: f64 = (0..r)
            .flat_map(|p| (p + 1..r).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        // Off-diagonal mass 1e-12 of the diagonal's: far below the singular values IK keeps.
        if off <= (1e-24 * scale) * scale {
            return;
        }
        for p in 0..r {
            for q in p + 1..r {
                let apq = a[p][q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut().take(r) {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
                for k in 0..r {
                    let (pk, qk) = (a[p][k], a[q][k]);
                    a[p][k] = c * pk - s * qk;
                    a[q][k] = s * pk + c * qk;
                }
                for row in v.iter_mut().take(r) {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
            }
        }
    }
}

/// Reachable goal sets, made by forward kinematics from random joint vectors inside the limits
/// and random pelvis poses (±0.5 m, ±0.5 rad tilt, ±1 rad yaw): both feet as supports, the COM
/// (x, y), both palms reaching, all with orientation. Deterministic: one seed, one sequence (the
/// accuracy tests and `hubo bench ik` solve the same sets).
pub struct RandomGoals(u64);

impl RandomGoals {
    /// A sequence from `seed` (not 0).
    pub fn new(seed: u64) -> Self {
        Self(seed.max(1))
    }

    /// Uniform in [0, 1) (xorshift64: reproducible everywhere, which is all a test needs).
    pub fn unit(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The next set, with the joint vector and pelvis pose that made it. The robot must have
    /// `r_foot_pad`, `l_foot_pad`, `r_palm_pad` and `l_palm_pad` links.
    pub fn next(&mut self, solver: &mut Solver<'_>) -> (Goals, [f64; NUM_SLOTS], Isometry3<f64>) {
        let mut q = [0.0; NUM_SLOTS];
        for (s, v) in q.iter_mut().enumerate() {
            let (lo, hi) = solver.limits(s);
            *v = lo + (hi - lo) * self.unit();
        }
        let base = Isometry3::from_parts(
            nalgebra::Translation3::new(self.unit() - 0.5, self.unit() - 0.5, 0.5 + self.unit()),
            UnitQuaternion::from_euler_angles(
                self.unit() - 0.5,
                self.unit() - 0.5,
                2.0 * self.unit() - 1.0,
            ),
        );
        solver.update(&q, &base);
        let robot = solver.robot;
        let goal = |name: &str| {
            let link = robot
                .link(name)
                .unwrap_or_else(|| panic!("RandomGoals needs a link {name}"));
            LinkGoal {
                link,
                pose: solver.poses[link],
                orientation: true,
            }
        };
        let goals = Goals {
            supports: vec![goal("r_foot_pad"), goal("l_foot_pad")],
            com: Some(ComGoal {
                position: Point3::from(solver.com()),
                height: false,
            }),
            reach: vec![goal("r_palm_pad"), goal("l_palm_pad")],
            posture: None,
        };
        (goals, q, base)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both feet as supports, where they are when the robot stands at home.
    fn standing_feet(solver: &mut Solver<'_>, feet: &[usize; 2]) -> Vec<LinkGoal> {
        let home = Isometry3::translation(0.0, 0.0, crate::drchubo_urdf::HOME_PELVIS_HEIGHT);
        solver.update(&[0.0; NUM_SLOTS], &home);
        feet.iter()
            .map(|&l| LinkGoal {
                link: l,
                pose: solver.poses[l],
                orientation: true,
            })
            .collect()
    }

    #[test]
    fn jacobi_rebuilds_a_symmetric_matrix_from_its_eigenvectors() {
        let mut rng = RandomGoals::new(7);
        for r in [1, 3, 12, ROWS] {
            let mut a = [[0.0; ROWS]; ROWS];
            for p in 0..r {
                for q in p..r {
                    let x = rng.unit() - 0.5;
                    a[p][q] = x;
                    a[q][p] = x;
                }
            }
            let original = a;
            let mut v = [[0.0; ROWS]; ROWS];
            jacobi_eigen(&mut a, r, &mut v);
            for p in 0..r {
                for q in 0..r {
                    let back: f64 = (0..r).map(|i| v[p][i] * a[i][i] * v[q][i]).sum();
                    assert!(
                        (back - original[p][q]).abs() < 1e-9,
                        "r {r}: {back} vs {}",
                        original[p][q]
                    );
                }
            }
        }
    }

    /// The analytic rows of a link's origin, its orientation and the COM against central
    /// differences of forward kinematics, at a random pose with a tilted pelvis.
    #[test]
    fn analytic_jacobians_match_finite_differences() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let mut rng = RandomGoals::new(3);
        let mut q = [0.0; NUM_SLOTS];
        for (s, v) in q.iter_mut().enumerate() {
            let (lo, hi) = solver.limits(s);
            *v = lo + (hi - lo) * rng.unit();
        }
        let base = Isometry3::from_parts(
            nalgebra::Translation3::new(0.1, -0.2, 0.9),
            UnitQuaternion::from_euler_angles(0.2, -0.1, 0.3),
        );
        let hand = robot.link("l_palm_pad").unwrap();
        let h = 1e-6;
        let measure = |solver: &mut Solver<'_>, q: &[f64; NUM_SLOTS], b: &Isometry3<f64>| {
            solver.update(q, b);
            (solver.poses[hand], solver.com())
        };
        for (point, what) in [
            (Point::Link(hand), "position"),
            (Point::Angle(hand), "orientation"),
            (Point::Com, "COM"),
        ] {
            solver.update(&q, &base);
            solver.begin_level();
            solver.add_rows(point, Vector3::zeros());
            let rows = solver.work.level.j;
            let movable = solver.movable;
            for c in (0..N).filter(|c| movable[*c]) {
                let shifted = |sign: f64| {
                    let (mut q2, mut b2) = (q, base);
                    let d = sign * h;
                    match c {
                        0..3 => b2.translation.vector[c] += d,
                        3..6 => {
                            b2.rotation = UnitQuaternion::from_scaled_axis(Vector3::ith(c - 3, d))
                                * b2.rotation
                        }
                        _ => q2[c - 6] += d,
                    }
                    (q2, b2)
                };
                let (qa, ba) = shifted(1.0);
                let (qb, bb) = shifted(-1.0);
                let (pa, ca) = measure(&mut solver, &qa, &ba);
                let (pb, cb) = measure(&mut solver, &qb, &bb);
                let numeric = match point {
                    Point::Link(_) => (pa.translation.vector - pb.translation.vector) / (2.0 * h),
                    Point::Angle(_) => {
                        (pa.rotation * pb.rotation.inverse()).scaled_axis() / (2.0 * h)
                    }
                    Point::Com => (ca - cb) / (2.0 * h),
                };
                for k in 0..3 {
                    assert!(
                        (rows[k][c] - numeric[k]).abs() < 1e-6,
                        "{what}, column {c}, axis {k}: analytic {} vs numeric {}",
                        rows[k][c],
                        numeric[k]
                    );
                }
            }
        }
    }

    /// Four end-effector frames and the COM (x, y: the thesis's balance constraint), from random
    /// joint vectors inside the limits and a random pelvis pose; each solved from a start up to
    /// 0.5 rad from the joint vector that made it (and 5 cm, 0.1 rad off for the pelvis): at
    /// least 99 % reach 0.1 mm and 1 mrad. (From the standing pose instead, see `hubo bench ik`.)
    #[test]
    fn at_least_99_percent_of_1000_random_reachable_goal_sets_converge() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let mut rng = RandomGoals::new(11);
        let (mut converged, mut worst) = (0, 0.0f64);
        let mut iterations = Vec::new();
        let cases = 1000;
        for _ in 0..cases {
            let (goals, q, base) = rng.next(&mut solver);
            let mut start = q;
            for (s, v) in start.iter_mut().enumerate() {
                let (lo, hi) = solver.limits(s);
                *v = (*v + 0.5 * (2.0 * rng.unit() - 1.0)).clamp(lo, hi);
            }
            let off = |rng: &mut RandomGoals, k: f64| k * (2.0 * rng.unit() - 1.0);
            let start_base = Isometry3::from_parts(
                nalgebra::Translation3::from(
                    base.translation.vector
                        + Vector3::new(
                            off(&mut rng, 0.05),
                            off(&mut rng, 0.05),
                            off(&mut rng, 0.05),
                        ),
                ),
                UnitQuaternion::from_euler_angles(
                    off(&mut rng, 0.1),
                    off(&mut rng, 0.1),
                    off(&mut rng, 0.1),
                ) * base.rotation,
            );
            match solver.solve(&goals, &start, &start_base, Tolerances::default()) {
                Ok(s) => {
                    converged += 1;
                    iterations.push(s.iterations);
                }
                Err(WbikError::NotConverged { position_m, .. }) => worst = worst.max(position_m),
                Err(e) => panic!("{e}"),
            }
        }
        iterations.sort_unstable();
        eprintln!(
            "{converged} of {cases} converged; iterations p50 {} max {}; worst miss {worst:.4} m",
            iterations[iterations.len() / 2],
            iterations.last().unwrap()
        );
        assert!(
            converged * 100 >= cases * 99,
            "{converged} of {cases} converged"
        );
    }

    /// The same kind of goal sets, from the standing pose (all joints 0, pelvis at home), with
    /// restarts (60 of 40 iterations): at least 99 % of the first 300 converge (all 300 do, in
    /// 40 s; the few of 1000 that do not cost most of the time, 4 min for 1000). `hubo bench ik`
    /// solves all 1000 and times them.
    #[test]
    fn at_least_99_percent_of_300_random_goal_sets_converge_from_the_standing_pose() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let home = Isometry3::translation(0.0, 0.0, crate::drchubo_urdf::HOME_PELVIS_HEIGHT);
        let tol = Tolerances {
            max_iterations: 40,
            ..Tolerances::default()
        };
        let mut rng = RandomGoals::new(11);
        let cases = 300;
        let mut converged = 0;
        for _ in 0..cases {
            let (goals, ..) = rng.next(&mut solver);
            if solver
                .solve_with_restarts(&goals, &[0.0; NUM_SLOTS], &home, tol, 60)
                .is_ok()
            {
                converged += 1;
            }
        }
        eprintln!("{converged} of {cases} converged from the standing pose");
        assert!(
            converged * 100 >= cases * 99,
            "{converged} of {cases} converged"
        );
    }

    /// Priorities: a COM goal far outside reach leaves the feet exactly where they must be.
    #[test]
    fn an_unreachable_com_goal_gives_way_to_the_supports() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let home = Isometry3::translation(0.0, 0.0, crate::drchubo_urdf::HOME_PELVIS_HEIGHT);
        solver.update(&[0.0; NUM_SLOTS], &home);
        let feet = ["r_foot_pad", "l_foot_pad"].map(|l| robot.link(l).unwrap());
        let goals = Goals {
            supports: standing_feet(&mut solver, &feet),
            com: Some(ComGoal {
                position: Point3::new(1.5, 0.0, 0.0),
                height: false,
            }),
            ..Goals::default()
        };
        let Err(WbikError::NotConverged { .. }) =
            solver.solve(&goals, &[0.0; NUM_SLOTS], &home, Tolerances::default())
        else {
            panic!("a COM 1.5 m ahead of the feet was reached");
        };
        let s = *solver.best();
        solver.update(&s.q, &s.base);
        for (&l, g) in feet.iter().zip(&goals.supports) {
            let d = (solver.poses[l].translation.vector - g.pose.translation.vector).norm();
            let a = (solver.poses[l].rotation * g.pose.rotation.inverse()).angle();
            assert!(d < 1e-4 && a < 1e-3, "foot moved {d} m, {a} rad");
        }
        for s2 in 0..NUM_SLOTS {
            let (lo, hi) = solver.limits(s2);
            assert!((lo..=hi).contains(&s.q[s2]), "slot {s2} outside its limits");
        }
        // It leaned as far as it could.
        assert!(solver.com().x > 0.05, "COM x {}", solver.com().x);
    }

    /// The posture is drawn toward in what the supports leave free: the arms (free of every task)
    /// reach the posture, the feet stay where they are.
    #[test]
    fn the_posture_moves_only_what_the_tasks_leave_free() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let home = Isometry3::translation(0.0, 0.0, crate::drchubo_urdf::HOME_PELVIS_HEIGHT);
        solver.update(&[0.0; NUM_SLOTS], &home);
        let feet = ["r_foot_pad", "l_foot_pad"].map(|l| robot.link(l).unwrap());
        let mut posture = [0.0; NUM_SLOTS];
        let reb = hubo_ipc::slot_of("REB").unwrap();
        posture[reb] = -1.0;
        let goals = Goals {
            supports: standing_feet(&mut solver, &feet),
            posture: Some((posture, 0.5)),
            ..Goals::default()
        };
        let s = solver
            .solve(&goals, &[0.0; NUM_SLOTS], &home, Tolerances::default())
            .unwrap();
        assert!((s.q[reb] + 1.0).abs() < 1e-3, "REB {}", s.q[reb]);
        solver.update(&s.q, &s.base);
        for (&l, g) in feet.iter().zip(&goals.supports) {
            let d = (solver.poses[l].translation.vector - g.pose.translation.vector).norm();
            assert!(d < 1e-4, "a foot moved {d} m");
        }
    }

    #[test]
    fn bad_goals_are_refused_by_name() {
        let robot = Robot::drchubo();
        let mut solver = Solver::new(&robot);
        let g = LinkGoal {
            link: 10_000,
            pose: Isometry3::identity(),
            orientation: false,
        };
        let err = solver
            .solve(
                &Goals {
                    supports: vec![g],
                    ..Goals::default()
                },
                &[0.0; NUM_SLOTS],
                &Isometry3::identity(),
                Tolerances::default(),
            )
            .unwrap_err();
        assert!(err.to_string().contains("link 10000"), "{err}");
        let err = solver
            .solve(
                &Goals {
                    reach: vec![g; MAX_REACH + 1],
                    ..Goals::default()
                },
                &[0.0; NUM_SLOTS],
                &Isometry3::identity(),
                Tolerances::default(),
            )
            .unwrap_err();
        assert!(err.to_string().contains("at most 4"), "{err}");
    }
}
