//! `hubo-test-peer`: the other process in end-to-end tests — a reference stream that can be
//! killed mid-stream, a rogue publisher that sends every kind of bad frame, an idle client that
//! only holds its slots, and a scribbler that writes random bytes into every file of an instance
//! it can open for writing.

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
        #[command(flatten)]
        sine: Sine,
    },
    /// [`Mode::Stream`] from another machine: through hubo-bridge at `endpoint` (Zenoh),
    /// authenticated as `user` with the password in `password_file`; carries on through a link
    /// that drops and comes back (Zenoh reconnects the session).
    RemoteStream {
        #[arg(long)]
        endpoint: String,
        #[arg(long)]
        user: String,
        #[arg(long)]
        password_file: std::path::PathBuf,
        #[command(flatten)]
        sine: Sine,
    },
    /// Sends bad frames of every kind mixed with valid frames that jump between REB's limits.
    Rogue {
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
    },
    /// Sends random reference frames as fast as it can: random mask, modes, kind, values (NaN,
    /// ±Inf, huge, subnormal, in range) and, one in eight, a wrong version.
    Random {
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Sends random command requests as fast as the channel answers them (random code, joint,
    /// arguments and, one in eight, version), counting the replies.
    Garbage {
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Holds its node and a reference sender, sending nothing and touching no shared memory.
    Hold {
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
    },
    /// Writes random bytes at random places into every file under the instance's directory that
    /// it may open for writing, over and over (uses no iceoryx2 itself).
    Scribble {
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// A sine on one joint: center + amplitude·sin(2π·freq·t), at `rate` frames a second.
#[derive(clap::Args)]
struct Sine {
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
}

impl Sine {
    /// Calls `send` with each frame of the sine until its duration is over.
    fn run(&self, mut send: impl FnMut(&RefFrame) -> Result<()>) -> Result<()> {
        let slot = slot_of(&self.joint).context("joint")?;
        let period = Duration::from_secs_f64(1.0 / self.rate);
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < self.duration {
            let t = start.elapsed().as_secs_f64();
            let mut f = RefFrame::empty(RefKind::Stream);
            let phase = 2.0 * std::f64::consts::PI * self.freq * t;
            f.set(
                slot,
                self.center + self.amplitude * phase.sin(),
                RefMode::Direct,
            );
            send(&f)?;
            std::thread::sleep(period);
        }
        Ok(())
    }
}

/// Every regular file under `dir`.
fn files_under(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        match e.file_type() {
            Ok(t) if t.is_dir() => files_under(&e.path(), out),
            Ok(t) if t.is_file() => out.push(e.path()),
            _ => {}
        }
    }
}

/// See [`Mode::Scribble`]. Prints what it wrote into and what it could not open.
fn scribble(instance: &Instance, duration: f64, seed: u64) {
    use std::collections::BTreeSet;
    use std::os::unix::fs::FileExt;
    let dir = hubo_ipc::access::instance_dir(instance);
    let mut rng = XorShift(seed.max(1));
    let (mut written, mut refused) = (BTreeSet::new(), BTreeSet::new());
    let mut writes = 0u64;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < duration {
        let mut files = Vec::new();
        files_under(&dir, &mut files);
        for path in files {
            let name = path
                .strip_prefix(&dir)
                .map_or_else(|_| path.display().to_string(), |p| p.display().to_string());
            let Ok(f) = std::fs::OpenOptions::new().write(true).open(&path) else {
                refused.insert(name);
                continue;
            };
            let len = f.metadata().map_or(0, |m| m.len());
            for _ in 0..4 {
                if len == 0 {
                    break;
                }
                let at = rng.next() % len;
                let bytes = rng.next().to_ne_bytes();
                let n = (1 + rng.next() % 8).min(len - at) as usize;
                if f.write_at(&bytes[..n], at).is_ok() {
                    writes += 1;
                }
            }
            written.insert(name);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    println!("{writes} writes into {} files", written.len());
    for f in &written {
        println!("written: {f}");
    }
    for f in refused.difference(&written) {
        println!("refused: {f}");
    }
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let instance = Instance::new(&cli.instance)?;
    if let Mode::RemoteStream {
        endpoint,
        user,
        password_file,
        sine,
    } = &cli.mode
    {
        let password = hubo_remote::Credentials::password_from(password_file)?;
        let credentials = hubo_remote::Credentials {
            user: user.clone(),
            password,
        };
        let mut remote = hubo_remote::Remote::connect(
            endpoint,
            instance.name(),
            Some(&credentials),
            &hubo_remote::Tls::default(),
        )?;
        println!("streaming");
        // A dropped link is the point of some tests: keep sending.
        return sine.run(|f| {
            let _ = remote.send_ref(f);
            Ok(())
        });
    }
    if let Mode::Scribble { duration, seed } = cli.mode {
        scribble(&instance, duration, seed);
        return Ok(());
    }
    let endpoint = Endpoint::new(&instance, &format!("peer-{}", std::process::id()))?;
    let mut tx = endpoint.ref_sender()?;
    let start = Instant::now();
    match cli.mode {
        Mode::Stream { sine } => sine.run(|f| Ok(tx.send(f)?))?,
        Mode::Hold { duration } => std::thread::sleep(Duration::from_secs_f64(duration)),
        Mode::Scribble { .. } | Mode::RemoteStream { .. } => {
            unreachable!("handled above, without hubod's shared memory")
        }
        Mode::Random { duration, seed } => {
            let mut rng = XorShift(seed.max(1));
            let mut i = 0u64;
            while start.elapsed().as_secs_f64() < duration {
                let mut f = RefFrame::empty(RefKind::Stream);
                // Mostly real slots (so the values are checked), one in eight any bits.
                f.mask = if rng.next().is_multiple_of(8) {
                    rng.next()
                } else {
                    rng.next() & ((1 << hubo_ipc::NUM_SLOTS) - 1)
                };
                f.kind = (rng.next() % 4) as u32;
                for s in 0..hubo_ipc::NUM_SLOTS {
                    f.mode[s] = (rng.next() % 3) as u8;
                    f.value[s] = rng.value();
                }
                if rng.next().is_multiple_of(8) {
                    f.header = hubo_ipc::wire::Header::new(i, 0);
                    f.header.version = (rng.next() % 4) as u32;
                    tx.send_raw(&f)?;
                } else {
                    tx.send(&f)?;
                }
                i += 1;
                if i.is_multiple_of(64) {
                    std::thread::yield_now();
                }
            }
            println!("{i} frames");
        }
        Mode::Garbage { duration, seed } => {
            let mut rng = XorShift(seed.max(1));
            let mut client = endpoint.command_client()?;
            let mut replies = 0u64;
            while start.elapsed().as_secs_f64() < duration {
                let code = (rng.next() % 16) as u32;
                // Never e-stop or release: the test engages e-stop itself.
                if code == hubo_ipc::wire::CommandCode::EStop as u32
                    || code == hubo_ipc::wire::CommandCode::Release as u32
                {
                    continue;
                }
                let mut r = hubo_ipc::wire::CommandRequest::new(
                    0,
                    hubo_ipc::wire::CommandCode::NullImu,
                    (rng.next() % 64) as i32 - 8,
                );
                r.code = code;
                r.args = std::array::from_fn(|_| rng.value());
                if rng.next().is_multiple_of(8) {
                    r.header.version = (rng.next() % 4) as u32;
                }
                client.call(r, Duration::from_secs(2))?;
                replies += 1;
            }
            println!("{replies} replies");
        }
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

/// A small deterministic generator (the peers' inputs are reproducible from their seed).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// NaN, ±Inf, huge, subnormal or an angle within ±4 rad.
    fn value(&mut self) -> f64 {
        match self.next() % 8 {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 1e300,
            4 => f64::from_bits(self.next() % 0x000f_ffff_ffff_ffff), // subnormal
            _ => (self.next() % 8000) as f64 / 1000.0 - 4.0,
        }
    }
}
