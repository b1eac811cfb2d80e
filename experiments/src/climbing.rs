//! Ladder climbing under physics (issue 17): the robot standing before a ladder, its climb
//! planned ([`hubo_model::climb`]) and played by the [`Climber`] in lock-step, each change of
//! stance gated by the exact method on the simulated state.

use std::io::Write;

use hubo_control::climb::{Climber, Event, ExecSettings, Status, What};
use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::climb::{ClimbSettings, Planned, Planner, sequence, start_before};
use hubo_model::sim::SimConfig;
use hubo_model::{JointTable, Robot, Scene};
use hubo_stability::gate::GateSettings;
use hubo_stability::gate::Verdict;
use hubo_stability::robot::StanceSettings;
use serde_json::{Value, json};

use crate::lockstep::{PERIOD, Sim, start_at};

/// Simulated time after the climb ends (done or stopped) in which it must go on holding, s.
pub const HOLD_S: f64 = 2.0;

/// The pelvis this far below where the plan has it means the robot fell (or hangs), m.
pub const FALL_DROP: f64 = 0.15;

/// The joint table's finger torque limit (RF1 … LF2), N·m.
pub const FINGER_TORQUE: f64 = 4.0;

/// One climb.
#[derive(Debug, Clone)]
pub struct Run {
    /// The scene with its ladder.
    pub scene: Scene,
    /// Rungs to climb after mounting.
    pub rungs: u32,
    /// The planner's settings.
    pub plan: ClimbSettings,
    /// The executor's (the gate on or off).
    pub exec: ExecSettings,
    /// The gate's margin.
    pub gate: GateSettings,
    /// The fingers' torque limit, N·m: the simulated motors', and what the gate and the watch
    /// take each phalanx to hold (eq. 6.7) — the robot knows its own hands.
    pub finger_torque: f64,
}

impl Run {
    /// `rungs` rungs of the ladder of `scene`, every setting at its default.
    pub fn new(scene: Scene, rungs: u32) -> Self {
        Self {
            scene,
            rungs,
            plan: ClimbSettings::default(),
            exec: ExecSettings::default(),
            gate: GateSettings::default(),
            finger_torque: FINGER_TORQUE,
        }
    }
}

/// What a climb reports as it goes.
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// A primitive's path was planned.
    Planned(&'a Planned),
    /// The climber did something.
    Event(&'a Event),
}

/// How a climb ended, by the simulator's truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Climbed {
    /// Primitives in the plan for the whole climb.
    pub primitives: usize,
    /// Of those, how many the planner found paths for.
    pub planned: usize,
    /// Why the planner stopped, if it did.
    pub plan_error: Option<String>,
    /// Primitives completed under physics.
    pub completed: usize,
    /// The climber's status at the end.
    pub status: Status,
    /// The pelvis dropped [`FALL_DROP`] below the plan's.
    pub fell: bool,
    /// The largest such drop, m.
    pub worst_drop: f64,
    /// Every gate verdict and primitive, in order.
    pub events: Vec<Event>,
    /// Simulated time of the climb, s.
    pub time: f64,
}

impl Climbed {
    /// Every planned primitive done, and not fallen.
    pub fn climbed(&self) -> bool {
        self.status == Status::Done && !self.fell && self.completed == self.primitives
    }

    /// Why it ended where it did, in a few words.
    pub fn stop_reason(&self) -> String {
        if self.fell {
            "fell".into()
        } else if let Status::Stopped { reason, .. } = &self.status {
            if reason.starts_with("the gate refused") {
                "gate refused".into()
            } else {
                "watch stopped".into()
            }
        } else if self.plan_error.is_some() && self.completed == self.planned {
            "no plan".into()
        } else if self.status == Status::Done {
            "climbed".into()
        } else {
            "time limit".into()
        }
    }
}

/// Plans and runs one climb; `trace` gets one line per cycle (time, primitive, true pelvis
/// x y z, planned pelvis x y z); `progress` hears of each primitive planned and each event as
/// it happens.
pub fn climb(
    run: &Run,
    mut trace: Option<&mut dyn Write>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Climbed, String> {
    let robot = Robot::drchubo();
    let table = JointTable::drchubo();
    let ladder = run.scene.ladder.clone().ok_or("the scene has no ladder")?;
    let (q, base, _) = start_before(&robot, &ladder, run.plan.clearance)?;
    let primitives = sequence(&ladder, &run.plan, run.rungs)?;
    let mut planner = Planner::new(&robot, &run.scene, run.plan, &q, &base)?;
    let (plan, plan_error) = planner.plan(&primitives, &q, &base, &mut |p| {
        progress(Progress::Planned(p))
    });
    let planned = plan.len();
    let (r, p, y) = base.rotation.euler_angles();
    let t = base.translation.vector;
    let scene = start_at(run.scene.clone(), &table, &q, [t.x, t.y, t.z, r, p, y]);
    let cfg = SimConfig {
        finger_torque_limit: Some(run.finger_torque),
        ..SimConfig::default()
    };
    let mut sim = Sim::new(&robot, &table, &scene, cfg).map_err(|e| e.to_string())?;
    let stance = StanceSettings {
        gravity: "base".into(),
        finger_torque_nm: run.finger_torque,
        ..StanceSettings::default()
    };
    // The pelvis the plan expects at each primitive's end (the start's before the first).
    let ends: Vec<nalgebra::Isometry3<f64>> = plan
        .iter()
        .map(|p| p.path.last().map_or(base, |w| w.base))
        .collect();
    let mut climber = Climber::new(robot, plan, run.exec, stance, run.gate, &q)?;
    // Per primitive: its path (about 50 poses of up to 0.15 rad at 0.4 rad/s is 20 s at most),
    // two grips and the pause.
    let limit_s = ends.len() as f64 * (20.0 + 2.0 * run.exec.grip_s + run.exec.settle_s) + 10.0;
    let (mut worst_drop, mut ended_at) = (0.0f64, None);
    let mut time = 0.0;
    for _ in 0..(limit_s / PERIOD) as usize {
        sim.step();
        time += PERIOD;
        let state = sim.state();
        let seen = climber.events().len();
        let status = climber.update(&state, PERIOD).clone();
        for e in &climber.events()[seen..] {
            progress(Progress::Event(e));
        }
        for s in 0..NUM_SLOTS {
            if table.limits(s).is_some() {
                let v = table.limits(s).map_or(0.0, |l| l.velocity);
                sim.slew(&[s], climber.reference()[s], v);
            }
        }
        let done = climber.completed();
        let expected = if done == 0 { base } else { ends[done - 1] };
        let truth = sim.base();
        let drop = expected.translation.z - truth.translation.z;
        worst_drop = worst_drop.max(drop);
        if let Some(w) = trace.as_deref_mut() {
            let (a, b) = (truth.translation, expected.translation);
            let _ = writeln!(
                w,
                "{time:.2} {done} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}",
                a.x, a.y, a.z, b.x, b.y, b.z
            );
        }
        if !matches!(status, Status::Running { .. }) {
            let at = *ended_at.get_or_insert(time);
            if time - at >= HOLD_S {
                break;
            }
        }
    }
    let completed = climber.completed();
    Ok(Climbed {
        primitives: primitives.len(),
        planned,
        plan_error: plan_error.map(|e| e.to_string()),
        completed,
        status: climber.status().clone(),
        fell: worst_drop > FALL_DROP,
        worst_drop,
        events: climber.events().to_vec(),
        time,
    })
}

/// One event as JSON (what `hubo climb --json` prints and the sweep's files hold).
pub fn event_json(e: &Event) -> Value {
    let mut v = json!({"time_s": e.time, "index": e.index, "primitive": e.primitive});
    match &e.what {
        What::Gate {
            limb,
            verdict,
            obeyed,
        } => {
            v["what"] = "gate".into();
            v["limb"] = limb.name().into();
            v["obeyed"] = (*obeyed).into();
            match verdict {
                Verdict::Go { s_star } => {
                    v["verdict"] = "go".into();
                    v["s_star"] = json!(s_star);
                }
                Verdict::Refuse { s_star, reason } => {
                    v["verdict"] = "refuse".into();
                    v["s_star"] = json!(s_star);
                    v["reason"] = (*reason).into();
                }
            }
        }
        What::Started => v["what"] = "moving".into(),
        What::Done { s_star } => {
            v["what"] = "done".into();
            v["s_star"] = json!(s_star);
        }
        What::Stopped(why) => {
            v["what"] = "stopped".into();
            v["reason"] = why.as_str().into();
        }
    }
    v
}

/// A climb as JSON: the ladder, the settings that matter, how it ended, every event. One file
/// of the sweep ([`crate::climb_map`]), and what `hubo climb --lockstep --json` prints.
pub fn report(run: &Run, c: &Climbed) -> Value {
    let ladder = run.scene.ladder.clone().unwrap_or_default();
    json!({
        "ladder": {"incline_deg": ladder.incline_deg, "rung_spacing": ladder.rung_spacing},
        "rungs": run.rungs,
        "gate": run.exec.gate,
        "finger_torque_nm": run.finger_torque,
        "status": c.status.name(),
        "reason": c.status.reason(),
        "climbed": c.climbed(),
        "ended": c.stop_reason(),
        "primitives": c.primitives,
        "planned": c.planned,
        "plan_error": c.plan_error,
        "completed": c.completed,
        "fell": c.fell,
        "worst_drop_m": c.worst_drop,
        "time_s": c.time,
        "events": c.events.iter().map(event_json).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_finger_torque_is_the_joint_tables() {
        let table = JointTable::drchubo();
        for f in ["RF1", "RF2", "LF1", "LF2"] {
            let slot = hubo_ipc::slot_of(f).unwrap_or(usize::MAX);
            assert_eq!(
                table.limits(slot).map(|l| l.torque),
                Some(FINGER_TORQUE),
                "{f}"
            );
        }
    }
}
