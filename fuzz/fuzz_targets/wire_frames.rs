//! Any sequence of frames a client can put in shared memory — joint references, commands and
//! trajectory requests, bytes as they come — through the daemon's own validation: nothing panics,
//! no motor command ever leaves the joint limits, jumps faster than the velocity limit or becomes
//! non-finite, and a refused reference frame changes nothing.
#![no_main]

use hubo_drivers::KinematicBackend;
use hubo_ipc::NUM_SLOTS;
use hubo_ipc::wire::{CommandRequest, Header, RefFrame, RefKind, TrajRequest};
use hubo_model::JointTable;
use hubod::control::{ControlSettings, Controller};
use hubod::logq::LogQueue;
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;

mod common;

const DT: f64 = 0.01;

#[derive(Arbitrary, Debug)]
enum Op {
    /// A reference frame: `body` overwrites everything after the header, byte for byte.
    Ref {
        source: u8,
        version_ok: bool,
        body: Vec<u8>,
    },
    /// A command request, any code, joint and arguments.
    Command {
        version_ok: bool,
        code: u32,
        joint: i32,
        args: [f64; 8],
    },
    /// A trajectory request with any counts, slots and numbers.
    Traj {
        interpolation: u32,
        points: u32,
        joints: u32,
        slots: Vec<u32>,
        numbers: Vec<f64>,
        goal_time_tolerance: f64,
    },
    /// Some control cycles.
    Cycles(u8),
}

fn header(ok: bool) -> Header {
    let mut h = Header::new(1, 0);
    if !ok {
        h.version = h.version.wrapping_add(1);
    }
    h
}

fn check(c: &Controller<u8>, before: &[f64; NUM_SLOTS]) {
    for (slot, lim) in c.limits().iter().enumerate() {
        let Some(l) = lim else { continue };
        let x = c.command()[slot];
        assert!(
            x.is_finite() && l.contains(x),
            "slot {slot}: command {x} outside {l:?}"
        );
        assert!(
            (x - before[slot]).abs() <= l.velocity * DT + 1e-9,
            "slot {slot} jumped {} → {x}",
            before[slot]
        );
    }
}

fuzz_target!(|ops: Vec<Op>| {
    let table = JointTable::drchubo();
    let settings = ControlSettings {
        filter_tau_s: 0.2,
        ref_timeout_ns: 500_000_000,
    };
    let mut ctl = Controller::<u8>::new(&table, settings, &[0.0; NUM_SLOTS]);
    let mut backend = KinematicBackend::new(&table);
    let log = LogQueue::new(64);
    let measured = [0.0; NUM_SLOTS];
    let mut now = 0u64;
    for op in ops.iter().take(64) {
        match op {
            Op::Ref {
                source,
                version_ok,
                body,
            } => {
                let mut f = RefFrame::empty(RefKind::Setpoint);
                let start = size_of::<Header>();
                let n = body.len().min(size_of::<RefFrame>() - start);
                // SAFETY: RefFrame is repr(C) of integers and floats: every byte pattern is a value.
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        body.as_ptr(),
                        (&raw mut f).cast::<u8>().add(start),
                        n,
                    )
                };
                f.header = header(*version_ok);
                let goal = *ctl.goal();
                if !ctl.accept(*source % 4, now, &f) {
                    assert_eq!(
                        goal.map(f64::to_bits),
                        ctl.goal().map(f64::to_bits),
                        "a refused frame changed goals"
                    );
                }
            }
            Op::Command {
                version_ok,
                code,
                joint,
                args,
            } => {
                let mut r = CommandRequest {
                    header: header(*version_ok),
                    id: 1,
                    code: *code,
                    joint: *joint,
                    args: *args,
                };
                r.header.seq = 1;
                let before = *ctl.command();
                use hubod::commands::{Decision, decide, send_board};
                if let Decision::Board(b) = decide(&mut ctl, &log, &measured, &r) {
                    let _ = send_board(&mut ctl, &mut backend, &measured, &b);
                }
                for (slot, lim) in ctl.limits().iter().enumerate() {
                    if let Some(l) = lim {
                        assert!(
                            ctl.command()[slot].is_finite() && l.contains(ctl.command()[slot]),
                            "slot {slot} after {r:?} (was {})",
                            before[slot]
                        );
                    }
                }
            }
            Op::Traj {
                interpolation,
                points,
                joints,
                slots,
                numbers,
                goal_time_tolerance,
            } => {
                // SAFETY: all-zero is a valid TrajRequest (integers and floats).
                let mut r: Box<TrajRequest> = unsafe { Box::new_zeroed().assume_init() };
                r.header = header(true);
                (r.interpolation, r.points, r.joints, r.goal_time_tolerance) =
                    (*interpolation, *points, *joints, *goal_time_tolerance);
                for (d, s) in r.slots.iter_mut().zip(slots) {
                    *d = *s;
                }
                let mut it = numbers.iter().copied();
                let (p, j) = ((*points as usize).min(8), (*joints as usize).min(NUM_SLOTS));
                for k in 0..p {
                    r.times[k] = it.next().unwrap_or(0.0);
                    for c in 0..j {
                        r.positions[k][c] = it.next().unwrap_or(0.0);
                        r.velocities[k][c] = it.next().unwrap_or(0.0);
                    }
                }
                if let Ok((traj, _)) = hubod::traj::from_request(&r) {
                    let limits = ctl.limits();
                    if traj.validate(limits, &measured, "request").is_ok() {
                        common::assert_stays_inside_limits(&traj, limits, &measured, 50);
                    }
                }
            }
            Op::Cycles(n) => {
                for _ in 0..*n % 32 {
                    now += (DT * 1e9) as u64;
                    let before = *ctl.command();
                    ctl.update(now, DT);
                    check(&ctl, &before);
                }
            }
        }
    }
});
