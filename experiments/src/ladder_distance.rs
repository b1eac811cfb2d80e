//! `ladder-distance`: thesis §6.6, Figs. 6.9–6.10. The four-point pose on the vertical ladder
//! ([`crate::ladder`]) at torso distances 0.34–0.56 m, each with the finger torque at scales of
//! the thesis's 1.5 N·m (the grip that held in its simulation, §6.5), each pose held 20 s;
//! **failure** is the thesis's: after the 20 s the pelvis is ≥ 0.01 m below the planned pose.
//! Where does the grip fail, and what did each method predict from the stance as the grip
//! closed: the exact method, and the partial Minkowski sums of depth 1 (the linear combination)
//! to 4 — with, at the thesis's grip, the foot force scale each needs to call the stance stable
//! (Fig. 6.9).

use hubo_model::{JointTable, Robot};
use hubo_stability::{Caps, Exact, Group};
use serde_json::json;

use crate::ladder::{
    MAX_SCALE, METHODS, ONLINE, Run, fmt, foot_scale, method_stable, online_table, scaled,
    simulate, verdicts,
};
use crate::plot::{Plot, Series};
use crate::{Case, Options, Outcome, Progress, Verdict, ladder, parallel};

/// The thesis's finger torque, N·m (§6.5: the least that held in its simulation).
const THESIS_TORQUE: f64 = 1.5;
/// Finger-force scales of [`THESIS_TORQUE`] simulated.
const SCALES: [f64; 4] = [0.5, 0.75, 1.0, 1.5];
/// Where the thesis's grip failed (Fig. 6.10), m.
const THESIS_FAILS_AT: f64 = 0.46;
/// Hold time, s (the thesis's 20 s).
const HOLD_S: f64 = 20.0;
fn distances(quick: bool) -> Vec<f64> {
    if quick {
        vec![0.36, 0.54]
    } else {
        (0..12).map(|k| 0.34 + 0.02 * k as f64).collect()
    }
}

/// One run's result, with each method's verdict.
struct Cell {
    torso: f64,
    scale: f64,
    /// `None`: no pose at this distance (the reason).
    run: Result<Run, String>,
    verdicts: [Verdict; 5],
}

fn cell(torso: f64, scale: f64, hold: f64) -> Result<Cell, String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let run = match ladder::pose(&robot, &ladder::ladder(), torso) {
        Ok(pose) => Ok(simulate(
            &robot,
            &table,
            &pose,
            THESIS_TORQUE * scale,
            hold,
        )?),
        Err(e) => Err(e),
    };
    let verdicts = match &run {
        Ok(r) => verdicts(&r.stance, &r.required),
        Err(_) => [Verdict::NotApplicable; 5],
    };
    Ok(Cell {
        torso,
        scale,
        run,
        verdicts,
    })
}

/// From the stance at the thesis's grip: the least finger torque the exact method calls stable
/// (the fingers' limits scaled, palms and feet as they are), N·m.
fn least_grip(r: &Run) -> Option<f64> {
    Exact::new()
        .group_scale(&r.stance, &r.required, Caps::PerBody, Group::Fingers)
        .scale
        .map(|s| s * r.torque)
}

/// At the thesis's grip: the foot-force scale each method needs (hands as they are).
fn foot_scales(r: &Run) -> [Option<f64>; 5] {
    std::array::from_fn(|m| {
        foot_scale(1.0, &mut |feet, hands| {
            method_stable(&scaled(&r.stance, feet, hands), &r.required, m).unwrap_or(false)
        })
    })
}

/// Runs the experiment. `quick`: two distances at half and all of the thesis's grip, 5 s each.
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let scales: Vec<f64> = if opts.quick {
        vec![0.5, 1.0]
    } else {
        SCALES.to_vec()
    };
    let hold = if opts.quick { 5.0 } else { HOLD_S };
    let grid: Vec<(f64, f64)> = distances(opts.quick)
        .into_iter()
        .flat_map(|d| scales.iter().map(move |s| (d, *s)))
        .collect();
    progress.add(grid.len() as u64);
    let cells = parallel(opts.jobs, &grid, |&(d, s)| {
        let c = cell(d, s, hold);
        progress.done();
        c
    })?;
    // Fig. 6.9 at the thesis's grip: one bisection per method and distance, in parallel.
    let at_thesis: Vec<&Cell> = cells
        .iter()
        .filter(|c| (c.scale - 1.0).abs() < 1e-9 && c.run.is_ok())
        .collect();
    let needs = parallel(opts.jobs, &at_thesis, |c| match &c.run {
        Ok(r) => Ok((foot_scales(r), least_grip(r))),
        Err(e) => Err(e.clone()),
    })?;

    let mut md = format!(
        "Held, or fell: at the end of 20 s (quick: 5 s) the pelvis ≥ 0.01 m below the planned pose (the drop at the end, mm), per torso distance and finger torque.\n\n| torso (m) | {} |\n|---|{}\n",
        scales
            .iter()
            .map(|s| format!("fingers {:.3} N·m (×{s})", THESIS_TORQUE * s))
            .collect::<Vec<_>>()
            .join(" | "),
        "---|".repeat(scales.len())
    );
    let mut csv = String::from(
        "torso_m,finger_scale,finger_torque_nm,held,drop_m,exact,minkowski1,minkowski2,minkowski3,minkowski4,exact_online,online_unstable_s,dropped_s\n",
    );
    let mut cases = Vec::new();
    let mut runs_json = Vec::new();
    for d in distances(opts.quick) {
        let row: Vec<String> = cells
            .iter()
            .filter(|c| (c.torso - d).abs() < 1e-9)
            .map(|c| match &c.run {
                Err(e) => format!("no pose ({e})"),
                Ok(r) if r.held => format!("held ({:.1})", r.drop_m * 1e3),
                Ok(r) => format!("**fell** ({:.0})", r.drop_m * 1e3),
            })
            .collect();
        md.push_str(&format!("| {d:.2} | {} |\n", row.join(" | ")));
    }
    for c in &cells {
        let v: Vec<String> = c.verdicts.iter().map(|v| format!("{v:?}")).collect();
        if let Ok(r) = &c.run {
            let secs = |v: Option<f64>| v.map_or(String::new(), |t| t.to_string());
            csv.push_str(&format!(
                "{:.2},{},{},{},{},{},{:?},{},{}\n",
                c.torso,
                c.scale,
                THESIS_TORQUE * c.scale,
                r.held,
                r.drop_m,
                v.join(","),
                r.online(),
                secs(r.warned_s),
                secs(r.dropped_s)
            ));
            cases.push(Case {
                experiment: "ladder-distance",
                label: format!(
                    "torso {:.2} m, fingers {:.3} N·m",
                    c.torso,
                    THESIS_TORQUE * c.scale
                ),
                fell: !r.held,
                verdicts: METHODS
                    .iter()
                    .copied()
                    .zip(c.verdicts)
                    .chain([(ONLINE, r.online())])
                    .collect(),
            });
        }
        runs_json.push(json!({"torso_m": c.torso, "finger_scale": c.scale, "finger_torque_nm": THESIS_TORQUE * c.scale,
            "no_pose": c.run.as_ref().err(), "held": c.run.as_ref().ok().map(|r| r.held), "drop_m": c.run.as_ref().ok().map(|r| r.drop_m), "most_drop_m": c.run.as_ref().ok().map(|r| r.most_drop_m),
            "dropped_s": c.run.as_ref().ok().and_then(|r| r.dropped_s), "online_unstable_s": c.run.as_ref().ok().and_then(|r| r.warned_s),
            "verdicts": METHODS.iter().zip(&c.verdicts).map(|(m, v)| (m.to_string(), json!(format!("{v:?}"))))
                .chain(c.run.as_ref().ok().map(|r| (ONLINE.to_string(), json!(format!("{:?}", r.online()))))).collect::<serde_json::Map<_, _>>()}));
    }
    let fails_at = |scale: f64| {
        cells
            .iter()
            .filter(|c| (c.scale - scale).abs() < 1e-9)
            .filter(|c| c.run.as_ref().is_ok_and(|r| !r.held))
            .map(|c| c.torso)
            .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))))
    };
    md.push_str(&format!(
        "\nThe grip first fails at torso {} m with the thesis's 1.5 N·m (thesis, Fig. 6.10: near {THESIS_FAILS_AT} m).\n",
        fmt(fails_at(1.0))
    ));
    md.push_str(&format!(
        "\nAt the thesis's grip (1.5 N·m), the foot-force scale each method needs to call the stance stable, the hands as they are (Fig. 6.9's finger scale 1; – = more than {MAX_SCALE}), and the least finger torque the exact method calls stable on that stance:\n\n| torso (m) | held | {} | exact: least grip (N·m) |\n|---|---|{}---|\n",
        METHODS.join(" | "),
        "---|".repeat(METHODS.len())
    ));
    let mut fig = Vec::new();
    for (c, (n, grip)) in at_thesis.iter().zip(&needs) {
        let held = c.run.as_ref().is_ok_and(|r| r.held);
        md.push_str(&format!(
            "| {:.2} | {} | {} | {} |\n",
            c.torso,
            if held { "yes" } else { "fell" },
            n.map(fmt).join(" | "),
            fmt(*grip)
        ));
        fig.push(json!({"torso_m": c.torso, "held": held, "exact_least_grip_nm": grip,
            "foot_scale": METHODS.iter().zip(n).map(|(m, v)| (m.to_string(), json!(v))).collect::<serde_json::Map<_, _>>()}));
    }
    md.push_str("\n(Thesis Fig. 6.9: its depth-4 partial sums needed a finger scale of about 1.25, its bisection on the foot scale.)\n\n");
    md.push_str(&online_table(
        &cells
            .iter()
            .filter_map(|c| {
                c.run.as_ref().ok().map(|r| {
                    (
                        format!("torso {:.2} m, fingers {:.3} N·m", c.torso, r.torque),
                        r,
                    )
                })
            })
            .collect::<Vec<_>>(),
    ));

    // Fig. 6.10 as a map (every run: held or fell, by distance and grip), with the exact
    // method's least grip from each distance's 1.5 N·m stance.
    let runs_where = |held: bool| -> Vec<(f64, f64)> {
        cells
            .iter()
            .filter_map(|c| match &c.run {
                Ok(r) if r.held == held => Some((c.torso, r.torque)),
                _ => None,
            })
            .collect()
    };
    let series = vec![
        Series::line(
            "exact: least grip it calls stable",
            at_thesis
                .iter()
                .zip(&needs)
                .filter_map(|(c, (_, g))| g.map(|g| (c.torso, g)))
                .collect(),
        ),
        Series::points("fell in the simulator", runs_where(false)),
        Series::points("held 20 s", runs_where(true)),
    ];
    let svg = Plot {
        title: "Grip against torso distance (Fig. 6.10): every run, and the exact method's least grip",
        x_label: "torso distance from the ladder, m",
        y_label: "finger torque, N·m",
        categories: None,
        series,
    }
    .svg();
    Ok(Outcome {
        name: "ladder-distance",
        title: "Grip failure against torso distance (thesis §6.6, Figs. 6.9–6.10)".into(),
        markdown: md,
        csv,
        svg,
        json: json!({"experiment": "ladder-distance", "hold_s": hold, "failure": "the pelvis 0.01 m or more below the planned pose at the end of the hold",
            "thesis_torque_nm": THESIS_TORQUE, "fails_at_m": fails_at(1.0), "thesis_fails_at_m": THESIS_FAILS_AT,
            "runs": runs_json, "fig_6_9": fig}),
        cases,
    })
}
