//! `hubo --remote E bench remote`: the latency of hubod's state through its hubo-bridge (Zenoh)
//! beside the same states read locally through iceoryx2, in one run. Run it where both reach
//! hubod: its shared memory and the bridge's endpoint (the same machine, another network
//! namespace or loopback); both ends then share CLOCK_MONOTONIC, so latency is the receive time
//! minus the state's own stamp.

use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use hubo_ipc::{Endpoint, Instance, monotonic_ns};
use hubo_tools::stats::Stream;
use serde_json::json;

/// What one path measured.
struct Path {
    latency: Stream,
    received: u64,
    missed: u64,
}

impl Path {
    fn json(&self, name: &str) -> serde_json::Value {
        let all = self.received + self.missed;
        json!({
            "path": name,
            "latency_us": self.latency.summary_us().map(|s| s.json()),
            "received": self.received,
            "missed": self.missed,
            "drop_rate": if all == 0 { 0.0 } else { self.missed as f64 / all as f64 },
        })
    }
}

/// Reads states locally until `stop`, counting gaps in hubod's sequence numbers.
fn local(instance: &Instance, stop: &AtomicBool) -> Result<Path> {
    let endpoint = Endpoint::new(instance, &format!("bench-local-{}", std::process::id()))?;
    let reader = endpoint.state_reader()?;
    let mut path = Path {
        latency: Stream::new(),
        received: 0,
        missed: 0,
    };
    let mut last: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        let Some(f) = reader.wait(Duration::from_millis(50))? else {
            continue;
        };
        let now = monotonic_ns();
        if last.is_some_and(|l| f.header.seq <= l) {
            continue;
        }
        if let Some(l) = last {
            path.missed += f.header.seq - l - 1;
        }
        last = Some(f.header.seq);
        path.received += 1;
        path.latency.add_ns(now.saturating_sub(f.header.stamp_ns));
    }
    Ok(path)
}

/// See the module. `samples` states through the bridge, `pings` round trips after.
pub fn run(
    instance: &Instance,
    remote: &super::remote::RemoteArgs,
    samples: u64,
    pings: u32,
    as_json: bool,
) -> Result<ExitCode> {
    let mut link = super::remote::connect(instance, remote)?;
    // The first state proves the path; the clocks agree only on one machine.
    link.next_state(Duration::from_secs(3))?
        .context("no state through the bridge within 3 s")?;
    let stop = Arc::new(AtomicBool::new(false));
    let local_thread = std::thread::spawn({
        let (instance, stop) = (instance.clone(), stop.clone());
        move || local(&instance, &stop)
    });
    let start_missed = link.link().missed;
    let start_received = link.link().received;
    let mut bridge = Stream::new();
    let started = Instant::now();
    let mut last_shown = Instant::now();
    let tty = std::io::stderr().is_terminal();
    while bridge.len() < samples {
        let Some(f) = link.each_state(Duration::from_secs(2))? else {
            stop.store(true, Ordering::Relaxed);
            anyhow::bail!(
                "no state through the bridge for 2 s after {} samples",
                bridge.len()
            );
        };
        bridge.add_ns(monotonic_ns().saturating_sub(f.header.stamp_ns));
        if tty && last_shown.elapsed() > Duration::from_secs(1) {
            last_shown = Instant::now();
            eprint!("\rbench remote: {} of {samples} states", bridge.len());
        }
    }
    eprintln!(
        "\rbench remote: {samples} states in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    stop.store(true, Ordering::Relaxed);
    let local = local_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the local reader panicked"))??;
    let stats = link.link();
    let through = Path {
        latency: bridge,
        received: stats.received - start_received,
        missed: stats.missed - start_missed,
    };
    let mut rtt = Stream::new();
    for _ in 0..pings {
        let d = link.ping(Duration::from_secs(1))?;
        rtt.add_ns(d.as_nanos() as u64);
    }
    let status = link.bridge_status(Duration::from_secs(1)).ok();
    let rows = [
        local.json("iceoryx2 (local)"),
        through.json("zenoh (hubo-bridge)"),
    ];
    let ping = rtt.summary_us().map(|s| s.json());
    if as_json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "endpoint": remote.remote,
                "paths": rows,
                "ping_rtt_us": ping,
                "bridge": status,
            }))?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "state latency, µs, the same run ({} through the bridge at {})",
        samples,
        remote.remote.as_deref().unwrap_or("?")
    );
    println!(
        "{:<20} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7}",
        "path", "p50", "p99", "p99.9", "max", "mean", "received", "missed", "drop %"
    );
    for r in &rows {
        let l = &r["latency_us"];
        let v = |k: &str| l[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:<20} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9} {:>7} {:>7.2}",
            r["path"].as_str().unwrap_or(""),
            v("p50"),
            v("p99"),
            v("p99_9"),
            v("max"),
            v("mean"),
            r["received"],
            r["missed"],
            100.0 * r["drop_rate"].as_f64().unwrap_or(f64::NAN)
        );
    }
    if let Some(p) = rtt.summary_us() {
        println!(
            "ping round trip through the bridge ({pings}): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            p.p50, p.p99, p.max
        );
    }
    Ok(ExitCode::SUCCESS)
}
