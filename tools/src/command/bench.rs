//! `hubo bench`: measurements for BENCHMARKS.md, each beside a baseline from the same run.

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use hubo_ipc::wire::{Header, StateFrame};
use hubo_ipc::{Endpoint, Instance, monotonic_ns};
use hubo_tools::connect::Client;
use hubo_tools::stats::Summary;
use serde_json::json;

/// `hubo bench ipc|loop|ik|remote`
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand, Debug)]
enum What {
    /// Cross-process latency of a state frame: iceoryx2 `state` channel vs a Unix-domain socket,
    /// each with a waiting and a polling reader, in one run.
    Ipc {
        /// Frames per configuration.
        #[arg(long, default_value_t = 5000)]
        samples: u64,
        /// Publish rate, Hz.
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// Hold /dev/cpu_dma_latency at 0 during the run (as hubod does).
        #[arg(long)]
        dma_latency: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Wake-up latency and cycle period of a running hubod, from its state frames.
    Loop {
        /// How long to record, s (at most an hour: the baseline keeps its samples).
        #[arg(long, default_value_t = 60.0, value_name = "S", value_parser = hubo_tools::args::seconds(0.1, 3600.0))]
        duration: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The whole-body IK beside the finite-difference IK on one four-point ladder pose (the same
    /// goals, the same run), and how often it finds random reachable goal sets from standing.
    Ik {
        /// Timed solves of each IK.
        #[arg(long, default_value_t = 200)]
        samples: usize,
        /// Random goal sets.
        #[arg(long, default_value_t = 200)]
        sets: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The latency of hubod's state through its hubo-bridge beside the same states read locally
    /// through iceoryx2, in one run (with `hubo --remote ENDPOINT`; run where both reach hubod).
    Remote {
        /// States to time through the bridge.
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
        samples: u64,
        /// Ping round trips to time after.
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(0..=100_000))]
        pings: u32,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// (internal) the receiving process of `bench ipc`.
    #[command(hide = true)]
    IpcPeer {
        #[arg(long)]
        transport: String,
        #[arg(long)]
        reader: String,
        #[arg(long)]
        samples: u64,
        #[arg(long)]
        target: String,
    },
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    match args.what {
        What::Ipc {
            samples,
            rate,
            dma_latency,
            json,
        } => ipc(samples, rate, dma_latency, json),
        What::Loop { duration, json } => loop_bench(instance, duration, json),
        What::Ik {
            samples,
            sets,
            json,
        } => super::bench_ik::run(samples, sets, json),
        What::Remote { .. } => {
            bail!(
                "hubo bench remote measures a bridge: give it with hubo --remote ENDPOINT bench remote"
            )
        }
        What::IpcPeer {
            transport,
            reader,
            samples,
            target,
        } => peer(&transport, &reader, samples, &target),
    }
}

/// `hubo --remote E bench ...`: only `bench remote` goes through a bridge.
pub fn run_remote(
    instance: &Instance,
    remote: &super::remote::RemoteArgs,
    args: Args,
) -> Result<ExitCode> {
    match args.what {
        What::Remote {
            samples,
            pings,
            json,
        } => super::bench_remote::run(instance, remote, samples, pings, json),
        _ => bail!("--remote works with `bench remote` only (the other benchmarks are local)"),
    }
}

const CONFIGS: [(&str, &str); 4] = [
    ("iceoryx2", "wait"),
    ("uds", "wait"),
    ("iceoryx2", "poll"),
    ("uds", "poll"),
];
const FRAME_BYTES: usize = std::mem::size_of::<StateFrame>();

fn frame_bytes(f: &StateFrame) -> &[u8] {
    // SAFETY: StateFrame is repr(C) plain old data; reading its bytes is sound.
    unsafe { std::slice::from_raw_parts((f as *const StateFrame).cast::<u8>(), FRAME_BYTES) }
}

fn ipc(samples: u64, rate: f64, dma: bool, as_json: bool) -> Result<ExitCode> {
    if !(1.0..=100_000.0).contains(&rate) || samples == 0 {
        bail!("--rate must be 1-100000 Hz and --samples > 0");
    }
    let _dma = if dma {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .context("--dma-latency: opening /dev/cpu_dma_latency")?;
        f.write_all(&0i32.to_ne_bytes())?;
        Some(f)
    } else {
        None
    };
    let exe = std::env::current_exe()?;
    let mut results = Vec::new();
    for (transport, reader) in CONFIGS {
        let target = format!(
            "bench{}{}{}",
            std::process::id(),
            &transport[..1],
            &reader[..1]
        );
        eprintln!(
            "bench ipc: {transport} / {reader} reader, {samples} frames of {FRAME_BYTES} B at {rate} Hz ..."
        );
        let r = run_config(&exe, transport, reader, samples, rate, &target)?;
        results.push(r);
    }
    if as_json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"frame_bytes": FRAME_BYTES, "rate_hz": rate, "dma_latency": dma, "results": results})
            )?
        );
    } else {
        println!(
            "frame {FRAME_BYTES} B, {rate} Hz, {samples} frames per row, cpu_dma_latency held: {dma}; latency in µs"
        );
        println!(
            "{:<9} {:<6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>6}",
            "transport", "reader", "p50", "p99", "p99.9", "max", "mean", "lost"
        );
        for r in &results {
            let l = &r["latency_us"];
            println!(
                "{:<9} {:<6} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>6}",
                r["transport"].as_str().unwrap_or(""),
                r["reader"].as_str().unwrap_or(""),
                l["p50"].as_f64().unwrap_or(f64::NAN),
                l["p99"].as_f64().unwrap_or(f64::NAN),
                l["p99_9"].as_f64().unwrap_or(f64::NAN),
                l["max"].as_f64().unwrap_or(f64::NAN),
                l["mean"].as_f64().unwrap_or(f64::NAN),
                r["lost"]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn run_config(
    exe: &std::path::Path,
    transport: &str,
    reader: &str,
    samples: u64,
    rate: f64,
    target: &str,
) -> Result<serde_json::Value> {
    let period_ns = (1e9 / rate) as u64;
    let sock_path = std::env::temp_dir().join(format!("{target}.sock"));
    let _ = std::fs::remove_file(&sock_path);
    // The sending side is set up before the peer starts, so the peer can connect at once.
    let instance = Instance::new(target)?;
    // Its own instance, with no hubod: make its directory as hubod would.
    hubo_ipc::access::prepare_dir(&hubo_ipc::access::ipc_dir())?;
    hubo_ipc::access::prepare_instance_dir(&instance)?;
    let endpoint = Endpoint::new(&instance, "bench-pub")?;
    let publisher = if transport == "iceoryx2" {
        Some(endpoint.state_publisher(4)?)
    } else {
        None
    };
    let listener = if transport == "uds" {
        Some(UnixListener::bind(&sock_path)?)
    } else {
        None
    };
    let peer_target = if transport == "uds" {
        sock_path.display().to_string()
    } else {
        target.to_owned()
    };
    let mut child = Command::new(exe)
        .args([
            "bench",
            "ipc-peer",
            "--transport",
            transport,
            "--reader",
            reader,
            "--samples",
            &samples.to_string(),
            "--target",
            &peer_target,
        ])
        .stdout(Stdio::piped())
        .spawn()?;
    let mut out = BufReader::new(child.stdout.take().expect("piped"));
    let mut stream = match &listener {
        Some(l) => Some(l.accept()?.0),
        None => None,
    };
    let mut line = String::new();
    out.read_line(&mut line)?;
    if line.trim() != "ready" {
        bail!("bench peer did not start: {line}");
    }
    std::thread::sleep(Duration::from_millis(200));
    let mut frame = StateFrame::zeroed();
    let mut next = monotonic_ns() + period_ns;
    for seq in 1..=samples {
        sleep_until(next);
        next += period_ns;
        frame.header = Header::new(seq, monotonic_ns());
        if let Some(p) = &publisher {
            p.publish(&frame)
                .map_err(|_| anyhow::anyhow!("publish failed"))?;
        }
        if let Some(s) = &mut stream {
            s.write_all(frame_bytes(&frame))?;
        }
    }
    let mut result = String::new();
    out.read_to_string(&mut result)?;
    child.wait()?;
    let _ = std::fs::remove_file(&sock_path);
    let mut v: serde_json::Value =
        serde_json::from_str(&result).with_context(|| format!("bench peer output: {result}"))?;
    v["transport"] = json!(transport);
    v["reader"] = json!(reader);
    Ok(v)
}

fn sleep_until(deadline_ns: u64) {
    let now = monotonic_ns();
    if deadline_ns > now {
        std::thread::sleep(Duration::from_nanos(deadline_ns - now));
    }
}

fn peer(transport: &str, reader: &str, samples: u64, target: &str) -> Result<ExitCode> {
    let wait = match reader {
        "wait" => true,
        "poll" => false,
        _ => bail!("reader must be wait or poll"),
    };
    let mut lat = Vec::with_capacity(samples as usize);
    let mut last_seq = 0;
    // A run ends at the last frame, or 2 s after the last one received.
    let give_up = Duration::from_secs(2);
    match transport {
        "iceoryx2" => {
            use iceoryx2::prelude::*;
            let instance = Instance::new(target)?;
            let client = Client::connect(&instance, "bench-sub")?;
            let waitset = WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<hubo_ipc::channels::Transport>()
                .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
            let guard = waitset
                .attach_notification(client.state.listener())
                .map_err(|e| anyhow::anyhow!("attach: {e:?}"))?;
            println!("ready");
            std::io::stdout().flush()?;
            let mut last_rx = Instant::now();
            while last_seq < samples && last_rx.elapsed() < give_up {
                if wait {
                    let _ = waitset.wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(&guard) {
                                client.state.drain_events();
                            }
                            CallbackProgression::Continue
                        },
                        Duration::from_millis(100),
                    );
                }
                if let Some(f) = client.state.latest()? {
                    let now = monotonic_ns();
                    if f.header.seq > last_seq {
                        lat.push((now - f.header.stamp_ns) as f64 * 1e-3);
                        last_seq = f.header.seq;
                        last_rx = Instant::now();
                    }
                }
            }
        }
        "uds" => {
            let mut s = UnixStream::connect(target)?;
            s.set_nonblocking(!wait)?;
            s.set_read_timeout(Some(give_up))?;
            println!("ready");
            std::io::stdout().flush()?;
            let mut buf = vec![0u8; FRAME_BYTES];
            let mut filled = 0;
            let mut last_rx = Instant::now();
            while last_seq < samples && last_rx.elapsed() < give_up {
                match s.read(&mut buf[filled..]) {
                    Ok(0) => break,
                    Ok(n) => filled += n,
                    Err(e)
                        if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::TimedOut =>
                    {
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                }
                if filled == FRAME_BYTES {
                    let now = monotonic_ns();
                    filled = 0;
                    // SAFETY: buf holds FRAME_BYTES bytes written from a StateFrame by the sender.
                    let f: StateFrame = unsafe { std::ptr::read_unaligned(buf.as_ptr().cast()) };
                    lat.push((now - f.header.stamp_ns) as f64 * 1e-3);
                    last_seq = f.header.seq;
                    last_rx = Instant::now();
                }
            }
        }
        _ => bail!("transport must be iceoryx2 or uds"),
    }
    let received = lat.len() as u64;
    let summary = Summary::of(&mut lat)
        .map(|s| s.json())
        .unwrap_or(json!(null));
    println!(
        "{}",
        json!({"samples": samples, "received": received, "lost": samples - received.min(samples), "latency_us": summary})
    );
    Ok(ExitCode::SUCCESS)
}

fn loop_bench(instance: &Instance, duration: f64, as_json: bool) -> Result<ExitCode> {
    let client = Client::connect(instance, "bench-loop")?;
    let period_ns = client.current(Duration::from_secs(1))?.timing.period_ns;
    let baseline = spawn_baseline_sleeper(period_ns, duration);
    let c = super::jitter::collect(
        &mut hubo_tools::connect::Follower::new(instance, "bench-loop"),
        duration,
        !as_json,
        None,
    )?;
    let (last, gaps) = (c.first, c.gaps);
    let frames = c.latency.len();
    let (mut base, base_fifo) = baseline
        .join()
        .map_err(|_| anyhow::anyhow!("baseline thread panicked"))?;
    let base_s = Summary::of(&mut base).context("no baseline samples")?;
    let lat_s = c.latency.summary_us().context("no frames")?;
    let per_s = c.period.summary_us().context("no frames")?;
    let del_s = c.delivery.summary_us().context("no frames")?;
    let (overruns, missed) = (c.overruns, c.missed_deadlines);
    let flags = hubo_tools::show::daemon_flag_names(last.daemon_flags);
    let v = json!({"instance": instance.name(), "duration_s": duration, "period_ns": last.timing.period_ns,
        "cycles": frames, "frames_missed_by_reader": gaps, "overruns": overruns, "missed_deadlines": missed,
        "daemon_flags": flags, "wake_latency_us": lat_s.json(), "cycle_period_us": per_s.json(),
        "delivery_us": del_s.json(),
        "baseline": {"what": "bare clock_nanosleep loop in this process, same period, same run", "sched_fifo": base_fifo,
            "wake_latency_us": base_s.json()}});
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "hubod '{}' at {:.0} Hz for {duration} s: {frames} cycles, {overruns} overruns, {missed} missed deadlines, {gaps} frames missed by this reader [{}]",
            instance.name(),
            1e9 / last.timing.period_ns as f64,
            flags.join(" ")
        );
        println!(
            "{:<44} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "µs", "p50", "p99", "p99.9", "max", "mean"
        );
        let base_name = if base_fifo {
            "baseline: bare sleep loop, same run, FIFO 49"
        } else {
            "baseline: bare sleep loop, same run, OTHER"
        };
        for (name, s) in [
            ("hubod wake-up latency", lat_s),
            ("hubod cycle period", per_s),
            ("delivery: frame stamped → this reader", del_s),
            (base_name, base_s),
        ] {
            println!(
                "{:<44} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
                name, s.p50, s.p99, s.p999, s.max, s.mean
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A bare absolute-deadline sleep loop at `period_ns` for `duration` s, SCHED_FIFO 49 if
/// permitted (as hubod's loop): the machine's own wake-up latency, measured beside hubod's.
fn spawn_baseline_sleeper(
    period_ns: u64,
    duration: f64,
) -> std::thread::JoinHandle<(Vec<f64>, bool)> {
    std::thread::spawn(move || {
        let param = libc::sched_param { sched_priority: 49 };
        // SAFETY: plain syscall on the calling thread.
        let fifo =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) }
                == 0;
        let n = (duration * 1e9 / period_ns.max(1) as f64) as usize;
        let mut lat = Vec::with_capacity(n + 1);
        let mut next = monotonic_ns() + period_ns;
        for _ in 0..n {
            let ts = libc::timespec {
                tv_sec: (next / 1_000_000_000) as libc::time_t,
                tv_nsec: (next % 1_000_000_000) as libc::c_long,
            };
            // SAFETY: valid timespec, absolute time, no remainder needed.
            unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            let now = monotonic_ns();
            lat.push((now as f64 - next as f64) * 1e-3);
            next += period_ns;
            while next < now {
                next += period_ns; // skip missed deadlines, as hubod does
            }
        }
        (lat, fifo)
    })
}
