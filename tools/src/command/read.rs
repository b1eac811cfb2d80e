//! `hubo read`

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use hubo_ipc::Instance;
use hubo_tools::connect::{Client, Followed, Follower};
use hubo_tools::show;

/// `hubo read [--watch] [--json] [--all]`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "With --watch, a daemon that stops or dies is waited for and reconnected to by itself.\nWith --watch --json, one JSON object per line."
)]
pub struct Args {
    #[command(flatten)]
    live: hubo_tools::args::Live,
    /// Also show slots this robot does not drive.
    #[arg(long)]
    all: bool,
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    if !args.live.watch {
        let client = Client::connect(instance, "read")?;
        let f = client.current(Duration::from_secs(1))?;
        print(&f, instance, &args)?;
        return Ok(ExitCode::SUCCESS);
    }
    let interval = Duration::from_secs_f64(args.live.interval);
    // The follower reconnects by itself when hubod stops, dies or restarts.
    let mut follower = Follower::new(instance, "read");
    let mut waiting_said = false;
    loop {
        match follower.next(interval.max(Duration::from_millis(200)))? {
            Followed::Frame { frame, .. } | Followed::Restarted(frame) => {
                waiting_said = false;
                print(&frame, instance, &args)?;
                std::thread::sleep(interval);
            }
            Followed::Waiting if !waiting_said => {
                eprintln!(
                    "hubo read: no state from hubod on instance '{}'; waiting for it...",
                    instance.name()
                );
                waiting_said = true;
            }
            Followed::Waiting => {}
        }
    }
}

/// `hubo --remote E read`
pub fn run_remote(
    instance: &Instance,
    remote: &super::remote::RemoteArgs,
    args: Args,
) -> Result<ExitCode> {
    super::remote::read(
        instance,
        remote,
        args.live.json,
        args.live.watch,
        args.all,
        args.live.interval,
    )
}

fn print(f: &hubo_ipc::wire::StateFrame, instance: &Instance, args: &Args) -> Result<()> {
    let mut out = std::io::stdout().lock();
    if args.live.json {
        writeln!(out, "{}", show::json(f, instance.name(), args.all))?;
    } else {
        if args.live.watch {
            write!(out, "\x1b[H\x1b[2J")?; // clear screen
        }
        write!(out, "{}", show::table(f, instance.name(), args.all))?;
    }
    out.flush()?;
    Ok(())
}
