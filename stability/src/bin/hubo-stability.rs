//! `hubo-stability`: the stability process. Subscribes to hubod's state (sleeping in an iceoryx2
//! WaitSet until a frame comes), turns each state into a stance (contacts from the pads or the FT
//! sensors, gravity from the IMU), runs the configured methods and publishes the results on
//! `<instance>/stability`. It only reads the daemon's state, at low priority (SCHED_IDLE by
//! default), so it can never slow the loop; when it falls behind it takes the newest state and
//! counts the ones it skipped. It waits for hubod to appear and reconnects after a restart.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use hubo_ipc::wire::{StabilityFrame, stability_method as m};
use hubo_ipc::{Endpoint, Instance, IpcError};
use hubo_stability::methods::{MethodSettings, Methods};
use hubo_stability::robot::{RobotStance, StanceSettings};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

/// The stability process (thesis ch. 6): CWS, exact LP and ZMP on every state of hubod.
#[derive(Parser, Debug)]
#[command(
    version,
    after_help = "Examples:\n  hubo-stability                          # exact + zmp on instance 'hubo', SCHED_IDLE\n  hubo-stability --methods exact,linear,minkowski,zmp --decimate 10\n  hubo-stability --config /etc/hubo/stability.toml\n\nSee the result with `hubo stability`."
)]
struct Args {
    /// hubod instance [env HUBO_INSTANCE, default "hubo"].
    #[arg(long, env = "HUBO_INSTANCE")]
    instance: Option<String>,
    /// Config file (TOML: decimate, priority, [methods], [stance]; unknown keys are refused).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Methods to run (comma-separated: exact, linear, minkowski, zmp) [config methods.run].
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<String>>,
    /// Evaluate every Nth state [config decimate, default 1].
    #[arg(long)]
    decimate: Option<u64>,
    /// Scheduling: "idle" (SCHED_IDLE), "batch" (SCHED_BATCH), "nice:N" (N 0-19) or "normal"
    /// [config priority, default "idle"].
    #[arg(long)]
    priority: Option<String>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

/// The config file.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Evaluate every Nth state [1].
    decimate: u64,
    /// See `--priority` ["idle"].
    priority: String,
    methods: MethodSettings,
    stance: StanceSettings,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            decimate: 1,
            priority: "idle".into(),
            methods: MethodSettings::default(),
            stance: StanceSettings::default(),
        }
    }
}

fn load(args: &Args) -> Result<Config> {
    let mut cfg = match &args.config {
        Some(p) => {
            let file = p.display().to_string();
            let text = std::fs::read_to_string(p)
                .map_err(|e| hubo_model::FileError::unreadable(&file, &e))?;
            toml::from_str::<Config>(&text)
                .map_err(|e| hubo_model::FileError::toml(&file, &text, &e))?
        }
        None => Config::default(),
    };
    if let Some(v) = &args.methods {
        cfg.methods.run = v.clone();
    }
    if let Some(v) = args.decimate {
        cfg.decimate = v;
    }
    if let Some(v) = &args.priority {
        cfg.priority = v.clone();
    }
    let bad = |(k, v, l): (String, String, &'static str)| anyhow::anyhow!("{k} = {v}: {l}");
    cfg.methods.validate().map_err(bad)?;
    cfg.stance.validate().map_err(bad)?;
    if !(1..=10_000).contains(&cfg.decimate) {
        bail!("decimate = {}: must be 1-10000", cfg.decimate);
    }
    priority(&cfg.priority, false)?;
    Ok(cfg)
}

/// Applies (or with `dry`, only checks) a scheduling choice for the whole process.
fn priority(p: &str, apply: bool) -> Result<()> {
    let policy = match p {
        "idle" => Some(libc::SCHED_IDLE),
        "batch" => Some(libc::SCHED_BATCH),
        "normal" => None,
        other => {
            let n: i32 = other
                .strip_prefix("nice:")
                .and_then(|n| n.parse().ok())
                .filter(|n| (0..=19).contains(n))
                .with_context(|| {
                    format!(
                        "priority = '{other}': must be idle, batch, normal or nice:N with N 0-19"
                    )
                })?;
            if apply {
                // SAFETY: setpriority on this process; no pointers.
                if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, n) } != 0 {
                    bail!("setpriority({n}): {}", std::io::Error::last_os_error());
                }
            }
            return Ok(());
        }
    };
    if let (Some(policy), true) = (policy, apply) {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: `param` is a valid sched_param; pid 0 is this process.
        if unsafe { libc::sched_setscheduler(0, policy, &param) } != 0 {
            bail!(
                "sched_setscheduler({p}): {}",
                std::io::Error::last_os_error()
            );
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("HUBO_LOG")
                .unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hubo-stability: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<()> {
    let cfg = load(&args)?;
    let instance = Instance::resolve(args.instance.as_deref())?;
    priority(&cfg.priority, true)?;
    let robot = RobotStance::new(hubo_model::Robot::drchubo()).map_err(anyhow::Error::msg)?;
    let endpoint = Endpoint::new(&instance, "stability")?;
    let publisher = endpoint.stability_publisher()?;
    let end = args
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    tracing::info!(instance = instance.name(), methods = ?cfg.methods.run, priority = cfg.priority, decimate = cfg.decimate, "hubo-stability started");
    let mut methods = Methods::new();
    let mut out = StabilityFrame::zeroed();
    let (mut results, mut skipped) = (0u64, 0u64);
    let mut waiting_logged = false;
    loop {
        if end.is_some_and(|e| Instant::now() >= e) {
            return Ok(());
        }
        // (Re)connect to hubod's state: it may not run yet, or have restarted.
        let reader = match endpoint.state_reader() {
            Ok(r) => r,
            Err(IpcError::NoDaemon { .. }) => {
                if !waiting_logged {
                    tracing::info!("waiting for hubod on instance '{}'", instance.name());
                    waiting_logged = true;
                }
                std::thread::sleep(Duration::from_millis(200));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        waiting_logged = false;
        tracing::info!("connected to hubod's state");
        let waitset = WaitSetBuilder::new()
            .create::<hubo_ipc::channels::Transport>()
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        let guard = waitset
            .attach_notification(reader.listener())
            .map_err(|e| anyhow::anyhow!("waitset attach: {e:?}"))?;
        let mut last_seq: Option<u64> = None;
        let mut last_frame = Instant::now();
        let mut stop = false;
        loop {
            // Sleep until a state comes (or 0.5 s, to notice the end or a vanished daemon).
            let woke = waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        reader.drain_events();
                    }
                    CallbackProgression::Continue
                },
                Duration::from_millis(500),
            );
            if woke.is_err()
                || matches!(
                    woke,
                    Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt)
                )
            {
                stop = true;
                break;
            }
            if end.is_some_and(|e| Instant::now() >= e) {
                stop = true;
                break;
            }
            let Some(state) = reader.latest()? else {
                if last_frame.elapsed() > Duration::from_secs(1) {
                    tracing::warn!("no state from hubod for 1 s: reconnecting");
                    break;
                }
                continue;
            };
            last_frame = Instant::now();
            if let Some(prev) = last_seq {
                if state.header.seq < prev {
                    tracing::info!("hubod restarted (cycle {} after {prev})", state.header.seq);
                } else {
                    skipped += (state.header.seq - prev).saturating_sub(1);
                }
            }
            last_seq = Some(state.header.seq);
            if state.header.seq % cfg.decimate != 0 {
                continue;
            }
            let eval = robot.evaluate(&state, &cfg.stance);
            let report = methods.run(&eval.stance, &eval.required, &cfg.methods);
            results += 1;
            out.header = hubo_ipc::wire::Header::new(results, hubo_ipc::monotonic_ns());
            out.state_seq = state.header.seq;
            out.state_stamp_ns = state.header.stamp_ns;
            out.skipped = skipped;
            out.contacts = eval.stance.contacts.len() as u32;
            out.bodies = eval.stance.bodies.len() as u32;
            out.required.copy_from_slice(eval.required.as_slice());
            out.methods = report.methods;
            if !eval.gravity_known {
                for r in &mut out.methods {
                    r.ran = 0;
                }
            }
            out.zmp_available = 0;
            if let Some(z) = report.zmp.as_ref().and_then(|v| v.zmp) {
                out.zmp_available = 1;
                out.zmp = [z.x, z.y];
            }
            out.cop_available = u32::from(eval.cop.is_some());
            if let Some(c) = eval.cop {
                out.cop = [c.x, c.y];
            }
            publisher.update_connections(); // readers that came since: they get this one too
            if publisher.publish(&out).is_err() {
                tracing::warn!("publishing a stability result failed");
            }
            if results == 1 {
                tracing::info!(
                    "first result: exact {}",
                    if out.methods[m::EXACT].stable != 0 {
                        "stable"
                    } else {
                        "not stable"
                    }
                );
            }
        }
        if stop {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_file_is_the_defaults_and_bad_values_are_named() {
        let text = include_str!("../../hubo-stability.example.toml");
        assert_eq!(toml::from_str::<Config>(text).unwrap(), Config::default());
        let args = |extra: &[&str]| Args::parse_from([&["hubo-stability"], extra].concat());
        let e = load(&args(&["--methods", "exact,wrong"])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "methods.run = 'wrong': must be one of exact, linear, minkowski, zmp"
        );
        let e = load(&args(&["--priority", "nice:40"])).unwrap_err();
        assert!(e.to_string().contains("nice:N with N 0-19"), "{e}");
        let e = load(&args(&["--decimate", "0"])).unwrap_err();
        assert_eq!(e.to_string(), "decimate = 0: must be 1-10000");
    }
}
