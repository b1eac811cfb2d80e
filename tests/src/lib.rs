//! Harness for the end-to-end tests: starts `hubod` and `hubo` as real processes and reads the
//! daemon's state through real iceoryx2 shared memory.
//!
//! The binaries are the workspace's own, found next to the test executable
//! (`target/<profile>/hubod`); build them first with `cargo build --workspace --bins` (the
//! README's test command does).

pub mod alloc;
pub mod conformance;

// The unit tests of the suite count allocations.
#[cfg(test)]
#[global_allocator]
static ALLOC: alloc::Counting = alloc::Counting;

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use hubo_ipc::wire::StateFrame;
use hubo_ipc::{Endpoint, Instance, StateReader};

/// Path of a workspace binary (`hubod`, `hubo`, `hubo-test-peer`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not found: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// An instance name no other test uses, so tests run in parallel.
pub fn unique_instance(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "t{}{}{}",
        tag,
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A running hubod, killed when dropped.
pub struct Daemon {
    /// The process.
    pub child: Child,
    /// Its instance.
    pub instance: String,
    log: PathBuf,
}

impl Daemon {
    /// Starts hubod on `instance` and waits until it publishes state. hubod takes SCHED_FIFO and
    /// locks memory where permitted (root in CI) and only warns where not, so tests need no root.
    pub fn start(instance: &str, extra: &[&str]) -> Self {
        Self::start_with_reader(instance, extra).0
    }

    /// [`Daemon::start`], also returning the reader that saw the first frame (for daemons that
    /// may finish before a new reader could connect, like a short lock-step run).
    pub fn start_with_reader(instance: &str, extra: &[&str]) -> (Self, Reader) {
        let log = std::env::temp_dir().join(format!("{instance}-{}.log", std::process::id()));
        let child = Command::new(bin("hubod"))
            .args(["--instance", instance])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).expect("log file"))
            .spawn()
            .expect("spawn hubod");
        let mut d = Self {
            child,
            instance: instance.to_owned(),
            log,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = d.child.try_wait().expect("try_wait") {
                panic!("hubod exited at start ({status}):\n{}", d.log());
            }
            if let Ok(r) = Reader::connect(instance)
                && r.next(Duration::from_millis(500)).is_some()
            {
                return (d, r);
            }
            assert!(
                Instant::now() < deadline,
                "hubod did not publish state within 20 s:\n{}\n{}",
                d.log(),
                threads(d.child.id())
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Everything hubod wrote to stderr so far.
    pub fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// Whether the process is still running.
    pub fn alive(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }

    /// SIGKILL, and reap.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM and wait for exit; returns the exit code.
    pub fn terminate(&mut self) -> Option<i32> {
        // SAFETY: plain kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        self.child.wait().ok().and_then(|s| s.code())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.log);
    }
}

/// What each thread of process `pid` is doing (name, state, kernel wait channel), from /proc:
/// for a failure message when a process does not get going.
pub fn threads(pid: u32) -> String {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return format!("process {pid}: gone");
    };
    let mut out = format!("threads of process {pid} (name, state, waiting in):");
    for task in tasks.flatten() {
        let read = |f: &str| std::fs::read_to_string(task.path().join(f)).unwrap_or_default();
        let stat = read("stat");
        // The state is the field after the parenthesised name.
        let state = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .unwrap_or("?")
            .to_owned();
        out += &format!(
            "\n  {} {state} {}",
            read("comm").trim(),
            read("wchan").trim()
        );
    }
    out
}

/// Runs `hubo --instance <instance> args...` to completion.
pub fn hubo(instance: &str, args: &[&str]) -> Output {
    Command::new(bin("hubo"))
        .args(["--instance", instance])
        .args(args)
        .output()
        .expect("run hubo")
}

/// Starts a helper process (`hubo-test-peer`), killed when dropped.
pub struct Peer(pub Child);

impl Peer {
    /// `hubo-test-peer <args>`
    pub fn start(args: &[&str]) -> Self {
        Self(
            Command::new(bin("hubo-test-peer"))
                .args(args)
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn peer"),
        )
    }

    /// A reference stream to `joint`: center + amplitude·sin(2π·freq·t), direct mode, plus any
    /// `extra` flags (`--rate`, `--duration`).
    pub fn stream(
        instance: &str,
        joint: &str,
        (center, amplitude, freq): (f64, f64, f64),
        extra: &[&str],
    ) -> Self {
        let (c, a, f) = (center.to_string(), amplitude.to_string(), freq.to_string());
        let mut args = vec![
            "--instance",
            instance,
            "stream",
            "--joint",
            joint,
            "--center",
            &c,
            "--amplitude",
            &a,
            "--freq",
            &f,
        ];
        args.extend_from_slice(extra);
        Self::start(&args)
    }

    /// Waits for the peer to end; returns whether it succeeded.
    pub fn wait(&mut self) -> bool {
        self.0.wait().map(|s| s.success()).unwrap_or(false)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Reads hubod's state from the test process, through shared memory.
pub struct Reader {
    _endpoint: Endpoint,
    state: StateReader,
}

impl Reader {
    /// Opens the state channel of `instance`.
    pub fn connect(instance: &str) -> Result<Self, hubo_ipc::IpcError> {
        let endpoint = Endpoint::new(&Instance::new(instance)?, "test-reader")?;
        let state = endpoint.state_reader()?;
        Ok(Self {
            _endpoint: endpoint,
            state,
        })
    }

    /// The next frame (waits up to `timeout`).
    pub fn next(&self, timeout: Duration) -> Option<StateFrame> {
        self.state.wait(timeout).expect("state channel")
    }

    /// Every frame published during `duration` that this reader saw (latest-value: a slow reader
    /// may skip some; compare seq numbers).
    pub fn collect(&self, duration: Duration) -> Vec<StateFrame> {
        let end = Instant::now() + duration;
        let mut out: Vec<StateFrame> = Vec::new();
        while Instant::now() < end {
            if let Some(f) = self.next(Duration::from_millis(50))
                && out.last().is_none_or(|l| l.header.seq != f.header.seq)
            {
                out.push(f);
            }
        }
        out
    }
}

/// A command's stdout and stderr together, for assertion messages and searching.
pub fn output_text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Fails unless every joint's command is as it was: what a refused request must leave.
pub fn assert_commands_unchanged(
    before: &hubo_ipc::wire::StateFrame,
    after: &hubo_ipc::wire::StateFrame,
) {
    for s in 0..hubo_ipc::wire::NUM_SLOTS {
        assert_eq!(
            after.joints[s].command,
            before.joints[s].command,
            "slot {s} ({}) moved",
            hubo_ipc::JOINT_NAMES[s]
        );
    }
}
