//! A state frame as a table for people and as JSON for scripts.

use std::fmt::Write;

use hubo_ipc::wire::{
    FT_NAMES, IMU_NAMES, JointState, Rejection, StateFrame, backend_kind, daemon_flags, joint_flags,
};
use hubo_ipc::{JOINT_NAMES, slots::UNUSED};
use serde_json::{Value, json};

/// Joint flag bits and their names in JSON.
const JOINT_FLAG_NAMES: [(u32, &str); 13] = [
    (joint_flags::ACTIVE, "active"),
    (joint_flags::CLAMPED, "clamped"),
    (joint_flags::SLEW_LIMITED, "slew_limited"),
    (joint_flags::STALE_HOLD, "stale_hold"),
    (joint_flags::ESTOP_HOLD, "estop_hold"),
    (joint_flags::FAULT, "fault"),
    (joint_flags::DIRECT, "direct"),
    (joint_flags::HOMED, "homed"),
    (joint_flags::CTRL_ON, "ctrl_on"),
    (joint_flags::DRIVER_ON, "driver_on"),
    (joint_flags::BOARD_ERROR, "board_error"),
    (joint_flags::CURRENT, "current"),
    (joint_flags::COMPLIANT, "compliant"),
];

/// Daemon flag bits and their names in JSON.
const DAEMON_FLAG_NAMES: [(u32, &str); 9] = [
    (daemon_flags::RUNNING, "running"),
    (daemon_flags::STOPPING, "stopping"),
    (daemon_flags::ESTOP, "estop"),
    (daemon_flags::SCHED_FIFO, "sched_fifo"),
    (daemon_flags::MEMORY_LOCKED, "memory_locked"),
    (daemon_flags::DMA_LATENCY, "dma_latency"),
    (daemon_flags::BACKEND_ERROR, "backend_error"),
    (daemon_flags::LOCKSTEP, "lockstep"),
    (daemon_flags::LOCKSTEP_HELD, "lockstep_held"),
];

fn names_of(table: &[(u32, &'static str)], flags: u32) -> Vec<&'static str> {
    table
        .iter()
        .filter(|(b, _)| flags & b != 0)
        .map(|(_, n)| *n)
        .collect()
}

fn bits_of(table: &[(u32, &str)], names: Option<&Value>) -> u32 {
    let names = names
        .and_then(Value::as_array)
        .map_or(&[][..], Vec::as_slice);
    table
        .iter()
        .filter(|(_, n)| names.iter().any(|v| v.as_str() == Some(n)))
        .fold(0, |acc, (b, _)| acc | b)
}

/// Names of the set bits of a joint's flags.
pub fn joint_flag_names(flags: u32) -> Vec<&'static str> {
    names_of(&JOINT_FLAG_NAMES, flags)
}

/// Names of the set bits of the daemon's flags.
pub fn daemon_flag_names(flags: u32) -> Vec<&'static str> {
    names_of(&DAEMON_FLAG_NAMES, flags)
}

fn is_shown(j: &JointState, slot: usize, all: bool) -> bool {
    JOINT_NAMES[slot] != UNUSED && (all || j.flags & joint_flags::ACTIVE != 0)
}

/// The frame as JSON (joints the robot does not have are left out unless `all`).
pub fn json(f: &StateFrame, instance: &str, all: bool) -> Value {
    let joints: Vec<Value> = f
        .joints
        .iter()
        .enumerate()
        .filter(|(slot, j)| is_shown(j, *slot, all))
        .map(|(slot, j)| {
            json!({"name": JOINT_NAMES[slot], "slot": slot, "goal": j.goal, "command": j.command,
                "position": j.position, "velocity": j.velocity, "lower": j.lower, "upper": j.upper,
                "max_velocity": j.max_velocity, "flags": joint_flag_names(j.flags),
                "current_a": (j.flags & joint_flags::CURRENT != 0).then_some(j.current),
                "temperature_c": (j.flags & joint_flags::CURRENT != 0).then_some(j.temperature)})
        })
        .collect();
    let rejections: serde_json::Map<String, Value> = Rejection::ALL
        .iter()
        .map(|r| (r.name().to_owned(), json!(f.rejected(*r))))
        .collect();
    let ft: Vec<Value> = f
        .ft
        .iter()
        .zip(FT_NAMES)
        .map(|(s, n)| json!({"name": n, "available": s.available != 0, "force": s.force, "torque": s.torque}))
        .collect();
    let imu: Vec<Value> = f
        .imu
        .iter()
        .zip(IMU_NAMES)
        .map(|(s, n)| json!({"name": n, "available": s.available != 0, "accel": s.accel, "gyro": s.gyro}))
        .collect();
    let t = &f.timing;
    let b = &f.base;
    json!({
        "instance": instance,
        "seq": f.header.seq,
        "stamp_ns": f.header.stamp_ns,
        "robot_time_s": f.robot_time_ns as f64 * 1e-9,
        "backend": backend_kind::name(f.backend),
        "daemon_flags": daemon_flag_names(f.daemon_flags),
        "filter_tau_s": f.filter_tau_s,
        "timing": {"period_ns": t.period_ns, "wake_latency_ns": t.wake_latency_ns, "read_ns": t.read_ns,
            "estimate_ns": t.estimate_ns, "update_ns": t.update_ns, "control_ns": t.control_ns, "write_ns": t.write_ns, "cycle_period_ns": t.cycle_period_ns,
            "overruns": t.overruns, "missed_deadlines": t.missed_deadlines, "log_dropped": t.log_dropped,
            "state_dropped": t.state_dropped, "channel_restarts": t.channel_restarts,
            "lockstep_wait_ns": t.lockstep_wait_ns, "lockstep_timeouts": t.lockstep_timeouts},
        "rejections": rejections,
        "joints": joints,
        "ft": ft,
        "imu": imu,
        "contacts": f.contacts.iter().zip(hubo_ipc::wire::PAD_NAMES).map(|(c, n)| json!({"pad": n, "available": c.available != 0,
            "points": c.points[..(c.count as usize).min(c.points.len())].iter().map(|p| json!({"position": p.position, "normal": p.normal, "force": p.force})).collect::<Vec<_>>()})).collect::<Vec<_>>(),
        "base": {"available": b.available != 0, "position": b.position, "orientation_xyzw": b.orientation,
            "linear_velocity": b.linear_velocity, "angular_velocity": b.angular_velocity},
        "bus": {"available": f.bus.available != 0, "open_mask": f.bus.open, "decode_errors": f.bus.decode_errors,
            "error_frames": f.bus.error_frames, "bus_off": f.bus.bus_off, "missed_replies": f.bus.missed_replies, "bus_failures": f.bus.bus_failures,
            "frames_sent": f.bus.frames_sent, "frames_received": f.bus.frames_received},
        "power": {"available": f.power.available != 0, "volts": f.power.volts, "amps": f.power.amps, "watts": f.power.watts},
        "estimate": estimate_json(&f.estimate),
        "controller": controller_json(&f.controller),
    })
}

/// The controller in the cycle (a walk): `null` when none has run.
fn controller_json(c: &hubo_ipc::wire::ControllerState) -> Value {
    use hubo_ipc::wire::{controller_kind, controller_status as st};
    if c.kind == controller_kind::NONE {
        return Value::Null;
    }
    json!({
        "kind": if c.kind == controller_kind::WALK { "walk" } else { "?" },
        "status": CONTROLLER_STATUS_NAMES.get(c.status as usize).unwrap_or(&"?"),
        "run": c.run, "landed": c.landed, "steps": c.steps, "stopping": c.stopping != 0,
        "time_s": c.time_s, "distance_m": c.distance_m, "zmp_error_m": c.zmp_error_m,
        "failure": (c.status == st::FAILED).then(|| c.failure()),
    })
}

/// [`hubo_ipc::wire::controller_status`] by value.
pub const CONTROLLER_STATUS_NAMES: [&str; 4] = ["idle", "running", "done", "failed"];

/// The loop's estimate (level frame: see `hubo_ipc::wire::EstimateState`).
fn estimate_json(e: &hubo_ipc::wire::EstimateState) -> Value {
    let cop = |k: usize| (e.cop_valid & (1 << k) != 0).then_some(e.foot_cop[k]);
    json!({"attitude_known": e.attitude_known != 0, "attitude_xyzw": e.attitude,
        "support": SUPPORT_NAMES.get(e.support as usize).copied().unwrap_or("?"),
        "foot_load_n": e.foot_load, "right_cop": cop(0), "left_cop": cop(1),
        "zmp": (e.zmp_valid != 0).then_some(e.zmp), "velocity": e.velocity.to_vec(),
        "ft": e.ft.iter().zip(FT_NAMES).map(|(s, n)| json!({"name": n, "force": s.force, "torque": s.torque})).collect::<Vec<_>>()})
}

/// Support phases by `hubo_ipc::wire::support` number.
pub const SUPPORT_NAMES: [&str; 4] = ["none", "right", "left", "double"];

/// What a viewer needs of a frame [`json`] wrote (a recording's message): sequence and times,
/// flags, joint positions and flags, FT, IMU, contacts and the base; the rest stays zero. Fields a
/// recording does not have (older recordings) stay zero too; a message that is not a state
/// frame's JSON is an error naming the field.
pub fn state_from_json(v: &Value) -> anyhow::Result<StateFrame> {
    use anyhow::Context as _;
    let mut f = StateFrame::zeroed();
    let num = |v: &Value, field: &str| -> anyhow::Result<f64> {
        v.get(field)
            .and_then(Value::as_f64)
            .with_context(|| format!("state message: '{field}' is missing or not a number"))
    };
    let arr3 = |v: Option<&Value>| -> [f64; 3] {
        let mut out = [0.0; 3];
        if let Some(a) = v.and_then(Value::as_array) {
            for (o, x) in out.iter_mut().zip(a) {
                *o = x.as_f64().unwrap_or(0.0);
            }
        }
        out
    };
    f.header.seq = num(v, "seq")? as u64;
    f.header.stamp_ns = num(v, "stamp_ns")? as u64;
    f.robot_time_ns = (num(v, "robot_time_s")? * 1e9).round() as u64;
    f.daemon_flags = bits_of(&DAEMON_FLAG_NAMES, v.get("daemon_flags"));
    f.backend = match v.get("backend").and_then(Value::as_str) {
        Some(name) => (0..8).find(|k| backend_kind::name(*k) == name).unwrap_or(0),
        None => 0,
    };
    let joints = v
        .get("joints")
        .and_then(Value::as_array)
        .context("state message: 'joints' is missing")?;
    for j in joints {
        let slot = num(j, "slot")? as usize;
        let Some(js) = f.joints.get_mut(slot) else {
            anyhow::bail!(
                "state message: joint slot {slot} is beyond the last ({})",
                JOINT_NAMES.len() - 1
            )
        };
        js.position = num(j, "position")?;
        js.goal = j.get("goal").and_then(Value::as_f64).unwrap_or(js.position);
        js.command = j
            .get("command")
            .and_then(Value::as_f64)
            .unwrap_or(js.position);
        js.flags = bits_of(&JOINT_FLAG_NAMES, j.get("flags"));
    }
    let list = |key: &str| {
        v.get(key)
            .and_then(Value::as_array)
            .map_or(&[][..], Vec::as_slice)
    };
    let available =
        |x: &Value| u32::from(x.get("available").and_then(Value::as_bool).unwrap_or(false));
    for (s, ft) in list("ft").iter().zip(f.ft.iter_mut()) {
        ft.available = available(s);
        ft.force = arr3(s.get("force"));
        ft.torque = arr3(s.get("torque"));
    }
    for (s, imu) in list("imu").iter().zip(f.imu.iter_mut()) {
        imu.available = available(s);
        imu.accel = arr3(s.get("accel"));
        imu.gyro = arr3(s.get("gyro"));
    }
    for (c, pad) in list("contacts").iter().zip(f.contacts.iter_mut()) {
        pad.available = available(c);
        let points = c
            .get("points")
            .and_then(Value::as_array)
            .map_or(&[][..], Vec::as_slice);
        for (p, src) in pad.points.iter_mut().zip(points) {
            p.position = arr3(src.get("position"));
            p.normal = arr3(src.get("normal"));
            p.force = src.get("force").and_then(Value::as_f64).unwrap_or(0.0);
        }
        pad.count = points.len().min(pad.points.len()) as u32;
    }
    if let Some(b) = v.get("base") {
        f.base.available = available(b);
        f.base.position = arr3(b.get("position"));
        let mut q = [0.0, 0.0, 0.0, 1.0];
        if let Some(a) = b.get("orientation_xyzw").and_then(Value::as_array) {
            for (o, x) in q.iter_mut().zip(a) {
                *o = x.as_f64().unwrap_or(0.0);
            }
        }
        f.base.orientation = q;
    }
    Ok(f)
}

/// The frame as a table.
pub fn table(f: &StateFrame, instance: &str, all: bool) -> String {
    let mut s = String::new();
    let t = &f.timing;
    let _ = writeln!(
        s,
        "hubod '{instance}'  backend {}  cycle {}  robot time {:.2} s  [{}]",
        backend_kind::name(f.backend),
        f.header.seq,
        f.robot_time_ns as f64 * 1e-9,
        daemon_flag_names(f.daemon_flags).join(" ")
    );
    let _ = writeln!(
        s,
        "loop  period {:.1} ms  wake-up {:.0} µs  read {:.0} µs  estimate {:.0} µs  update {:.0} µs (control {:.0})  write {:.0} µs  overruns {}  missed {}",
        t.period_ns as f64 * 1e-6,
        t.wake_latency_ns as f64 * 1e-3,
        t.read_ns as f64 * 1e-3,
        t.estimate_ns as f64 * 1e-3,
        t.update_ns as f64 * 1e-3,
        t.control_ns as f64 * 1e-3,
        t.write_ns as f64 * 1e-3,
        t.overruns,
        t.missed_deadlines
    );
    if t.channel_restarts > 0 {
        let _ = writeln!(
            s,
            "channels  restarted {} time(s) after the channel process crashed or hung (see hubod's log)",
            t.channel_restarts
        );
    }
    let refused: Vec<String> = Rejection::ALL
        .iter()
        .filter(|r| f.rejected(**r) > 0)
        .map(|r| format!("{} {}", r.name(), f.rejected(*r)))
        .collect();
    let _ = writeln!(
        s,
        "refused  {}",
        if refused.is_empty() {
            "none".to_owned()
        } else {
            refused.join(", ")
        }
    );
    let avail: Vec<&str> = FT_NAMES
        .iter()
        .zip(&f.ft)
        .filter(|(_, x)| x.available != 0)
        .map(|(n, _)| *n)
        .chain(
            IMU_NAMES
                .iter()
                .zip(&f.imu)
                .filter(|(_, x)| x.available != 0)
                .map(|(n, _)| *n),
        )
        .collect();
    let _ = writeln!(
        s,
        "sensors  {}",
        if avail.is_empty() {
            "none available (FT, IMU)".to_owned()
        } else {
            avail.join(" ")
        }
    );
    let e = &f.estimate;
    if e.attitude_known != 0 || e.foot_load.iter().any(|l| *l != 0.0) {
        let [x, y, z, w] = e.attitude;
        let (roll, pitch, yaw) =
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
                .euler_angles();
        let zmp = if e.zmp_valid != 0 {
            format!("ZMP x {:+.3} y {:+.3} m", e.zmp[0], e.zmp[1])
        } else {
            "no ZMP".to_owned()
        };
        let _ = writeln!(
            s,
            "estimate  pelvis roll {:+.2}° pitch {:+.2}° yaw {:+.2}°  support {}  feet R {:.0} N L {:.0} N  {zmp} (level frame)",
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees(),
            SUPPORT_NAMES.get(e.support as usize).unwrap_or(&"?"),
            e.foot_load[0],
            e.foot_load[1],
        );
    }
    let c = &f.controller;
    if c.kind == hubo_ipc::wire::controller_kind::WALK {
        let _ = writeln!(
            s,
            "walk  {}{}  step {}/{}  {:.2} m  {:.1} s  ZMP error {}{}",
            CONTROLLER_STATUS_NAMES
                .get(c.status as usize)
                .unwrap_or(&"?"),
            if c.stopping != 0 { " (stopping)" } else { "" },
            c.landed,
            c.steps,
            c.distance_m,
            c.time_s,
            if c.zmp_error_m.is_nan() {
                "not measured".to_owned()
            } else {
                format!("{:.0} mm", c.zmp_error_m * 1e3)
            },
            if c.status == hubo_ipc::wire::controller_status::FAILED {
                format!(": {}", c.failure())
            } else {
                String::new()
            }
        );
    }
    if f.bus.available != 0 {
        let b = &f.bus;
        let open = |bit: u32| if b.open & bit != 0 { "up" } else { "DOWN" };
        let _ = writeln!(
            s,
            "can  bus0 {} bus1 {}  sent {}  received {}  missed replies {}  decode errors {}  error frames {} (bus-off {})  bus failures {}",
            open(1),
            open(2),
            b.frames_sent,
            b.frames_received,
            b.missed_replies,
            b.decode_errors,
            b.error_frames,
            b.bus_off,
            b.bus_failures
        );
    }
    if f.power.available != 0 {
        let p = &f.power;
        let _ = writeln!(
            s,
            "power  {:.2} V  {:.2} A  {:.1} W",
            p.volts, p.amps, p.watts
        );
    }
    let currents = f.joints.iter().any(|j| j.flags & joint_flags::CURRENT != 0);
    let _ = write!(
        s,
        "{:<5} {:>9} {:>9} {:>9} {:>9}",
        "joint", "goal", "command", "position", "velocity"
    );
    let _ = writeln!(
        s,
        "{}  flags",
        if currents {
            format!(" {:>7} {:>5}", "amps", "°C")
        } else {
            String::new()
        }
    );
    for (slot, j) in f.joints.iter().enumerate() {
        if !is_shown(j, slot, all) {
            continue;
        }
        let flags: Vec<&str> = joint_flag_names(j.flags)
            .into_iter()
            .filter(|n| *n != "active")
            .collect();
        let flags: Vec<&str> = flags.into_iter().filter(|n| *n != "current").collect();
        let _ = write!(
            s,
            "{:<5} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
            JOINT_NAMES[slot],
            j.goal + 0.0, // + 0.0 shows -0.0 as 0.0
            j.command + 0.0,
            j.position + 0.0,
            j.velocity + 0.0,
        );
        if currents {
            let _ = if j.flags & joint_flags::CURRENT != 0 {
                write!(s, " {:>7.2} {:>5.0}", j.current, j.temperature)
            } else {
                write!(s, " {:>7} {:>5}", "-", "-")
            };
        }
        let _ = writeln!(
            s,
            "  {}",
            if j.flags & joint_flags::ACTIVE == 0 {
                "inactive".to_owned()
            } else {
                flags.join(" ")
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_state_message_reads_back_as_the_frame_a_viewer_needs() {
        let mut f = StateFrame::zeroed();
        f.header.seq = 42;
        f.header.stamp_ns = 7_000;
        f.robot_time_ns = 1_230_000_000;
        f.backend = backend_kind::SIM;
        f.daemon_flags = daemon_flags::RUNNING | daemon_flags::ESTOP;
        let reb = hubo_ipc::slot_of("REB").unwrap();
        f.joints[reb].position = -1.2;
        f.joints[reb].flags = joint_flags::ACTIVE | joint_flags::FAULT;
        f.ft[2].available = 1;
        f.ft[2].force = [1.0, 2.0, 300.0];
        f.ft[2].torque = [0.5, -0.25, 0.0];
        f.base.available = 1;
        f.base.position = [0.1, 0.2, 0.9];
        f.base.orientation = [0.0, 0.0, 0.6, 0.8];
        f.contacts[2].available = 1;
        f.contacts[2].count = 2;
        f.contacts[2].points[1].position = [0.1, 0.05, -0.02];
        f.contacts[2].points[1].normal = [0.0, 0.0, 1.0];
        f.contacts[2].points[1].force = 55.0;
        let back = state_from_json(&json(&f, "hubo", false)).unwrap();
        assert_eq!(back.header.seq, 42);
        assert_eq!(back.robot_time_ns, f.robot_time_ns);
        assert_eq!(back.backend, f.backend);
        assert_eq!(back.daemon_flags, f.daemon_flags);
        assert_eq!(back.joints[reb].position, -1.2);
        assert_eq!(back.joints[reb].flags, f.joints[reb].flags);
        assert_eq!(back.ft[2].force, f.ft[2].force);
        assert_eq!(back.ft[2].torque, f.ft[2].torque);
        assert_eq!(back.base.position, f.base.position);
        assert_eq!(back.base.orientation, f.base.orientation);
        assert_eq!(back.contacts[2].count, 2);
        assert_eq!(back.contacts[2].points[1], f.contacts[2].points[1]);

        let e = state_from_json(&serde_json::json!({"seq": 1})).unwrap_err();
        assert!(e.to_string().contains("'stamp_ns'"), "{e}");
    }
}
