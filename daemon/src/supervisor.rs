//! Starts hubod's channel process ([`crate::host`]) and keeps one running: a normal thread of the
//! loop process waits on it, and when it exits, is killed or stops beating for
//! [`HANG_AFTER`], starts a new one on the same link, counts the restart (in every state frame) and
//! backs off while new ones fail. The loop never waits for any of this.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use crate::link::{Link, Params, phase};

/// A channel process that has not bumped its heartbeat for this long is hung, and is killed.
pub const HANG_AFTER: Duration = Duration::from_secs(2);
/// How long the first channel process may take to open its ports (debug builds under QEMU are slow).
const FIRST_START_WITHIN: Duration = Duration::from_secs(60);
/// How often the supervisor looks at its child.
const WATCH_EVERY: Duration = Duration::from_millis(20);

/// The channel process and its supervisor thread; dropping it stops both (after the channel
/// process has published what is queued). Not a [`crate::worker::Worker`]: it must see a stop
/// request while a new channel process is still opening its ports (that may take a minute).
pub struct Supervisor {
    link: Arc<Link>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    restarts: Arc<AtomicU64>,
}

impl Supervisor {
    /// Starts `exe --channel-process` serving `params` and returns once it serves, or with its
    /// error if it cannot.
    pub fn start(exe: &Path, params: Params) -> Result<Self> {
        let link = Arc::new(Link::create(params)?);
        let stop = Arc::new(AtomicBool::new(false));
        let restarts = Arc::new(AtomicU64::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let thread = std::thread::Builder::new()
            .name("hubod-supervisor".into())
            .spawn({
                let (link, stop, restarts, exe) = (
                    link.clone(),
                    stop.clone(),
                    restarts.clone(),
                    exe.to_path_buf(),
                );
                move || {
                    crate::rt::normal_scheduling();
                    let child = match start_child(&exe, &link, &stop, FIRST_START_WITHIN) {
                        Ok(c) => {
                            let _ = ready_tx.send(Ok(()));
                            c
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(format!("{e:#}")));
                            return;
                        }
                    };
                    supervise(child, &exe, &link, &stop, &restarts);
                }
            })?;
        ready_rx
            .recv()
            .context("the supervisor thread died while starting the channel process")?
            .map_err(anyhow::Error::msg)?;
        Ok(Self {
            link,
            stop,
            thread: Some(thread),
            restarts,
        })
    }

    /// The loop process's end of the link.
    pub fn link(&self) -> &Arc<Link> {
        &self.link
    }

    /// Channel processes started after the first, since start.
    pub fn restarts(&self) -> u64 {
        self.restarts.load(Ordering::Relaxed)
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Starts a channel process and waits until it serves; kills it if it fails or takes longer than
/// `within`.
fn start_child(exe: &Path, link: &Link, stop: &AtomicBool, within: Duration) -> Result<Child> {
    let sh = link.shared();
    sh.phase.store(phase::STARTING, Ordering::Release);
    sh.stop.store(0, Ordering::Release);
    while sh.errors.pop(&link.corrupt).is_some() {}
    let mut cmd = Command::new(exe);
    {
        use std::os::unix::process::CommandExt;
        // So `ps` shows "hubod --channel-process" however it was started (/proc/self/exe).
        cmd.arg0("hubod");
    }
    cmd.arg("--channel-process").stdin(Stdio::null());
    link.prepare_child(&mut cmd);
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting the channel process {}", exe.display()))?;
    let deadline = Instant::now() + within;
    loop {
        match sh.phase.load(Ordering::Acquire) {
            phase::SERVING => return Ok(child),
            phase::FAILED => {
                let why = sh
                    .errors
                    .pop(&link.corrupt)
                    .map_or_else(|| "no reason given".into(), |t| t.to_string_lossy());
                let _ = child.wait();
                bail!(why);
            }
            _ => {}
        }
        if let Some(status) = child.try_wait()? {
            bail!("the channel process ended while opening its ports: {status}");
        }
        if Instant::now() > deadline || stop.load(Ordering::Relaxed) {
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "the channel process did not open its ports within {} s",
                within.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Watches `child` until `stop`; replaces it whenever it ends or hangs.
fn supervise(mut child: Child, exe: &Path, link: &Link, stop: &AtomicBool, restarts: &AtomicU64) {
    let sh = link.shared();
    let mut corrupt_seen = 0;
    loop {
        let mut beat = (sh.heartbeat.load(Ordering::Relaxed), Instant::now());
        let why = loop {
            if stop.load(Ordering::Relaxed) {
                // It publishes what is queued (the STOPPING frame), then exits.
                sh.stop.store(1, Ordering::Release);
                link.wake();
                let deadline = Instant::now() + Duration::from_secs(3);
                while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
                    std::thread::sleep(Duration::from_millis(10));
                }
                let _ = child.kill();
                let _ = child.wait();
                return;
            }
            if let Ok(Some(status)) = child.try_wait() {
                break format!("ended ({status})");
            }
            let now = sh.heartbeat.load(Ordering::Relaxed);
            if now != beat.0 {
                beat = (now, Instant::now());
            } else if beat.1.elapsed() > HANG_AFTER {
                let _ = child.kill();
                let _ = child.wait();
                break format!(
                    "hung (no heartbeat for {} s) and was killed",
                    HANG_AFTER.as_secs()
                );
            }
            // The loop process's pops count impossible ring indices; say so once per change.
            let corrupt = link.corrupt.load(Ordering::Relaxed);
            if corrupt != corrupt_seen {
                corrupt_seen = corrupt;
                tracing::error!(
                    "a ring of the link had impossible indices ({corrupt} time(s) since start); it was emptied"
                );
            }
            std::thread::park_timeout(WATCH_EVERY);
        };
        let n = restarts.fetch_add(1, Ordering::Relaxed) + 1;
        tracing::error!(
            "hubod's channel process {why}; the loop keeps running, references hold, e-stop works by \
             signal and socket; starting a new one (restart {n})"
        );
        // New ones that fail (the instance still held by a live process, say) are retried with
        // a growing pause, until one serves or hubod stops.
        let mut pause = Duration::from_millis(100);
        child = loop {
            let until = Instant::now() + pause;
            while Instant::now() < until {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                std::thread::park_timeout(WATCH_EVERY);
            }
            match start_child(exe, link, stop, FIRST_START_WITHIN) {
                Ok(c) => {
                    tracing::info!("hubod's channel process serves again (restart {n})");
                    break c;
                }
                Err(e) => {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    tracing::error!("a new channel process could not start: {e:#}; retrying");
                    pause = (pause * 2).min(Duration::from_secs(5));
                }
            }
        };
    }
}
