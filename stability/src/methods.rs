//! Every method on one stance, timed: what the process publishes and `hubo stability check`
//! prints.

use hubo_ipc::wire::{MethodResult, stability_method as m};
use nalgebra::{Rotation3, Vector2, Vector3};

use crate::exact::{Caps, Exact};
#[cfg(feature = "hull")]
use crate::hull::{Hull, linear_points, minkowski_points};
use crate::stance::{Stance, Wrench};
use crate::zmp::{polygon_margin, support_polygon, zmp};

/// Which methods run, and their parameters (the process's config, `[methods]`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MethodSettings {
    /// Methods to run: any of "exact", "linear", "minkowski", "zmp" [["exact", "zmp"]].
    pub run: Vec<String>,
    /// Depth of the partial Minkowski sum [2].
    pub minkowski_depth: usize,
    /// Most points the partial Minkowski sum may enumerate [20000].
    pub minkowski_budget: usize,
    /// The push whose largest multiple the exact method reports as its margin: a wrench (N, N·m)
    /// applied to the robot, hip coordinates [[1, 0, 0, 0, 0, 0]: pushed forward, in N].
    pub push: [f64; 6],
}

impl Default for MethodSettings {
    fn default() -> Self {
        Self {
            run: vec!["exact".into(), "zmp".into()],
            minkowski_depth: 2,
            minkowski_budget: 20_000,
            push: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }
}

impl MethodSettings {
    /// Checks every value; the error names the key, the value and the limit.
    pub fn validate(&self) -> Result<(), (String, String, &'static str)> {
        for r in &self.run {
            if !m::NAMES.contains(&r.as_str()) {
                return Err((
                    "methods.run".into(),
                    format!("'{r}'"),
                    "must be one of exact, linear, minkowski, zmp",
                ));
            }
        }
        if !(1..=32).contains(&self.minkowski_depth) {
            return Err((
                "methods.minkowski_depth".into(),
                self.minkowski_depth.to_string(),
                "must be 1-32",
            ));
        }
        if !(1..=10_000_000).contains(&self.minkowski_budget) {
            return Err((
                "methods.minkowski_budget".into(),
                self.minkowski_budget.to_string(),
                "must be 1-10000000",
            ));
        }
        if !self.push.iter().all(|v| v.is_finite()) || self.push.iter().all(|v| *v == 0.0) {
            return Err((
                "methods.push".into(),
                format!("{:?}", self.push),
                "must be finite and not all zero",
            ));
        }
        Ok(())
    }

    fn runs(&self, name: &str) -> bool {
        self.run.iter().any(|r| r == name)
    }
}

/// The ZMP picture of a stance, when its contacts are coplanar and face against gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct ZmpView {
    /// ZMP, in a frame at the hip origin with z against gravity, m.
    pub zmp: Option<Vector2<f64>>,
    /// The support polygon in that frame, counter-clockwise.
    pub polygon: Vec<Vector2<f64>>,
    /// Signed distance of the ZMP to the polygon's edge, m (> 0 inside).
    pub margin: f64,
}

/// Every method's result on one stance.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// By [`m`] index.
    pub methods: [MethodResult; 4],
    /// The ZMP picture (only with "zmp" and coplanar horizontal contacts).
    pub zmp: Option<ZmpView>,
    /// Why a hull method could not run, if one could not.
    pub notes: Vec<String>,
}

/// Runs the methods, reusing their workspaces.
#[derive(Default)]
pub struct Methods {
    exact: Exact,
}

impl Methods {
    /// New workspaces.
    pub fn new() -> Self {
        Self::default()
    }

    /// Evaluates `stance` against `required` with every method `cfg` selects.
    pub fn run(&mut self, stance: &Stance, required: &Wrench, cfg: &MethodSettings) -> Report {
        let mut out = [MethodResult {
            margin: f64::NAN,
            scale: f64::NAN,
            ..MethodResult::default()
        }; 4];
        let mut notes = Vec::new();
        let mut zmp_view = None;
        let timed = |f: &mut dyn FnMut(&mut MethodResult)| {
            let mut r = MethodResult {
                ran: 1,
                margin: f64::NAN,
                scale: f64::NAN,
                ..MethodResult::default()
            };
            let t = thread_cpu_ns();
            f(&mut r);
            r.compute_ns = thread_cpu_ns() - t;
            r
        };
        if cfg.runs("exact") {
            let exact = &mut self.exact;
            out[m::EXACT] = timed(&mut |r| {
                // A push p on the robot: the contacts must also supply −p.
                let (s, margin) = exact.check_with_margin(
                    stance,
                    required,
                    Caps::PerBody,
                    &-Wrench::from_row_slice(&cfg.push),
                );
                r.stable = u32::from(s.stable);
                r.scale = s.scale.unwrap_or(f64::INFINITY);
                r.margin = margin.unwrap_or(0.0);
            });
        }
        for (name, k) in [("linear", m::LINEAR), ("minkowski", m::MINKOWSKI)] {
            if !cfg.runs(name) {
                continue;
            }
            let mut note = None;
            out[k] = timed(&mut |r| hull_method(k, stance, required, cfg, r, &mut note));
            notes.extend(note);
        }
        if cfg.runs("zmp") {
            out[m::ZMP] = timed(&mut |r| {
                zmp_view = zmp_of(stance, required);
                match &zmp_view {
                    Some(v) => {
                        r.margin = v.margin;
                        r.stable = u32::from(v.zmp.is_some() && v.margin > 0.0);
                    }
                    None => r.ran = 0, // not flat ground: ZMP does not apply
                }
            });
        }
        Report {
            methods: out,
            zmp: zmp_view,
            notes,
        }
    }
}

/// The thesis's linear (`k` = LINEAR) or partial-Minkowski hull method into `r`; `note` says
/// why it could not run, or that the sum stopped at its budget. Without qhull (the fuzz build,
/// feature `hull` off) it does not run, and says so.
fn hull_method(
    k: usize,
    stance: &Stance,
    required: &Wrench,
    cfg: &MethodSettings,
    r: &mut MethodResult,
    note: &mut Option<String>,
) {
    let name = if k == m::LINEAR {
        "linear"
    } else {
        "minkowski"
    };
    #[cfg(not(feature = "hull"))]
    {
        let _ = (stance, required, cfg);
        r.ran = 0;
        *note = Some(format!(
            "{name}: this build has no hull methods (feature 'hull')"
        ));
    }
    #[cfg(feature = "hull")]
    {
        let points = if k == m::LINEAR {
            linear_points(stance)
        } else {
            minkowski_points(stance, cfg.minkowski_depth, cfg.minkowski_budget).map(
                |(p, complete)| {
                    if !complete {
                        *note = Some(format!(
                            "minkowski: stopped at the budget of {} points (a subset: conservative)",
                            cfg.minkowski_budget
                        ));
                    }
                    p
                },
            )
        };
        match points.and_then(|p| Hull::new(&p)) {
            Ok(h) => {
                r.margin = h.margin(required);
                r.stable = u32::from(r.margin > 0.0);
            }
            Err(e) => {
                *note = Some(format!("{name}: {e}"));
                r.margin = f64::NAN;
            }
        }
    }
}

/// CPU time of this thread, ns: what a method costs. (The process runs at idle priority, so wall
/// time would also count the time others ran.)
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out-pointer; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The ZMP and support polygon when every contact faces against gravity on one plane (within
/// 2° and 5 mm); gravity's direction is that of `−required`'s force.
pub fn zmp_of(stance: &Stance, required: &Wrench) -> Option<ZmpView> {
    let f = Vector3::new(required[0], required[1], required[2]);
    if stance.contacts.is_empty() || f.norm() < 1e-9 {
        return None;
    }
    let up = f.normalize();
    // A frame at the hip origin with z up (against gravity).
    let r = Rotation3::rotation_between(&up, &Vector3::z())
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let flat = stance
        .contacts
        .iter()
        .all(|c| c.normal.dot(&up) > 2f64.to_radians().cos());
    let heights: Vec<f64> = stance.contacts.iter().map(|c| (r * c.position).z).collect();
    let (lo, hi) = heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), h| {
            (a.min(*h), b.max(*h))
        });
    if !flat || hi - lo > 0.005 {
        return None;
    }
    let rf = r * f;
    let rm = r * Vector3::new(required[3], required[4], required[5]);
    let w = Wrench::new(rf.x, rf.y, rf.z, rm.x, rm.y, rm.z);
    let polygon = support_polygon(
        &stance
            .contacts
            .iter()
            .map(|c| (r * c.position).xy())
            .collect::<Vec<_>>(),
    );
    let z = zmp(&w, (lo + hi) / 2.0);
    let margin = z.map_or(f64::NEG_INFINITY, |p| polygon_margin(&polygon, &p));
    Some(ZmpView {
        zmp: z,
        polygon,
        margin,
    })
}
