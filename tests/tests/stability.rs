//! The stability process against hubod on the simulator (issue 5): live results that follow the
//! pose, SIGKILL and restart without disturbing the daemon, and the gravity wrench from the IMU.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use hubo_ipc::wire::{StabilityFrame, stability_method as m};
use hubo_ipc::{Endpoint, Instance};
use hubo_stability::robot::{RobotStance, StanceSettings};
use hubo_tests::{Daemon, unique_instance};

/// hubo-stability on `inst`, killed when dropped.
struct Stability(Child);

fn log_path(inst: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("{inst}-stability.log"))
}

impl Stability {
    /// Started at nice 10 instead of its default SCHED_IDLE: these tests share 2 cores with others,
    /// and an idle-class process can get no CPU for seconds then. (The default is checked by
    /// `by_default_it_runs_in_the_idle_scheduling_class`.)
    fn start(inst: &str, extra: &[&str]) -> Self {
        Self::start_with(inst, &[&["--priority", "nice:10"], extra].concat())
    }

    fn start_with(inst: &str, args: &[&str]) -> Self {
        let log = log_path(inst);
        let child = Command::new(hubo_tests::bin("hubo-stability"))
            .args(["--instance", inst])
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .expect("spawn hubo-stability");
        Self(child)
    }

    fn kill9(&mut self) {
        // SAFETY: signalling our own child.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGKILL);
        }
        let _ = self.0.wait();
    }
}

impl Drop for Stability {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The newest result, waiting up to 10 s for the process to publish one of a state after `after`.
fn result_after(inst: &str, after: u64) -> StabilityFrame {
    let endpoint = Endpoint::new(&Instance::new(inst).unwrap(), "test-stability").unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Ok(reader) = endpoint.stability_reader()
            && let Ok(Some(f)) = reader.wait(Duration::from_millis(500))
            && f.state_seq > after
        {
            return f;
        }
        assert!(
            Instant::now() < deadline,
            "no stability result after state {after} within 10 s; hubo-stability:\n{}",
            std::fs::read_to_string(log_path(inst)).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_stability_process_follows_the_pose_live() {
    let inst = unique_instance("stab");
    let (_d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim"]);
    let _s = Stability::start(&inst, &[]);
    let seq = reader.next(Duration::from_secs(2)).unwrap().header.seq;
    let standing = result_after(&inst, seq + 100); // settled for a second
    let e = &standing.methods[m::EXACT];
    assert!(
        e.ran == 1 && e.stable == 1 && e.scale < 1.0,
        "standing: {standing:?}"
    );
    assert_eq!(standing.contacts, 8, "standing: both soles' corners");
    assert!(
        standing.zmp_available == 1 && standing.zmp[0].abs() < 0.02,
        "standing ZMP {:?}",
        standing.zmp
    );
    // A lean: both arms forward moves the COM, so the ZMP, forward; a forward push is then
    // resisted less.
    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "RSP=-0.5",
            "LSP=-0.5",
            "--wait",
            "--tolerance",
            "0.02",
            "--timeout",
            "10",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seq = reader.next(Duration::from_secs(2)).unwrap().header.seq;
    let lean = result_after(&inst, seq + 100);
    assert!(
        lean.methods[m::EXACT].stable == 1,
        "the lean is still stable: {lean:?}"
    );
    assert!(
        lean.zmp[0] > standing.zmp[0] + 0.015,
        "ZMP x {} → {}",
        standing.zmp[0],
        lean.zmp[0]
    );
    assert!(
        lean.methods[m::EXACT].margin < standing.methods[m::EXACT].margin - 5.0,
        "forward push margin {} → {} N",
        standing.methods[m::EXACT].margin,
        lean.methods[m::EXACT].margin
    );
    assert!(
        lean.methods[m::ZMP].margin < standing.methods[m::ZMP].margin - 0.015,
        "ZMP margin {} → {} m",
        standing.methods[m::ZMP].margin,
        lean.methods[m::ZMP].margin
    );
    // `hubo stability` shows it, as a table and as JSON.
    let out = hubo_tests::hubo(&inst, &["stability", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["methods"]["exact"]["stable"], true, "{v}");
    let out = hubo_tests::hubo(&inst, &["stability"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("exact") && text.contains("STABLE") && text.contains("zmp"),
        "{text}"
    );
}

#[test]
fn killing_the_stability_process_does_not_disturb_the_daemon_and_a_restart_resumes() {
    let inst = unique_instance("stabkill");
    let (mut d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim"]);
    let frame = || {
        reader
            .next(Duration::from_secs(2))
            .expect("hubod publishes")
    };
    std::thread::sleep(Duration::from_secs(1)); // past the start-up
    // Overruns of the daemon alone, over 3 s: the baseline of this machine.
    let a = frame();
    std::thread::sleep(Duration::from_secs(3));
    let b = frame();
    let mut s = Stability::start(&inst, &[]);
    let first = result_after(&inst, b.header.seq);
    std::thread::sleep(Duration::from_secs(1));
    s.kill9();
    std::thread::sleep(Duration::from_secs(2));
    let c = frame();
    assert!(d.alive(), "hubod died:\n{}", d.log());
    // Per second, against the same daemon alone just before (this machine's own overruns).
    let secs = |x: &hubo_ipc::wire::StateFrame, y: &hubo_ipc::wire::StateFrame| {
        (y.header.stamp_ns - x.header.stamp_ns) as f64 * 1e-9
    };
    let (alone_rate, with_rate) = (
        (b.timing.overruns - a.timing.overruns) as f64 / secs(&a, &b),
        (c.timing.overruns - b.timing.overruns) as f64 / secs(&b, &c),
    );
    let (alone_hz, with_hz) = (
        (b.header.seq - a.header.seq) as f64 / secs(&a, &b),
        (c.header.seq - b.header.seq) as f64 / secs(&b, &c),
    );
    eprintln!(
        "hubod alone: {alone_hz:.1} Hz, {alone_rate:.2} overruns/s; with hubo-stability running and SIGKILLed: {with_hz:.1} Hz, {with_rate:.2} overruns/s"
    );
    assert!(
        with_rate <= 2.0 * alone_rate + 1.0,
        "hubod overran {with_rate:.2}/s with the stability process (and its SIGKILL), {alone_rate:.2}/s alone"
    );
    assert!(
        with_hz >= 0.9 * alone_hz,
        "the loop slowed: {with_hz:.1} Hz, {alone_hz:.1} Hz alone"
    );
    // Restarted, it publishes again, on fresh states, counting from 1.
    let _s2 = Stability::start(&inst, &[]);
    let again = result_after(&inst, c.header.seq);
    assert!(
        again.header.seq < first.header.seq + 1000 && again.methods[m::EXACT].ran == 1,
        "{again:?}"
    );
}

#[test]
fn the_gravity_wrench_from_the_imu_equals_the_one_from_the_model_com_when_standing() {
    let inst = unique_instance("stabimu");
    let (_d, reader) = Daemon::start_with_reader(
        &inst,
        &["--backend", "sim", "--clock", "lockstep", "--duration", "3"],
    );
    let mut last = None;
    while let Some(f) = reader.next(Duration::from_secs(5)) {
        if f.robot_time_ns > 2_000_000_000 {
            last = Some(f);
            break;
        }
    }
    let f = last.expect("a settled state");
    let robot = RobotStance::new(hubo_model::Robot::drchubo()).unwrap();
    let imu = robot.evaluate(
        &f,
        &StanceSettings {
            gravity: "imu".into(),
            ..StanceSettings::default()
        },
    );
    let base = robot.evaluate(
        &f,
        &StanceSettings {
            gravity: "base".into(),
            ..StanceSettings::default()
        },
    );
    assert!(imu.gravity_known && base.gravity_known);
    let weight = robot.mass() * hubo_stability::G;
    let (df, dm) = (
        (imu.required - base.required).fixed_rows::<3>(0).norm(),
        (imu.required - base.required).fixed_rows::<3>(3).norm(),
    );
    eprintln!("IMU vs model: force differs by {df:.3} N of {weight:.1} N, moment by {dm:.4} N·m");
    assert!(
        df < 0.01 * weight,
        "force: IMU {:?} vs model {:?}",
        imu.required,
        base.required
    );
    assert!(
        dm < 0.01 * weight * 0.1,
        "moment: IMU {:?} vs model {:?}",
        imu.required,
        base.required
    );
    // And the stance agrees: both soles, exact says stable.
    assert_eq!(imu.stance.contacts.len(), 8);
}

#[test]
fn on_the_ladder_palms_and_a_closed_thumb_are_contacts_each_with_its_own_limit() {
    let inst = unique_instance("stabladder");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../sim-backend/scenes/ladder-on-rung.toml"
    );
    let (_d, reader) = Daemon::start_with_reader(&inst, &["--backend", "sim", "--scene", scene]);
    // Close the thumbs on the rung (the fingers' phalanges report through the palm pads).
    let _ = hubo_tests::hubo(
        &inst,
        &["pose", "RF2=1.2", "LF2=1.2", "--wait", "--timeout", "3"],
    );
    std::thread::sleep(Duration::from_millis(500));
    let f = reader.next(Duration::from_secs(2)).unwrap();
    let robot = RobotStance::new(hubo_model::Robot::drchubo()).unwrap();
    let cfg = StanceSettings::default();
    let e = robot.evaluate(&f, &cfg);
    let names: Vec<&str> = e.stance.bodies.iter().map(|b| b.name.as_str()).collect();
    for body in ["r_foot", "l_foot", "r_palm", "l_palm"] {
        assert!(names.contains(&body), "{body} not in contact: {names:?}");
    }
    let fingers: Vec<&hubo_stability::Body> = e
        .stance
        .bodies
        .iter()
        .filter(|b| b.group == hubo_stability::Group::Fingers)
        .collect();
    assert!(!fingers.is_empty(), "no phalanx in contact: {names:?}");
    // Eq. 6.7: 1.5 N·m over 0.05 m.
    assert!(
        fingers
            .iter()
            .all(|b| (b.force_limit - 30.0).abs() < 1e-9 && b.name.contains("thumb")),
        "{fingers:?}"
    );
    let s =
        hubo_stability::Exact::new().check(&e.stance, &e.required, hubo_stability::Caps::PerBody);
    assert!(s.stable, "the ladder start pose holds: {s:?}");
}

#[test]
fn by_default_it_runs_in_the_idle_scheduling_class() {
    let inst = unique_instance("stabidle");
    let _d = Daemon::start(&inst, &[]);
    let s = Stability::start_with(&inst, &[]);
    let pid = s.0.id() as libc::pid_t;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        // SAFETY: a query about our own child's scheduling policy.
        let policy = unsafe { libc::sched_getscheduler(pid) };
        if policy == libc::SCHED_IDLE {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "hubo-stability's policy is {policy}, not SCHED_IDLE ({}):\n{}",
            libc::SCHED_IDLE,
            std::fs::read_to_string(log_path(&inst)).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
