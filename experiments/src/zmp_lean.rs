//! `zmp-lean`: thesis §6.4, Fig. 6.5 and Table 6.2. The robot leans forward at the hips and
//! ankles with the torso upright (hip pitch +a, ankle pitch −a: on our model, whose joints follow
//! Hubo-ACH's signs, Table 6.2's −9.1°/+9.1° lean the body back over the heels, so we take the
//! text's "lean forward" and mirror the signs), then swings both arms forward (shoulder pitch −θ)
//! until it falls forward.
//!
//! For each lean a, every method's predicted limit θ* comes from the planned pose alone, before
//! any simulation: the stance the stability process would build from that state (both soles on
//! the floor, their corners as contacts, gravity from the pelvis's tilt), judged by the exact LP,
//! the linear hull, the partial Minkowski sum of depth 2 (the full sum for two feet) and the ZMP.
//! Then a bisection on separate simulated runs finds the arm angle at which the robot falls: each
//! run settles 1 s in the lean with the arms down, swings the arms at 0.1 rad/s to θ and holds
//! 3 s; it fell if a sole turned off the floor by more than 0.5° at any time. A run swings
//! through every smaller angle, so "fell by θ" only grows with θ and the bisection is sound.

use hubo_ipc::slot_of;
use hubo_ipc::wire::{NUM_SLOTS, StateFrame, backend_kind, stability_method as m};
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use hubo_stability::methods::{MethodSettings, Methods};
use hubo_stability::robot::{RobotStance, StanceSettings};
use hubo_stability::{Caps, Exact};
use nalgebra::UnitQuaternion;
use serde_json::json;

use crate::lockstep::{Sim, standing_base, start_at};
use crate::plot::{Plot, Series};
use crate::{Case, Options, Outcome, Progress, Verdict, parallel};

/// The thesis's lean (Table 6.2), deg, and what it reports for it (§6.4), rad.
const THESIS_LEAN_DEG: f64 = 9.1;
const THESIS_PREDICTED: f64 = 0.546;
const THESIS_FELL: f64 = 0.560;

/// The leans of the full run, deg ("varying torso offsets", Fig. 6.5).
const LEANS_DEG: [f64; 5] = [6.0, 7.0, 8.0, THESIS_LEAN_DEG, 10.0];

/// The arm angles searched, rad: arms down to horizontal and a little past.
const ARM_MAX: f64 = 1.6;

/// Simulated runs per lean: the first at [`ARM_MAX`], then a bisection to 1.6/2^7 = 0.0125 rad.
const RUNS: usize = 8;

/// The methods compared on the planned pose, by their names in the tables.
const METHODS: [&str; 4] = ["exact", "linear hull", "minkowski depth 2", "zmp"];

/// The exact method on the simulated state during each run, as the stability process runs it:
/// with the soles' corners where an FT sensor says the foot is loaded (what the real robot has),
/// and with the simulator's own contact points.
const ONLINE: [&str; 2] = [
    "exact, online (FT soles)",
    "exact, online (sim contact points)",
];

fn slots(names: [&str; 2]) -> [usize; 2] {
    names.map(|n| slot_of(n).expect("Hubo-ACH joint names"))
}

/// Joint angles of lean `a` (rad) with the arms at `theta` (rad, forward).
fn pose(a: f64, theta: f64) -> [f64; NUM_SLOTS] {
    let mut q = [0.0; NUM_SLOTS];
    for s in slots(["RHP", "LHP"]) {
        q[s] = a;
    }
    for s in slots(["RAP", "LAP"]) {
        q[s] = -a;
    }
    for s in slots(["RSP", "LSP"]) {
        q[s] = -theta;
    }
    q
}

/// The state the stability process would see for `q` standing on both soles: joint angles, both
/// feet loaded, the pelvis tilted as the soles' levelling requires.
fn planned_state(robot: &Robot, q: &[f64; NUM_SLOTS]) -> StateFrame {
    let mut f = StateFrame::zeroed();
    f.backend = backend_kind::SIM;
    for s in 0..NUM_SLOTS {
        f.joints[s].position = q[s];
    }
    let weight = robot.total_mass() * hubo_stability::G / 2.0;
    for k in 2..4 {
        f.ft[k].available = 1;
        f.ft[k].force = [0.0, 0.0, weight];
    }
    let [_, _, _, r, p, y] = standing_base(robot, q);
    let o = UnitQuaternion::from_euler_angles(r, p, y);
    f.base.available = 1;
    f.base.orientation = [o.i, o.j, o.k, o.w];
    f
}

/// Each method's verdict on the planned pose (lean `a`, arms `theta`).
struct Predictor {
    robot: Robot,
    stance: RobotStance,
    settings: StanceSettings,
    methods: Methods,
    run: MethodSettings,
}

impl Predictor {
    fn new() -> Result<Self, String> {
        let robot = Robot::drchubo();
        Ok(Self {
            stance: RobotStance::new(robot.clone())?,
            robot,
            settings: StanceSettings {
                gravity: "base".into(),
                ..StanceSettings::default()
            },
            methods: Methods::new(),
            run: MethodSettings {
                run: ["exact", "linear", "minkowski", "zmp"]
                    .map(String::from)
                    .to_vec(),
                minkowski_depth: 2,
                ..MethodSettings::default()
            },
        })
    }

    fn verdicts(&mut self, a: f64, theta: f64) -> [Verdict; 4] {
        let e = self
            .stance
            .evaluate(&planned_state(&self.robot, &pose(a, theta)), &self.settings);
        let r = self.methods.run(&e.stance, &e.required, &self.run);
        [m::EXACT, m::LINEAR, m::MINKOWSKI, m::ZMP].map(|k| {
            let res = &r.methods[k];
            if res.ran == 0 || (k != m::EXACT && res.margin.is_nan()) {
                Verdict::NotApplicable
            } else {
                Verdict::from(res.stable != 0)
            }
        })
    }

    /// Per method, the largest arm angle up to which it predicts stable (the first change of
    /// verdict, scanned in 0.05 rad steps then bisected to 0.1 mrad; up to [`ARM_MAX`] the arms
    /// only carry the COM further forward); `None` if stable to [`ARM_MAX`]; NaN if it never
    /// said stable.
    fn limits(&mut self, a: f64) -> [Option<f64>; 4] {
        let mut out = [None; 4];
        for (k, slot) in out.iter_mut().enumerate() {
            let stable = |p: &mut Self, t: f64| p.verdicts(a, t)[k] == Verdict::Stable;
            if !stable(self, 0.0) {
                *slot = Some(f64::NAN);
                continue;
            }
            let steps = (ARM_MAX / 0.05).round() as usize;
            let mut before = 0.0;
            for i in 1..=steps {
                let t = ARM_MAX * i as f64 / steps as f64;
                if !stable(self, t) {
                    let (mut lo, mut hi) = (before, t);
                    while hi - lo > 1e-4 {
                        let mid = 0.5 * (lo + hi);
                        if stable(self, mid) {
                            lo = mid
                        } else {
                            hi = mid
                        }
                    }
                    *slot = Some(0.5 * (lo + hi));
                    break;
                }
                before = t;
            }
        }
        out
    }
}

/// What one simulated run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Run {
    Stood,
    Fell,
    /// It tipped while settling in the lean, before the arms moved: no result.
    NotSettled,
}

/// The online estimate: the exact method on each simulated state, as the stability process
/// would run it beside hubod (the simulator's own contact points, gravity from the base pose).
struct Online {
    stance: RobotStance,
    settings: StanceSettings,
    exact: Exact,
}

impl Online {
    fn new(robot: &Robot) -> Result<Self, String> {
        Ok(Self {
            stance: RobotStance::new(robot.clone())?,
            settings: StanceSettings {
                gravity: "base".into(),
                ..StanceSettings::default()
            },
            exact: Exact::new(),
        })
    }

    /// Per [`ONLINE`] variant, whether the simulated state is stable.
    fn stable(&mut self, sim: &Sim) -> [bool; 2] {
        let with_points = sim.state();
        let mut ft_only = with_points;
        for c in &mut ft_only.contacts {
            c.available = 0;
        }
        [ft_only, with_points].map(|state| {
            let e = self.stance.evaluate(&state, &self.settings);
            self.exact
                .check(&e.stance, &e.required, Caps::PerBody)
                .stable
        })
    }
}

/// One simulated run: the outcome, and per [`ONLINE`] variant the arm reference at which it
/// first said unstable (at or before the tipping onset), if it did.
fn simulate(
    robot: &Robot,
    table: &JointTable,
    a: f64,
    theta: f64,
) -> Result<(Run, [Option<f64>; 2]), String> {
    let q = pose(a, 0.0);
    let scene = start_at(Scene::default(), table, &q, standing_base(robot, &q));
    let mut sim =
        Sim::new(robot, table, &scene, SimConfig::default()).map_err(|e| e.to_string())?;
    let mut online = Online::new(robot)?;
    for _ in 0..100 {
        sim.step();
        if sim.tipping() {
            return Ok((Run::NotSettled, [None; 2]));
        }
    }
    let arms = slots(["RSP", "LSP"]);
    let mut flagged = [None; 2];
    let mut hold = 0;
    while hold < 300 {
        if sim.slew(&arms, -theta, 0.1) {
            hold += 1;
        }
        sim.step();
        for (f, stable) in flagged.iter_mut().zip(online.stable(&sim)) {
            if f.is_none() && !stable {
                *f = Some(-sim.reference(arms[0]));
            }
        }
        if sim.tipping() {
            return Ok((Run::Fell, flagged));
        }
    }
    Ok((Run::Stood, flagged))
}

/// One lean's result.
struct Lean {
    deg: f64,
    /// Per method (METHODS order), its predicted limit.
    predicted: [Option<f64>; 4],
    /// Every simulated run: arm angle, outcome, and where the online estimate said unstable.
    runs: Vec<(f64, Run, [Option<f64>; 2])>,
    /// The simulated fall: the largest angle it stood at and the smallest it fell at; `None` for
    /// the latter when it stood at [`ARM_MAX`].
    bracket: Option<(f64, Option<f64>)>,
    /// Per run, each method's verdict (METHODS, then ONLINE).
    verdicts: Vec<[Verdict; 6]>,
}

impl Lean {
    /// Where online variant `k` said unstable in the run that fell at the smallest angle.
    fn online_flag(&self, k: usize) -> Option<f64> {
        let hi = self.bracket?.1?;
        self.runs.iter().find(|r| r.0 == hi).and_then(|r| r.2[k])
    }
}

fn lean(deg: f64, progress: &dyn Progress) -> Result<Lean, String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let a = deg.to_radians();
    let mut predictor = Predictor::new()?;
    let predicted = predictor.limits(a);
    let mut runs = Vec::new();
    let (mut lo, mut hi) = (0.0, ARM_MAX);
    let mut bracket = None;
    for k in 0..RUNS {
        let theta = if k == 0 { ARM_MAX } else { 0.5 * (lo + hi) };
        let (r, flagged) = simulate(&robot, &table, a, theta)?;
        progress.done();
        runs.push((theta, r, flagged));
        match r {
            Run::NotSettled => break,
            Run::Stood if k == 0 => {
                bracket = Some((ARM_MAX, None));
                break;
            }
            Run::Stood => lo = theta,
            Run::Fell => hi = theta,
        }
        bracket = Some((lo, Some(hi)));
    }
    // Runs left unplanned by an early stop still count as finished for the bar.
    for _ in runs.len()..RUNS {
        progress.done();
    }
    if runs.iter().any(|r| r.1 == Run::NotSettled) {
        bracket = None;
    }
    let verdicts = runs
        .iter()
        .map(|(t, _, flagged)| {
            let [e, l, k, z] = predictor.verdicts(a, *t);
            [
                e,
                l,
                k,
                z,
                Verdict::from(flagged[0].is_none()),
                Verdict::from(flagged[1].is_none()),
            ]
        })
        .collect();
    Ok(Lean {
        deg,
        predicted,
        runs,
        bracket,
        verdicts,
    })
}

fn fmt_limit(v: Option<f64>) -> String {
    match v {
        None => format!("stable to {ARM_MAX}"),
        Some(x) if x.is_nan() => "never stable".into(),
        Some(x) => format!("{x:.3}"),
    }
}

/// Runs the experiment. `quick`: the thesis's lean only.
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let leans: Vec<f64> = if opts.quick {
        vec![THESIS_LEAN_DEG]
    } else {
        LEANS_DEG.to_vec()
    };
    progress.add((leans.len() * RUNS) as u64);
    let results = parallel(opts.jobs, &leans, |&d| lean(d, progress))?;

    let names: Vec<&'static str> = METHODS.iter().chain(&ONLINE).copied().collect();
    let mut md = format!(
        "| lean (deg) | simulated fall (rad) | {} | {} | margin of the exact method: planned / online (FT soles) | false positives (runs) |\n|---|---|---|---|---|---|---|---|---|---|\n",
        METHODS.map(|m| format!("{m} θ* (rad)")).join(" | "),
        ONLINE
            .map(|m| format!("{m}: unstable at (rad)"))
            .join(" | ")
    );
    let mut csv = String::from(
        "lean_deg,stood_at_rad,fell_at_rad,exact_rad,linear_rad,minkowski2_rad,zmp_rad,online_ft_soles_rad,online_sim_points_rad\n",
    );
    let mut rows = Vec::new();
    let mut cases = Vec::new();
    for l in &results {
        let fall = match l.bracket {
            None => "not settled (fell in the lean before the arms moved)".to_string(),
            Some((lo, None)) => format!("stood at {lo}"),
            Some((lo, Some(hi))) => format!("{:.3} ± {:.3}", 0.5 * (lo + hi), 0.5 * (hi - lo)),
        };
        let fell_at = l.bracket.and_then(|b| b.1.map(|hi| 0.5 * (b.0 + hi)));
        let pct = |p: Option<f64>| match (p, fell_at) {
            (Some(p), Some(f)) if p.is_finite() => format!("{:+.1} %", 100.0 * (f - p) / f),
            _ => "–".into(),
        };
        let margin = format!("{} / {}", pct(l.predicted[0]), pct(l.online_flag(0)));
        // A false positive: a run that fell although the method called it stable.
        let fps: Vec<String> = names
            .iter()
            .enumerate()
            .filter_map(|(k, name)| {
                let n = l
                    .runs
                    .iter()
                    .zip(&l.verdicts)
                    .filter(|(r, v)| r.1 == Run::Fell && v[k] == Verdict::Stable)
                    .count();
                (n > 0).then(|| format!("{name}: {n}"))
            })
            .collect();
        md.push_str(&format!(
            "| {}{} | {fall} | {} | {} | {margin} | {} |\n",
            l.deg,
            if (l.deg - THESIS_LEAN_DEG).abs() < 1e-9 {
                " (Table 6.2)"
            } else {
                ""
            },
            l.predicted.map(fmt_limit).join(" | "),
            [0, 1]
                .map(|k| l.online_flag(k).map_or("–".into(), |v| format!("{v:.3}")))
                .join(" | "),
            if fps.is_empty() {
                "none".into()
            } else {
                fps.join(", ")
            }
        ));
        let num = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            l.deg,
            num(l.bracket.map(|b| b.0)),
            num(l.bracket.and_then(|b| b.1)),
            l.predicted.map(num).join(","),
            num(l.online_flag(0)),
            num(l.online_flag(1))
        ));
        let limit = |p: Option<f64>| match p {
            Some(x) if x.is_nan() => json!("never stable"),
            p => json!(p),
        };
        rows.push(json!({"lean_deg": l.deg,
            "simulated": l.bracket.map(|(lo, hi)| json!({"stood_at_rad": lo, "fell_at_rad": hi})),
            "not_settled": l.bracket.is_none(),
            "predicted_rad": METHODS.iter().zip(l.predicted).map(|(m, p)| (m.to_string(), limit(p))).collect::<serde_json::Map<_, _>>(),
            "online_unstable_at_rad": ONLINE.iter().enumerate().map(|(k, m)| (m.to_string(), json!(l.online_flag(k)))).collect::<serde_json::Map<_, _>>(),
            "runs": l.runs.iter().zip(&l.verdicts).map(|(r, v)| json!({"arm_rad": r.0, "outcome": format!("{:?}", r.1),
                "online_unstable_at_rad": r.2,
                "verdicts": names.iter().zip(v).map(|(m, v)| (m.to_string(), json!(format!("{v:?}")))).collect::<serde_json::Map<_, _>>()})).collect::<Vec<_>>()}));
        for (r, v) in l.runs.iter().zip(&l.verdicts) {
            if r.1 == Run::NotSettled {
                continue;
            }
            cases.push(Case {
                experiment: "zmp-lean",
                label: format!("lean {}°, arms {:.3} rad", l.deg, r.0),
                fell: r.1 == Run::Fell,
                verdicts: names.iter().copied().zip(v.iter().copied()).collect(),
            });
        }
    }
    md.push_str(&format!(
        "| thesis, {THESIS_LEAN_DEG} (OpenHubo) | {THESIS_FELL} | CWS {THESIS_PREDICTED} | | | | | | +2.5 % | none |\n"
    ));
    let fallen: Vec<(f64, f64)> = results
        .iter()
        .filter_map(|l| {
            l.bracket
                .and_then(|b| b.1.map(|hi| (l.deg, 0.5 * (b.0 + hi))))
        })
        .collect();
    let mut series = vec![Series::line("simulated fall", fallen)];
    for (k, name) in METHODS.iter().enumerate() {
        let pts = results
            .iter()
            .filter_map(|l| l.predicted[k].filter(|v| v.is_finite()).map(|v| (l.deg, v)))
            .collect();
        series.push(Series::line(&format!("{name} θ*"), pts));
    }
    for (k, name) in ONLINE.iter().enumerate() {
        series.push(Series::line(
            name,
            results
                .iter()
                .filter_map(|l| l.online_flag(k).map(|v| (l.deg, v)))
                .collect(),
        ));
    }
    series.push(Series::points(
        "thesis: fell",
        vec![(THESIS_LEAN_DEG, THESIS_FELL)],
    ));
    series.push(Series::points(
        "thesis: CWS predicted",
        vec![(THESIS_LEAN_DEG, THESIS_PREDICTED)],
    ));
    let svg = Plot {
        title: "Forward lean (Fig. 6.5): arm angle at the fall, simulated and predicted",
        x_label: "lean at hips and ankles, deg",
        y_label: "arm angle (shoulder pitch forward), rad",
        categories: None,
        series,
    }
    .svg();
    Ok(Outcome {
        name: "zmp-lean",
        title: "Forward lean against the ZMP (thesis §6.4, Fig. 6.5, Table 6.2)".into(),
        markdown: md,
        csv,
        svg,
        json: json!({"experiment": "zmp-lean", "arm_max_rad": ARM_MAX, "runs_per_lean": RUNS,
            "fall_criterion": "a sole turned off the floor by more than 0.5° during the swing or the 3 s hold",
            "thesis": {"lean_deg": THESIS_LEAN_DEG, "predicted_rad": THESIS_PREDICTED, "fell_rad": THESIS_FELL},
            "leans": rows}),
        cases,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    #[test]
    fn the_lean_keeps_the_pelvis_upright_and_moves_the_com_forward() {
        let robot = Robot::drchubo();
        let pad = robot.link("r_foot_pad").unwrap();
        let com_x = |q: &[f64; NUM_SLOTS]| {
            let poses = robot.forward_kinematics(q, &Isometry3::identity());
            (poses[pad].inverse() * robot.center_of_mass(&poses)).x
        };
        let b = standing_base(&robot, &pose(0.15, 0.0));
        assert!(b[3].abs() + b[4].abs() + b[5].abs() < 1e-9, "{b:?}");
        assert!(com_x(&pose(0.15, 0.0)) > com_x(&pose(0.0, 0.0)) + 0.05);
        assert!(com_x(&pose(0.15, 0.5)) > com_x(&pose(0.15, 0.0)));
    }

    #[test]
    fn every_method_predicts_a_limit_that_shrinks_as_the_lean_grows() {
        let mut p = Predictor::new().unwrap();
        let (small, large) = (p.limits(7f64.to_radians()), p.limits(10f64.to_radians()));
        for k in 0..4 {
            let (s, l) = (small[k].unwrap(), large[k].unwrap());
            assert!(
                s.is_finite() && l.is_finite() && l < s,
                "{}: {s} {l}",
                METHODS[k]
            );
        }
    }
}
