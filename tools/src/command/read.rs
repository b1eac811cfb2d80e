//! `hubo read`

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use hubo_ipc::Instance;
use hubo_tools::connect::{Client, STALE_AFTER, check_live};
use hubo_tools::show;

/// `hubo read [--watch] [--json] [--all]`
#[derive(clap::Args, Debug)]
#[command(after_help = "With --watch, a daemon that stops or dies is waited for and reconnected to by itself.\nWith --watch --json, one JSON object per line.")]
pub struct Args {
    /// Keep refreshing until interrupted.
    #[arg(long, short)]
    watch: bool,
    /// Refresh interval for --watch, s.
    #[arg(long, default_value_t = 0.2, value_name = "S")]
    interval: f64,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also show slots this robot does not drive.
    #[arg(long)]
    all: bool,
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    if !args.watch {
        let client = Client::connect(instance, "read")?;
        let f = client.current(Duration::from_secs(1))?;
        print(&f, instance, &args)?;
        return Ok(ExitCode::SUCCESS);
    }
    let interval = Duration::from_secs_f64(args.interval.clamp(0.01, 60.0));
    let mut waiting_said = false;
    loop {
        match Client::connect(instance, "read") {
            Ok(client) => {
                waiting_said = false;
                watch(&client, instance, &args, interval)?;
                eprintln!("hubo read: lost hubod on instance '{}'; waiting for it to come back", instance.name());
            }
            Err(e) => {
                if !waiting_said {
                    eprintln!("hubo read: {e:#}; waiting for hubod...");
                    waiting_said = true;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Shows frames until the daemon is gone; returns then (errors only for output failures).
fn watch(client: &Client, instance: &Instance, args: &Args, interval: Duration) -> Result<()> {
    let mut last_frame = Instant::now();
    let mut last_seq = None;
    loop {
        let frame = match client.state.wait(interval) {
            Ok(f) => f,
            Err(_) => return Ok(()),
        };
        match frame {
            Some(f) if check_live(&f, instance).is_ok()
                && last_seq != Some(f.header.seq) => {
                    last_seq = Some(f.header.seq);
                    last_frame = Instant::now();
                    print(&f, instance, args)?;
                }
            Some(_) => return Ok(()), // stopping or stale
            None if last_frame.elapsed() > STALE_AFTER => return Ok(()),
            None => {}
        }
        std::thread::sleep(interval);
    }
}

fn print(f: &hubo_ipc::wire::StateFrame, instance: &Instance, args: &Args) -> Result<()> {
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(out, "{}", show::json(f, instance.name(), args.all))?;
    } else {
        if args.watch {
            write!(out, "\x1b[H\x1b[2J")?; // clear screen
        }
        write!(out, "{}", show::table(f, instance.name(), args.all))?;
    }
    out.flush()?;
    Ok(())
}
