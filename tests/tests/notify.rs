//! systemd's notify protocol (issue 7), with this test as the listener on a Unix datagram socket
//! given as NOTIFY_SOCKET: READY=1 once state is published, WATCHDOG=1 at least twice per
//! WATCHDOG_USEC, pings stop within one interval when the loop stalls (the test-only switch
//! HUBOD_TEST_STALL_AFTER_CYCLES), STOPPING=1 on SIGTERM.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hubo_tests::{Reader, unique_instance};

const WATCHDOG: Duration = Duration::from_millis(400);

/// hubod under a fake systemd: the messages it sends, with when they came.
/// What the listener heard, with when.
type Heard = Arc<Mutex<Vec<(Instant, String)>>>;

fn start(inst: &str, stall_after: Option<u64>) -> (std::process::Child, Heard) {
    let path = std::env::temp_dir().join(format!("{inst}.notify"));
    let _ = std::fs::remove_file(&path);
    let sock = UnixDatagram::bind(&path).unwrap();
    let messages = Arc::new(Mutex::new(Vec::new()));
    let m = messages.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while let Ok(n) = sock.recv(&mut buf) {
            m.lock().unwrap().push((
                Instant::now(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
    });
    let mut cmd = Command::new(hubo_tests::bin("hubod"));
    cmd.args(["--instance", inst])
        .env("NOTIFY_SOCKET", &path)
        .env("WATCHDOG_USEC", WATCHDOG.as_micros().to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if let Some(n) = stall_after {
        cmd.env("HUBOD_TEST_STALL_AFTER_CYCLES", n.to_string());
    }
    (cmd.spawn().unwrap(), messages)
}

fn wait_for(messages: &Mutex<Vec<(Instant, String)>>, what: &str) -> Instant {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some((t, _)) = messages
            .lock()
            .unwrap()
            .iter()
            .find(|(_, m)| m.lines().any(|l| l == what))
        {
            return *t;
        }
        assert!(
            Instant::now() < deadline,
            "no {what} within 20 s: {:?}",
            messages.lock().unwrap()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn ready_after_the_first_state_watchdog_while_it_runs_stopping_on_sigterm() {
    let inst = unique_instance("notify");
    let (mut child, messages) = start(&inst, None);
    let ready = wait_for(&messages, "READY=1");
    // The state exists when READY comes.
    let reader = Reader::connect(&inst).expect("hubod's channels exist at READY=1");
    assert!(reader.next(Duration::from_millis(500)).is_some());
    // Pings: at least twice per watchdog interval, over 2 s.
    std::thread::sleep(Duration::from_secs(2));
    let pings: Vec<Instant> = messages
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, m)| m.trim() == "WATCHDOG=1" && *t > ready)
        .map(|(t, _)| *t)
        .collect();
    assert!(
        pings.len() as f64 >= 2.0 * 2.0 / WATCHDOG.as_secs_f64(),
        "{} pings in 2 s",
        pings.len()
    );
    assert!(
        pings
            .windows(2)
            .all(|w| w[1] - w[0] < WATCHDOG / 2 + Duration::from_millis(100)),
        "a gap between pings"
    );
    // SIGTERM: STOPPING=1.
    // SAFETY: signalling our own child.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    wait_for(&messages, "STOPPING=1");
    assert!(child.wait().unwrap().success());
}

#[test]
fn a_stalled_loop_stops_the_watchdog_pings_within_one_interval() {
    let inst = unique_instance("stall");
    let (mut child, messages) = start(&inst, Some(150));
    wait_for(&messages, "READY=1");
    // The loop stalls at cycle 150: state stops coming.
    let reader = Reader::connect(&inst).unwrap();
    let mut last_frame = Instant::now();
    let mut last_seq = 0;
    while last_frame.elapsed() < Duration::from_millis(500) {
        if let Some(f) = reader.next(Duration::from_millis(50))
            && f.header.seq != last_seq
        {
            last_seq = f.header.seq;
            last_frame = Instant::now();
        }
    }
    assert!(
        (140..=160).contains(&last_seq),
        "stalled at cycle {last_seq}"
    );
    std::thread::sleep(Duration::from_secs(1));
    let last_ping = messages
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, m)| m.trim() == "WATCHDOG=1")
        .map(|(t, _)| *t)
        .max()
        .expect("pings before the stall");
    assert!(
        last_ping < last_frame + WATCHDOG,
        "a ping {:?} after the loop stalled",
        last_ping - last_frame
    );
    let _ = child.kill();
    let _ = child.wait();
}
