//! `hubo demo`: moves the arms through a few poses and draws them moving.

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use hubo_ipc::wire::{RefFrame, RefKind, RefMode};
use hubo_ipc::{Instance, JOINT_NAMES, slot_of};
use hubo_tools::connect::Client;

/// `hubo demo`
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds to hold each pose.
    #[arg(long, default_value_t = 2.0, value_name = "S", value_parser = hubo_tools::args::seconds(0.2, 60.0))]
    hold: f64,
}

const POSES: [(&str, &[(&str, f64)]); 4] = [
    (
        "elbows bent (OpenHubo's REP/LEP = -1.57)",
        &[("REP", -1.57), ("LEP", -1.57)],
    ),
    (
        "right arm forward, waist turned",
        &[("RSP", -1.2), ("REB", -0.6), ("WST", 0.5)],
    ),
    (
        "left arm forward, waist turned back",
        &[
            ("LSP", -1.2),
            ("LEB", -0.6),
            ("RSP", 0.0),
            ("REB", 0.0),
            ("WST", -0.5),
        ],
    ),
    (
        "home",
        &[
            ("LSP", 0.0),
            ("LEB", 0.0),
            ("RSP", 0.0),
            ("REB", 0.0),
            ("WST", 0.0),
        ],
    ),
];

const SHOWN: [&str; 5] = ["WST", "RSP", "REB", "LSP", "LEB"];

fn bar(value: f64, lower: f64, upper: f64) -> String {
    const W: usize = 40;
    let span = (upper - lower).max(1e-9);
    let at = (((value - lower) / span) * (W as f64 - 1.0))
        .round()
        .clamp(0.0, W as f64 - 1.0) as usize;
    let zero = (((0.0 - lower) / span) * (W as f64 - 1.0))
        .round()
        .clamp(0.0, W as f64 - 1.0) as usize;
    (0..W)
        .map(|i| {
            if i == at {
                '#'
            } else if i == zero {
                '|'
            } else {
                '-'
            }
        })
        .collect()
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let client = Client::connect(instance, "demo")?;
    let mut sender = client.endpoint.ref_sender()?;
    let state = client.current(Duration::from_secs(1))?;
    if state.daemon_flags & hubo_ipc::wire::daemon_flags::ESTOP != 0 {
        hubo_tools::refuse!("hubod is in e-stop and refuses references: `hubo cmd release` first");
    }
    let mut seq = state.header.seq;
    let mut out = std::io::stdout();
    println!(
        "hubo demo: moving the arms of the robot on instance '{}' (Ctrl-C to stop)\n",
        instance.name()
    );
    for (title, pose) in POSES {
        let mut frame = RefFrame::empty(RefKind::Setpoint);
        for (name, v) in pose {
            frame.set(
                slot_of(name).expect("demo joints exist"),
                *v,
                RefMode::Filter,
            );
        }
        sender.send(&frame)?;
        let start = Instant::now();
        let mut first = true;
        while start.elapsed().as_secs_f64() < args.hold {
            let f = client.next(seq, Duration::from_secs(1))?;
            seq = f.header.seq;
            if !first {
                write!(out, "\x1b[{}A", SHOWN.len() + 1)?;
            }
            first = false;
            writeln!(
                out,
                "{:<50}",
                format!("-> {title}  t={:.1}s", start.elapsed().as_secs_f64())
            )?;
            for name in SHOWN {
                let s = slot_of(name).expect("demo joints exist");
                let j = &f.joints[s];
                writeln!(
                    out,
                    "  {:<4} {:+.3} rad  [{}]",
                    JOINT_NAMES[s],
                    j.position,
                    bar(j.position, j.lower, j.upper)
                )?;
            }
            out.flush()?;
            std::thread::sleep(Duration::from_millis(50));
        }
        println!();
    }
    println!("done. Try: hubo read, hubo pose REB=-1.0 --wait, hubo cmd estop");
    Ok(ExitCode::SUCCESS)
}
