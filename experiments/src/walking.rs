//! Walking and stair-climbing under physics (issue 16): the walker of hubo-control with its
//! stabilizer, on the simulated robot in lock-step at hubod's period, as hubod runs it.
//!
//! - `walk-map`: flat walks over step length × step period, and stair climbs over rise × period;
//!   which end standing, and how far each got.
//! - `walk-feedback`: the same walks with the stabilizer on and off, on the model the controller
//!   knows and with errors it does not know about (a heavier torso, a load in one hand).
//! - `walk-push`: the largest push on the torso, frontal and lateral, survived standing and
//!   walking, with the stabilizer on and off.
//!
//! A run ends standing when the walk is done, the pelvis never tilted past 0.5 rad, and nothing but
//! the soles touched the floor or the stair, through the walk and 2 s after it.

use std::io::Write;

use hubo_control::controller::{Input, LoopController, Output, Status};
use hubo_control::estimate::{Estimator, EstimatorSettings, ImuKind};
use hubo_control::walk::{Gait, WalkParams, Walker, WalkerSettings, angle_diff};
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use serde_json::json;

use crate::lockstep::{PERIOD, Sim};
use crate::plot::{MapCell, MapPanel, map_svg};
use crate::{Options, Outcome, Progress, parallel};

/// Standing before the walk starts, cycles (the robot settles on its soles).
const SETTLE_CYCLES: usize = 300;
/// Past this tilt of the pelvis, rad, the robot has fallen.
const FALLEN_TILT: f64 = 0.5;
/// The thesis's stair (Table 4.2): tread, m.
pub const TREAD: f64 = 0.221;

/// A push on the torso during a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// When, s after the walk started.
    pub at_s: f64,
    /// The impulse, world frame, N·s.
    pub impulse: [f64; 3],
    /// The run ends this long after the push, s (0: at the walk's end as usual).
    pub watch_s: f64,
}

/// One simulated walk.
#[derive(Debug, Clone)]
pub struct Run {
    /// The world.
    pub scene: Scene,
    /// The robot the simulator simulates (the walker always has the nominal model).
    pub simulated: Robot,
    /// The walker's settings.
    pub settings: WalkerSettings,
    /// The walk.
    pub params: WalkParams,
    /// A push, if any.
    pub push: Option<Push>,
}

impl Run {
    /// `params` on the nominal robot in `scene` with the default settings.
    pub fn new(scene: Scene, params: WalkParams) -> Self {
        Self {
            scene,
            simulated: Robot::drchubo(),
            settings: WalkerSettings::default(),
            params,
            push: None,
        }
    }

    /// The same with the stabilizer on or off.
    pub fn stabilized(mut self, on: bool) -> Self {
        self.settings.stabilizer.enabled = on;
        self
    }
}

/// What a walk did, by the simulator's truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Walked {
    /// The walker's status at the end.
    pub status: Status,
    /// Its failure, if it failed.
    pub failure: Option<&'static str>,
    /// Steps landed by the plan.
    pub landed: u32,
    /// The walker's planned pelvis travel so far, m.
    pub planned: f64,
    /// The true pelvis travel in the start heading, forward and left, m.
    pub forward: f64,
    /// See `forward`.
    pub left: f64,
    /// Heading change, rad.
    pub yaw: f64,
    /// Height gain of the pelvis from the start to the end, m.
    pub climbed: f64,
    /// The pelvis's lowest height, m.
    pub lowest: f64,
    /// The pelvis tilted past [`FALLEN_TILT`].
    pub tipped: bool,
    /// Cycles in which a part other than the soles touched the scene, and the first such.
    pub touched: usize,
    /// See `touched`.
    pub first_touch: Option<String>,
    /// Simulated time of the walk, s.
    pub time: f64,
}

impl Walked {
    /// Ended standing: done, never tipped, only the soles touching.
    pub fn stood(&self) -> bool {
        self.status == Status::Done && !self.tipped && self.touched == 0
    }

    /// In words, for tables.
    pub fn verdict(&self) -> String {
        if self.stood() {
            format!("✓ {:.2} m", self.forward.hypot(self.left))
        } else {
            let why = if self.tipped {
                "fell".to_owned()
            } else if self.touched > 0 {
                return format!(
                    "✗ touched: {} (reached step {})",
                    self.first_touch.as_deref().unwrap_or("?"),
                    self.landed
                );
            } else {
                self.failure.unwrap_or("did not finish").to_owned()
            };
            format!("✗ {why} at step {}", self.landed)
        }
    }
}

/// Runs one walk; `trace` gets one line per cycle (time, ZMP reference x y, preview COM x y,
/// commanded pelvis x y, true pelvis x y z, estimated support, true roll pitch, estimated roll
/// pitch, DCM error x y, desired ZMP x y, right and left foot vertical force).
pub fn walk(run: &Run, mut trace: Option<&mut dyn Write>) -> Result<Walked, String> {
    let nominal = Robot::drchubo();
    let table = JointTable::drchubo();
    let mut sim = Sim::new(&run.simulated, &table, &run.scene, SimConfig::default())
        .map_err(|e| e.to_string())?;
    let mut est = Estimator::new(
        &nominal,
        EstimatorSettings::default(),
        ImuKind::Accelerometer,
    )
    .map_err(|e| e.to_string())?;
    let mut walker = Walker::new(&nominal, run.settings).map_err(|e| e.to_string())?;
    let mut command = [0.0; NUM_SLOTS];
    let mut start = None;
    let (mut lowest, mut status, mut after) = (f64::INFINITY, Status::Idle, 0);
    let (mut touched, mut first_touch, mut tipped) = (0, None, false);
    let mut walk_time = 0.0;
    let limit = SETTLE_CYCLES + (walker_duration(&run.params, &run.settings) / PERIOD) as usize;
    for k in 0..limit + 400 {
        sim.step();
        for (s, c) in command.iter_mut().enumerate() {
            *c = sim.reference(s);
        }
        let m = *sim.measured();
        let e = *est.update(&m.position, &m.ft, &m.imu, PERIOD);
        let input = Input {
            dt: PERIOD,
            position: &m.position,
            command: &command,
            estimate: &e,
        };
        if k < SETTLE_CYCLES {
            continue;
        }
        if k == SETTLE_CYCLES {
            walker
                .start(run.params, &input)
                .map_err(|r| format!("the walk was refused: {r}"))?;
            start = Some(sim.base());
        }
        let t = (k - SETTLE_CYCLES) as f64 * PERIOD;
        if let Some(p) = run.push
            && (t - p.at_s).abs() < PERIOD / 2.0
        {
            sim.push(p.impulse).map_err(|e| e.to_string())?;
        }
        let mut out = Output::default();
        status = walker.update(&input, &mut out);
        if status == Status::Running {
            walk_time = t;
        }
        for s in 0..NUM_SLOTS {
            if out.mask & (1 << s) != 0 {
                let v = table.limits(s).map_or(0.0, |l| l.velocity);
                sim.slew(&[s], out.position[s], v);
            }
        }
        let base = sim.base();
        lowest = lowest.min(base.translation.z);
        let parts = sim.touches_beyond_soles();
        if !parts.is_empty() {
            touched += 1;
            first_touch.get_or_insert_with(|| format!("{}, {:.1} s", parts.join(", "), t));
        }
        let (roll, pitch, _) = base.rotation.euler_angles();
        if let (Some(f), Some((r, c, _))) = (trace.as_mut(), walker.reference()) {
            let p = walker.pelvis().translation;
            let (eroll, epitch, _) = e.attitude.euler_angles();
            let st = walker.stabilizer();
            let v = [
                sim.time(),
                r[0],
                r[1],
                c[0],
                c[1],
                p.x,
                p.y,
                base.translation.x,
                base.translation.y,
                base.translation.z,
                e.support as u32 as f64,
                roll,
                pitch,
                eroll,
                epitch,
                st.dcm_error[0],
                st.dcm_error[1],
                st.zmp_desired[0],
                st.zmp_desired[1],
                m.ft[2].force[2],
                m.ft[3].force[2],
            ];
            let line: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
            writeln!(f, "{}", line.join(" ")).map_err(|e| e.to_string())?;
        }
        if roll.abs().max(pitch.abs()) > FALLEN_TILT {
            tipped = true;
            break;
        }
        if let Some(p) = run.push
            && p.watch_s > 0.0
            && t > p.at_s + p.watch_s
        {
            break;
        }
        // After the walk: 2 s more, the legs held where the walker left them.
        if status != Status::Running {
            after += 1;
            if after > 200 {
                break;
            }
        }
    }
    let b0 = start.ok_or("the run ended before the walk started")?;
    let d = sim.base().translation.vector - b0.translation.vector;
    let h0 = b0.rotation.euler_angles().2;
    let (s, c) = h0.sin_cos();
    // A push run watched for a while counts as done when it is still walking as planned.
    let status = match run.push {
        Some(p) if p.watch_s > 0.0 && status == Status::Running => Status::Done,
        _ => status,
    };
    Ok(Walked {
        status,
        failure: walker.progress().failure,
        landed: walker.progress().landed,
        planned: walker.progress().distance,
        forward: c * d.x + s * d.y,
        left: -s * d.x + c * d.y,
        yaw: angle_diff(sim.base().rotation.euler_angles().2, h0),
        climbed: d.z,
        lowest,
        tipped,
        touched,
        first_touch,
        time: walk_time,
    })
}

/// How long a walk takes at most, s (the walker's own phases and every step, with room).
fn walker_duration(p: &WalkParams, s: &WalkerSettings) -> f64 {
    s.prepare_s + s.shift_s + f64::from(p.steps) * p.period + 2.0 * s.settle_s + 2.0
}

/// The stair walk: `treads` treads of the thesis's depth, up (`rise` > 0) or down, one tread per
/// pair of steps.
pub fn stairs(treads: u32, rise: f64, period: f64) -> WalkParams {
    WalkParams {
        steps: 2 * treads,
        length: TREAD,
        rise,
        period,
        gait: Gait::StepTo,
        ..WalkParams::default()
    }
}

/// The stair scene `sim-backend/scenes/stairs.toml` (built in) with another rise: the robot at
/// the origin, its toes 2 cm before the first riser, the arms in to clear the handrails.
pub fn stair_scene(rise: f64) -> Result<Scene, String> {
    let mut scene = Scene::parse(
        include_str!("../../sim-backend/scenes/stairs.toml"),
        "stairs.toml",
    )
    .map_err(|e| e.to_string())?;
    if let Some(s) = scene.stairs.as_mut() {
        s.rise = rise;
    }
    scene.validate().map_err(|e| e.to_string())?;
    Ok(scene)
}

/// `robot` with `kg` more at the centre of mass of `link` (its inertia scaled with its mass):
/// a model error the walker does not know about.
pub fn heavier(robot: &Robot, link: &str, kg: f64) -> Result<Robot, String> {
    let mut r = robot.clone();
    let i = r
        .link(link)
        .ok_or_else(|| format!("the model has no {link}"))?;
    let l = &mut r.links[i];
    l.inertia *= (l.mass + kg) / l.mass.max(1e-9);
    l.mass += kg;
    Ok(r)
}

/// The flat map's step lengths, m, and periods, s.
const MAP_LENGTHS: [f64; 6] = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30];
const MAP_PERIODS: [f64; 9] = [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4];
/// The stair map's rises, m, and periods, s.
const STAIR_RISES: [f64; 11] = [
    0.10, 0.11, 0.12, 0.13, 0.14, 0.15, 0.16, 0.17, 0.18, 0.19, 0.20,
];
const STAIR_PERIODS: [f64; 5] = [1.2, 1.6, 2.0, 2.4, 2.8];
/// Steps of a flat map walk, treads of a stair climb.
const MAP_STEPS: u32 = 10;
const MAP_TREADS: u32 = 4;

/// `walk-map`.
pub fn map(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let (lengths, periods, rises, stair_periods): (&[f64], &[f64], &[f64], &[f64]) = if opts.quick {
        (&[0.25], &[0.8], &[0.195], &[2.0])
    } else {
        (&MAP_LENGTHS, &MAP_PERIODS, &STAIR_RISES, &STAIR_PERIODS)
    };
    let mut runs = Vec::new();
    for &l in lengths {
        for &p in periods {
            let params = WalkParams {
                steps: MAP_STEPS,
                length: l,
                period: p,
                ..WalkParams::default()
            };
            runs.push(("flat", l, p, Run::new(Scene::default(), params)));
        }
    }
    for &r in rises {
        for &p in stair_periods {
            runs.push((
                "stairs",
                r,
                p,
                Run::new(stair_scene(r)?, stairs(MAP_TREADS, r, p)),
            ));
        }
    }
    progress.add(runs.len() as u64);
    let results = parallel(opts.jobs, &runs, |(_, _, _, run)| {
        let w = walk(run, None);
        progress.done();
        w
    })?;
    let mut md = String::new();
    let mut csv = String::from(
        "kind,length_or_rise_m,period_s,stood,forward_m,left_m,yaw_deg,climbed_m,landed,steps,verdict\n",
    );
    let mut rows = Vec::new();
    let mut flat_cells = Vec::new();
    let mut stair_cells = Vec::new();
    let mut fastest: Option<(f64, f64, f64)> = None;
    for ((kind, x, p, run), w) in runs.iter().zip(&results) {
        let _ = std::fmt::Write::write_fmt(
            &mut csv,
            format_args!(
                "{kind},{x},{p},{},{:.4},{:.4},{:.2},{:.4},{},{},{}\n",
                w.stood(),
                w.forward,
                w.left,
                w.yaw.to_degrees(),
                w.climbed,
                w.landed,
                run.params.steps,
                w.verdict()
            ),
        );
        rows.push(json!({"kind": kind, "x": x, "period_s": p, "stood": w.stood(), "planned_m": w.planned, "forward_m": w.forward,
            "left_m": w.left, "yaw_deg": w.yaw.to_degrees(), "climbed_m": w.climbed, "landed": w.landed,
            "steps": run.params.steps, "verdict": w.verdict()}));
        let cell = MapCell {
            x: *p,
            y: *x,
            ok: w.stood(),
            label: if *kind == "flat" {
                format!("{:.2}", w.forward)
            } else {
                format!("{}", w.landed / 2)
            },
        };
        if *kind == "flat" {
            flat_cells.push(cell);
            if w.stood() {
                let speed = x / p;
                if fastest.is_none_or(|f| speed > f.0) {
                    fastest = Some((speed, *x, *p));
                }
            }
        } else {
            stair_cells.push(cell);
        }
    }
    let table = |md: &mut String, kind: &str, xs: &[f64], unit: &str, ps: &[f64]| {
        let _ = std::fmt::Write::write_fmt(
            md,
            format_args!(
                "| {unit} \\ period | {} |\n|---|{}\n",
                ps.iter()
                    .map(|p| format!("{p} s"))
                    .collect::<Vec<_>>()
                    .join(" | "),
                "---|".repeat(ps.len())
            ),
        );
        for &x in xs {
            let cells: Vec<String> = ps
                .iter()
                .map(|p| {
                    runs.iter()
                        .zip(&results)
                        .find(|((k, a, b, _), _)| *k == kind && *a == x && *b == *p)
                        .map_or(String::new(), |(_, w)| w.verdict())
                })
                .collect();
            let _ =
                std::fmt::Write::write_fmt(md, format_args!("| {x} | {} |\n", cells.join(" | ")));
        }
    };
    let stood = |kind: &str| {
        runs.iter()
            .zip(&results)
            .filter(|((k, ..), w)| *k == kind && w.stood())
            .count()
    };
    let count = |kind: &str| runs.iter().filter(|(k, ..)| *k == kind).count();
    let _ = std::fmt::Write::write_fmt(
        &mut md,
        format_args!(
            "Flat: {MAP_STEPS} steps, each cell the true pelvis travel (✓ ended standing) or where it fell; {} of {} stood.\n\n",
            stood("flat"),
            count("flat")
        ),
    );
    table(&mut md, "flat", lengths, "step length (m)", periods);
    let _ = std::fmt::Write::write_fmt(
        &mut md,
        format_args!(
            "\nStairs: {MAP_TREADS} treads up (tread {TREAD} m, step-to), by rise; {} of {} stood.\n\n",
            stood("stairs"),
            count("stairs")
        ),
    );
    table(&mut md, "stairs", rises, "rise (m)", stair_periods);
    let fastest_text = fastest.map_or("no flat walk stood".to_owned(), |(v, l, p)| {
        format!("{v:.3} m/s ({l} m steps every {p} s)")
    });
    let _ = std::fmt::Write::write_fmt(
        &mut md,
        format_args!(
            "\nFastest flat walk that stood: {fastest_text} (Hubo2's published top speed: about 0.4 m/s).\n"
        ),
    );
    let svg = map_svg(
        "Walks that ended standing (green) or fell (red): flat (true travel, m), stairs (treads climbed)",
        &[
            MapPanel {
                x_label: "flat, 10 steps: period (s)",
                y_label: "step length (m)",
                cells: flat_cells,
                ..MapPanel::default()
            },
            MapPanel {
                x_label: "stairs up, 4 treads: period (s)",
                y_label: "rise (m)",
                cells: stair_cells,
                ..MapPanel::default()
            },
        ],
    );
    Ok(Outcome {
        name: "walk-map",
        title: "Walking and stair-climbing success maps (issue 16)".into(),
        markdown: md,
        csv,
        svg,
        json: json!({"runs": rows, "fastest_m_per_s": fastest.map(|f| f.0)}),
        cases: Vec::new(),
    })
}

/// The walks of `walk-feedback`, by name.
fn feedback_walks(quick: bool) -> Result<Vec<(&'static str, Scene, WalkParams)>, String> {
    let flat = (
        "10 × 0.25 m at 0.8 s",
        Scene::default(),
        WalkParams {
            steps: 10,
            length: 0.25,
            period: 0.8,
            ..WalkParams::default()
        },
    );
    if quick {
        return Ok(vec![flat]);
    }
    Ok(vec![
        flat,
        (
            "10 × 0.15 m at 1.0 s",
            Scene::default(),
            WalkParams {
                steps: 10,
                length: 0.15,
                period: 1.0,
                ..WalkParams::default()
            },
        ),
        (
            "4 treads up (rise 0.195 m, 2 s)",
            stair_scene(0.195)?,
            stairs(4, 0.195, 2.0),
        ),
    ])
}

/// `walk-feedback`.
pub fn feedback(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let nominal = Robot::drchubo();
    let errors: Vec<(&str, Robot)> = if opts.quick {
        vec![("none", nominal.clone())]
    } else {
        vec![
            ("none", nominal.clone()),
            ("torso +3 kg", heavier(&nominal, "torso", 3.0)?),
            ("2 kg in the right hand", heavier(&nominal, "r_hand", 2.0)?),
        ]
    };
    let mut runs = Vec::new();
    for (name, scene, params) in feedback_walks(opts.quick)? {
        for (error, robot) in &errors {
            for on in [true, false] {
                let mut run = Run::new(scene.clone(), params).stabilized(on);
                run.simulated = robot.clone();
                runs.push((name, *error, on, run));
            }
        }
    }
    progress.add(runs.len() as u64);
    let results = parallel(opts.jobs, &runs, |(.., run)| {
        let w = walk(run, None);
        progress.done();
        w
    })?;
    let mut md = String::from(
        "Each walk with the stabilizer (feedback from the feet's FT sensors and the IMU) and without it (the pattern alone, open loop), on the model the walker knows and with errors it does not know about.\n\n| walk | model error | stabilized | open loop |\n|---|---|---|---|\n",
    );
    let mut csv =
        String::from("walk,model_error,stabilized,stood,forward_m,left_m,yaw_deg,landed,verdict\n");
    let mut rows = Vec::new();
    for pair in runs.chunks(2).zip(results.chunks(2)) {
        let ((name, error, ..), _) = (&pair.0[0], ());
        let _ = std::fmt::Write::write_fmt(
            &mut md,
            format_args!(
                "| {name} | {error} | {} | {} |\n",
                pair.1[0].verdict(),
                pair.1[1].verdict()
            ),
        );
        for ((name, error, on, _), w) in pair.0.iter().zip(pair.1) {
            let _ = std::fmt::Write::write_fmt(
                &mut csv,
                format_args!(
                    "{name},{error},{on},{},{:.4},{:.4},{:.2},{},{}\n",
                    w.stood(),
                    w.forward,
                    w.left,
                    w.yaw.to_degrees(),
                    w.landed,
                    w.verdict()
                ),
            );
            rows.push(json!({"walk": name, "model_error": error, "stabilized": on, "stood": w.stood(),
                "forward_m": w.forward, "left_m": w.left, "yaw_deg": w.yaw.to_degrees(), "landed": w.landed,
                "verdict": w.verdict()}));
        }
    }
    let cells: Vec<MapCell> = runs
        .iter()
        .zip(&results)
        .enumerate()
        .map(|(i, ((_, _, on, _), w))| MapCell {
            x: if *on { 0.0 } else { 1.0 },
            y: (i / 2) as f64,
            ok: w.stood(),
            label: format!("{:.2} m", w.forward),
        })
        .collect();
    let svg = map_svg(
        "Stabilized and open loop: ended standing (green) or fell (red), true travel",
        &[MapPanel {
            x_label: "",
            y_label: "",
            x_names: vec!["stabilized".into(), "open loop".into()],
            y_names: runs
                .chunks(2)
                .map(|r| format!("{}, error: {}", r[0].0, r[0].1))
                .collect(),
            cells,
        }],
    );
    Ok(Outcome {
        name: "walk-feedback",
        title: "Feedback's worth: stabilized and open-loop walks, with model errors (issue 16)"
            .into(),
        markdown: md,
        csv,
        svg,
        json: json!({"runs": rows}),
        cases: Vec::new(),
    })
}

/// The largest impulse searched, N·s.
const PUSH_MAX: f64 = 80.0;
/// Runs per search: the first at [`PUSH_MAX`], then a bisection to 80/2^6 = 1.25 N·s.
const PUSH_RUNS: usize = 7;

/// One push search: how the robot is pushed.
#[derive(Debug, Clone, Copy)]
struct PushCase {
    walking: bool,
    lateral: bool,
    stabilized: bool,
}

impl PushCase {
    fn run(&self, impulse: f64) -> Run {
        let dir = if self.lateral {
            [0.0, impulse, 0.0]
        } else {
            [impulse, 0.0, 0.0]
        };
        let mut run = if self.walking {
            // Mid single support of step 5 of 10 × 0.15 m at 0.8 s.
            let params = WalkParams {
                steps: 10,
                length: 0.15,
                period: 0.8,
                ..WalkParams::default()
            };
            let s = WalkerSettings::default();
            let at_s = s.prepare_s + s.shift_s + 4.0 * 0.8 + 0.8 * (1.0 - s.double_support) / 2.0;
            let mut r = Run::new(Scene::default(), params);
            r.push = Some(Push {
                at_s,
                impulse: dir,
                watch_s: 0.0,
            });
            r
        } else {
            // Standing on both feet, knees bent, the stabilizer holding the COM between them: the
            // walk's preparation made long, the push 2 s into it, watched for 3 s.
            let mut r = Run::new(
                Scene::default(),
                WalkParams {
                    steps: 2,
                    length: 0.0,
                    ..WalkParams::default()
                },
            );
            r.settings.prepare_s = 8.0;
            r.push = Some(Push {
                at_s: 2.0,
                impulse: dir,
                watch_s: 3.0,
            });
            r
        };
        run.settings.stabilizer.enabled = self.stabilized;
        run
    }
}

/// `walk-push`.
pub fn push(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let mut cases = Vec::new();
    for walking in [false, true] {
        for lateral in [false, true] {
            for stabilized in [true, false] {
                if opts.quick && (walking || lateral || !stabilized) {
                    continue;
                }
                cases.push(PushCase {
                    walking,
                    lateral,
                    stabilized,
                });
            }
        }
    }
    let runs = if opts.quick { 2 } else { PUSH_RUNS };
    progress.add((cases.len() * runs) as u64);
    let results = parallel(opts.jobs, &cases, |c| {
        // Bisection on separate runs: the largest impulse survived, the smallest that felled it,
        // and every run's impulse and outcome.
        let (mut held, mut fell) = (0.0, f64::INFINITY);
        let mut probes = Vec::new();
        let mut try_one = |probe: f64| -> Result<bool, String> {
            let w = walk(&c.run(probe), None)?;
            progress.done();
            probes.push((probe, w.stood(), w.verdict()));
            Ok(w.stood())
        };
        if opts.quick {
            // A gentle push and the largest: one should hold, the other fell it.
            for probe in [5.0, PUSH_MAX] {
                if try_one(probe)? {
                    held = probe;
                } else {
                    fell = fell.min(probe);
                }
            }
        } else {
            let mut probe = PUSH_MAX;
            for _ in 0..runs {
                if try_one(probe)? {
                    held = probe;
                } else {
                    fell = probe;
                }
                if held >= PUSH_MAX {
                    break;
                }
                probe = (held + fell.min(PUSH_MAX)) / 2.0;
            }
        }
        Ok((held, fell, probes))
    })?;
    let mut md = format!(
        "The largest impulse on the torso (at its centre of mass, within one 1 ms physics step) survived, by bisection on separate runs between 0 and {PUSH_MAX} N·s; \"fell at\" is the smallest that felled it. Standing: knees bent, both feet down, pushed 2 s in and watched 3 s; walking: 10 steps of 0.15 m at 0.8 s, pushed in the middle of step 5's single support, the walk had to end standing. Frontal pushes come from behind (+x), lateral ones from the right (+y).\n\n| while | push | stabilized: held | fell at | open loop: held | fell at |\n|---|---|---|---|---|---|\n"
    );
    let mut csv = String::from("while,push,stabilized,impulse_ns,stood,verdict\n");
    let mut rows = Vec::new();
    let fmt = |v: f64| {
        if v.is_finite() {
            format!("{v:.1} N·s")
        } else {
            format!("> {PUSH_MAX} N·s")
        }
    };
    let names = |c: &PushCase| {
        (
            if c.walking { "walking" } else { "standing" },
            if c.lateral { "lateral" } else { "frontal" },
        )
    };
    for (c, (held, fell, probes)) in cases.iter().zip(&results) {
        let (while_, push) = names(c);
        for (impulse, stood, verdict) in probes {
            let _ = std::fmt::Write::write_fmt(
                &mut csv,
                format_args!(
                    "{while_},{push},{},{impulse},{stood},{verdict}\n",
                    c.stabilized
                ),
            );
        }
        rows.push(
            json!({"walking": c.walking, "lateral": c.lateral, "stabilized": c.stabilized,
            "held_ns": held, "fell_ns": if fell.is_finite() { json!(fell) } else { json!(null) }}),
        );
    }
    for walking in [false, true] {
        for lateral in [false, true] {
            let find = |on: bool| {
                cases
                    .iter()
                    .zip(&results)
                    .find(|(c, _)| {
                        c.walking == walking && c.lateral == lateral && c.stabilized == on
                    })
                    .map(|(_, r)| (r.0, r.1))
            };
            let (Some(on), off) = (find(true), find(false)) else {
                continue;
            };
            let off_text = off.map_or(("-".into(), "-".into()), |(h, f)| (fmt(h), fmt(f)));
            let _ = std::fmt::Write::write_fmt(
                &mut md,
                format_args!(
                    "| {} | {} | {} | {} | {} | {} |\n",
                    if walking { "walking" } else { "standing" },
                    if lateral { "lateral" } else { "frontal" },
                    fmt(on.0),
                    fmt(on.1),
                    off_text.0,
                    off_text.1
                ),
            );
        }
    }
    let cells: Vec<MapCell> = cases
        .iter()
        .zip(&results)
        .map(|(c, (held, ..))| MapCell {
            x: f64::from(u8::from(!c.stabilized)),
            y: f64::from(u8::from(c.walking) * 2 + u8::from(c.lateral)),
            ok: *held > 0.0,
            label: format!("{held:.1} N·s"),
        })
        .collect();
    let svg = map_svg(
        "The largest push on the torso survived (N·s); red: not even the smallest",
        &[MapPanel {
            x_label: "",
            y_label: "",
            x_names: vec!["stabilized".into(), "open loop".into()],
            y_names: [
                "standing, frontal",
                "standing, lateral",
                "walking, frontal",
                "walking, lateral",
            ]
            .map(String::from)
            .to_vec(),
            cells,
        }],
    );
    Ok(Outcome {
        name: "walk-push",
        title: "The largest push survived, standing and walking (issue 16)".into(),
        markdown: md,
        csv,
        svg,
        json: json!({"searches": rows}),
        cases: Vec::new(),
    })
}
