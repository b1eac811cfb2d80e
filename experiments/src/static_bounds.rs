//! `static-bounds`: thesis Table 3.6. The robot stands at home on the floor; one joint pair turns
//! slowly (0.02–0.1 rad/s: quasi-static) toward its limit until a sole turns off the floor by
//! more than 0.5° ([`lockstep::TIP_ONSET`]): the tipping onset, read as the pair's mean measured
//! angle. Beside it, the model's bound (the COM over the sole's edge,
//! [`hubo_model::static_bounds`]) and the thesis's hardware and OpenHubo columns.

use hubo_ipc::slot_of;
use hubo_model::sim::SimConfig;
use hubo_model::static_bounds::{Bound, Pose, static_bound};
use hubo_model::{JointTable, Robot, Scene};
use nalgebra::Isometry3;
use serde_json::{Value, json};

use crate::lockstep::{self, Sim};
use crate::plot::{Plot, Series};
use crate::{Case, Options, Outcome, Progress, Verdict, parallel};

/// One row and direction of the table.
#[derive(Debug, Clone, Copy)]
struct Row {
    pose: Pose,
    sign: f64,
}

/// What the simulated robot did.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Simulated {
    /// It tipped with the pair at this mean measured angle, rad.
    TippedAt(f64),
    /// It stood with the pair at its limit, rad.
    StoodAtLimit(f64),
    /// It tipped before the ramp began: no result.
    NotSettled,
}

/// How fast each pair turns, rad/s: slow enough that the motion's own inertia is a few percent
/// of gravity's moment at the onset (the arms are light and travel far).
fn ramp_velocity(pose: Pose) -> f64 {
    match pose {
        Pose::AnkleTilt | Pose::KneeBend => 0.02,
        Pose::HipTilt => 0.05,
        Pose::ShoulderSwing => 0.1,
    }
}

/// Whether turning `pose` by `sign` moves the COM forward, in the sole's frame (the model's).
fn moves_forward(robot: &Robot, pose: Pose, sign: f64) -> bool {
    let pad = robot
        .link("r_foot_pad")
        .expect("the DRC-Hubo model has soles");
    let com_x = |theta: f64| {
        let mut q = [0.0; hubo_ipc::wire::NUM_SLOTS];
        for j in pose.joints() {
            q[slot_of(j).expect("Table 3.6 names Hubo-ACH joints")] = theta;
        }
        let poses = robot.forward_kinematics(&q, &Isometry3::identity());
        (poses[pad].inverse() * robot.center_of_mass(&poses)).x
    };
    com_x(0.05 * sign) > com_x(0.0)
}

fn simulate(row: Row, robot: &Robot, table: &JointTable) -> Result<Simulated, String> {
    let mut sim = Sim::new(robot, table, &Scene::default(), SimConfig::default())
        .map_err(|e| e.to_string())?;
    let slots: Vec<usize> = row
        .pose
        .joints()
        .iter()
        .map(|j| slot_of(j).expect("Table 3.6 names Hubo-ACH joints"))
        .collect();
    let mean = |sim: &Sim| {
        slots
            .iter()
            .map(|&s| sim.measured().position[s])
            .sum::<f64>()
            / slots.len() as f64
    };
    // Settle for 1 s at home.
    for _ in 0..100 {
        sim.step();
        if sim.tipping() {
            return Ok(Simulated::NotSettled);
        }
    }
    let limit = table
        .limits(slots[0])
        .map(|l| if row.sign > 0.0 { l.upper } else { l.lower })
        .ok_or("the joint is not in the table")?;
    let velocity = ramp_velocity(row.pose);
    let mut hold = 0;
    // Turn toward the limit, then hold there for 2 s.
    while hold < 200 {
        if sim.slew(&slots, limit, velocity) {
            hold += 1;
        }
        sim.step();
        if sim.tipping() {
            return Ok(Simulated::TippedAt(mean(&sim)));
        }
    }
    Ok(Simulated::StoodAtLimit(mean(&sim)))
}

/// Runs the experiment. `quick`: the ankle row only (both directions).
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<Outcome, String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let poses: &[Pose] = if opts.quick {
        &[Pose::AnkleTilt]
    } else {
        &Pose::ALL
    };
    let rows: Vec<Row> = poses
        .iter()
        .flat_map(|&pose| [1.0, -1.0].map(|sign| Row { pose, sign }))
        .collect();
    // The model's bound first: a direction the joint cannot turn is not simulated.
    let bounds: Vec<Option<Bound>> = rows
        .iter()
        .map(|r| static_bound(&robot, r.pose, r.sign))
        .collect();
    let todo: Vec<usize> = (0..rows.len()).filter(|&i| bounds[i].is_some()).collect();
    progress.add(todo.len() as u64);
    let simulated = parallel(opts.jobs, &todo, |&i| {
        let r = simulate(rows[i], &robot, &table);
        progress.done();
        r
    })?;

    let mut records = Vec::new();
    let mut cases = Vec::new();
    let mut md = String::from(
        "| pose | joints | turned | model bound (rad) | simulated onset (rad) | sim / model | thesis hardware (rad) | thesis OpenHubo (rad) |\n|---|---|---|---|---|---|---|---|\n",
    );
    let mut csv = String::from(
        "pose,joints,sign,com_moves,model_kind,model_rad,sim_kind,sim_rad,thesis_hardware_rad,thesis_openhubo_rad\n",
    );
    let mut sim_iter = simulated.into_iter();
    for (i, row) in rows.iter().enumerate() {
        let (hw, oh) = row.pose.thesis_bounds();
        let joints = row.pose.joints().join(",");
        let dir = if row.sign > 0.0 { "+" } else { "−" };
        let Some(bound) = bounds[i] else {
            md.push_str(&format!(
                "| {} | {joints} | {dir} | cannot turn this way | – | – | ±{hw} | ±{oh} |\n",
                row.pose.name()
            ));
            csv.push_str(&format!(
                "{},\"{joints}\",{},,none,,none,,{hw},{oh}\n",
                row.pose.name(),
                row.sign
            ));
            records.push(json!({"pose": row.pose.name(), "joints": row.pose.joints(), "sign": row.sign, "model": null, "simulated": null,
                "thesis_hardware_rad": hw, "thesis_openhubo_rad": oh}));
            continue;
        };
        let sim = sim_iter.next().expect("one simulation per bound");
        let forward = moves_forward(&robot, row.pose, row.sign);
        let (model_kind, model_rad, model_text) = match bound {
            Bound::TipsAt(a) => ("tips", a, format!("{a:+.3}")),
            Bound::StandsToLimit(a) => ("stands", a, format!("stands to the limit {a:+.2}")),
        };
        let (sim_kind, sim_rad, sim_text) = match sim {
            Simulated::TippedAt(a) => ("tipped", Some(a), format!("{a:+.3}")),
            Simulated::StoodAtLimit(a) => ("stood", Some(a), format!("stood at {a:+.2}")),
            Simulated::NotSettled => ("not settled", None, "fell before the ramp".into()),
        };
        let ratio = match (bound, sim) {
            (Bound::TipsAt(m), Simulated::TippedAt(s)) => format!("{:.3}", s / m),
            _ => "–".into(),
        };
        md.push_str(&format!(
            "| {} | {joints} | {dir} (COM {}) | {model_text} | {sim_text} | {ratio} | ±{hw} | ±{oh} |\n",
            row.pose.name(),
            if forward { "forward" } else { "back" }
        ));
        csv.push_str(&format!(
            "{},\"{joints}\",{},{},{model_kind},{model_rad},{sim_kind},{},{hw},{oh}\n",
            row.pose.name(),
            row.sign,
            if forward { "forward" } else { "back" },
            sim_rad.map_or(String::new(), |v| v.to_string())
        ));
        records.push(
            json!({"pose": row.pose.name(), "joints": row.pose.joints(), "sign": row.sign,
            "com_moves": if forward { "forward" } else { "back" },
            "model": {"kind": model_kind, "rad": model_rad},
            "simulated": {"kind": sim_kind, "rad": sim_rad},
            "thesis_hardware_rad": hw, "thesis_openhubo_rad": oh}),
        );
        // As a case for the confusion tables: the model's static bound is a prediction at the
        // simulated onset angle (it says "tips" there when the onset is past its bound).
        if let Simulated::TippedAt(a) | Simulated::StoodAtLimit(a) = sim {
            let fell = matches!(sim, Simulated::TippedAt(_));
            let predicted_stable = match bound {
                Bound::TipsAt(m) => a.abs() < m.abs(),
                Bound::StandsToLimit(_) => true,
            };
            cases.push(Case {
                experiment: "static-bounds",
                label: format!("{} {dir}", row.pose.name()),
                fell,
                verdicts: vec![("model COM bound", Verdict::from(predicted_stable))],
            });
        }
    }
    let plot = picture(&rows, &bounds, &records);
    Ok(Outcome {
        name: "static-bounds",
        title: "Static stability bounds (thesis Table 3.6)".into(),
        markdown: md,
        csv,
        svg: plot,
        json: json!({"experiment": "static-bounds", "onset_criterion_rad": lockstep::TIP_ONSET,
            "onset_criterion": "a sole turned off the floor by more than 0.5°", "rows": records}),
        cases,
    })
}

/// Per row, the bound's magnitude: model, simulated, thesis hardware, thesis OpenHubo.
fn picture(rows: &[Row], bounds: &[Option<Bound>], records: &[Value]) -> String {
    let labels: Vec<String> = rows
        .iter()
        .map(|r| format!("{} {}", r.pose.name(), if r.sign > 0.0 { "+" } else { "−" }))
        .collect();
    let pick = |f: &dyn Fn(usize) -> Option<f64>| -> Vec<(f64, f64)> {
        (0..rows.len())
            .filter_map(|i| f(i).map(|v| (i as f64, v.abs())))
            .collect()
    };
    let model = pick(&|i| match bounds[i] {
        Some(Bound::TipsAt(a)) | Some(Bound::StandsToLimit(a)) => Some(a),
        None => None,
    });
    let sim = pick(&|i| records[i]["simulated"]["rad"].as_f64());
    let hw = pick(&|i| Some(rows[i].pose.thesis_bounds().0));
    let oh = pick(&|i| Some(rows[i].pose.thesis_bounds().1));
    Plot {
        title: "Static stability bounds (Table 3.6): |angle| at tipping or at the joint limit",
        x_label: "row",
        y_label: "|joint angle|, rad",
        categories: Some(labels),
        series: vec![
            Series::points("model (COM over the sole edge)", model),
            Series::points("simulated onset", sim),
            Series::points("thesis hardware", hw),
            Series::points("thesis OpenHubo", oh),
        ],
    }
    .svg()
}
