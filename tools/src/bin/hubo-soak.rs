//! `hubo-soak`: hubod (sim backend) + hubo-stability + four clients — a pose loop, a trajectory
//! loop, a recorder and the jitter tool — for a set time, optionally killing each with SIGKILL
//! on the way (and the daemon last). Reports missed cycles, overruns, RSS over time, frames lost,
//! crashes, and how long each client took to resume after the daemon's restart.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use hubo_ipc::{Endpoint, Instance, StabilityReader};
use hubo_tools::connect::{Followed, Follower};
use serde_json::{Value, json};

#[derive(Parser)]
#[command(
    version,
    about = "Soak test: hubod (sim) + hubo-stability + pose, trajectory, recorder and jitter clients"
)]
#[command(
    after_help = "Pass: no process crashed, no client failed outside a daemon restart, every client resumed within \
--resume-limit after the daemon's restart.\nWrites OUT/soak.json, OUT/rss.svg and each process's log in OUT/.\nExamples:\n  \
hubo-soak --duration 3600 --out soak-1h\n  hubo-soak --duration 150 --kills --json"
)]
struct Args {
    /// How long, s.
    #[arg(long, default_value_t = 600.0)]
    duration: f64,
    /// SIGKILL each process once during the soak (stability, pose, trajectory, recorder, jitter,
    /// then hubod), restarting it as systemd would.
    #[arg(long)]
    kills: bool,
    /// Where the report, the RSS plot and the logs go.
    #[arg(long, default_value = "soak-out")]
    out: PathBuf,
    /// The longest a client may take to resume after the daemon restarts, s.
    #[arg(long, default_value_t = 1.0)]
    resume_limit: f64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// How a process is looked after.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// Runs the whole soak; exiting on its own is a crash.
    Service,
    /// Runs one command at a time, over and over; each failure is counted.
    Loop,
    /// Runs the whole soak and exits at its end with a JSON report on stdout.
    Reporter,
}

struct Proc {
    name: &'static str,
    kind: Kind,
    /// Command lines, used in turn (a loop alternates between them).
    variants: Vec<Vec<String>>,
    child: Option<Child>,
    /// Set when this program killed it (not a crash).
    killed: bool,
    starts: u32,
    crashes: u32,
    /// Loop runs that succeeded / failed, and failures while hubod was down or restarting.
    ok: u32,
    failed: u32,
    failed_in_restart: u32,
    /// JSON reports of finished reporters.
    reports: Vec<Value>,
    rss_kb: Vec<(f64, u64)>,
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe.with_file_name(name);
    if !path.exists() {
        bail!(
            "{} not found beside hubo-soak: build the workspace's binaries (cargo build --workspace --bins)",
            path.display()
        );
    }
    Ok(path)
}

impl Proc {
    fn new(name: &'static str, kind: Kind, variants: &[&[&str]]) -> Self {
        let variants = variants
            .iter()
            .map(|v| v.iter().map(|s| s.to_string()).collect())
            .collect();
        Self {
            name,
            kind,
            variants,
            child: None,
            killed: false,
            starts: 0,
            crashes: 0,
            ok: 0,
            failed: 0,
            failed_in_restart: 0,
            reports: Vec::new(),
            rss_kb: Vec::new(),
        }
    }

    /// Starts it; a reporter's `--duration` is set to `remaining_s` (a restarted one ends with
    /// the soak too).
    fn start(&mut self, instance: &Instance, out: &Path, remaining_s: f64) -> Result<()> {
        let mut line = self.variants[self.starts as usize % self.variants.len()].clone();
        if let Some(i) = line.iter().position(|a| a == "--duration") {
            line[i + 1] = format!("{}", remaining_s.ceil().max(1.0) as u64 + 3);
        }
        let (bin, args) = line.split_first().expect("a command");
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out.join(format!("{}.log", self.name)))?;
        let stdout = if self.kind == Kind::Reporter {
            Stdio::piped()
        } else {
            Stdio::null()
        };
        let child = Command::new(sibling(bin)?)
            .args(args)
            .env("HUBO_INSTANCE", instance.name())
            .stdout(stdout)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {bin}"))?;
        self.child = Some(child);
        self.killed = false;
        self.starts += 1;
        Ok(())
    }

    fn pid(&self) -> Option<i32> {
        self.child.as_ref().map(|c| c.id() as i32)
    }

    fn kill9(&mut self) {
        if let Some(pid) = self.pid() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            self.killed = true;
        }
    }

    /// Reaps the process if it ended: `Some(success)`.
    fn reap(&mut self) -> Result<Option<bool>> {
        let Some(c) = &mut self.child else {
            return Ok(None);
        };
        let Some(status) = c.try_wait()? else {
            return Ok(None);
        };
        #[allow(clippy::zombie_processes)] // reaped: try_wait above returned its status
        let mut child = self.child.take().expect("present");
        if self.kind == Kind::Reporter && !self.killed {
            let mut text = String::new();
            std::io::Read::read_to_string(child.stdout.as_mut().expect("piped"), &mut text)?;
            if let Ok(v) = serde_json::from_str::<Value>(&text) {
                self.reports.push(v);
            }
        }
        Ok(Some(status.success()))
    }
}

fn rss_kb(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Per daemon run: its counters at the first and last frame seen.
#[derive(Default, Clone, Copy)]
struct Run {
    first: Option<hubo_ipc::wire::LoopTiming>,
    last: Option<hubo_ipc::wire::LoopTiming>,
    frames: u64,
    gaps: u64,
}

impl Run {
    fn add(&self, total: &mut [u64; 4]) {
        if let (Some(a), Some(b)) = (self.first, self.last) {
            total[0] += b.overruns - a.overruns;
            total[1] += b.missed_deadlines - a.missed_deadlines;
            total[2] += b.state_dropped - a.state_dropped;
        }
        total[3] += self.gaps;
    }
}

/// A few polylines of RSS against time (hand-written: plotters would add a dozen crates for this).
fn rss_svg(procs: &[Proc], duration: f64) -> String {
    let (w, h, l, r, t, b) = (900.0, 420.0, 70.0, 150.0, 40.0, 50.0);
    let max = procs
        .iter()
        .flat_map(|p| p.rss_kb.iter().map(|x| x.1))
        .max()
        .unwrap_or(1)
        .max(1) as f64
        / 1024.0
        * 1.1;
    let colours = [
        "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    ];
    let (x, y) = (
        |s: f64| l + (w - l - r) * s / duration,
        |mb: f64| h - b - (h - t - b) * mb / max,
    );
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='12'>\n<rect width='100%' height='100%' fill='white'/>\n"
    );
    let _ = writeln!(
        s,
        "<text x='{l}' y='24' font-size='15'>Resident memory (RSS) during the soak, MB</text>"
    );
    for i in 0..=5 {
        let (mb, sec) = (max * i as f64 / 5.0, duration * i as f64 / 5.0);
        let (yl, xr) = (y(mb), w - r);
        let _ = writeln!(
            s,
            "<line x1='{l}' x2='{xr}' y1='{yl:.1}' y2='{yl:.1}' stroke='#ddd'/><text x='{}' y='{:.1}' text-anchor='end'>{mb:.0}</text>",
            l - 6.0,
            yl + 4.0
        );
        let _ = writeln!(
            s,
            "<text x='{:.1}' y='{}' text-anchor='middle'>{sec:.0} s</text>",
            x(sec),
            h - b + 18.0
        );
    }
    for (i, p) in procs.iter().enumerate() {
        let c = colours[i % colours.len()];
        let pts: Vec<String> = p
            .rss_kb
            .iter()
            .map(|(t, kb)| format!("{:.1},{:.1}", x(*t), y(*kb as f64 / 1024.0)))
            .collect();
        let _ = writeln!(
            s,
            "<polyline fill='none' stroke='{c}' stroke-width='1.5' points='{}'/>",
            pts.join(" ")
        );
        let _ = writeln!(
            s,
            "<rect x='{}' y='{}' width='12' height='12' fill='{c}'/><text x='{}' y='{}'>{}</text>",
            w - r + 10.0,
            t + 20.0 * i as f64,
            w - r + 28.0,
            t + 20.0 * i as f64 + 10.0,
            p.name
        );
    }
    s + "</svg>\n"
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("hubo-soak: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(a: &Args) -> Result<bool> {
    if !(a.duration >= 30.0 && a.duration <= 7.0 * 86_400.0) {
        bail!("--duration {}: must be 30 s to 7 days", a.duration);
    }
    if !(a.resume_limit > 0.0 && a.resume_limit.is_finite()) {
        bail!("--resume-limit {}: must be > 0 s", a.resume_limit);
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let instance = Instance::new(&format!("soak{}", std::process::id()))?;
    let traj = a.out.join("soak-arms.csv");
    std::fs::write(
        &traj,
        "t,RSP,LSP,REB,LEB\n1.0,-0.4,-0.4,-0.6,-0.6\n2.0,0.0,0.0,0.0,0.0\n",
    )?;
    let mcap = a.out.join("soak.mcap").display().to_string();
    let inst = instance.name().to_owned();
    let mut procs = vec![
        Proc::new(
            "hubod",
            Kind::Service,
            &[&["hubod", "--instance", &inst, "--backend", "sim"]],
        ),
        Proc::new("hubo-stability", Kind::Service, &[&["hubo-stability"]]),
        Proc::new(
            "pose",
            Kind::Loop,
            &[
                &[
                    "hubo",
                    "pose",
                    "WST=0.3",
                    "NKY=-0.2",
                    "--wait",
                    "--timeout",
                    "10",
                ],
                &[
                    "hubo",
                    "pose",
                    "WST=-0.2",
                    "NKY=0.2",
                    "--wait",
                    "--timeout",
                    "10",
                ],
            ],
        ),
        Proc::new(
            "trajectory",
            Kind::Loop,
            &[&["hubo", "traj", "run", &traj.display().to_string(), "--wait"]],
        ),
        Proc::new(
            "record",
            Kind::Reporter,
            &[&[
                "hubo",
                "record",
                "--out",
                &mcap,
                "--duration",
                "0",
                "--json",
            ]],
        ),
        Proc::new(
            "jitter",
            Kind::Reporter,
            &[&["hubo", "jitter", "--duration", "0", "--json"]],
        ),
    ];
    let say = |m: String| {
        if a.json {
            eprintln!("{m}")
        } else {
            println!("{m}")
        }
    };
    say(format!(
        "hubo-soak: instance {inst}, {} s{}, output in {}",
        a.duration,
        if a.kills {
            ", SIGKILL of each process"
        } else {
            ""
        },
        a.out.display()
    ));
    procs[0].start(&instance, &a.out, a.duration)?;
    let mut follower = Follower::new(&instance, "soak");
    let t0 = Instant::now();
    // Wait for the daemon, then start the others.
    loop {
        if let Followed::Frame { .. } | Followed::Restarted(_) =
            follower.next(Duration::from_millis(500))?
        {
            break;
        }
        if t0.elapsed() > Duration::from_secs(30) {
            bail!(
                "hubod did not publish state within 30 s (see {}/hubod.log)",
                a.out.display()
            );
        }
    }
    for p in procs.iter_mut().skip(1) {
        p.start(&instance, &a.out, a.duration)?;
    }
    let start = Instant::now();
    let now_s = || start.elapsed().as_secs_f64();
    // Kill plan: one process at a time, spread over the middle of the soak; the daemon last.
    let plan: Vec<(f64, usize)> = if a.kills {
        (1..procs.len())
            .chain([0])
            .enumerate()
            .map(|(k, i)| {
                (
                    a.duration * (k as f64 + 1.0) / (procs.len() as f64 + 1.5),
                    i,
                )
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut next_kill = 0;
    let mut runs: Vec<Run> = vec![Run::default()];
    // The daemon is down from its kill until its new run's first frame (plus a grace period for
    // loop commands that were under way).
    let mut down_since: Option<f64> = None;
    let mut restart_windows: Vec<(f64, f64)> = Vec::new();
    let mut restarts: Vec<Value> = Vec::new();
    let mut waiting_stability: Option<(u64, f64)> = None; // new run's first stamp, soak time
    let endpoint = Endpoint::new(&instance, "soak-stability")?;
    let mut stability: Option<StabilityReader> = None;
    let mut last_rss = -1.0;
    let mut last_note = 0.0;
    while now_s() < a.duration {
        // State: per-run counters, restarts, resume.
        match follower.next(Duration::from_millis(50))? {
            Followed::Frame { frame, gap } => {
                let r = runs.last_mut().expect("a run");
                r.first.get_or_insert(frame.timing);
                r.last = Some(frame.timing);
                r.frames += 1;
                r.gaps += gap;
            }
            Followed::Restarted(frame) => {
                runs.push(Run {
                    first: Some(frame.timing),
                    last: Some(frame.timing),
                    frames: 1,
                    gaps: 0,
                });
                let t = now_s();
                let from = down_since.take().unwrap_or(t);
                restart_windows.push((from, t + 12.0));
                // The new run's first cycle was (seq - 1) periods before this frame.
                let daemon_up_ns = frame.header.stamp_ns
                    - (frame.header.seq.saturating_sub(1)) * frame.timing.period_ns;
                restarts.push(json!({"killed_at_s": from, "first_frame_at_s": t, "monitor_resumed_at_seq": frame.header.seq}));
                waiting_stability = Some((daemon_up_ns, t));
                say(format!(
                    "  {t:7.1} s  hubod is back (monitor resumed at its cycle {})",
                    frame.header.seq
                ));
            }
            Followed::Waiting => {}
        }
        // Stability results on the new daemon's states.
        if stability.is_none() {
            stability = endpoint.stability_reader().ok();
        }
        if let (Some((up_ns, _)), Some(r)) = (waiting_stability, &stability) {
            match r.latest() {
                Ok(Some(s)) if s.state_stamp_ns >= up_ns => {
                    let resume = (s.header.stamp_ns.saturating_sub(up_ns)) as f64 * 1e-9;
                    if let Some(last) = restarts.last_mut() {
                        last["stability_resume_s"] = json!(resume);
                    }
                    waiting_stability = None;
                }
                Ok(_) => {}
                Err(_) => stability = None,
            }
        }
        // Processes: reap, count, restart.
        let t = now_s();
        let in_restart = down_since.is_some()
            || restart_windows
                .iter()
                .any(|(from, to)| t >= *from && t <= *to);
        for i in 0..procs.len() {
            let Some(success) = procs[i].reap()? else {
                continue;
            };
            let p = &mut procs[i];
            match (p.kind, p.killed, success) {
                (_, true, _) => {}
                (Kind::Loop, false, true) => p.ok += 1,
                (Kind::Loop, false, false) if in_restart => p.failed_in_restart += 1,
                (Kind::Loop, false, false) => {
                    p.failed += 1;
                    say(format!(
                        "  {t:7.1} s  {} failed (see {}/{}.log)",
                        p.name,
                        a.out.display(),
                        p.name
                    ));
                }
                (_, false, _) => {
                    p.crashes += 1;
                    say(format!(
                        "  {t:7.1} s  {} exited by itself: a crash (see {}/{}.log)",
                        p.name,
                        a.out.display(),
                        p.name
                    ));
                }
            }
            if i == 0 {
                down_since.get_or_insert(t);
            }
            p.start(&instance, &a.out, a.duration - t)?;
        }
        // Kills.
        if next_kill < plan.len() && t >= plan[next_kill].0 {
            let i = plan[next_kill].1;
            say(format!(
                "  {t:7.1} s  kill -9 {} (pid {})",
                procs[i].name,
                procs[i].pid().unwrap_or(0)
            ));
            procs[i].kill9();
            if i == 0 {
                down_since = Some(t);
            }
            next_kill += 1;
        }
        // RSS, once a second.
        if t - last_rss >= 1.0 {
            last_rss = t;
            for p in procs.iter_mut() {
                if let Some(kb) = p.pid().and_then(rss_kb) {
                    p.rss_kb.push((t, kb));
                }
            }
        }
        if !a.json && t - last_note >= 30.0 {
            last_note = t;
            let f: u64 = runs.iter().map(|r| r.frames).sum();
            println!(
                "  {t:7.1} s  {f} states seen, hubod RSS {} kB",
                procs[0].rss_kb.last().map_or(0, |x| x.1)
            );
        }
    }
    // The reporters end by themselves a little after the soak (their --duration); the rest are stopped.
    let deadline = Instant::now() + Duration::from_secs(30);
    while procs
        .iter()
        .any(|p| p.kind == Kind::Reporter && p.child.is_some())
        && Instant::now() < deadline
    {
        for p in procs.iter_mut().filter(|p| p.kind == Kind::Reporter) {
            if let Some(false) = p.reap()? {
                p.crashes += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    for p in procs.iter_mut() {
        if p.child.is_some() {
            if p.kind == Kind::Reporter {
                p.crashes += 1; // it did not finish
            }
            p.kill9();
            let _ = p.child.take().map(|mut c| c.wait());
        }
    }
    // Figures.
    let mut totals = [0u64; 4];
    for r in &runs {
        r.add(&mut totals);
    }
    let frames: u64 = runs.iter().map(|r| r.frames).sum();
    let period_s = runs
        .iter()
        .find_map(|r| r.first)
        .map_or(0.01, |t| t.period_ns as f64 * 1e-9);
    // Each reporter's resume: the first cycle of the new daemon it read.
    for p in procs.iter().filter(|p| p.kind == Kind::Reporter) {
        let seqs: Vec<u64> = p
            .reports
            .iter()
            .flat_map(|r| r["resumed_at_seq"].as_array().cloned().unwrap_or_default())
            .filter_map(|v| v.as_u64())
            .collect();
        for (k, seq) in seqs.iter().enumerate() {
            if let Some(rs) = restarts.get_mut(k) {
                rs[format!("{}_resume_s", p.name)] =
                    json!((seq.saturating_sub(1)) as f64 * period_s);
            }
        }
    }
    let mut ok = true;
    let mut problems: Vec<String> = Vec::new();
    for p in &procs {
        if p.crashes > 0 {
            problems.push(format!("{} crashed {} time(s)", p.name, p.crashes));
        }
        if p.failed > 0 {
            problems.push(format!(
                "{} failed {} time(s) while hubod ran",
                p.name, p.failed
            ));
        }
        if p.kind == Kind::Loop && p.ok == 0 {
            problems.push(format!("{} never succeeded", p.name));
        }
    }
    let expected_restarts = usize::from(a.kills);
    if restarts.len() != expected_restarts {
        problems.push(format!(
            "hubod restarted {} time(s), expected {expected_restarts}",
            restarts.len()
        ));
    }
    for r in &restarts {
        for who in ["stability", "record", "jitter"] {
            match r[format!("{who}_resume_s")].as_f64() {
                Some(s) if s <= a.resume_limit => {}
                Some(s) => problems.push(format!(
                    "{who} resumed {s:.2} s after hubod's restart (limit {} s)",
                    a.resume_limit
                )),
                None => problems.push(format!("{who} did not resume after hubod's restart")),
            }
        }
    }
    ok &= problems.is_empty();
    let rss = |p: &Proc| {
        let v: Vec<u64> = p.rss_kb.iter().map(|x| x.1).collect();
        // Growth from the end of the first fifth (past start-up) to the end.
        let settled = v.get(v.len() / 5).copied().unwrap_or(0);
        json!({"first_kb": v.first(), "settled_kb": settled, "last_kb": v.last(), "max_kb": v.iter().max(), "growth_kb": v.last().map(|l| *l as i64 - settled as i64)})
    };
    let report = json!({
        "pass": ok, "problems": problems, "instance": inst, "duration_s": a.duration, "kills": a.kills,
        "daemon": {"runs": runs.len(), "states_seen": frames, "overruns": totals[0], "missed_deadlines": totals[1],
            "states_dropped_by_publisher": totals[2], "states_missed_by_monitor": totals[3],
            "overruns_per_s": totals[0] as f64 / a.duration},
        "restarts": restarts,
        "processes": procs.iter().map(|p| json!({"name": p.name, "starts": p.starts, "crashes": p.crashes, "ok": p.ok, "failed": p.failed,
            "failed_during_restart": p.failed_in_restart, "rss": rss(p), "report": p.reports.last()})).collect::<Vec<_>>(),
    });
    std::fs::write(
        a.out.join("soak.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    std::fs::write(a.out.join("rss.svg"), rss_svg(&procs, a.duration))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{}: {frames} states over {} daemon run(s); {} overruns ({:.2}/s), {} missed deadlines, {} states missed by the monitor",
            if ok { "PASS" } else { "FAIL" },
            runs.len(),
            totals[0],
            totals[0] as f64 / a.duration,
            totals[1],
            totals[3]
        );
        for p in &procs {
            let v = &rss(p);
            println!(
                "  {:<15} starts {:>2}  crashes {}  ok {:>4}  failed {} (+{} during restart)  RSS {} → {} kB",
                p.name,
                p.starts,
                p.crashes,
                p.ok,
                p.failed,
                p.failed_in_restart,
                v["settled_kb"],
                v["last_kb"]
            );
        }
        for r in &restarts {
            println!("  restart: {r}");
        }
        for m in &problems {
            println!("  problem: {m}");
        }
        println!(
            "  report {}, picture {}",
            a.out.join("soak.json").display(),
            a.out.join("rss.svg").display()
        );
    }
    Ok(ok)
}
