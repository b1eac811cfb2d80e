//! `hubo top`: a live terminal view of the robot — loop figures over the last second, the
//! trajectory, stability (when hubo-stability runs), the CAN buses, and every joint with its
//! faults first.

use std::fmt::Write as _;
use std::io::Write as _;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use hubo_ipc::wire::{StateFrame, joint_flags as jf, stability_method as m, traj_status};
use hubo_ipc::{Endpoint, Instance, JOINT_NAMES};
use hubo_tools::connect::{Client, Followed, Follower};
use hubo_tools::show::{daemon_flag_names, joint_flag_names};

/// `hubo top [--interval S] [--iterations N]`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "q or Ctrl-C quits. Without a terminal (or with --iterations), it prints that many views and exits."
)]
pub struct Args {
    /// Refresh interval, s.
    #[arg(long, default_value_t = 0.5, value_name = "S", value_parser = hubo_tools::args::seconds(0.05, 60.0))]
    interval: f64,
    /// Stop after this many views (default: until interrupted).
    #[arg(long, value_name = "N")]
    iterations: Option<u64>,
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    // Fails early when no hubod runs; later it follows the daemon through restarts.
    Client::connect(instance, "top")?.current(Duration::from_secs(1))?;
    let mut follower = Follower::new(instance, "top");
    let endpoint = Endpoint::new(instance, "top-stability")?;
    let mut stability = endpoint.stability_reader().ok();
    let interval = Duration::from_secs_f64(args.interval);
    let tty = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let mut shown = 0u64;
    loop {
        // Every frame of the interval, for the loop figures.
        let until = Instant::now() + interval;
        let mut lat: Vec<f64> = Vec::new();
        let mut last: Option<StateFrame> = None;
        let mut first: Option<StateFrame> = None;
        while Instant::now() < until || last.is_none() {
            let f = match follower.next(Duration::from_millis(100))? {
                Followed::Frame { frame, .. } => *frame,
                // A new daemon: its counters start again, so do the interval's figures.
                Followed::Restarted(frame) => {
                    (first, lat) = (None, Vec::new());
                    *frame
                }
                Followed::Waiting => continue,
            };
            lat.push(f.timing.wake_latency_ns as f64 * 1e-3);
            first.get_or_insert(f);
            last = Some(f);
        }
        if stability.is_none() {
            stability = endpoint.stability_reader().ok();
        }
        let st = stability.as_ref().and_then(|r| r.latest().ok().flatten());
        let (f, f0) = (last.expect("frames"), first.expect("frames"));
        let view = render(instance, &f, &f0, &mut lat, st.as_ref());
        if tty {
            print!("\x1b[2J\x1b[H");
        }
        print!("{view}");
        std::io::stdout().flush()?;
        shown += 1;
        if args.iterations.is_some_and(|n| shown >= n) {
            return Ok(ExitCode::SUCCESS);
        }
    }
}

fn render(
    instance: &Instance,
    f: &StateFrame,
    f0: &StateFrame,
    lat: &mut [f64],
    st: Option<&hubo_ipc::wire::StabilityFrame>,
) -> String {
    let mut s = String::new();
    let t = &f.timing;
    let _ = writeln!(
        s,
        "hubod '{}'  {}  cycle {}  robot time {:.1} s  [{}]",
        instance.name(),
        hubo_ipc::wire::backend_kind::name(f.backend),
        f.header.seq,
        f.robot_time_ns as f64 * 1e-9,
        daemon_flag_names(f.daemon_flags).join(" ")
    );
    lat.sort_by(f64::total_cmp);
    let p = |q: f64| lat[((q * lat.len() as f64).ceil() as usize).clamp(1, lat.len()) - 1];
    let _ = writeln!(
        s,
        "loop  {} cycles  wake-up p50 {:.0} µs  max {:.0} µs  overruns +{} ({} total)  read {:.0} µs  estimate {:.0} µs  update {:.0} µs (control {:.0})  write {:.0} µs",
        lat.len(),
        p(0.5),
        p(1.0),
        t.overruns - f0.timing.overruns,
        t.overruns,
        t.read_ns as f64 * 1e-3,
        t.estimate_ns as f64 * 1e-3,
        t.update_ns as f64 * 1e-3,
        t.control_ns as f64 * 1e-3,
        t.write_ns as f64 * 1e-3
    );
    for tr in f.traj.iter().filter(|t| t.id != 0) {
        let status = traj_status::NAMES.get(tr.status as usize).unwrap_or(&"?");
        let err = if tr.error_slot >= 0 {
            format!(
                "  {} off by {:.3} rad",
                JOINT_NAMES[tr.error_slot as usize], tr.error
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "traj  {status}  {:.2}/{:.2} s  waypoint {}{err}",
            tr.time_s.min(tr.duration_s),
            tr.duration_s,
            tr.point
        );
    }
    match st {
        Some(r) => {
            let e = &r.methods[m::EXACT];
            let _ = writeln!(
                s,
                "stability  {}  s* {:.3}  push margin {:.0} N  zmp {}  contacts {} on {} bodies",
                if e.ran == 0 {
                    "-"
                } else if e.stable != 0 {
                    "STABLE"
                } else {
                    "UNSTABLE"
                },
                e.scale,
                e.margin,
                if r.zmp_available != 0 {
                    format!("({:.3}, {:.3}) m", r.zmp[0], r.zmp[1])
                } else {
                    "-".into()
                },
                r.contacts,
                r.bodies
            );
        }
        None => {
            let _ = writeln!(s, "stability  (no hubo-stability running)");
        }
    }
    if f.bus.available != 0 {
        let b = &f.bus;
        let _ = writeln!(
            s,
            "can  open {:02b}  missed {}  decode errors {}  error frames {} (bus-off {})  failures {}",
            b.open, b.missed_replies, b.decode_errors, b.error_frames, b.bus_off, b.bus_failures
        );
    }
    // Joints: faulted ones first, then the rest in slot order, four per line.
    let mut joints: Vec<usize> = (0..hubo_ipc::NUM_SLOTS)
        .filter(|s| f.joints[*s].flags & jf::ACTIVE != 0)
        .collect();
    joints.sort_by_key(|s| (f.joints[*s].flags & (jf::FAULT | jf::BOARD_ERROR) == 0, *s));
    let faults = joints
        .iter()
        .filter(|s| f.joints[**s].flags & (jf::FAULT | jf::BOARD_ERROR) != 0)
        .count();
    let _ = writeln!(s, "joints  {} active, {faults} faulted", joints.len());
    for row in joints.chunks(4) {
        for slot in row {
            let j = &f.joints[*slot];
            let marks: String = joint_flag_names(j.flags)
                .iter()
                .filter_map(|n| match *n {
                    "fault" => Some('F'),
                    "board_error" => Some('B'),
                    "estop_hold" => Some('E'),
                    "slew_limited" => Some('S'),
                    "clamped" => Some('C'),
                    "stale_hold" => Some('H'),
                    _ => None,
                })
                .collect();
            let _ = write!(
                s,
                "{:<4} {:>8.3} {:<3}  ",
                JOINT_NAMES[*slot],
                j.position + 0.0,
                marks
            );
        }
        s.push('\n');
    }
    s.push_str(
        "flags: F fault  B board error  E e-stop hold  S slew-limited  C clamped  H stale hold\n",
    );
    s
}
