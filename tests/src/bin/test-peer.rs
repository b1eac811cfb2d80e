//! `hubo-test-peer`: the other process in end-to-end tests — a reference stream that can be
//! killed mid-stream, a rogue publisher that sends every kind of bad frame, and an idle client
//! that only holds its slots.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use hubo_ipc::wire::{RefFrame, RefKind, RefMode, WIRE_VERSION};
use hubo_ipc::{Endpoint, Instance, slot_of};

#[derive(Parser)]
struct Cli {
    #[arg(long)]
    instance: String,
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand)]
enum Mode {
    /// Streams center + amplitude·sin(2π·freq·t) to one joint, in direct mode, as a stream.
    Stream {
        #[arg(long)]
        joint: String,
        #[arg(long, allow_negative_numbers = true)]
        center: f64,
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        amplitude: f64,
        #[arg(long, default_value_t = 0.5)]
        freq: f64,
        #[arg(long, default_value_t = 100.0)]
        rate: f64,
        #[arg(long, default_value_t = 3600.0)]
        duration: f64,
    },
    /// Sends bad frames of every kind mixed with valid frames that jump between REB's limits.
    Rogue {
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
    },
    /// Holds its node and a reference sender, sending nothing and touching no shared memory.
    Hold {
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let instance = Instance::new(&cli.instance)?;
    let endpoint = Endpoint::new(&instance, &format!("peer-{}", std::process::id()))?;
    let mut tx = endpoint.ref_sender()?;
    let start = Instant::now();
    match cli.mode {
        Mode::Stream {
            joint,
            center,
            amplitude,
            freq,
            rate,
            duration,
        } => {
            let slot = slot_of(&joint).context("joint")?;
            let period = Duration::from_secs_f64(1.0 / rate);
            while start.elapsed().as_secs_f64() < duration {
                let t = start.elapsed().as_secs_f64();
                let mut f = RefFrame::empty(RefKind::Stream);
                f.set(
                    slot,
                    center + amplitude * (2.0 * std::f64::consts::PI * freq * t).sin(),
                    RefMode::Direct,
                );
                tx.send(&f)?;
                std::thread::sleep(period);
            }
        }
        Mode::Hold { duration } => std::thread::sleep(Duration::from_secs_f64(duration)),
        Mode::Rogue { duration } => {
            let reb = slot_of("REB").expect("REB");
            let mut i = 0u64;
            while start.elapsed().as_secs_f64() < duration {
                let mut f = RefFrame::empty(RefKind::Stream);
                match i % 12 {
                    0 => f.set(reb, f64::NAN, RefMode::Direct),
                    1 => f.set(reb, f64::INFINITY, RefMode::Direct),
                    2 => f.set(reb, f64::NEG_INFINITY, RefMode::Direct),
                    3 => f.set(reb, 1e300, RefMode::Direct),
                    4 => f.set(reb, -1e300, RefMode::Direct),
                    5 => {
                        f.set(reb, 0.1, RefMode::Direct);
                        f.mask |= 1 << 45; // slot 45 does not exist
                    }
                    6 => {
                        f.set(reb, 0.1, RefMode::Direct);
                        f.mode[reb] = 7; // no such mode
                    }
                    7 => f.set(slot_of("RF4").expect("RF4"), 0.1, RefMode::Direct), // not on DRC-Hubo
                    8 => {
                        f.set(reb, 0.1, RefMode::Direct);
                        f.kind = 99;
                    }
                    9 => {
                        f.set(reb, 0.1, RefMode::Direct);
                        f.header = hubo_ipc::wire::Header::new(i, 0);
                        f.header.version = WIRE_VERSION + 1;
                        tx.send_raw(&f)?;
                        i += 1;
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    // Valid frames that ask for the largest possible jumps.
                    10 => f.set(reb, -2.66, RefMode::Direct),
                    _ => f.set(reb, 0.35, RefMode::Direct),
                }
                tx.send(&f)?;
                i += 1;
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }
    Ok(())
}
