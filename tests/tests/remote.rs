//! hubod over the network: `hubo-bridge` in one network namespace, a remote client in another,
//! joined by a veth pair the test makes (private addresses inside the two namespaces only; both
//! are deleted at the end). hubod runs in this one; the bridge reaches it through shared memory.
//! Needs CAP_NET_ADMIN (root), as CI has.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use hubo_ipc::slot_of;
use hubo_ipc::wire::{daemon_flags, joint_flags};
use hubo_tests::{Daemon, Reader, bin, output_text, unique_instance};

/// `ip ARGS`, which must succeed within 10 s.
fn ip(args: &[&str]) {
    let out = Command::new("timeout")
        .arg("10")
        .arg("ip")
        .args(args)
        .output()
        .expect("run ip (iproute2)");
    assert!(
        out.status.success(),
        "ip {}: {}\nthese tests make network namespaces and need CAP_NET_ADMIN (root)",
        args.join(" "),
        output_text(&out)
    );
}

/// Two network namespaces, the bridge's and the operator's, joined by a veth pair; deleted (with
/// the pair) when dropped.
struct Link {
    bridge_ns: String,
    operator_ns: String,
    bridge_addr: String,
}

impl Link {
    fn new() -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}-{n}", std::process::id());
        // A /30 of 10.77.0.0/16 per link, for tests that run at once.
        let k = (std::process::id() * 4 + n) % 16_000;
        let (hi, lo) = (k / 64, (k % 64) * 4);
        let link = Self {
            bridge_ns: format!("hubo-br-{tag}"),
            operator_ns: format!("hubo-op-{tag}"),
            bridge_addr: format!("10.77.{hi}.{}", lo + 1),
        };
        let operator_addr = format!("10.77.{hi}.{}/30", lo + 2);
        ip(&["netns", "add", &link.bridge_ns]);
        ip(&["netns", "add", &link.operator_ns]);
        ip(&[
            "link",
            "add",
            "hubo-br",
            "netns",
            &link.bridge_ns,
            "type",
            "veth",
            "peer",
            "name",
            "hubo-op",
            "netns",
            &link.operator_ns,
        ]);
        let bridge_cidr = format!("{}/30", link.bridge_addr);
        for (ns, dev, addr) in [
            (&link.bridge_ns, "hubo-br", &bridge_cidr),
            (&link.operator_ns, "hubo-op", &operator_addr),
        ] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
        }
        link
    }

    fn endpoint(&self) -> String {
        format!("tcp/{}:7447", self.bridge_addr)
    }

    /// Takes the operator's end of the pair down or up (the cable pulled, put back).
    fn set_up(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.operator_ns, "link", "set", "hubo-op", state]);
    }

    /// `program args` in namespace `ns`.
    fn command(ns: &str, program: &Path, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program).args(args);
        c
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        for ns in [&self.bridge_ns, &self.operator_ns] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// A running process, killed when dropped.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A bridge's users file and an operator's password file.
struct Accounts {
    dir: PathBuf,
}

impl Accounts {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("hubo-remote-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("users"), "operator:correct-horse\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        let private = std::fs::Permissions::from_mode(0o600);
        std::fs::set_permissions(dir.join("users"), private).unwrap();
        std::fs::write(dir.join("password"), "correct-horse\n").unwrap();
        std::fs::write(dir.join("wrong"), "battery-staple\n").unwrap();
        Self { dir }
    }

    fn file(&self, name: &str) -> String {
        self.dir.join(name).display().to_string()
    }
}

impl Drop for Accounts {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// hubod, its bridge in the bridge's namespace, and the link to the operator's.
struct Station {
    daemon: Daemon,
    link: Link,
    accounts: Accounts,
    _bridge: Running,
}

impl Station {
    fn start(tag: &str) -> Self {
        let instance = unique_instance(tag);
        let daemon = Daemon::start(&instance, &[]);
        let link = Link::new();
        let accounts = Accounts::new(tag);
        let bridge = Link::command(
            &link.bridge_ns,
            &bin("hubo-bridge"),
            &[
                "--instance",
                &instance,
                "--listen",
                &link.endpoint(),
                "--users",
                &accounts.file("users"),
            ],
        )
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(accounts.dir.join("bridge.log")).unwrap())
        .spawn()
        .expect("spawn hubo-bridge");
        let station = Self {
            daemon,
            link,
            accounts,
            _bridge: Running(bridge),
        };
        // Up when a remote read gets a state through it.
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let out = station.hubo(&["read", "--json"]);
            if out.status.success() {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "no state through the bridge within 30 s: {}\nthe bridge's log:\n{}",
                output_text(&out),
                std::fs::read_to_string(station.accounts.dir.join("bridge.log"))
                    .unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(300));
        }
        station
    }

    fn instance(&self) -> &str {
        &self.daemon.instance
    }

    /// `hubo --remote ... ARGS` from the operator's namespace, as `operator` with `password`.
    fn hubo_as(&self, password: Option<&str>, args: &[&str]) -> Output {
        let endpoint = self.link.endpoint();
        let mut all = vec!["--instance", self.instance(), "--remote", &endpoint];
        let file;
        if let Some(p) = password {
            file = self.accounts.file(p);
            all.extend(["--user", "operator", "--password-file", &file]);
        }
        all.extend_from_slice(args);
        Link::command(&self.link.operator_ns, &bin("hubo"), &all)
            .env_remove("HUBO_USER")
            .output()
            .expect("run hubo")
    }

    fn hubo(&self, args: &[&str]) -> Output {
        self.hubo_as(Some("password"), args)
    }
}

#[test]
fn a_remote_operator_reads_poses_and_stops_the_robot_and_strangers_are_refused() {
    let station = Station::start("rem");
    let reader = Reader::connect(station.instance()).unwrap();

    // The state, through the bridge, with the link's figures.
    let out = station.hubo(&["read", "--json"]);
    assert!(out.status.success(), "{}", output_text(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["seq"].as_u64().unwrap() > 0, "{v}");
    assert!(v["link"]["rtt_ms"].as_f64().unwrap() > 0.0, "{v}");
    assert_eq!(v["link"]["endpoint"], station.link.endpoint());

    // No credentials, or the wrong password: refused by the bridge, nothing reaches hubod.
    for password in [None, Some("wrong")] {
        let out = station.hubo_as(password, &["pose", "REP=-0.4"]);
        assert!(!out.status.success(), "{password:?}: {}", output_text(&out));
        assert!(
            output_text(&out).contains("could not reach hubo-bridge"),
            "{password:?}: {}",
            output_text(&out)
        );
    }
    let rep = slot_of("REP").unwrap();
    let f = reader.next(Duration::from_secs(1)).unwrap();
    assert!(
        f.joints[rep].goal.abs() < 1e-9,
        "a refused client moved REP"
    );

    // A pose streams until it is reached.
    let out = station.hubo(&["pose", "REP=-0.4", "--timeout", "30"]);
    assert!(out.status.success(), "{}", output_text(&out));
    let f = reader.next(Duration::from_secs(1)).unwrap();
    assert!(
        (f.joints[rep].position + 0.4).abs() <= 0.01,
        "REP at {}",
        f.joints[rep].position
    );

    // Bad input is refused with the reason, as locally.
    let out = station.hubo(&["pose", "REP=9"]);
    assert!(!out.status.success());
    assert!(
        output_text(&out).contains("outside its limits"),
        "{}",
        output_text(&out)
    );

    // Commands: e-stop through the bridge, then release.
    let out = station.hubo(&["cmd", "estop"]);
    assert!(out.status.success(), "{}", output_text(&out));
    let f = reader.next(Duration::from_secs(1)).unwrap();
    assert_ne!(
        f.daemon_flags & daemon_flags::ESTOP,
        0,
        "e-stop not engaged"
    );
    let out = station.hubo(&["cmd", "release"]);
    assert!(out.status.success(), "{}", output_text(&out));

    // The status table, from the remote state (REP is OpenHubo's name for REB).
    let out = station.hubo(&["cmd", "status", "REP"]);
    assert!(out.status.success(), "{}", output_text(&out));
    assert!(output_text(&out).contains("REB"), "{}", output_text(&out));
}

/// The remote stream's joint: (position, stale-held) from the newest state.
fn joint(reader: &Reader, slot: usize) -> (f64, bool) {
    let f = reader.next(Duration::from_secs(1)).expect("state");
    let j = &f.joints[slot];
    (j.position, j.flags & joint_flags::STALE_HOLD != 0)
}

/// Waits up to `limit` for `what` of the remote joint; returns how long it took.
fn until(
    reader: &Reader,
    slot: usize,
    limit: Duration,
    what: impl Fn(f64, bool) -> bool,
) -> Duration {
    let start = Instant::now();
    loop {
        let (p, held) = joint(reader, slot);
        if what(p, held) {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < limit,
            "not within {limit:?}: position {p}, held {held}"
        );
    }
}

#[test]
fn cutting_the_link_holds_the_remote_joints_and_the_stream_comes_back_after() {
    let station = Station::start("cut");
    let reader = Reader::connect(station.instance()).unwrap();
    let lep = slot_of("LEP").unwrap();
    let password = station.accounts.file("password");
    let endpoint = station.link.endpoint();
    let _stream = Running(
        Link::command(
            &station.link.operator_ns,
            &bin("hubo-test-peer"),
            &[
                "--instance",
                station.instance(),
                "remote-stream",
                "--endpoint",
                &endpoint,
                "--user",
                "operator",
                "--password-file",
                &password,
                "--joint",
                "LEP",
                "--center",
                "-0.5",
                "--amplitude",
                "0.2",
                "--freq",
                "0.5",
            ],
        )
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(station.accounts.dir.join("stream.log")).unwrap())
        .spawn()
        .expect("spawn the remote stream"),
    );
    // Streaming: LEP on the sine (-0.5 ± 0.2), not held.
    let log = station.accounts.dir.join("stream.log");
    let streaming = until(&reader, lep, Duration::from_secs(20), |p, held| {
        !held && (p + 0.5).abs() < 0.25
    });
    assert!(
        streaming < Duration::from_secs(20),
        "{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );

    // A second of streaming, then the cable is pulled.
    std::thread::sleep(Duration::from_secs(1));
    station.link.set_up(false);
    let held_after = until(&reader, lep, Duration::from_secs(10), |_, held| held);
    let (p0, _) = joint(&reader, lep);
    std::thread::sleep(Duration::from_secs(1));
    let (p1, held) = joint(&reader, lep);
    assert!(
        held && (p1 - p0).abs() < 1e-9,
        "LEP moved while held: {p0} -> {p1}"
    );
    // Longer than the lease: both ends close the session.
    std::thread::sleep(Duration::from_millis(hubo_remote::LEASE_MS + 1000));

    station.link.set_up(true);
    let back_after = until(&reader, lep, Duration::from_secs(30), |p, held| {
        !held && (p - p1).abs() > 0.01
    });
    eprintln!(
        "link cut: LEP held after {:.2} s; link back: streaming again after {:.2} s",
        held_after.as_secs_f64(),
        back_after.as_secs_f64()
    );
    let f = reader.next(Duration::from_secs(1)).unwrap();
    assert_eq!(
        f.daemon_flags & daemon_flags::ESTOP,
        0,
        "a dropped link is not an e-stop"
    );
    // The bridge's status (refreshed five times a second): the stream's client, heard again,
    // with the references the cut lost.
    std::thread::sleep(Duration::from_millis(500));
    let out = station.hubo(&["read", "--json"]);
    assert!(out.status.success(), "{}", output_text(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let clients = v["bridge"]["clients"].as_array().unwrap();
    assert_eq!(clients.len(), 1, "{v}");
    let c = &clients[0];
    eprintln!("the bridge's view of the stream: {c}");
    assert!(c["refs"].as_u64().unwrap() > 100, "{c}");
    assert!(c["refs_missed"].as_u64().unwrap() > 0, "{c}");
    assert!(c["silent_s"].as_f64().unwrap() < 0.5, "{c}");
}

#[test]
fn state_latency_through_the_bridge_beside_local_iceoryx2_in_one_run() {
    let station = Station::start("lat");
    let out = station.hubo(&[
        "bench",
        "remote",
        "--samples",
        "300",
        "--pings",
        "20",
        "--json",
    ]);
    assert!(out.status.success(), "{}", output_text(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{v:#}");
    let paths = v["paths"].as_array().unwrap();
    assert_eq!(paths.len(), 2);
    for p in paths {
        assert!(p["received"].as_u64().unwrap() > 0, "{p}");
        let l = &p["latency_us"];
        assert!(l["p50"].as_f64().unwrap() > 0.0, "{p}");
        assert!(
            l["max"].as_f64().unwrap() >= l["p50"].as_f64().unwrap(),
            "{p}"
        );
    }
    assert_eq!(v["ping_rtt_us"]["n"], 20);
    assert_eq!(v["bridge"]["hubod"], "running");
}
