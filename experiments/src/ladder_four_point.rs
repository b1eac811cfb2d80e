//! `ladder-four-point`: thesis §6.5, Tables 6.3–6.4. For each torso distance of Table 6.3's
//! range, the four-point pose on the vertical ladder ([`crate::ladder`]); the finger torque
//! bisected on separate runs until the weakest grip that holds and the strongest that does not
//! are within 10 % (the thesis's "less than 10 % excess"); then, from the stance the simulator's
//! own contacts give with that grip, each method's force scale: the exact method's s*, and per
//! finger-force scale 1–9 the foot-force scale the linear hull, the partial Minkowski sums of
//! depths 2–4 and the exact method each need to call it stable (Table 6.4).
//!
//! A run: the pose with the fingers closed onto the rung (planned), 1 s for the fingers to press
//! at their torque limit, then 20 s held. **Failure** (the thesis's, §6.6): at the end the pelvis
//! is ≥ 0.01 m below the planned pose. The stance each method judges is the simulated state
//! 0.1 s in (the fingers pressing at their limit, before a weak grip slips), with the finger limit
//! of eq. 6.7 at that run's torque.

use hubo_model::{JointTable, Robot};
use hubo_stability::{Caps, Exact, Stance, Wrench};
use serde_json::json;

use crate::ladder::{
    MAX_SCALE, METHODS, ONLINE, Run, fmt, foot_scale, method_stable, online_table, scaled,
    simulate, verdicts,
};
use crate::plot::{Plot, Series};
use crate::{Case, Options, Outcome, Progress, Verdict, ladder, parallel};

/// Table 6.3's torso distances, m.
const DISTANCES: [f64; 5] = [0.25, 0.35, 0.45, 0.55, 0.65];
/// The finger torques searched, N·m (the joint table's limit is 4).
const TORQUE_RANGE: (f64, f64) = (0.05, 4.0);
/// The bisection stops when the two torques are within this ratio.
const EXCESS: f64 = 1.1;
/// Most runs per distance: the strongest grip first, then the bisection (ln 80 / ln 1.1 ≈ 46,
/// halved in log each run: 6 more).
const MAX_RUNS: usize = 8;
/// Held this long, s, after the grip's second.
const HOLD_S: f64 = 20.0;
/// Table 6.4's finger scales.
const FINGER_SCALES: [f64; 9] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];

/// Table 6.4, the thesis's linear combination: (foot scale, finger scale, prediction).
const THESIS_TABLE_6_4: [(Option<f64>, f64, bool); 9] = [
    (None, 1.0, false),
    (None, 2.0, false),
    (None, 3.0, false),
    (None, 4.0, false),
    (None, 5.0, false),
    (Some(8.0), 6.0, false),
    (Some(6.0), 7.0, true),
    (Some(4.0), 8.0, true),
    (Some(3.0), 9.0, true),
];

/// Per method ([`METHODS`]), per finger scale, the foot scale it needs.
type Table64 = [[Option<f64>; 9]; 5];

/// The rows of Table 6.4 computed (indices into [`FINGER_SCALES`]): every one, or in the quick
/// form finger scales 1 and 7 (where the thesis's linear combination turned stable).
fn table_rows(quick: bool) -> Vec<usize> {
    if quick { vec![0, 6] } else { (0..9).collect() }
}

fn table_6_4(stance: &Stance, required: &Wrench, rows: &[usize]) -> Table64 {
    let mut out = [[None; 9]; 5];
    for &i in rows {
        for (m, row) in out.iter_mut().enumerate() {
            row[i] = foot_scale(FINGER_SCALES[i], &mut |feet, hands| {
                method_stable(&scaled(stance, feet, hands), required, m).unwrap_or(false)
            });
        }
    }
    out
}

/// One distance's result.
struct Distance {
    torso: f64,
    /// Why there is no result, if none.
    failed: Option<String>,
    runs: Vec<Run>,
    /// The weakest grip that held and the strongest that did not, N·m.
    bracket: Option<(f64, Option<f64>)>,
    /// The exact method's s* on the held stance.
    s_star: Option<f64>,
    table: Option<Table64>,
    /// Per run, every method's verdict ([`METHODS`]).
    verdicts: Vec<[Verdict; 5]>,
}

fn distance(torso: f64, quick: bool, progress: &dyn Progress) -> Result<Distance, String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let runs_planned = if quick { 4 } else { MAX_RUNS };
    let hold = if quick { 5.0 } else { HOLD_S };
    let mut out = Distance {
        torso,
        failed: None,
        runs: Vec::new(),
        bracket: None,
        s_star: None,
        table: None,
        verdicts: Vec::new(),
    };
    let pose = match ladder::pose(&robot, &ladder::ladder(), torso) {
        Ok(p) => p,
        Err(e) => {
            (0..runs_planned).for_each(|_| progress.done());
            out.failed = Some(format!("no pose: {e}"));
            return Ok(out);
        }
    };
    let (mut lo, mut hi) = TORQUE_RANGE;
    let mut held_at = None;
    for k in 0..runs_planned {
        let torque = if k == 0 { hi } else { (lo * hi).sqrt() };
        let run = simulate(&robot, &table, &pose, torque, hold)?;
        progress.done();
        let held = run.held;
        out.runs.push(run);
        if k == 0 && !held {
            out.failed = Some(format!(
                "does not hold even at {} N·m (the joint table's finger torque)",
                TORQUE_RANGE.1
            ));
            break;
        }
        if held {
            hi = torque;
            held_at = Some(out.runs.len() - 1);
        } else {
            lo = torque;
        }
        if hi / lo <= EXCESS {
            break;
        }
    }
    (out.runs.len()..runs_planned).for_each(|_| progress.done());
    out.verdicts = out
        .runs
        .iter()
        .map(|r| verdicts(&r.stance, &r.required))
        .collect();
    if out.failed.is_none()
        && let Some(i) = held_at
    {
        let failed_lo = out.runs.iter().any(|r| !r.held).then_some(lo);
        out.bracket = Some((hi, failed_lo));
        let r = &out.runs[i];
        out.s_star = Exact::new()
            .check(&r.stance, &r.required, Caps::PerBody)
            .scale;
        out.table = Some(table_6_4(&r.stance, &r.required, &table_rows(quick)));
    }
    Ok(out)
}

/// Runs the experiment. `quick`: one distance, 4 runs of 5 s.
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let distances: Vec<f64> = if opts.quick {
        vec![0.35]
    } else {
        DISTANCES.to_vec()
    };
    let per = if opts.quick { 4 } else { MAX_RUNS };
    progress.add((distances.len() * per) as u64);
    let results = parallel(opts.jobs, &distances, |&d| {
        distance(d, opts.quick, progress)
    })?;

    let mut md = String::from(
        "| torso distance (m) | grip that holds (N·m) | strongest that fails (N·m) | exact s* (held stance) | contacts / bodies | result |\n|---|---|---|---|---|---|\n",
    );
    let mut csv = String::from("torso_m,held_nm,failed_nm,s_star,method,finger_scale,foot_scale\n");
    let mut rows = Vec::new();
    let mut cases = Vec::new();
    let mut table64 = String::new();
    for d in &results {
        let held = d
            .runs
            .iter()
            .find(|r| d.bracket.is_some_and(|b| b.0 == r.torque));
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            d.torso,
            fmt(d.bracket.map(|b| b.0)),
            fmt(d.bracket.and_then(|b| b.1)),
            d.s_star.map_or("none".into(), |s| format!("{s:.3}")),
            held.map_or("–".into(), |r| format!(
                "{} / {}",
                r.stance.contacts.len(),
                r.stance.bodies.len()
            )),
            d.failed.clone().unwrap_or_else(|| "held".into())
        ));
        if let Some(t) = &d.table {
            table64.push_str(&format!(
                "\nTorso {} m (grip {} N·m): the foot-force scale each method needs per finger-force scale (– = more than {MAX_SCALE}).\n\n| finger scale | {} | thesis (linear) foot scale | thesis prediction |\n|---|{}---|---|\n",
                d.torso,
                fmt(d.bracket.map(|b| b.0)),
                METHODS.join(" | "),
                "---|".repeat(METHODS.len())
            ));
            for i in table_rows(opts.quick) {
                let f = FINGER_SCALES[i];
                let (tf, _, tp) = THESIS_TABLE_6_4[i];
                table64.push_str(&format!(
                    "| {f} | {} | {} | {} |\n",
                    t.map(|row| fmt(row[i])).join(" | "),
                    tf.map_or("–".into(), |v| v.to_string()),
                    tp
                ));
                for (m, name) in METHODS.iter().enumerate() {
                    csv.push_str(&format!(
                        "{},{},{},{},{name},{f},{}\n",
                        d.torso,
                        fmt(d.bracket.map(|b| b.0)),
                        fmt(d.bracket.and_then(|b| b.1)),
                        d.s_star.map_or(String::new(), |s| s.to_string()),
                        t[m][i].map_or(String::new(), |v| v.to_string())
                    ));
                }
            }
        }
        rows.push(json!({"torso_m": d.torso, "failed": d.failed,
            "held_nm": d.bracket.map(|b| b.0), "failed_nm": d.bracket.and_then(|b| b.1), "s_star": d.s_star,
            "table_6_4": d.table.map(|t| METHODS.iter().enumerate().map(|(m, n)| (n.to_string(), json!(t[m]))).collect::<serde_json::Map<_, _>>()),
            "runs": d.runs.iter().zip(&d.verdicts).map(|(r, v)| json!({"finger_torque_nm": r.torque, "held": r.held, "drop_m": r.drop_m, "most_drop_m": r.most_drop_m,
                "contacts": r.stance.contacts.len(), "bodies": r.stance.bodies.len(), "dropped_s": r.dropped_s, "online_unstable_s": r.warned_s,
                "verdicts": METHODS.iter().zip(v).map(|(m, v)| (m.to_string(), json!(format!("{v:?}")))).chain([(ONLINE.to_string(), json!(format!("{:?}", r.online())))]).collect::<serde_json::Map<_, _>>()})).collect::<Vec<_>>()}));
        for (r, v) in d.runs.iter().zip(&d.verdicts) {
            cases.push(Case {
                experiment: "ladder-four-point",
                label: format!("torso {} m, fingers {:.3} N·m", d.torso, r.torque),
                fell: !r.held,
                verdicts: METHODS
                    .iter()
                    .copied()
                    .zip(v.iter().copied())
                    .chain([(ONLINE, r.online())])
                    .collect(),
            });
        }
    }
    md.push_str(&table64);

    md.push_str("\nThesis Table 6.4 (its linear combination; finger torque under 10 % excess): foot scale – / – / – / – / – / 8 / 6 / 4 / 3 at finger scale 1–9, stable only from 7.\n");
    md.push('\n');
    md.push_str(&online_table(
        &results
            .iter()
            .flat_map(|d| {
                d.runs.iter().map(move |r| {
                    (
                        format!("torso {} m, fingers {:.3} N·m", d.torso, r.torque),
                        r,
                    )
                })
            })
            .collect::<Vec<_>>(),
    ));
    // The thesis's method only (Table 6.4 is about it): one line per distance.
    let mut series = Vec::new();
    for d in &results {
        if let Some(t) = &d.table {
            let pts = FINGER_SCALES
                .iter()
                .zip(t[1])
                .filter_map(|(f, v)| v.map(|v| (*f, v)))
                .collect();
            series.push(Series::line(
                &format!("linear hull, torso {} m", d.torso),
                pts,
            ));
        }
    }
    series.push(Series::points(
        "thesis Table 6.4 (linear)",
        THESIS_TABLE_6_4
            .iter()
            .filter_map(|(foot, f, _)| foot.map(|v| (*f, v)))
            .collect(),
    ));
    let svg = Plot {
        title: "Four-point ladder stance (Table 6.4): foot scale the linear hull needs per hand scale",
        x_label: "finger (hand) force scale",
        y_label: "foot force scale needed",
        categories: None,
        series,
    }
    .svg();
    Ok(Outcome {
        name: "ladder-four-point",
        title: "Four-point contact on a vertical ladder (thesis §6.5, Tables 6.3–6.4)".into(),
        markdown: md,
        csv,
        svg,
        json: json!({"experiment": "ladder-four-point", "hold_s": if opts.quick { 5.0 } else { HOLD_S },
            "failure": "the pelvis 0.01 m or more below the planned pose at the end of the hold", "excess": EXCESS, "distances": rows}),
        cases,
    })
}
