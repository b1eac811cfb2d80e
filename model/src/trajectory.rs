//! Joint trajectories: named joints and timed waypoints (positions, optional velocities), from
//! CSV, TOML or JSON; validated against joint limits before anything moves; interpolated
//! linearly, by cubic Hermite splines or by quintic polynomials. Pure: the files are text here,
//! and sampling allocates nothing (hubod samples inside its loop).
//!
//! CSV: a header `t,JOINT,...` (a column `JOINT:v` gives that joint's velocity), one row per
//! waypoint; `#` lines are comments. TOML / JSON:
//!
//! ```toml
//! interpolation = "cubic"         # linear, cubic (default) or quintic
//! joints = ["RSP", "REB"]
//! path_tolerance = 0.2            # rad, all joints; or a table { RSP = 0.1 }
//! goal_tolerance = 0.02
//! [[point]]
//! t = 1.0
//! positions = [-0.5, -0.8]
//! velocities = [0.0, 0.0]         # optional
//! ```

use hubo_ipc::slots::{JOINT_NAMES, NUM_SLOTS};

use crate::FileError;
use serde::Deserialize;

use crate::JointLimits;

/// How waypoints are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Straight lines (velocity jumps at waypoints).
    Linear,
    /// Cubic Hermite: positions and velocities continuous (velocities given, or estimated).
    Cubic,
    /// Quintic: positions, velocities and accelerations continuous (accelerations 0 at waypoints).
    Quintic,
}

/// A trajectory, ready to validate and run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Slots of the joints it moves, in column order.
    pub joints: Vec<usize>,
    /// Waypoint times, s from the start.
    pub times: Vec<f64>,
    /// Positions per waypoint, rad, in `joints` order.
    pub positions: Vec<Vec<f64>>,
    /// Velocities per waypoint, rad/s (given or estimated, see [`Trajectory::fill_velocities`]).
    pub velocities: Vec<Vec<f64>>,
    /// Whether the file gave the velocities.
    pub velocities_given: bool,
    /// How waypoints are joined.
    pub interpolation: Interpolation,
    /// Largest allowed |measured − desired| while it runs, per joint, rad.
    pub path_tolerance: Vec<f64>,
    /// Largest allowed |measured − last waypoint| at the end, per joint, rad.
    pub goal_tolerance: Vec<f64>,
    /// The file line of each waypoint (for errors found later).
    pub lines: Vec<usize>,
}

/// Default path tolerance, rad, when a file gives none.
pub const DEFAULT_PATH_TOLERANCE: f64 = 0.2;
/// Default goal tolerance, rad.
pub const DEFAULT_GOAL_TOLERANCE: f64 = 0.02;

fn joint_slot(name: &str) -> Result<usize, String> {
    hubo_ipc::joint_slot(name).map_err(|e| e.to_string())
}

impl Trajectory {
    /// Parses `text` by the file's extension (`.csv`, `.toml`, `.json`).
    pub fn parse(text: &str, file: &str) -> Result<Self, FileError> {
        let lower = file.to_ascii_lowercase();
        if lower.ends_with(".csv") {
            Self::parse_csv(text, file)
        } else if lower.ends_with(".json") {
            Self::parse_structured(text, file, true)
        } else if lower.ends_with(".toml") {
            Self::parse_structured(text, file, false)
        } else {
            Err(FileError {
                field: None,
                file: file.into(),
                line: 0,
                column: None,
                reason: "unknown format: name the file .csv, .toml or .json".into(),
            })
        }
    }

    /// CSV with a `t,JOINT,...` header.
    pub fn parse_csv(text: &str, file: &str) -> Result<Self, FileError> {
        let err = |line: usize, column: Option<usize>, reason: String| FileError {
            field: None,
            file: file.into(),
            line,
            column,
            reason,
        };
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l))
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let Some((hline, header)) = rows.next() else {
            return Err(err(
                0,
                None,
                "empty file: expected a header `t,JOINT,...`".into(),
            ));
        };
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        if cols.first() != Some(&"t") {
            return Err(err(
                hline,
                Some(1),
                format!(
                    "the first column must be `t` (time, s), not '{}'",
                    cols.first().unwrap_or(&"")
                ),
            ));
        }
        // Columns: positions of joints, and `JOINT:v` velocities.
        let mut joints: Vec<usize> = Vec::new();
        let mut kinds: Vec<(bool, usize)> = Vec::new(); // (is velocity, joint index)
        let column_of = |k: usize| cols[..k].iter().map(|c| c.len() + 1).sum::<usize>() + 1;
        for (k, c) in cols.iter().enumerate().skip(1) {
            let (name, velocity) = match c.strip_suffix(":v") {
                Some(n) => (n, true),
                None => (*c, false),
            };
            let slot = joint_slot(name).map_err(|r| err(hline, Some(column_of(k)), r))?;
            if velocity {
                let Some(j) = joints.iter().position(|s| *s == slot) else {
                    return Err(err(
                        hline,
                        Some(column_of(k)),
                        format!("velocity column '{c}' before the position column '{name}'"),
                    ));
                };
                if kinds.iter().any(|(v, i)| *v && *i == j) {
                    return Err(err(hline, Some(column_of(k)), format!("'{c}' twice")));
                }
                kinds.push((true, j));
            } else {
                if joints.contains(&slot) {
                    return Err(err(
                        hline,
                        Some(column_of(k)),
                        format!("joint '{name}' twice"),
                    ));
                }
                joints.push(slot);
                kinds.push((false, joints.len() - 1));
            }
        }
        if joints.is_empty() {
            return Err(err(hline, None, "no joint columns".into()));
        }
        let velocities_given = kinds.iter().any(|(v, _)| *v);
        if velocities_given && kinds.iter().filter(|(v, _)| *v).count() != joints.len() {
            return Err(err(
                hline,
                None,
                "give a velocity column for every joint, or for none".into(),
            ));
        }
        let mut t = Self::empty(joints, Interpolation::Cubic, velocities_given);
        for (line, row) in rows {
            let cells: Vec<&str> = row.split(',').collect();
            if cells.len() != cols.len() {
                return Err(err(
                    line,
                    None,
                    format!(
                        "{} values, the header has {} columns",
                        cells.len(),
                        cols.len()
                    ),
                ));
            }
            let mut p = vec![0.0; t.joints.len()];
            let mut v = vec![0.0; t.joints.len()];
            let mut time = 0.0;
            let mut col = 1;
            for (k, cell) in cells.iter().enumerate() {
                let x: f64 = cell.trim().parse().map_err(|_| {
                    err(
                        line,
                        Some(col),
                        format!("'{}' is not a number", cell.trim()),
                    )
                })?;
                if !x.is_finite() {
                    return Err(err(
                        line,
                        Some(col),
                        format!("{} is not finite", cell.trim()),
                    ));
                }
                match k {
                    0 => time = x,
                    _ => match kinds[k - 1] {
                        (false, j) => p[j] = x,
                        (true, j) => v[j] = x,
                    },
                }
                col += cell.len() + 1;
            }
            t.push(line, time, p, v);
        }
        t.finish(file)
    }

    /// TOML or JSON (see the module docs).
    pub fn parse_structured(text: &str, file: &str, json: bool) -> Result<Self, FileError> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Tolerance {
            All(f64),
            Each(std::collections::BTreeMap<String, f64>),
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Point {
            t: f64,
            positions: Vec<f64>,
            velocities: Option<Vec<f64>>,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            #[serde(default = "cubic")]
            interpolation: Interpolation,
            joints: Vec<String>,
            path_tolerance: Option<Tolerance>,
            goal_tolerance: Option<Tolerance>,
            point: Vec<Point>,
        }
        fn cubic() -> Interpolation {
            Interpolation::Cubic
        }
        let err = |line: usize, column: Option<usize>, reason: String| FileError {
            field: None,
            file: file.into(),
            line,
            column,
            reason,
        };
        let f: File = if json {
            serde_json::from_str(text)
                .map_err(|e| err(e.line(), Some(e.column()), e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| {
                let at = e.span().map_or(0, |s| s.start);
                let line = crate::line_of(text, at);
                let column = at - text[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
                err(line, Some(column), e.message().to_owned())
            })?
        };
        // The line of the n-th point (TOML `[[point]]` headers; JSON: unknown, 0).
        let point_line = |n: usize| {
            if json {
                0
            } else {
                text.lines()
                    .enumerate()
                    .filter(|(_, l)| l.trim() == "[[point]]")
                    .nth(n)
                    .map_or(0, |(i, _)| i + 1)
            }
        };
        let mut joints = Vec::new();
        for name in &f.joints {
            let s = joint_slot(name).map_err(|r| err(0, None, format!("joints: {r}")))?;
            if joints.contains(&s) {
                return Err(err(0, None, format!("joints: '{name}' twice")));
            }
            joints.push(s);
        }
        let given = f.point.iter().any(|p| p.velocities.is_some());
        let mut t = Self::empty(joints, f.interpolation, given);
        for (n, p) in f.point.iter().enumerate() {
            let line = point_line(n);
            if p.positions.len() != t.joints.len() {
                return Err(err(
                    line,
                    None,
                    format!(
                        "point {}: {} positions for {} joints",
                        n + 1,
                        p.positions.len(),
                        t.joints.len()
                    ),
                ));
            }
            let v = match (&p.velocities, given) {
                (Some(v), _) if v.len() == t.joints.len() => v.clone(),
                (Some(v), _) => {
                    return Err(err(
                        line,
                        None,
                        format!(
                            "point {}: {} velocities for {} joints",
                            n + 1,
                            v.len(),
                            t.joints.len()
                        ),
                    ));
                }
                (None, true) => {
                    return Err(err(
                        line,
                        None,
                        format!(
                            "point {}: velocities missing (give them for every point or none)",
                            n + 1
                        ),
                    ));
                }
                (None, false) => vec![0.0; t.joints.len()],
            };
            if !p.t.is_finite() || p.positions.iter().chain(&v).any(|x| !x.is_finite()) {
                return Err(err(
                    line,
                    None,
                    format!("point {}: values must be finite", n + 1),
                ));
            }
            t.push(line, p.t, p.positions.clone(), v);
        }
        for (tol, out, key) in [
            (&f.path_tolerance, &mut t.path_tolerance, "path_tolerance"),
            (&f.goal_tolerance, &mut t.goal_tolerance, "goal_tolerance"),
        ] {
            match tol {
                None => {}
                Some(Tolerance::All(x)) => out.iter_mut().for_each(|o| *o = *x),
                Some(Tolerance::Each(m)) => {
                    for (name, x) in m {
                        let s =
                            joint_slot(name).map_err(|r| err(0, None, format!("{key}: {r}")))?;
                        let Some(j) = t.joints.iter().position(|j| *j == s) else {
                            return Err(err(
                                0,
                                None,
                                format!("{key}: '{name}' is not one of the trajectory's joints"),
                            ));
                        };
                        out[j] = *x;
                    }
                }
            }
            if let Some(x) = out.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return Err(err(0, None, format!("{key} = {x}: must be > 0 rad")));
            }
        }
        t.finish(file)
    }

    fn empty(joints: Vec<usize>, interpolation: Interpolation, velocities_given: bool) -> Self {
        let n = joints.len();
        Self {
            joints,
            times: Vec::new(),
            positions: Vec::new(),
            velocities: Vec::new(),
            velocities_given,
            interpolation,
            path_tolerance: vec![DEFAULT_PATH_TOLERANCE; n],
            goal_tolerance: vec![DEFAULT_GOAL_TOLERANCE; n],
            lines: Vec::new(),
        }
    }

    fn push(&mut self, line: usize, t: f64, p: Vec<f64>, v: Vec<f64>) {
        self.lines.push(line);
        self.times.push(t);
        self.positions.push(p);
        self.velocities.push(v);
    }

    /// Checks the times and fills missing velocities.
    fn finish(mut self, file: &str) -> Result<Self, FileError> {
        if self.times.is_empty() {
            return Err(FileError {
                field: None,
                file: file.into(),
                line: 0,
                column: None,
                reason: "no waypoints".into(),
            });
        }
        for k in 0..self.times.len() {
            let t = self.times[k];
            let bad = if t < 0.0 {
                Some(format!("t = {t}: times start at 0 or later"))
            } else if k > 0 && t <= self.times[k - 1] {
                Some(format!(
                    "t = {t}: times must increase strictly (the previous point is at {})",
                    self.times[k - 1]
                ))
            } else {
                None
            };
            if let Some(reason) = bad {
                return Err(FileError {
                    field: None,
                    file: file.into(),
                    line: self.lines[k],
                    column: Some(1),
                    reason,
                });
            }
        }
        if !self.velocities_given {
            self.fill_velocities();
        }
        Ok(self)
    }

    /// Velocities where the file gave none: 0 at the ends and where the path turns, else the
    /// mean of the neighbouring slopes (no overshoot at a peak).
    pub fn fill_velocities(&mut self) {
        let n = self.times.len();
        for k in 0..n {
            for j in 0..self.joints.len() {
                self.velocities[k][j] = if k == 0 || k + 1 == n {
                    0.0
                } else {
                    let a = (self.positions[k][j] - self.positions[k - 1][j])
                        / (self.times[k] - self.times[k - 1]);
                    let b = (self.positions[k + 1][j] - self.positions[k][j])
                        / (self.times[k + 1] - self.times[k]);
                    if a * b <= 0.0 { 0.0 } else { (a + b) / 2.0 }
                };
            }
        }
    }

    /// The request that asks hubod to run it, its goal reachable up to `goal_time_s` after its
    /// end; an error if it has more waypoints than a request carries.
    pub fn to_request(
        &self,
        goal_time_s: f64,
    ) -> Result<Box<hubo_ipc::wire::TrajRequest>, FileError> {
        use hubo_ipc::wire::{MAX_TRAJ_POINTS, TrajRequest, traj_op};
        if self.times.len() > MAX_TRAJ_POINTS {
            return Err(FileError {
                file: String::new(),
                line: 0,
                column: None,
                field: None,
                reason: format!(
                    "{} waypoints: hubod takes at most {MAX_TRAJ_POINTS}",
                    self.times.len()
                ),
            });
        }
        let mut r = TrajRequest::boxed(traj_op::RUN);
        r.interpolation = match self.interpolation {
            Interpolation::Linear => 0,
            Interpolation::Cubic => 1,
            Interpolation::Quintic => 2,
        };
        r.points = self.times.len() as u32;
        r.joints = self.joints.len() as u32;
        for (j, s) in self.joints.iter().enumerate() {
            r.slots[j] = *s as u32;
            r.path_tolerance[j] = self.path_tolerance[j];
            r.goal_tolerance[j] = self.goal_tolerance[j];
        }
        for k in 0..self.times.len() {
            r.times[k] = self.times[k];
            r.positions[k][..self.joints.len()].copy_from_slice(&self.positions[k]);
            r.velocities[k][..self.joints.len()].copy_from_slice(&self.velocities[k]);
        }
        r.goal_time_tolerance = goal_time_s;
        Ok(r)
    }

    /// Duration, s.
    pub fn duration(&self) -> f64 {
        *self.times.last().expect("finish() requires a waypoint")
    }

    /// Checks every point against `limits` and the path from `start` (the current positions,
    /// reached by a segment from t = 0 to the first waypoint) against the velocity limits. The
    /// error names the waypoint's line, the joint, the value and the limit.
    pub fn validate(
        &self,
        limits: &[Option<JointLimits>; NUM_SLOTS],
        start: &[f64; NUM_SLOTS],
        file: &str,
    ) -> Result<(), FileError> {
        let err = |line: usize, reason: String| FileError {
            field: None,
            file: file.into(),
            line,
            column: None,
            reason,
        };
        for (j, slot) in self.joints.iter().enumerate() {
            let name = JOINT_NAMES[*slot];
            let Some(l) = limits[*slot] else {
                return Err(err(0, format!("joint {name} is not on this robot")));
            };
            for k in 0..self.times.len() {
                let (p, v) = (self.positions[k][j], self.velocities[k][j]);
                if !l.contains(p) {
                    return Err(err(
                        self.lines[k],
                        format!(
                            "{name} = {p} at t = {}: outside its limits [{}, {}] rad",
                            self.times[k], l.lower, l.upper
                        ),
                    ));
                }
                if v.abs() > l.velocity {
                    return Err(err(
                        self.lines[k],
                        format!(
                            "{name}:v = {v} at t = {}: over its velocity limit {} rad/s",
                            self.times[k], l.velocity
                        ),
                    ));
                }
            }
            // The interpolated path, segment by segment (the first from the current position).
            for k in 0..self.times.len() {
                let (t0, q0, v0) = if k == 0 {
                    (0.0, start[*slot], 0.0)
                } else {
                    (
                        self.times[k - 1],
                        self.positions[k - 1][j],
                        self.velocities[k - 1][j],
                    )
                };
                let (t1, q1, v1) = (self.times[k], self.positions[k][j], self.velocities[k][j]);
                if t1 <= t0 {
                    if (q1 - q0).abs() > 1e-9 {
                        return Err(err(
                            self.lines[k],
                            format!(
                                "{name}: the first point is at t = 0 but {:.4} rad from the current position {q0:.4}; give it time",
                                q1 - q0
                            ),
                        ));
                    }
                    continue;
                }
                let (peak, lowest, highest) = self.segment_extremes(t1 - t0, q0, v0, q1, v1);
                let between = || {
                    if k == 0 {
                        "from the current position to the first point".to_owned()
                    } else {
                        format!("between t = {t0} and t = {t1}")
                    }
                };
                // Cubic and quintic segments can overshoot their end points (through velocities).
                if lowest < l.lower - 1e-9 || highest > l.upper + 1e-9 {
                    let x = if lowest < l.lower - 1e-9 {
                        lowest
                    } else {
                        highest
                    };
                    return Err(err(
                        self.lines[k],
                        format!(
                            "{name} reaches {x:.4} rad {}: outside its limits [{}, {}] rad (the interpolation overshoots; lower the velocities)",
                            between(),
                            l.lower,
                            l.upper
                        ),
                    ));
                }
                if peak > l.velocity * (1.0 + 1e-9) {
                    return Err(err(
                        self.lines[k],
                        format!(
                            "{name} moves at {peak:.3} rad/s {}: over its velocity limit {} rad/s (too fast)",
                            between(),
                            l.velocity
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The highest speed and the lowest and highest position on one segment, for this
    /// interpolation.
    fn segment_extremes(&self, h: f64, q0: f64, v0: f64, q1: f64, v1: f64) -> (f64, f64, f64) {
        match self.interpolation {
            Interpolation::Linear => (((q1 - q0) / h).abs(), q0.min(q1), q0.max(q1)),
            _ => {
                // Sampled finely: exact enough for a limit check (low-order polynomials).
                (0..=64).fold((0.0, q0.min(q1), q0.max(q1)), |(peak, lo, hi), i| {
                    let (q, v) =
                        segment(self.interpolation, h, q0, v0, q1, v1, h * i as f64 / 64.0);
                    (f64::max(peak, v.abs()), lo.min(q), hi.max(q))
                })
            }
        }
    }

    /// Desired positions and velocities at time `t` (clamped to the trajectory's span), starting
    /// from `start` at t = 0, written into `q` and `qd` in `joints` order. `cursor` remembers the
    /// segment between calls (so each call is O(1) for increasing times). No allocation.
    pub fn sample(&self, t: f64, start: &[f64], cursor: &mut usize, q: &mut [f64], qd: &mut [f64]) {
        let n = self.times.len();
        let t = t.clamp(0.0, self.duration());
        while *cursor < n && self.times[*cursor] < t {
            *cursor += 1;
        }
        while *cursor > 0 && self.times[*cursor - 1] >= t {
            *cursor -= 1;
        }
        let k = (*cursor).min(n - 1);
        for j in 0..self.joints.len() {
            let (t0, q0, v0) = if k == 0 {
                (0.0, start[j], 0.0)
            } else {
                (
                    self.times[k - 1],
                    self.positions[k - 1][j],
                    self.velocities[k - 1][j],
                )
            };
            let (t1, q1, v1) = (self.times[k], self.positions[k][j], self.velocities[k][j]);
            let h = t1 - t0;
            if h <= 0.0 {
                (q[j], qd[j]) = (q1, v1);
            } else {
                let (v0, v1) = if self.interpolation == Interpolation::Linear {
                    (0.0, 0.0)
                } else {
                    (v0, v1)
                };
                (q[j], qd[j]) = segment(
                    self.interpolation,
                    h,
                    q0,
                    v0,
                    q1,
                    v1,
                    (t - t0).clamp(0.0, h),
                );
            }
        }
    }
}

/// Position and velocity at `s` into a segment of length `h` from (q0, v0) to (q1, v1).
fn segment(
    interp: Interpolation,
    h: f64,
    q0: f64,
    v0: f64,
    q1: f64,
    v1: f64,
    s: f64,
) -> (f64, f64) {
    let u = s / h;
    match interp {
        Interpolation::Linear => (q0 + (q1 - q0) * u, (q1 - q0) / h),
        Interpolation::Cubic => {
            // Hermite basis.
            let (u2, u3) = (u * u, u * u * u);
            let q = (2.0 * u3 - 3.0 * u2 + 1.0) * q0
                + (u3 - 2.0 * u2 + u) * h * v0
                + (-2.0 * u3 + 3.0 * u2) * q1
                + (u3 - u2) * h * v1;
            let d = ((6.0 * u2 - 6.0 * u) * q0
                + (3.0 * u2 - 4.0 * u + 1.0) * h * v0
                + (-6.0 * u2 + 6.0 * u) * q1
                + (3.0 * u2 - 2.0 * u) * h * v1)
                / h;
            (q, d)
        }
        Interpolation::Quintic => {
            // Zero accelerations at both ends.
            let (u2, u3, u4, u5) = (u * u, u * u * u, u.powi(4), u.powi(5));
            let (h0, h1, h2, h3) = (
                1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
                u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
                10.0 * u3 - 15.0 * u4 + 6.0 * u5,
                -4.0 * u3 + 7.0 * u4 - 3.0 * u5,
            );
            let (d0, d1, d2, d3) = (
                -30.0 * u2 + 60.0 * u3 - 30.0 * u4,
                1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4,
                30.0 * u2 - 60.0 * u3 + 30.0 * u4,
                -12.0 * u2 + 28.0 * u3 - 15.0 * u4,
            );
            (
                h0 * q0 + h1 * h * v0 + h2 * q1 + h3 * h * v1,
                (d0 * q0 + d1 * h * v0 + d2 * q1 + d3 * h * v1) / h,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointTable;

    const CSV: &str =
        "# arms forward and back\nt,RSP,REB\n1.0,-0.5,-0.8\n2.0,-0.2,-0.4\n3.0,0.0,0.0\n";

    fn limits() -> [Option<JointLimits>; NUM_SLOTS] {
        *JointTable::drchubo().slots()
    }

    #[test]
    fn csv_loads_and_every_interpolation_passes_its_waypoints() {
        for interp in [
            Interpolation::Linear,
            Interpolation::Cubic,
            Interpolation::Quintic,
        ] {
            let mut t = Trajectory::parse(CSV, "a.csv").unwrap();
            t.interpolation = interp;
            t.validate(&limits(), &[0.0; NUM_SLOTS], "a.csv").unwrap();
            let (mut q, mut qd, mut cursor) = ([0.0; 2], [0.0; 2], 0);
            for (k, time) in t.times.clone().iter().enumerate() {
                t.sample(*time, &[0.0, 0.0], &mut cursor, &mut q, &mut qd);
                assert!(
                    (q[0] - t.positions[k][0]).abs() < 1e-12
                        && (q[1] - t.positions[k][1]).abs() < 1e-12,
                    "{interp:?} at {time}: {q:?}"
                );
            }
            // Continuous in between, and it starts from the current position.
            t.sample(0.0, &[0.0, 0.0], &mut cursor, &mut q, &mut qd);
            assert_eq!(q, [0.0, 0.0]);
            t.sample(10.0, &[0.0, 0.0], &mut cursor, &mut q, &mut qd);
            assert_eq!(q, [0.0, 0.0]);
        }
    }

    #[test]
    fn cubic_velocities_are_continuous_and_zero_at_the_ends() {
        let t = Trajectory::parse(CSV, "a.csv").unwrap();
        let (mut q, mut qd, mut c) = ([0.0; 2], [0.0; 2], 0);
        let (mut qa, mut qda) = ([0.0; 2], [0.0; 2]);
        for k in 0..t.times.len() {
            let time = t.times[k];
            t.sample(time - 1e-7, &[0.0, 0.0], &mut c, &mut q, &mut qd);
            t.sample(time + 1e-7, &[0.0, 0.0], &mut c, &mut qa, &mut qda);
            assert!(
                (qd[0] - qda[0]).abs() < 1e-4,
                "velocity jumps at {time}: {qd:?} → {qda:?}"
            );
        }
        t.sample(3.0, &[0.0, 0.0], &mut c, &mut q, &mut qd);
        assert_eq!(qd, [0.0, 0.0]);
    }

    #[test]
    fn toml_and_json_load_with_tolerances() {
        let toml = "interpolation = \"quintic\"\njoints = [\"RSP\", \"REB\"]\npath_tolerance = { REB = 0.1 }\ngoal_tolerance = 0.01\n\n[[point]]\nt = 1.0\npositions = [-0.5, -0.8]\n";
        let t = Trajectory::parse(toml, "a.toml").unwrap();
        assert_eq!(
            (
                t.interpolation,
                t.path_tolerance.clone(),
                t.goal_tolerance.clone()
            ),
            (
                Interpolation::Quintic,
                vec![DEFAULT_PATH_TOLERANCE, 0.1],
                vec![0.01, 0.01]
            )
        );
        let json = r#"{"joints": ["RSP"], "point": [{"t": 1.0, "positions": [-0.5], "velocities": [0.0]}]}"#;
        let t = Trajectory::parse(json, "a.json").unwrap();
        assert!(t.velocities_given && t.interpolation == Interpolation::Cubic);
    }

    #[test]
    fn a_cubic_path_that_overshoots_a_limit_between_points_is_refused() {
        // REB ≤ 0.35 rad: leaving 0.3 at +1 rad/s carries the cubic to ≈ 0.53 before it turns.
        let mut t = Trajectory::parse("t,REB,REB:v\n1.0,0.3,1.0\n3.0,0.0,0.0\n", "o.csv").unwrap();
        t.interpolation = Interpolation::Cubic;
        let e = t
            .validate(&limits(), &[0.0; NUM_SLOTS], "o.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("o.csv:3: REB reaches 0.53")
                && e.contains("between t = 1 and t = 3: outside its limits [-2.66, 0.35] rad"),
            "{e}"
        );
        // Linear interpolation of the same points stays between them.
        t.interpolation = Interpolation::Linear;
        t.validate(&limits(), &[0.0; NUM_SLOTS], "o.csv").unwrap();
    }

    fn refused(text: &str, file: &str, start: f64) -> String {
        match Trajectory::parse(text, file) {
            Err(e) => e.to_string(),
            Ok(t) => t
                .validate(&limits(), &[start; NUM_SLOTS], file)
                .map(|_| String::new())
                .unwrap_or_else(|e| e.to_string()),
        }
    }

    #[test]
    fn invalid_files_are_refused_with_line_column_and_reason() {
        assert_eq!(
            refused("t,RSP\n1.0,0.1\n0.5,0.2\n", "b.csv", 0.0),
            "b.csv:3:1: t = 0.5: times must increase strictly (the previous point is at 1)"
        );
        assert_eq!(
            refused("t,RSX\n1,0\n", "b.csv", 0.0),
            "b.csv:1:3: 'RSX' is not a joint name (did you mean RSP, RSR, RSY?)"
        );
        assert_eq!(
            refused("t,RSP\n1,NaN\n", "b.csv", 0.0),
            "b.csv:2:3: NaN is not finite"
        );
        assert_eq!(
            refused("t,RSP\n1,abc\n", "b.csv", 0.0),
            "b.csv:2:3: 'abc' is not a number"
        );
        assert!(
            refused("t,RSP\n1,9.0\n", "b.csv", 0.0)
                .starts_with("b.csv:2: RSP = 9 at t = 1: outside its limits")
        );
        assert!(
            refused("t,RSP\n0.1,-2.0\n", "b.csv", 0.0)
                .contains("from the current position to the first point: over its velocity limit"),
            "{}",
            refused("t,RSP\n0.1,-2.0\n", "b.csv", 0.0)
        );
        assert!(refused("t,RSP\n0,-1.0\n", "b.csv", 0.0).contains("give it time"));
        assert!(
            refused("t,RSP\n1,-0.2\n1.1,-1.5\n", "b.csv", 0.0)
                .contains("between t = 1 and t = 1.1: over its velocity limit")
        );
        assert!(
            refused("t,RSP\n1,0\n", "b.txt", 0.0).contains("name the file .csv, .toml or .json")
        );
        assert!(
            refused(
                "joints = [\"RSP\"]\nbogus = 1\n[[point]]\nt = 1\npositions = [0]\n",
                "b.toml",
                0.0
            )
            .starts_with("b.toml:2:1: unknown field `bogus`"),
            "{}",
            refused(
                "joints = [\"RSP\"]\nbogus = 1\n[[point]]\nt = 1\npositions = [0]\n",
                "b.toml",
                0.0
            )
        );
        assert!(
            refused(
                "joints = [\"RSP\"]\n[[point]]\nt = 1\npositions = [0, 1]\n",
                "b.toml",
                0.0
            )
            .starts_with("b.toml:2: point 1: 2 positions for 1 joints")
        );
        assert!(
            refused("{\"joints\": [\"RSP\"], \"point\": [}", "b.json", 0.0)
                .starts_with("b.json:1:")
        );
    }
}
