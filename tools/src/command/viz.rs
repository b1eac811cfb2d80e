//! `hubo viz`: the robot in 3-D, live in the Rerun viewer (native, or the web viewer for a
//! browser), or an MCAP recording played back in it. The view is a client of the state channel
//! like any other, at its own rate: it never slows hubod's loop.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use hubo_ipc::wire::StabilityFrame;
use hubo_ipc::{Endpoint, Instance};
use hubo_model::{Robot, Scene};
use hubo_tools::connect::{Followed, Follower};
use hubo_tools::viz::{Batch, Painter};
use serde_json::{Value, json};

/// The Rerun this build speaks to (the bridge's SDK; its viewer must be of the same minor version).
pub const RERUN_VERSION: &str = "0.36";

/// `hubo viz [FILE.mcap] [--web] [--connect URL] [--rate HZ] [--duration S]`
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Live (no FILE): starts the Rerun viewer (`rerun`, Python package rerun-sdk 0.36; see README) and
streams the robot to it: links posed by the model's FK (the simulator's base pose, else the pelvis
at its home height), the scene hubod runs, contact points and forces, FT wrenches, CoP, ZMP and
support polygon, the stability verdict over the head and margins as time series (when
hubo-stability runs), trajectory progress, faulted joints in red. It follows hubod through
restarts. Ctrl-C ends it.
With --web the viewer runs in a browser instead: open the address it prints (also from another
machine: the web viewer and its gRPC port listen on every interface). A viewer that falls behind
(the top bar's \"Latency\" grows: software rendering, no GPU) keeps up with fewer, larger messages:
RERUN_FLUSH_TICK_SECS=0.5 (default here 0.1 s), or a lower --rate.
With FILE, plays an MCAP recording of `hubo record` back in the viewer (older recordings without
a scene show the default floor). 3-D recordings: `hubo record --out FILE.rrd`, opened by `rerun FILE.rrd`.
Examples:
  hubod --backend sim --scene sim-backend/scenes/ladder-on-rung.toml &
  hubo viz --web
  hubo viz --connect rerun+http://127.0.0.1:9876/proxy --rate 50
  hubo viz run.mcap
  hubo viz run.mcap --save run.rrd   # convert, then: rerun run.rrd")]
pub struct Args {
    /// An MCAP recording (`hubo record --out FILE.mcap`) to play back instead of the live robot.
    file: Option<PathBuf>,
    /// Serve the web viewer (a browser shows it) instead of opening the native viewer.
    #[arg(long, conflicts_with = "connect")]
    web: bool,
    /// Stream to a running viewer or server at this gRPC address instead of starting one.
    #[arg(long, value_name = "URL")]
    connect: Option<String>,
    /// The Python with Rerun's SDK (rerun-sdk 0.36) [default: $HUBO_PYTHON, else this checkout's
    /// .venv/bin/python, else python3].
    #[arg(long, value_name = "PATH")]
    python: Option<PathBuf>,
    /// Port of the viewer's gRPC server (the SDK connects there).
    #[arg(long, default_value_t = 9876, value_name = "PORT")]
    port: u16,
    /// Port of the web viewer (with --web).
    #[arg(long, default_value_t = 9090, value_name = "PORT")]
    web_port: u16,
    /// Frames per second of robot time sent to the viewer (1–1000; above the loop's rate, every
    /// frame).
    #[arg(
        long,
        default_value_t = 30.0,
        value_name = "HZ",
        allow_hyphen_values = true
    )]
    rate: f64,
    /// Stop after this long, s (default: until Ctrl-C).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// With FILE: convert the recording to a 3-D recording (.rrd) instead of opening a viewer.
    #[arg(long, value_name = "FILE.rrd", requires = "file", conflicts_with_all = ["web", "connect"])]
    save: Option<PathBuf>,
}

/// The rate's limits, Hz.
const RATE_LIMITS: (f64, f64) = (1.0, 1000.0);

/// Checks a frame rate given on the command line (`field` names the flag).
pub fn check_rate(field: &str, rate: f64) -> Result<()> {
    if !(rate.is_finite() && rate >= RATE_LIMITS.0 && rate <= RATE_LIMITS.1) {
        bail!(
            "{field} {rate}: must be within {}–{} Hz",
            RATE_LIMITS.0,
            RATE_LIMITS.1
        );
    }
    Ok(())
}

/// Checks a duration given on the command line.
pub fn check_duration(duration: Option<f64>) -> Result<()> {
    if let Some(d) = duration
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration {d}: must be > 0 s");
    }
    Ok(())
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    check_rate("--rate", args.rate)?;
    check_duration(args.duration)?;
    if args.web && args.port == args.web_port {
        bail!(
            "--web-port {}: must differ from --port (the gRPC server's)",
            args.web_port
        );
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C handler")?;
    }
    // Before any viewer starts: a bad file or a missing daemon is reported without side effects.
    let source = match &args.file {
        Some(f) => Source::Recording(Box::new(read_recording(f)?)),
        None => {
            hubo_tools::connect::Client::connect(instance, "viz")?
                .current(Duration::from_secs(1))?;
            Source::Live
        }
    };
    let sink = match (&args.connect, args.web) {
        _ if args.save.is_some() => Sink::None,
        (Some(url), _) => Sink::Connect(url.clone()),
        (None, true) => {
            port_free(args.port)?;
            port_free(args.web_port)?;
            Sink::Web(args.port, args.web_port)
        }
        (None, false) => {
            port_free(args.port)?;
            Sink::Spawn(args.port)
        }
    };
    let mut bridge = Bridge::start(
        args.python.as_deref(),
        &sink,
        args.save.as_deref(),
        args.file.is_some(),
    )?;
    let url = match &args.save {
        Some(f) => f.display().to_string(),
        None => bridge.url.clone(),
    };
    if args.web {
        let encoded = url
            .replace('%', "%25")
            .replace(':', "%3A")
            .replace('/', "%2F")
            .replace('+', "%2B");
        println!(
            "the robot in your browser: http://127.0.0.1:{}/?url={encoded}",
            args.web_port
        );
    }
    match source {
        Source::Recording(r) => {
            let n = play(&mut bridge, &r)?;
            bridge.finish()?;
            println!(
                "sent {n} frames of {} to {url}",
                args.file.as_deref().unwrap_or(Path::new("")).display()
            );
        }
        Source::Live => {
            let stats = stream_live(
                instance,
                &mut bridge,
                args.rate,
                args.duration,
                &stop,
                |s| {
                    eprint!(
                        "\rviewing hubod '{}' at {url}: {} frames sent, {} restarts ",
                        instance.name(),
                        s.sent,
                        s.restarts
                    );
                },
            )?;
            bridge.finish()?;
            eprintln!();
            println!("sent {} frames to the viewer at {url}", stats.sent);
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn port_free(port: u16) -> Result<()> {
    if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
        bail!(
            "port {port} is taken (another viewer?): stream to it with --connect rerun+http://127.0.0.1:{port}/proxy, or pick another port"
        );
    }
    Ok(())
}

/// Where the bridge sends the robot.
pub enum Sink {
    /// A running viewer or server (its gRPC address).
    Connect(String),
    /// A native viewer it starts, with its gRPC server on this port.
    Spawn(u16),
    /// The web viewer it serves: gRPC port, web port.
    Web(u16, u16),
    /// Only the file given to [`Bridge::start`].
    None,
}

/// The Python process that hands [`Batch`]es to Rerun's SDK (see `viz_bridge.py`).
pub struct Bridge {
    child: Child,
    /// The web viewer's server, when the bridge feeds one (it ends with the bridge).
    server: Option<WebServer>,
    input: std::io::BufWriter<std::process::ChildStdin>,
    /// The viewer's gRPC address ("" when only saving).
    pub url: String,
}

/// The bridge's source, run by `python -c`: nothing to install beside the binary.
const BRIDGE: &str = include_str!("../viz_bridge.py");

impl Bridge {
    /// Starts the bridge with `python` (see [`find_python`]) sending to `sink`, and also to
    /// `save` when given; `panels` shows the viewer's side and time panels (for playback).
    pub fn start(
        python: Option<&Path>,
        sink: &Sink,
        save: Option<&Path>,
        panels: bool,
    ) -> Result<Self> {
        let python = find_python(python)?;
        let mut cmd = Command::new(&python);
        cmd.arg("-c").arg(BRIDGE);
        let mut server = None;
        match sink {
            Sink::Connect(url) => {
                cmd.args(["--connect", url]);
            }
            Sink::Spawn(port) => {
                cmd.args(["--spawn", &port.to_string()]);
            }
            Sink::Web(grpc, web) => {
                // The viewer's own command serves the web viewer: the Python SDK's in-process
                // server (rr.serve_grpc) hung at start in about one run in three here.
                server = Some(WebServer::start(&python, *grpc, *web)?);
                cmd.args(["--connect", &format!("rerun+http://127.0.0.1:{grpc}/proxy")]);
            }
            Sink::None => {}
        }
        if let Some(f) = save {
            cmd.arg("--save").arg(f);
        }
        if panels {
            cmd.arg("--panels");
        }
        // The SDK sends a chunk per entity per flush, and a viewer takes in so many messages per
        // frame it draws: a slow one (software rendering, a loaded machine) falls behind for good
        // at the SDK's default 8 ms. 0.1 s live (what a person cannot tell apart), 2 s for a file
        // (large chunks compress and index better).
        let tick = if matches!(sink, Sink::None) {
            "2"
        } else {
            "0.1"
        };
        // (Rerun's own setting wins where a person made it.)
        if std::env::var_os("RERUN_FLUSH_TICK_SECS").is_none() {
            cmd.env("RERUN_FLUSH_TICK_SECS", tick);
        }
        cmd.env("RERUN_FLUSH_NUM_BYTES", "16000000");
        cmd.env("RERUN_ANALYTICS", "false")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting the viewer bridge with {}", python.display()))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line)?;
        let hello: Value = match serde_json::from_str(&line) {
            Ok(v) => v,
            Err(_) => {
                let status = child.wait()?;
                bail!(
                    "the viewer bridge ({}) did not start ({status}); its error is above",
                    python.display()
                )
            }
        };
        let version = hello["rerun"].as_str().unwrap_or("");
        if !version.starts_with(&format!("{RERUN_VERSION}.")) {
            let _ = child.kill();
            bail!(
                "{} has Rerun {version:?}; hubo viz speaks to Rerun {RERUN_VERSION}.x \
                 (bash scripts/setup.sh --viewer installs it into .venv)",
                python.display()
            );
        }
        let input = std::io::BufWriter::new(child.stdin.take().expect("piped stdin"));
        Ok(Self {
            child,
            server,
            input,
            url: hello["url"].as_str().unwrap_or("").to_owned(),
        })
    }

    /// Sends one batch.
    pub fn send(&mut self, batch: &Batch) -> Result<()> {
        use std::io::Write as _;
        let sent = serde_json::to_writer(&mut self.input, batch)
            .map_err(anyhow::Error::from)
            .and_then(|()| Ok(self.input.write_all(b"\n")?))
            // Now, not when the buffer fills: a live view must not wait for the next frames.
            .and_then(|()| Ok(self.input.flush()?));
        if sent.is_err() {
            // The bridge is gone: its own message (on stderr) says why.
            let status = self.child.wait()?;
            bail!("the viewer bridge stopped ({status})");
        }
        Ok(())
    }

    /// Ends the stream and waits until everything is delivered (or written).
    pub fn finish(mut self) -> Result<()> {
        use std::io::Write as _;
        self.input.flush()?;
        drop(self.input);
        let status = self.child.wait()?;
        drop(self.server);
        anyhow::ensure!(status.success(), "the viewer bridge failed ({status})");
        Ok(())
    }
}

/// `rerun --serve-web`: the web viewer over HTTP and the gRPC server it reads; killed when dropped,
/// and by the kernel when hubo viz dies (even by SIGKILL): no server is left holding the ports.
struct WebServer(Child);

/// Runs the wheel's viewer binary in place of Python (`exec`: one process, the one hubo viz
/// kills; the wheel's `rerun` script would run it as a grandchild that outlives a kill).
const EXEC_VIEWER: &str = "import os, sys, rerun_cli; \
exe = os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun'); os.execv(exe, [exe] + sys.argv[1:])";

impl WebServer {
    /// Starts the viewer of `python`'s Rerun wheel, waiting until both ports listen.
    fn start(python: &Path, grpc: u16, web: u16) -> Result<Self> {
        use std::os::unix::process::CommandExt as _;
        let mut cmd = Command::new(python);
        cmd.args(["-c", EXEC_VIEWER, "--serve-web", "--port"])
            .arg(grpc.to_string())
            .arg("--web-viewer-port")
            .arg(web.to_string())
            .env("RERUN_ANALYTICS", "false")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        // SAFETY: only async-signal-safe calls between fork and exec (prctl, getppid).
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() == 1 {
                    return Err(std::io::Error::other("hubo viz exited"));
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting the web viewer with {}", python.display()))?;
        let mut server = Self(child);
        let deadline = Instant::now() + Duration::from_secs(60);
        for port in [grpc, web] {
            while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
                if let Some(status) = server.0.try_wait()? {
                    bail!(
                        "the web viewer ({}) exited ({status}) before it listened on port {port}",
                        python.display()
                    );
                }
                if Instant::now() > deadline {
                    bail!(
                        "the web viewer ({}) did not listen on port {port} within 60 s",
                        python.display()
                    );
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        Ok(server)
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The Python with Rerun's SDK: the flag, $HUBO_PYTHON, this checkout's .venv (what
/// `scripts/setup.sh --viewer` makes), or `python3` on PATH.
pub fn find_python(flag: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = flag {
        return Ok(p.to_owned());
    }
    if let Some(p) = std::env::var_os("HUBO_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if venv.is_file() {
        return Ok(venv);
    }
    Ok(PathBuf::from("python3"))
}

enum Source {
    Live,
    Recording(Box<Recording>),
}

/// What [`stream_live`] did.
#[derive(Debug, Default, Clone, Copy)]
pub struct LiveStats {
    /// Frames sent.
    pub sent: u64,
    /// State frames the reader saw.
    pub seen: u64,
    /// Frames the reader never saw (the channel keeps only the latest).
    pub missed: u64,
    /// hubod restarts followed.
    pub restarts: u64,
    /// Stability results sent with a frame.
    pub stability: u64,
    /// First and last cycle sent.
    pub cycles: (u64, u64),
}

/// Streams `instance`'s robot into `rec` at `rate` Hz of robot time until `stop`, `duration` (s of
/// wall time) or a fatal error; `progress` is called about once a second. The scene (and the
/// robot's shapes) go first, and again after hubod restarts (it may run another scene).
pub fn stream_live(
    instance: &Instance,
    bridge: &mut Bridge,
    rate: f64,
    duration: Option<f64>,
    stop: &AtomicBool,
    mut progress: impl FnMut(&LiveStats),
) -> Result<LiveStats> {
    let mut painter = Painter::new(Robot::drchubo());
    let mut follower = Follower::new(instance, "viz");
    let endpoint = Endpoint::new(instance, &format!("viz-stability-{}", std::process::id()))?;
    let mut stability = endpoint.stability_reader().ok();
    let mut latest_stability: Option<StabilityFrame> = None;
    let every_ns = (1e9 / rate) as u64;
    let mut next_ns = 0u64;
    let mut stats = LiveStats::default();
    let start = Instant::now();
    let mut shown = Instant::now();
    let mut scene_started = None;
    let mut scene_waited: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed)
        && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d)
    {
        let f = match follower.next(Duration::from_millis(200))? {
            Followed::Frame { frame, gap } => {
                stats.missed += gap;
                frame
            }
            Followed::Restarted(frame) => {
                stats.restarts += 1;
                next_ns = 0;
                latest_stability = None;
                frame
            }
            Followed::Waiting => continue,
        };
        stats.seen += 1;
        if scene_started != Some(f.started_ns) {
            // A restarted hubod may publish its scene a little after its first frames (its
            // channel process starts on a loaded machine): asked again each frame until it
            // comes, the robot drawn meanwhile (its shapes are the same). Never a reason to stop.
            match follower.scene(Duration::from_millis(50)) {
                Ok(scene) if scene.started_ns == f.started_ns => {
                    bridge.send(&painter.scene(&scene.scene, &scene.file))?;
                    scene_started = Some(f.started_ns);
                    scene_waited = None;
                }
                result => {
                    let since = *scene_waited.get_or_insert_with(Instant::now);
                    if since.elapsed() > Duration::from_secs(5) {
                        let why = result
                            .err()
                            .map_or("an older daemon's".to_owned(), |e| format!("{e:#}"));
                        eprintln!("hubo viz: no scene from hubod for 5 s ({why}); still asking");
                        scene_waited = Some(Instant::now());
                    }
                    if scene_started.is_none() {
                        continue; // nothing drawn yet: the robot's shapes come with the scene
                    }
                }
            }
        }
        if stability.is_none() && stats.seen % 100 == 0 {
            stability = endpoint.stability_reader().ok();
        }
        if let Some(r) = &stability
            && let Ok(Some(s)) = r.latest()
        {
            latest_stability = Some(s);
        }
        // On a grid of robot time, a quarter step early counts: the loop's own times wobble.
        if f.robot_time_ns + every_ns / 4 < next_ns {
            continue;
        }
        next_ns = if next_ns + every_ns > f.robot_time_ns {
            next_ns + every_ns
        } else {
            f.robot_time_ns + every_ns // fell behind (or a restart): a new grid
        };
        // The result is shown with the state it judged, or a later one.
        let s = latest_stability.filter(|s| s.state_seq <= f.header.seq);
        stats.stability += u64::from(s.is_some());
        bridge.send(&painter.frame(&f, s.as_ref()))?;
        stats.cycles = (
            if stats.sent == 0 {
                f.header.seq
            } else {
                stats.cycles.0
            },
            f.header.seq,
        );
        stats.sent += 1;
        if shown.elapsed() >= Duration::from_secs(1) {
            shown = Instant::now();
            progress(&stats);
        }
    }
    Ok(stats)
}

/// An MCAP recording read for playback.
struct Recording {
    scene: Scene,
    scene_file: String,
    states: Vec<Value>,
    stability: Vec<Value>,
}

/// Reads a `hubo record` MCAP file: its state and stability messages and the scene it names.
fn read_recording(file: &Path) -> Result<Recording> {
    let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let mut rec = Recording {
        scene: Scene::default(),
        scene_file: String::new(),
        states: Vec::new(),
        stability: Vec::new(),
    };
    let summary = mcap::Summary::read(&bytes)
        .with_context(|| format!("{}: not an MCAP file", file.display()))?;
    if let Some(s) = &summary {
        for m in &s.metadata_indexes {
            if m.name == super::record::SCENE_METADATA {
                let meta = mcap::read::metadata(&bytes, m)?;
                let text = meta.metadata.get("toml").cloned().unwrap_or_default();
                rec.scene = Scene::parse(&text, &format!("{}: its scene", file.display()))?;
                rec.scene_file = meta.metadata.get("file").cloned().unwrap_or_default();
            }
        }
    }
    for msg in mcap::MessageStream::new(&bytes)? {
        let msg = msg?;
        let v: Value = serde_json::from_slice(&msg.data)
            .with_context(|| format!("a message on {} is not JSON", msg.channel.topic))?;
        match msg.channel.topic.as_str() {
            super::record::STATE_TOPIC => rec.states.push(v),
            super::record::STABILITY_TOPIC => rec.stability.push(v),
            _ => {}
        }
    }
    if rec.states.is_empty() {
        bail!("{}: no state messages to play", file.display());
    }
    Ok(rec)
}

/// Sends every frame of a recording at its robot time (the viewer then plays it back).
fn play(bridge: &mut Bridge, r: &Recording) -> Result<u64> {
    let mut painter = Painter::new(Robot::drchubo());
    bridge.send(&painter.scene(&r.scene, &r.scene_file))?;
    let results: Vec<StabilityFrame> = r
        .stability
        .iter()
        .filter_map(super::stability::frame_from_json)
        .collect();
    let mut next_result = 0;
    let mut latest: Option<&StabilityFrame> = None;
    let mut n = 0;
    for v in &r.states {
        let f = hubo_tools::show::state_from_json(v)?;
        while next_result < results.len() && results[next_result].state_seq <= f.header.seq {
            latest = Some(&results[next_result]);
            next_result += 1;
        }
        bridge.send(&painter.frame(&f, latest))?;
        n += 1;
    }
    Ok(n)
}

/// The summary of a live run as JSON (for `hubo record --json`).
pub fn stats_json(s: &LiveStats) -> Value {
    json!({"frames": s.sent, "seen": s.seen, "missed": s.missed, "restarts": s.restarts,
        "stability_results": s.stability, "first_seq": s.cycles.0, "last_seq": s.cycles.1})
}
