//! `hubo jitter`: the latency histogram of hubod's loop, from the state stream (every frame
//! carries its wake-up latency, cycle period and phase times), optionally beside cyclictest run at
//! the same period and priority over the same interval.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use hubo_ipc::Instance;
use hubo_ipc::wire::StateFrame;
use hubo_tools::connect::{Client, Followed, Follower};
use hubo_tools::jitter::{Histogram, ascii, cyclictest_text, parse_cyclictest, svg};
use hubo_tools::stats::Stream;
use serde_json::json;

/// `hubo jitter [--duration S] [--plot FILE] [--cyclictest-hist FILE] [--vs-cyclictest]`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  hubo jitter --duration 60 --plot jitter.png\n  hubo jitter --vs-cyclictest --duration 30 --plot vs.svg\n  hubo jitter --cyclictest-hist hist.txt   # plot it with cyclictest's own scripts\n\n--vs-cyclictest needs cyclictest (Debian: rt-tests); it runs at the daemon's period, SCHED_FIFO at\n--priority, with its histogram at 1 µs, during the same interval.\n\nRows: wake-up latency, cycle period, then the cycle's phases (backend read, estimate, update, backend\nwrite); control is the part of update the controllers in the cycle take (the walker, while it walks)."
)]
pub struct Args {
    /// How long to record, s.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Histogram bin width, µs.
    #[arg(long, default_value_t = 1.0, value_name = "US")]
    bin_us: f64,
    /// Histogram range, µs (longer values count as overflows, as in cyclictest -h).
    #[arg(long, default_value_t = 10_000.0, value_name = "US")]
    max_us: f64,
    /// Write the histogram as a picture (.svg, or .png through rsvg-convert).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Write the wake-up latency histogram in cyclictest's -h format.
    #[arg(long, value_name = "FILE")]
    cyclictest_hist: Option<PathBuf>,
    /// Run cyclictest at the same period and priority during the same interval, side by side.
    #[arg(long)]
    vs_cyclictest: bool,
    /// SCHED_FIFO priority of cyclictest's thread (hubod's loop: realtime.priority, 49).
    #[arg(long, default_value_t = 49)]
    priority: u32,
    /// JSON instead of tables.
    #[arg(long)]
    json: bool,
}

/// Loop figures of every frame seen in an interval, as streams: memory stays the same however
/// long the run.
pub struct Collected {
    /// The first frame.
    pub first: StateFrame,
    /// Wake-up latency.
    pub latency: Stream,
    /// The wake-up latency again, in the caller's fixed bins if it gave some (for the picture and
    /// cyclictest's format).
    pub latency_bins: Option<Histogram>,
    /// Cycle period (wake to wake).
    pub period: Stream,
    /// Delivery: from the loop stamping a frame to this reader holding it (through hubod's
    /// channel process and iceoryx2).
    pub delivery: Stream,
    /// Phase times: backend read, estimate, update, backend write; and the controllers' part of
    /// update (the walker).
    pub phases: [Stream; 5],
    /// Frames this reader did not see (the state channel keeps only the latest).
    pub gaps: u64,
    /// Overruns and missed deadlines in the interval (summed over daemon restarts).
    pub overruns: u64,
    /// See `overruns`.
    pub missed_deadlines: u64,
    /// For each restart of hubod seen: the first cycle of the new daemon that was read (1 = none
    /// lost).
    pub resumed_at_seq: Vec<u64>,
}

/// Reads every state frame for `duration` s (a progress line on stderr when `progress`),
/// following hubod through restarts; wake-up latencies also go into `bins` when given.
pub fn collect(
    follower: &mut Follower,
    duration: f64,
    progress: bool,
    bins: Option<Histogram>,
) -> Result<Collected> {
    let first = match follower.next(Duration::from_secs(1))? {
        Followed::Frame { frame, .. } | Followed::Restarted(frame) => *frame,
        Followed::Waiting => bail!("no state from hubod within 1 s: is it running?"),
    };
    let mut c = Collected {
        first,
        latency: Stream::new(),
        latency_bins: bins,
        period: Stream::new(),
        delivery: Stream::new(),
        phases: [
            Stream::new(),
            Stream::new(),
            Stream::new(),
            Stream::new(),
            Stream::new(),
        ],
        gaps: 0,
        overruns: 0,
        missed_deadlines: 0,
        resumed_at_seq: Vec::new(),
    };
    // Counters are per daemon run: add up each run's increase.
    let (mut run_first, mut last) = (first.timing, first.timing);
    let start = Instant::now();
    let mut shown = 0u64;
    let end_run =
        |c: &mut Collected, a: &hubo_ipc::wire::LoopTiming, b: &hubo_ipc::wire::LoopTiming| {
            c.overruns += b.overruns - a.overruns;
            c.missed_deadlines += b.missed_deadlines - a.missed_deadlines;
        };
    while start.elapsed().as_secs_f64() < duration {
        let f = match follower.next(Duration::from_millis(200))? {
            Followed::Frame { frame, gap } => {
                c.gaps += gap;
                frame
            }
            Followed::Restarted(frame) => {
                end_run(&mut c, &run_first, &last);
                c.resumed_at_seq.push(frame.header.seq);
                if progress {
                    eprintln!(
                        "\nhubod restarted: following it from its cycle {}",
                        frame.header.seq
                    );
                }
                run_first = frame.timing;
                frame
            }
            Followed::Waiting => continue,
        };
        c.delivery
            .add_ns(hubo_ipc::channels::monotonic_ns().saturating_sub(f.header.stamp_ns));
        let t = &f.timing;
        c.latency.add_ns(t.wake_latency_ns.max(0) as u64); // never negative: the loop sleeps to absolute deadlines
        if let Some(h) = &mut c.latency_bins {
            h.add(t.wake_latency_ns as f64 * 1e-3);
        }
        if t.cycle_period_ns > 0 {
            c.period.add_ns(t.cycle_period_ns);
        }
        for (s, ns) in c.phases.iter_mut().zip([
            t.read_ns,
            t.estimate_ns,
            t.update_ns,
            t.write_ns,
            t.control_ns,
        ]) {
            s.add_ns(ns);
        }
        last = f.timing;
        let secs = start.elapsed().as_secs();
        if progress && secs > shown {
            shown = secs;
            eprint!(
                "\rrecording: {secs}/{duration:.0} s, {} cycles",
                c.latency.len()
            );
        }
    }
    end_run(&mut c, &run_first, &last);
    if progress {
        eprintln!();
    }
    Ok(c)
}

/// cyclictest at `period_us` for `duration` s; its histogram (1 µs bins up to `max_us`).
fn spawn_cyclictest(
    period_us: u64,
    duration: f64,
    priority: u32,
    max_us: f64,
) -> Result<std::process::Child> {
    Command::new("cyclictest")
        .args(["-t1", "-q", "-m", &format!("-p{priority}"), &format!("-i{period_us}"), &format!("-D{}", duration.ceil() as u64), &format!("-h{}", max_us as u64)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("--vs-cyclictest needs cyclictest (Debian package rt-tests: scripts/setup.sh installs it)")
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    if !(args.duration > 0.0 && args.duration <= 86_400.0) {
        bail!(
            "--duration {}: must be > 0 and at most 86400 s",
            args.duration
        );
    }
    if !(args.bin_us > 0.0 && args.max_us > args.bin_us && args.max_us / args.bin_us <= 1e7) {
        bail!(
            "--bin-us {} / --max-us {}: need 0 < bin < max and at most 10^7 bins",
            args.bin_us,
            args.max_us
        );
    }
    let mut follower = Follower::new(instance, "jitter");
    let period_ns = Client::connect(instance, "jitter")?
        .current(Duration::from_secs(1))?
        .timing
        .period_ns;
    let cyclic = if args.vs_cyclictest {
        Some(spawn_cyclictest(
            period_ns / 1000,
            args.duration,
            args.priority,
            args.max_us,
        )?)
    } else {
        None
    };
    let bins = (args.max_us / args.bin_us).ceil() as usize;
    let c = collect(
        &mut follower,
        args.duration,
        !args.json,
        Some(Histogram::new(args.bin_us, bins)),
    )?;
    let lat = c
        .latency_bins
        .as_ref()
        .expect("collect fills the bins it was given");
    let cyclic = match cyclic {
        Some(child) => {
            let out = child.wait_with_output()?;
            if !out.status.success() {
                bail!(
                    "cyclictest failed ({}): {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim()
                );
            }
            let text = String::from_utf8_lossy(&out.stdout);
            let parsed = parse_cyclictest(&text)
                .map_err(|e| anyhow::anyhow!("cyclictest's histogram: {e}"))?;
            Some(parsed.column(0))
        }
        None => None,
    };
    let (overruns, missed) = (c.overruns, c.missed_deadlines);
    let rows = [
        ("wake-up latency", c.latency.summary_us()),
        ("cycle period", c.period.summary_us()),
        ("backend read", c.phases[0].summary_us()),
        ("estimate", c.phases[1].summary_us()),
        ("update", c.phases[2].summary_us()),
        ("backend write", c.phases[3].summary_us()),
        // A part of update: the controllers in the cycle (the walker; ~0 while none runs).
        ("control", c.phases[4].summary_us()),
    ];
    let period_sd = c.period.std_dev_us();
    let hist_stats = |h: &Histogram| json!({"n": h.n, "min": h.min, "mean": h.mean(), "p50": h.percentile(0.5), "p99": h.percentile(0.99), "p99_9": h.percentile(0.999), "max": h.max, "overflows": h.overflows});
    if args.json {
        let mut v = json!({"instance": instance.name(), "duration_s": args.duration, "period_us": period_ns as f64 * 1e-3, "cycles": c.latency.len(),
            "frames_missed_by_reader": c.gaps, "restarts": c.resumed_at_seq.len(), "resumed_at_seq": c.resumed_at_seq, "overruns": overruns, "missed_deadlines": missed, "period_std_dev_us": period_sd,
            "bin_us": args.bin_us, "histogram": hist_stats(lat)});
        for (name, s) in &rows {
            v[name.replace([' ', '-'], "_")] = s.map_or(serde_json::Value::Null, |s| s.json());
        }
        if let Some(h) = &cyclic {
            v["cyclictest"] = hist_stats(h);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "hubod '{}' at {:.0} Hz for {} s: {} cycles, {overruns} overruns, {missed} missed deadlines, {} frames not seen by this reader{}; period std dev {period_sd:.1} µs",
            instance.name(),
            1e9 / period_ns as f64,
            args.duration,
            c.latency.len(),
            c.gaps,
            if c.resumed_at_seq.is_empty() {
                String::new()
            } else {
                format!(", {} restarts of hubod followed", c.resumed_at_seq.len())
            }
        );
        println!(
            "{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "µs", "min", "mean", "p50", "p99", "p99.9", "max"
        );
        for (name, s) in &rows {
            if let Some(s) = s {
                println!(
                    "{name:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
                    s.min, s.mean, s.p50, s.p99, s.p999, s.max
                );
            }
        }
        if let Some(h) = &cyclic {
            println!(
                "{:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}   (1 µs bins, same interval, FIFO {})",
                "cyclictest",
                h.min,
                h.mean(),
                h.percentile(0.5),
                h.percentile(0.99),
                h.percentile(0.999),
                h.max,
                args.priority
            );
        }
        println!("\nwake-up latency of hubod:");
        print!("{}", ascii(lat, 24, 50));
    }
    if let Some(path) = &args.cyclictest_hist {
        let text = cyclictest_text(
            &[lat],
            &format!(
                "hubo jitter: wake-up latency of hubod '{}', {} cycles at {} µs, bins of {} µs",
                instance.name(),
                c.latency.len(),
                period_ns / 1000,
                args.bin_us
            ),
        );
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        if !args.json {
            println!("wrote {}", path.display());
        }
    }
    if let Some(path) = &args.plot {
        let title = format!(
            "wake-up latency, hubod '{}' at {:.0} Hz, {} s",
            instance.name(),
            1e9 / period_ns as f64,
            args.duration
        );
        let mut series = vec![("hubod", lat)];
        if let Some(h) = &cyclic {
            series.push(("cyclictest", h));
        }
        write_picture(&svg(&title, &series), path)?;
        if !args.json {
            println!("wrote {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn write_picture(svg: &str, path: &Path) -> Result<()> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        super::view::write_png(svg, path)
    } else {
        std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))
    }
}
