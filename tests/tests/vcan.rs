//! CAN tests on the kernel's real vcan (issue 4). Run through `tests/vcan/run.sh`, which brings
//! up vcan0 and vcan1 natively or in a QEMU guest and sets HUBO_VCAN=1; `scripts/test.sh` does
//! that. Outside it these tests fail, on purpose: a CAN test that quietly passes without a bus
//! would prove nothing.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::process::Command;
use std::time::Duration;

use hubo_drivers::can::bus::{CanBus, Received};
use hubo_drivers::can::codec::{BoardFrame, JointStatus, NullKind, PcFrame};
use hubo_drivers::can::{CanFrame, CanTable};

fn vcan() {
    assert_eq!(
        std::env::var("HUBO_VCAN").as_deref(),
        Ok("1"),
        "run the CAN tests with tests/vcan/run.sh (it provides vcan0/vcan1)"
    );
}

/// One of each frame the PC sends, for the DRC-Hubo's boards.
fn pc_frames() -> Vec<PcFrame> {
    vec![
        PcFrame::RefJmc {
            board: 0x03,
            counts: [123_456, -7],
        },
        PcFrame::RefDrcNeck {
            board: 0x22,
            raw: [0, 2048, 4095],
        },
        PcFrame::RefDrcWristFingers {
            board: 0x24,
            wrist_counts: -4074,
            finger_current: [10, -3],
        },
        PcFrame::GetEncoder {
            board: 0x08,
            choice: 0,
        },
        PcFrame::GetStatus { board: 0x09 },
        PcFrame::GetCurrent { board: 0x0A },
        PcFrame::Home {
            board: 0x00,
            channel: 1,
        },
        PcFrame::CtrlOn { board: 0x01 },
        PcFrame::CtrlOff { board: 0x01 },
        PcFrame::Fet {
            board: 0x02,
            on: true,
        },
        PcFrame::NullSensor {
            sensor: 1,
            kind: NullKind::Ft,
        },
        PcFrame::RequestFt { sensor: 6 },
        PcFrame::RequestImu { sensor: 3 },
        PcFrame::ReadPower,
    ]
}

fn homed_first_channel() -> [JointStatus; 5] {
    let mut flags = [JointStatus::default(); 5];
    flags[0] = JointStatus {
        home_flag: 6,
        ctrl_on: true,
        driver_on: true,
        ..JointStatus::default()
    };
    flags
}

#[test]
fn every_frame_kind_crosses_the_kernel_bus_intact() {
    vcan();
    let table = CanTable::drchubo();
    let (pc, board) = (
        CanBus::open("vcan0").unwrap(),
        CanBus::open("vcan0").unwrap(),
    );
    for f in pc_frames() {
        pc.send(&f.encode().unwrap()).unwrap();
        let Some(Received::Frame(got)) = board.recv(Duration::from_secs(2)).unwrap() else {
            panic!("{f:?} did not arrive")
        };
        assert_eq!(PcFrame::decode(&got, |b| table.board_kind(b)), Ok(f));
    }
    let replies = [
        BoardFrame::EncoderJmc {
            board: 0x03,
            channels: 2,
            counts: [99, -99],
        },
        BoardFrame::Status {
            board: 0x01,
            channels: 1,
            flags: homed_first_channel(),
        },
        BoardFrame::Ft {
            sensor: 1,
            mx: 150,
            my: -20,
            fz: 2400,
        },
        BoardFrame::Imu {
            sensor: 3,
            ax: 1,
            ay: -1,
            wx: 30,
            wy: -30,
        },
        BoardFrame::Power {
            volts: 4810,
            amps: 512,
            watts: 2463,
        },
    ];
    for r in replies {
        board.send(&r.encode()).unwrap();
        let Some(Received::Frame(got)) = pc.recv(Duration::from_secs(2)).unwrap() else {
            panic!("{r:?} did not arrive")
        };
        assert_eq!(
            BoardFrame::decode(&got, |b| table.board_kind(b), |s| table.sensor_exists(s)),
            Ok(r)
        );
    }
    // Nothing else is on the bus.
    assert_eq!(pc.recv(Duration::from_millis(50)).unwrap(), None);
}

/// can-utils' candump on `bus`, writing `-L` log lines to a file (a pipe nobody reads would
/// fill and make it drop frames).
struct Candump {
    child: std::process::Child,
    file: std::path::PathBuf,
}

impl Candump {
    fn start(bus: &str) -> Self {
        let file = std::env::temp_dir().join(format!(
            "candump-{bus}-{}-{}.log",
            std::process::id(),
            hubo_tests::unique_instance("d")
        ));
        let out = std::fs::File::create(&file).unwrap();
        let child = Command::new("candump")
            .args(["-L", bus])
            .stdout(out)
            .spawn()
            .expect("candump (apt-get install can-utils)");
        std::thread::sleep(Duration::from_millis(300)); // let it bind
        Self { child, file }
    }

    /// Stops it with SIGTERM (so that it flushes) and returns the lines.
    fn stop(mut self) -> Vec<String> {
        // SAFETY: signalling our own child process by its pid.
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGTERM);
        }
        let _ = self.child.wait();
        let text = std::fs::read_to_string(&self.file).unwrap_or_default();
        let _ = std::fs::remove_file(&self.file);
        text.lines().map(str::to_owned).collect()
    }
}

impl Drop for Candump {
    /// A test that fails before `stop` must not leave candump running on the bus.
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.file);
    }
}

/// Parses one line of `candump -L` ("(1700000000.123456) vcan1 013#E80300010080").
fn parse_candump(line: &str) -> Option<(String, CanFrame)> {
    let mut parts = line.split_whitespace().skip(1);
    let iface = parts.next()?.to_owned();
    let (id, data) = parts.next()?.split_once('#')?;
    let id = u16::from_str_radix(id, 16).ok()?;
    let bytes: Vec<u8> = (0..data.len() / 2)
        .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16))
        .collect::<Result<_, _>>()
        .ok()?;
    Some((iface, CanFrame::new(id, &bytes)))
}

#[test]
fn a_candump_capture_shows_exactly_the_frames_sent() {
    vcan();
    // can-utils' candump, an independent reader of the same kernel bus.
    let dump = Candump::start("vcan1");
    let bus = CanBus::open("vcan1").unwrap();
    let sent: Vec<CanFrame> = pc_frames().iter().map(|f| f.encode().unwrap()).collect();
    for f in &sent {
        bus.send(f).unwrap();
    }
    std::thread::sleep(Duration::from_millis(300));
    let lines = dump.stop();
    let captured: Vec<CanFrame> = lines
        .iter()
        .filter_map(|l| parse_candump(l))
        .map(|(iface, f)| {
            assert_eq!(iface, "vcan1");
            f
        })
        .collect();
    assert_eq!(captured, sent, "candump saw:\n{}", lines.join("\n"));
}

/// hubo-vboards on vcan0/vcan1, killed when dropped.
struct Boards(std::process::Child);

impl Boards {
    fn start(extra: &[&str]) -> Self {
        let child = Command::new(hubo_tests::bin("hubo-vboards"))
            .args(["--bus", "vcan0,vcan1"])
            .args(extra)
            .spawn()
            .expect("hubo-vboards");
        std::thread::sleep(Duration::from_millis(300));
        Self(child)
    }
}

impl Drop for Boards {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn hubod_drives_the_virtual_boards_and_each_fault_marks_only_its_joints() {
    vcan();
    use hubo_ipc::wire::joint_flags;
    // Faults on command: lines appended to the control file.
    let control = std::env::temp_dir().join(format!("vboards-control-{}.txt", std::process::id()));
    std::fs::write(&control, "").unwrap();
    let command = |line: &str| {
        use std::io::Write;
        writeln!(
            std::fs::OpenOptions::new()
                .append(true)
                .open(&control)
                .unwrap(),
            "{line}"
        )
        .unwrap();
    };
    let _boards = Boards::start(&["--control", control.to_str().unwrap()]);
    let inst = hubo_tests::unique_instance("can");
    let (d, reader, config) = can_daemon(&inst);

    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "REB=-0.5",
            "LSP=0.3",
            "--wait",
            "--tolerance",
            "0.01",
            "--timeout",
            "8",
        ],
    );
    assert!(
        out.status.success(),
        "{}\nhubod:\n{}",
        String::from_utf8_lossy(&out.stderr),
        d.log()
    );
    let (reb, rsy, lsp) = (
        hubo_ipc::slot_of("REB").unwrap(),
        hubo_ipc::slot_of("RSY").unwrap(),
        hubo_ipc::slot_of("LSP").unwrap(),
    );
    // hubo read shows the positions decoded from the boards' encoder frames.
    let out = hubo_tests::hubo(&inst, &["read", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "can", "{v}");
    let f = reader.next(Duration::from_secs(2)).unwrap();
    assert!(
        (f.joints[reb].position + 0.5).abs() < 0.01 && (f.joints[lsp].position - 0.3).abs() < 0.01,
        "REB {} LSP {}",
        f.joints[reb].position,
        f.joints[lsp].position
    );
    assert!(
        f.joints.iter().all(|j| j.flags & joint_flags::FAULT == 0),
        "a fault before any was injected"
    );

    // The loop's own rate without faults, the baseline for "keeps its period" below.
    let rate = |a: &hubo_ipc::wire::StateFrame, b: &hubo_ipc::wire::StateFrame| {
        (b.header.seq - a.header.seq) as f64
            / ((b.header.stamp_ns - a.header.stamp_ns) as f64 * 1e-9)
    };
    let base_start = reader.next(Duration::from_secs(2)).unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let faults_start = reader.next(Duration::from_secs(2)).unwrap();
    let baseline = rate(&base_start, &faults_start);
    let wait_for = |what: &str, cond: &dyn Fn(&hubo_ipc::wire::StateFrame) -> bool| {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let f = reader.next(Duration::from_secs(2)).expect("state");
            if cond(&f) {
                return f;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{what} did not happen within 30 s; hubod:\n{}",
                d.log()
            );
        }
    };
    // Each fault shows up on exactly its board's joints, and clears on recovery.
    let only = |f: &hubo_ipc::wire::StateFrame, slots: &[usize]| {
        f.joints
            .iter()
            .enumerate()
            .all(|(s, j)| (j.flags & joint_flags::FAULT != 0) == slots.contains(&s))
    };
    let (rap, rar) = (
        hubo_ipc::slot_of("RAP").unwrap(),
        hubo_ipc::slot_of("RAR").unwrap(),
    );
    for (on, off, slots, what) in [
        (
            "silent JMC9",
            "answer JMC9",
            vec![rsy, reb],
            "a silent JMC9 (RSY, REB)",
        ),
        // Late by more than fault_after_cycles cycles (the protocol has no sequence numbers: once
        // late replies arrive every cycle, they cannot be told from timely ones).
        (
            "late JMC9 3000",
            "late JMC9 0",
            vec![rsy, reb],
            "JMC9 answering 3 s late",
        ),
        (
            "garbage JMC3",
            "clean JMC3",
            vec![rap, rar],
            "JMC3 (RAP, RAR) answering with wrong-length frames",
        ),
    ] {
        let before = reader.next(Duration::from_secs(2)).unwrap();
        let errors_before = before.bus.decode_errors;
        command(on);
        let f = wait_for(what, &|f| {
            slots
                .iter()
                .all(|s| f.joints[*s].flags & joint_flags::FAULT != 0)
        });
        // Within the set number of cycles (10), plus a few for the emulator's 20 ms control-file poll.
        let cycles = f.header.seq - before.header.seq;
        assert!(
            cycles <= 10 + 5,
            "{what}: faulted only after {cycles} cycles"
        );
        assert!(
            only(&f, &slots),
            "{what}: faults on other joints too: {:?}",
            f.joints
                .iter()
                .enumerate()
                .filter(|(_, j)| j.flags & joint_flags::FAULT != 0)
                .map(|(s, _)| hubo_ipc::JOINT_NAMES[s])
                .collect::<Vec<_>>()
        );
        if on.starts_with("garbage") {
            assert!(
                f.bus.decode_errors > errors_before,
                "wrong-length replies were not counted"
            );
        }
        command(off);
        let f = wait_for(&format!("recovery from {what}"), &|f| only(f, &[]));
        eprintln!(
            "{what}: loop at {:.2} Hz, {} overruns",
            rate(&before, &f),
            f.timing.overruns - before.timing.overruns
        );
    }
    // A bus that goes away: every joint on it is faulted, the failure counted; the driver reopens
    // it when it is back.
    let bus0: Vec<usize> = {
        let t = CanTable::drchubo();
        t.joints
            .iter()
            .filter(|j| j.active && t.boards[j.board].bus == 0)
            .map(|j| j.slot)
            .collect()
    };
    let ip = |args: &[&str]| {
        assert!(
            Command::new("ip").args(args).status().unwrap().success(),
            "ip {args:?}"
        )
    };
    let before = reader.next(Duration::from_secs(2)).unwrap();
    ip(&["link", "set", "vcan0", "down"]);
    let f = wait_for("bus 0 down", &|f| {
        bus0.iter()
            .all(|s| f.joints[*s].flags & joint_flags::FAULT != 0)
    });
    assert!(only(&f, &bus0), "faults beyond bus 0's joints");
    assert!(
        f.bus.bus_failures > 0 && f.bus.open & 1 == 0,
        "bus failure not shown: {:?}",
        f.bus
    );
    ip(&["link", "set", "vcan0", "up"]);
    let f = wait_for("bus 0 reopened", &|f| only(f, &[]) && f.bus.open == 3);
    assert!(f.bus.bus_failures > 0);
    eprintln!(
        "bus down: loop at {:.2} Hz, {} overruns",
        rate(&before, &f),
        f.timing.overruns - before.timing.overruns
    );

    // Error frames are counted; a bus-off silences bus 1's boards (their joints only are faulted)
    // until the controller restarts.
    let bus1: Vec<usize> = {
        let t = CanTable::drchubo();
        t.joints
            .iter()
            .filter(|j| j.active && t.boards[j.board].bus == 1)
            .map(|j| j.slot)
            .collect()
    };
    let before = reader.next(Duration::from_secs(2)).unwrap();
    for _ in 0..3 {
        command("error 0");
    }
    wait_for("3 error frames counted", &|f| {
        f.bus.error_frames >= before.bus.error_frames + 3
    });
    command("busoff 1 2000");
    let f = wait_for("bus 1 off", &|f| {
        f.bus.bus_off > before.bus.bus_off
            && bus1
                .iter()
                .all(|s| f.joints[*s].flags & joint_flags::FAULT != 0)
    });
    assert!(
        only(&f, &bus1),
        "bus-off of bus 1: faults beyond its joints"
    );
    assert_eq!(f.bus.bus_off, before.bus.bus_off + 1, "{:?}", f.bus);
    let f = wait_for("bus 1 restarted", &|f| only(f, &[]));
    eprintln!(
        "error frames, bus-off: loop at {:.2} Hz, {} overruns",
        rate(&before, &f),
        f.timing.overruns - before.timing.overruns
    );
    assert!(
        f.bus.error_frames >= before.bus.error_frames + 5,
        "error frames (3 + bus-off + restarted) not all counted: {:?}",
        f.bus
    );

    // Throughout the faults the loop kept its rate.
    let faults_end = reader.next(Duration::from_secs(2)).unwrap();
    let during = rate(&faults_start, &faults_end);
    eprintln!(
        "loop rate: {baseline:.2} Hz without faults, {during:.2} Hz during them (period {PERIOD_S} s)"
    );
    assert!(
        during >= 0.85 * baseline,
        "the loop slowed under faults: {during:.2} Hz vs {baseline:.2} Hz before"
    );

    // A stuck encoder: the board reports a big error once the reference moves away.
    command("stuck LSP");
    let out = hubo_tests::hubo(&inst, &["pose", "LSP=0.0"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f = wait_for("a stuck LSP encoder reported", &|f| {
        f.joints[lsp].flags & joint_flags::BOARD_ERROR != 0
    });
    assert!(only(&f, &[lsp]), "stuck LSP: faults elsewhere");
    command("unstuck LSP");
    wait_for("LSP moving again", &|f| {
        only(f, &[]) && (f.joints[lsp].position).abs() < 0.01
    });
    let _ = (
        std::fs::remove_file(&control),
        std::fs::remove_file(&config),
    );
}

/// The loop period of the CAN tests: 10 Hz, so that the emulated guest (10-50 times slower
/// than the host) answers within half a period, as the boards do at 100 Hz on the robot.
const PERIOD_S: f64 = 0.1;

/// hubod on the can backend with the virtual boards, generous timeouts for an emulated guest.
fn can_daemon(inst: &str) -> (hubo_tests::Daemon, hubo_tests::Reader, std::path::PathBuf) {
    can_daemon_with(inst, &[])
}

/// [`can_daemon`] with more of hubod's flags.
fn can_daemon_with(
    inst: &str,
    extra: &[&str],
) -> (hubo_tests::Daemon, hubo_tests::Reader, std::path::PathBuf) {
    can_daemon_config(inst, extra, "")
}

/// [`can_daemon_with`] with more of its config file (`config` is appended).
fn can_daemon_config(
    inst: &str,
    extra: &[&str],
    config_text: &str,
) -> (hubo_tests::Daemon, hubo_tests::Reader, std::path::PathBuf) {
    let config = std::env::temp_dir().join(format!("{inst}.toml"));
    // The guest can stall for a second when its host is busy: commands wait up to 10 s for the
    // loop, a board parameter reply at start up to 0.2 s (an emulated CPU; 20 ms by default).
    std::fs::write(&config, format!("period_s = {PERIOD_S}\ncommand_timeout_s = 10.0\n[can]\nreply_timeout_s = {}\nfault_after_cycles = 10\nboard_param_timeout_s = 0.2\n{config_text}", PERIOD_S / 2.0)).unwrap();
    let (d, r) = hubo_tests::Daemon::start_with_reader(
        inst,
        &[
            "--backend",
            "can",
            "--bus",
            "vcan0,vcan1",
            "--no-rt",
            "--config",
            config.to_str().unwrap(),
        ]
        .into_iter()
        .chain(extra.iter().copied())
        .collect::<Vec<_>>(),
    );
    (d, r, config)
}

#[test]
fn every_active_joint_of_each_robot_reaches_a_pose_on_its_virtual_boards() {
    vcan();
    for robot in ["drchubo", "huboplus"] {
        let table = hubo_model::JointTable::builtin(robot).unwrap();
        let _boards = Boards::start(&["--table", robot]);
        let inst = hubo_tests::unique_instance(&format!("pose-{robot}"));
        let (d, reader, config) = can_daemon_with(&inst, &["--table", robot]);
        // Every joint the robot has, 0.1 rad (fingers 0.3) into its range from the middle.
        let mut goal = Vec::new();
        for (slot, l) in table.slots().iter().enumerate() {
            let Some(l) = l else { continue };
            let step = if table.part(slot) == Some(hubo_model::JointPart::Finger) {
                0.3
            } else {
                0.1
            };
            let q = (0.5 * (l.lower + l.upper) + step).min(l.upper);
            goal.push((slot, q));
        }
        let args: Vec<String> = goal
            .iter()
            .map(|(s, q)| format!("{}={q:.3}", hubo_ipc::JOINT_NAMES[*s]))
            .collect();
        let mut cmd: Vec<&str> = vec!["pose"];
        cmd.extend(args.iter().map(String::as_str));
        cmd.extend(["--wait", "--timeout", "60"]);
        let out = hubo_tests::hubo(&inst, &cmd);
        assert!(
            out.status.success(),
            "{robot}: {}\n{}",
            hubo_tests::output_text(&out),
            d.log()
        );
        assert!(
            d.log().contains(&format!("{robot}, {} joints", goal.len())),
            "hubod did not run the {robot} table:\n{}",
            d.log()
        );
        // Measured on the boards' encoders, as the state channel shows them.
        let f = reader.next(Duration::from_secs(5)).expect("a state frame");
        for (slot, q) in &goal {
            let at = f.joints[*slot].position;
            // Fingers run in a current loop, not a position servo: they may creep a little
            // after reaching the pose (CI, a loaded guest: RF1 0.012 rad past it).
            let name = hubo_ipc::JOINT_NAMES[*slot];
            let finger = name.len() == 3 && (name.starts_with("RF") || name.starts_with("LF"));
            let tolerance = if finger { 0.02 } else { 0.011 };
            assert!(
                (at - q).abs() < tolerance,
                "{robot}: {} at {at:.4} rad, not {q:.3}",
                hubo_ipc::JOINT_NAMES[*slot]
            );
        }
        drop(d);
        let _ = std::fs::remove_file(config);
    }
}

#[test]
fn a_pose_puts_the_expected_reference_frames_on_the_bus() {
    vcan();
    let _boards = Boards::start(&[]);
    let inst = hubo_tests::unique_instance("capture");
    let (d, _reader, config) = can_daemon(&inst);
    let dump = Candump::start("vcan1");
    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "RSP=0.2",
            "RSR=-0.1",
            "--mode",
            "direct",
            "--wait",
            "--timeout",
            "8",
        ],
    );
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        d.log()
    );
    std::thread::sleep(Duration::from_millis(300));
    let lines = dump.stop();
    // Decoded here from the capture's bytes (not by the driver): JMC8 = RSP ch0, RSR ch1, ID 0x18,
    // 24-bit sign-magnitude counts, LSB first; DRC RSP 10:25 · 100 · 4000 / 2π, RSR 1:1 · 100 · 4000 / 2π.
    let sign_mag = |b: &[u8]| {
        let v = i64::from(b[0]) | i64::from(b[1]) << 8 | i64::from(b[2] & 0x7F) << 16;
        if b[2] & 0x80 != 0 { -v } else { v }
    };
    let refs: Vec<(i64, i64)> = lines
        .iter()
        .filter_map(|l| parse_candump(l))
        .filter(|(_, f)| f.id == 0x18)
        .map(|(_, f)| {
            assert_eq!(f.len, 6, "JMC8 reference frame length");
            (sign_mag(&f.data[0..3]), sign_mag(&f.data[3..6]))
        })
        .collect();
    assert!(
        refs.len() >= 5,
        "only {} reference frames for JMC8 in the capture",
        refs.len()
    );
    let (rsp, rsr) = *refs.last().unwrap();
    let per_rad = |drive: f64, driven: f64| driven / drive * 100.0 * 4000.0 / std::f64::consts::TAU;
    assert!(
        (rsp as f64 - 0.2 * per_rad(10.0, 25.0)).abs() <= 2.0,
        "RSP reference {rsp} counts"
    );
    assert!(
        (rsr as f64 + 0.1 * per_rad(1.0, 1.0)).abs() <= 2.0,
        "RSR reference {rsr} counts"
    );
    // The references moved there gradually (velocity-limited), never past the goal.
    assert!(
        refs.iter()
            .all(|(a, _)| *a >= 0 && (*a as f64) <= 0.2 * per_rad(10.0, 25.0) + 2.0)
    );
    let _ = std::fs::remove_file(config);
}

#[test]
fn a_flood_of_random_frames_neither_crashes_nor_stalls_the_driver_and_is_counted() {
    vcan();
    let _boards = Boards::start(&[]);
    let inst = hubo_tests::unique_instance("flood");
    let (mut d, reader, config) = can_daemon(&inst);
    let before = reader.next(Duration::from_secs(2)).unwrap();
    let started = std::time::Instant::now();
    // can-utils' cangen: random identifiers, lengths and data, back to back, on both buses.
    let gens: Vec<_> = ["vcan0", "vcan1"]
        .iter()
        .map(|bus| {
            Command::new("cangen")
                .args([
                    bus, "-g", "0", "-I", "r", "-L", "r", "-D", "r", "-n", "3000",
                ])
                .spawn()
                .expect("cangen (can-utils)")
        })
        .collect();
    for mut g in gens {
        assert!(g.wait().unwrap().success());
    }
    std::thread::sleep(Duration::from_millis(500));
    assert!(d.alive(), "hubod died under the flood:\n{}", d.log());
    let after = reader
        .next(Duration::from_secs(2))
        .expect("hubod still publishes");
    let due = started.elapsed().as_secs_f64() / PERIOD_S;
    let ran = (after.header.seq - before.header.seq) as f64;
    assert!(
        ran >= 0.5 * due,
        "the loop stalled: {ran} cycles in the time of {due:.0} (cycle {} → {})",
        before.header.seq,
        after.header.seq
    );
    assert!(
        after.bus.decode_errors > before.bus.decode_errors,
        "no decode errors counted for 6000 random frames: {:?}",
        after.bus
    );
    // And it still drives the joints.
    let out = hubo_tests::hubo(&inst, &["pose", "REB=-0.3", "--wait", "--timeout", "8"]);
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        d.log()
    );
    let _ = std::fs::remove_file(config);
}

#[test]
fn board_commands_put_the_right_frames_on_the_bus_and_ctrl_waits_for_homing() {
    vcan();
    let _boards = Boards::start(&["--unhomed"]);
    let inst = hubo_tests::unique_instance("cmds");
    let (d, _reader, config) = can_daemon(&inst);
    let cmd = |args: &[&str]| {
        let mut all = vec!["cmd", "--timeout", "20"];
        all.extend_from_slice(args);
        let out = hubo_tests::hubo(&inst, &all);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned()
                + &String::from_utf8_lossy(&out.stderr),
        )
    };
    // Hubo-ACH's rule: control on only for a homed joint; the reply says why.
    let (code, text) = cmd(&["ctrl", "RKN", "on"]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("RKN") && text.contains("not homed"), "{text}");
    // A joint name that does not exist never reaches hubod.
    let (code, text) = cmd(&["home", "RKX"]);
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("did you mean"), "{text}");

    let dump = Candump::start("vcan0");
    let (code, text) = cmd(&["home", "RKN"]);
    assert_eq!(code, Some(0), "{text}\n{}", d.log());
    let (code, text) = cmd(&["null-ft", "RFFT"]);
    assert_eq!(code, Some(0), "{text}");
    // After homing (1 s on the virtual board) ctrl on is taken.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let (code, text) = cmd(&["ctrl", "RKN", "on"]);
        if code == Some(0) {
            break;
        }
        assert!(text.contains("not homed"), "{text}");
        assert!(
            std::time::Instant::now() < deadline,
            "RKN never counted as homed:\n{}",
            d.log()
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    std::thread::sleep(Duration::from_millis(200));
    let frames: Vec<CanFrame> = dump
        .stop()
        .iter()
        .filter_map(|l| parse_candump(l))
        .map(|(_, f)| f)
        .filter(|f| f.id == 0x01)
        .collect();
    // JMC2 (RKN, channel 0): home = [board, 0x11, ((0+1) << 4) | 2, 0 × 5]; RFFT (sensor 1): null =
    // [0x30, 0x81, 0x00]; control on = [board, 0x0E].
    for (want, what) in [
        (&[0x02u8, 0x11, 0x12, 0, 0, 0, 0, 0][..], "home RKN"),
        (&[0x30, 0x81, 0x00][..], "null RFFT"),
        (&[0x02, 0x0E][..], "ctrl on JMC2"),
    ] {
        assert!(
            frames.iter().any(|f| f.bytes() == want),
            "no {what} frame {want:02x?} on can0; commands seen: {:02x?}",
            frames
                .iter()
                .map(|f| f.bytes().to_vec())
                .collect::<Vec<_>>()
        );
    }
    let _ = std::fs::remove_file(config);
}

#[test]
fn beep_alarm_gains_and_tilt_put_their_frames_on_the_bus_and_the_tilt_is_in_state() {
    vcan();
    use hubo_drivers::can::vboards::FOOT_TILT_OFFSET;
    let _boards = Boards::start(&[]);
    let inst = hubo_tests::unique_instance("beep");
    // Gains from the config are set at start: the capture begins before hubod.
    let dumps = [Candump::start("vcan0"), Candump::start("vcan1")];
    let (d, reader, config) =
        can_daemon_config(&inst, &[], "[can.gains.RAP]\nkp = 700\nki = 1\nkd = 20\n");
    let cmd = |args: &[&str]| {
        let mut all = vec!["cmd", "--timeout", "20"];
        all.extend_from_slice(args);
        let out = hubo_tests::hubo(&inst, &all);
        (out.status.code(), hubo_tests::output_text(&out))
    };
    // The foot tilt sensors, read every cycle: the boards' offset, in rad, in TILT_R / TILT_L.
    let f = reader.next(Duration::from_secs(5)).expect("a state frame");
    for (k, want) in FOOT_TILT_OFFSET.iter().enumerate() {
        assert_eq!(f.imu[k].available, 1, "tilt {k} not read");
        for a in 0..2 {
            assert!(
                (f.imu[k].accel[a] - want[a]).abs() < 2e-4,
                "tilt {k}: {:?}",
                f.imu[k]
            );
        }
    }
    for args in [
        &["beep", "LSP", "--seconds", "1.5"][..],
        &["alarm", "RKN", "3"],
        &["gains", "RKN", "--kp", "900", "--ki", "2", "--kd", "30"],
        &[
            "gains",
            "LSR",
            "--kp",
            "40",
            "--ki",
            "0",
            "--kd",
            "1",
            "--current",
        ],
        &["null-tilt", "TILT_L"],
    ] {
        let (code, text) = cmd(args);
        assert_eq!(code, Some(0), "{args:?}: {text}\n{}", d.log());
        assert!(text.contains("sent"), "{text}");
    }
    // Refused with the reason, and nothing sent: a board without gains, a gain out of range, a
    // beep too short, gains in e-stop.
    for (args, says) in [
        (
            &["gains", "RF1", "--kp", "1", "--ki", "1", "--kd", "1"][..],
            "no gains",
        ),
        (
            &["gains", "RKN", "--kp", "70000", "--ki", "0", "--kd", "0"],
            "gains kp = 70000",
        ),
        (&["beep", "LSP", "--seconds", "0"], "beep seconds = 0"),
        (&["null-tilt", "IMU"], "not a foot tilt sensor"),
    ] {
        let (code, text) = cmd(args);
        assert_ne!(code, Some(0), "{args:?} was taken: {text}");
        assert!(text.contains(says), "{args:?}: {text}");
    }
    let (code, _) = cmd(&["estop"]);
    assert_eq!(code, Some(0));
    let (code, text) = cmd(&["gains", "RKN", "--kp", "1", "--ki", "1", "--kd", "1"]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("e-stop"), "{text}");
    std::thread::sleep(Duration::from_millis(500));
    // The left foot's tilt nulled in state, the right one not.
    let f = reader.next(Duration::from_secs(5)).expect("a state frame");
    assert_eq!(
        f.imu[1].accel, [0.0; 3],
        "TILT_L after null-tilt: {:?}",
        f.imu[1]
    );
    assert!(f.imu[0].accel[0] != 0.0);
    let [can0, can1] = dumps.map(|d| {
        d.stop()
            .iter()
            .filter_map(|l| parse_candump(l))
            .map(|(_, f)| f)
            .filter(|f| f.id == 0x01)
            .map(|f| f.bytes().to_vec())
            .collect::<Vec<_>>()
    });
    // Decoded here by the protocol reference, not by the driver: beep [BNO, 0x83, tenths],
    // alarm [BNO, 0x82, sound 0-3], gains [BNO, 0x07 + channel (0x09 + channel: current),
    // kp, ki, kd as u16 LE], null tilt [sensor + 0x2F, 0x81, 0x04]. RKN = JMC2 channel 0 (can0),
    // LSP and LSR = JMC10 channels 0 and 1 (can1), LFFT = sensor 2.
    for (frames, want, what) in [
        (&can1, &[0x0Au8, 0x83, 15][..], "beep LSP 1.5 s"),
        (&can0, &[0x02, 0x82, 2], "alarm 3 on RKN"),
        (
            &can0,
            &[0x02, 0x07, 0x84, 0x03, 2, 0, 30, 0],
            "position gains RKN",
        ),
        (&can1, &[0x0A, 0x0A, 40, 0, 0, 0, 1, 0], "current gains LSR"),
        (&can0, &[0x31, 0x81, 0x04], "null TILT_L"),
        (
            &can0,
            &[0x03, 0x07, 0xBC, 0x02, 1, 0, 20, 0],
            "RAP's gains from the config",
        ),
    ] {
        assert!(
            frames.iter().any(|f| f == want),
            "no {what} frame {want:02x?}; commands seen: {frames:02x?}"
        );
    }
    // The refused ones sent nothing: one gains frame per accepted command.
    let gains = |frames: &[Vec<u8>]| {
        frames
            .iter()
            .filter(|f| f.len() == 8 && (0x07..=0x0A).contains(&f[1]))
            .count()
    };
    assert_eq!(
        gains(&can0) + gains(&can1),
        3,
        "the config's and two commands'"
    );
    let _ = std::fs::remove_file(config);
}

#[test]
fn a_compliant_arm_joint_yields_to_a_push_and_holds_without_a_jump_when_it_ends() {
    vcan();
    use hubo_ipc::wire::joint_flags::COMPLIANT;
    let control = std::env::temp_dir().join(format!("vboards-push-{}.txt", std::process::id()));
    std::fs::write(&control, "").unwrap();
    let push = |nm: f64| {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&control)
            .unwrap();
        writeln!(f, "push LSP {nm}").unwrap();
    };
    let _boards = Boards::start(&["--control", control.to_str().unwrap()]);
    let inst = hubo_tests::unique_instance("comply");
    let (d, reader, config) = can_daemon(&inst);
    let cmd = |args: &[&str]| {
        let mut all = vec!["cmd", "--timeout", "20"];
        all.extend_from_slice(args);
        let out = hubo_tests::hubo(&inst, &all);
        (out.status.code(), hubo_tests::output_text(&out))
    };
    let lsp = hubo_ipc::slot_of("LSP").unwrap();
    let wait_for = |what: &str, ok: &dyn Fn(&hubo_ipc::wire::JointState) -> bool| {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let f = reader.next(Duration::from_secs(5)).expect("a state frame");
            if ok(&f.joints[lsp]) {
                return f.joints[lsp];
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{what}: LSP {:?}\n{}",
                f.joints[lsp],
                d.log()
            );
        }
    };
    // Refused with the reason: a board that cannot, a joint without gains, bad gains.
    for (args, says) in [
        (&["comply", "RF1", "on"][..], "cannot comply"),
        (&["comply", "LHY", "on"], "no compliance gains"),
        (
            &[
                "comply",
                "LSP",
                "on",
                "--kp",
                "80",
                "--kd",
                "0",
                "--max-pwm",
                "150",
            ],
            "comply max_pwm = 150",
        ),
    ] {
        let (code, text) = cmd(args);
        assert_ne!(code, Some(0), "{args:?} was taken: {text}");
        assert!(text.contains(says), "{args:?}: {text}");
    }
    // Stiff: the push moves nothing.
    push(10.0);
    std::thread::sleep(Duration::from_secs(1));
    let stiff = wait_for("stiff", &|_| true).position;
    assert!(stiff.abs() < 0.005, "a stiff LSP yielded to {stiff}");
    let dump = Candump::start("vcan1");
    let (code, text) = cmd(&["comply", "LSP", "on"]);
    assert_eq!(code, Some(0), "{text}\n{}", d.log());
    wait_for("compliance on", &|j| j.flags & COMPLIANT != 0);
    // It yields to the push: the PD (80 %/rad) balances it near 0.06 rad on these boards.
    let yielded = wait_for("yielding", &|j| j.position > 0.04).position;
    // Compliance ends while the arm is pushed aside: where it is becomes the reference, and
    // it stays there when the push lets go (stiff again: no spring back to 0, no jump).
    let (code, text) = cmd(&["comply", "LSP", "off"]);
    assert_eq!(code, Some(0), "{text}");
    let off = wait_for("compliance off", &|j| j.flags & COMPLIANT == 0);
    push(0.0);
    std::thread::sleep(Duration::from_secs(2));
    let after = wait_for("holding", &|_| true);
    assert!(
        (after.position - off.position).abs() < 0.01 && after.position > 0.03,
        "it moved from {:.4} to {:.4} after compliance (pushed to {yielded:.4})",
        off.position,
        after.position
    );
    assert!((after.command - after.position).abs() < 0.01, "{after:?}");
    // An e-stop ends compliance: the joint holds stiffly where it was, pushed or not.
    let (code, text) = cmd(&["comply", "LSP", "on"]);
    assert_eq!(code, Some(0), "{text}");
    wait_for("compliance on again", &|j| j.flags & COMPLIANT != 0);
    push(10.0);
    let pushed = wait_for("yielding again", &|j| j.position > after.position + 0.03).position;
    assert_eq!(cmd(&["estop"]).0, Some(0));
    let stopped = wait_for("compliance ended by the e-stop", &|j| {
        j.flags & COMPLIANT == 0
    });
    std::thread::sleep(Duration::from_secs(2));
    let held = wait_for("held in e-stop", &|_| true);
    // Held where the e-stop found it, still pushed aside (not sprung back to the reference).
    // Not compared with `pushed`: on a loaded guest the emulated arm can overshoot its balance
    // point, so the yield first seen may be a peak (CI: 0.247, then 0.125 at the balance).
    assert!(
        (held.position - stopped.position).abs() < 0.01 && stopped.position > after.position + 0.03,
        "pushed to {pushed:.4} from {:.4}, e-stopped at {:.4}, then at {:.4}",
        after.position,
        stopped.position,
        held.position
    );
    push(0.0);
    // In e-stop compliance is never entered.
    let (code, text) = cmd(&["comply", "LSP", "on"]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("e-stop"), "{text}");
    // The frames: high-resolution PWM to JMC10 (LSP ch0, LSR ch1), decoded here: [0x0A, 0x0D,
    // 0x03, hi|dir, lo, hi|dir, lo], duty in 0.1 %, at most 8 %.
    let pwm: Vec<i32> = dump
        .stop()
        .iter()
        .filter_map(|l| parse_candump(l))
        .map(|(_, f)| f)
        .filter(|f| f.id == 0x01 && f.len == 7 && f.data[0] == 0x0A && f.data[1] == 0x0D)
        .map(|f| {
            assert_eq!(f.data[2], 0x03, "high-resolution mode");
            let m = (i32::from(f.data[3] & 0xF0) << 4) | i32::from(f.data[4]);
            if f.data[3] & 1 == 1 { -m } else { m }
        })
        .collect();
    assert!(pwm.len() >= 5, "{} PWM frames", pwm.len());
    assert!(pwm.iter().all(|d| d.abs() <= 80), "{pwm:?}");
    assert!(
        pwm.iter().any(|d| *d != 0),
        "the PD never answered the push"
    );
    let _ = std::fs::remove_file(config);
    let _ = std::fs::remove_file(control);
}

#[test]
fn board_parameters_are_read_at_start_shown_on_the_cli_and_limits_and_home_written() {
    vcan();
    let _boards = Boards::start(&["--firmware-limit", "LKN=-0.77:2.71"]);
    let dump = Candump::start("vcan0");
    let inst = hubo_tests::unique_instance("params");
    let (d, _reader, config) = can_daemon(&inst);
    std::thread::sleep(Duration::from_millis(500));
    let log = d.log();
    assert!(
        log.contains(
            "LKN: its board's firmware limits -0.770…2.710 rad are wider than hubod's 0.000…2.609"
        ),
        "{log}"
    );
    assert!(!log.contains("did not all come"), "{log}");

    // The values on the CLI: LKN's firmware limits as given to its board, marked wider.
    let board_json = |inst: &str, joint: &str| -> serde_json::Value {
        let out = hubo_tests::hubo(inst, &["board", "params", joint, "--json"]);
        assert!(out.status.success(), "{out:?}");
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let table = CanTable::drchubo();
    let lkn_slot = hubo_ipc::joint_slot("LKN").unwrap();
    let lkn = *table.joint(lkn_slot).unwrap();
    let v = board_json(&inst, "LKN");
    let j = &v["joints"][0];
    assert_eq!(
        (j["joint"].as_str(), j["read"].as_bool()),
        (Some("LKN"), Some(true)),
        "{v}"
    );
    let close = |x: &serde_json::Value, want: f64| (x.as_f64().unwrap() - want).abs() < 1e-3;
    assert!(
        close(&j["lower_rad"], -0.77) && close(&j["upper_rad"], 2.71),
        "{v}"
    );
    assert_eq!(j["wider_than_hubod"], true, "{v}");
    assert_eq!(
        j["params"]["encoder_resolution"], lkn.scale.encoder as i64,
        "{v}"
    );
    let all = hubo_tests::hubo(&inst, &["board", "params"]);
    let text = String::from_utf8_lossy(&all.stdout);
    assert!(all.status.success() && text.contains("WIDER"), "{all:?}");
    assert_eq!(
        text.lines().count(),
        1 + table.joints.iter().filter(|j| j.active).count(),
        "{text}"
    );

    // Writing: a dry run sends nothing, no confirmation on a pipe refuses, a limit the joint is
    // outside is refused by hubod, bad values are named; then limits and home go out.
    let set = [
        "board",
        "set-limits",
        "LKN",
        "--lower",
        "-0.5",
        "--upper",
        "2.6",
    ];
    let out = hubo_tests::hubo(&inst, &set);
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("dry run"),
        "{out:?}"
    );
    let out = hubo_tests::hubo(&inst, &[&set[..], &["--write"]].concat());
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not a terminal"),
        "{out:?}"
    );
    let refused = |args: &[&str], why: &str| {
        let out = hubo_tests::hubo(&inst, &[args, &["--write", "--yes"]].concat());
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            !out.status.success() && said.contains(why),
            "{args:?}: {said}"
        );
    };
    refused(
        &[
            "board",
            "set-limits",
            "LKN",
            "--lower",
            "0.5",
            "--upper",
            "2.6",
        ],
        "outside the limits",
    );
    refused(
        &[
            "board",
            "set-limits",
            "LKN",
            "--lower",
            "1",
            "--upper",
            "-1",
        ],
        "lower = 1: must be below upper = -1",
    );
    refused(
        &[
            "board",
            "set-limits",
            "LKN",
            "--lower",
            "-9",
            "--upper",
            "1",
        ],
        "lower = -9: must be within ±6.283",
    );
    refused(
        &[
            "board",
            "set-home",
            "LKN",
            "--offset",
            "0.1",
            "--search-limit",
            "300",
        ],
        "search limit = 300",
    );
    refused(
        &[
            "board",
            "set-home",
            "LKN",
            "--offset",
            "0.1",
            "--search-direction",
            "2",
        ],
        "search direction = 2",
    );
    refused(
        &[
            "board",
            "set-limits",
            "NKY",
            "--lower",
            "-1",
            "--upper",
            "1",
        ],
        "refused for NKY: its board keeps no firmware limits",
    );
    let out = hubo_tests::hubo(&inst, &[&set[..], &["--write", "--yes"]].concat());
    assert!(out.status.success(), "{out:?}");
    let home = ["board", "set-home", "LKN", "--offset", "0.25"];
    refused(&home, "under position control");
    let out = hubo_tests::hubo(&inst, &["cmd", "ctrl", "LKN", "off"]);
    assert!(out.status.success(), "{out:?}");
    // Its status (one board a cycle) shows ctrl off before hubod takes the home.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let out = hubo_tests::hubo(&inst, &[&home[..], &["--write", "--yes"]].concat());
        if out.status.success() {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline
                && String::from_utf8_lossy(&out.stdout).contains("under position control"),
            "{out:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // What hubod now says it sent, before any read-back.
    let j = board_json(&inst, "LKN")["joints"][0].clone();
    assert_eq!(j["written"], true);
    assert!(
        close(&j["lower_rad"], -0.5) && close(&j["upper_rad"], 2.6),
        "{j}"
    );
    assert!(close(&j["home_offset_rad"], 0.25), "{j}");
    drop(d);

    let frames: Vec<CanFrame> = dump
        .stop()
        .iter()
        .filter_map(|l| parse_candump(l))
        .map(|(_, f)| f)
        .collect();
    // The requests, decoded here: [BNO, 0x24, index]; JMC2 (RKN, channel 0): A-F are 1-6, G-I
    // 20-22 (protocol reference §1.4).
    let asked: Vec<u8> = frames
        .iter()
        .filter(|f| f.id == 0x01 && f.len == 3 && f.data[0] == 0x02 && f.data[1] == 0x24)
        .map(|f| f.data[2])
        .collect();
    assert_eq!(
        asked,
        vec![1, 2, 3, 4, 5, 6, 20, 21, 22],
        "RKN's parameter requests"
    );
    // The writes, decoded here: [BNO, 0x50/0x56 + ch, (update << 1) | enable, i32 LE] and
    // [BNO, 0x30 + ch, search limit, direction, i32 LE] (protocol reference §1.4).
    let bno = table.boards[lkn.board].number;
    let ch = lkn.channel;
    let counts = |rad: f64| (lkn.dir * rad * lkn.scale.counts_per_rad()).round() as i32;
    let (a, b) = (counts(-0.5), counts(2.6));
    let i32_at = |d: &[u8; 8], i: usize| i32::from_le_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]);
    let writes: Vec<(u8, u8, i32)> = frames
        .iter()
        .filter(|f| {
            f.id == 0x01 && f.data[0] == bno && f.len == 7 && (0x50..=0x5B).contains(&f.data[1])
        })
        .map(|f| (f.data[1], f.data[2], i32_at(&f.data, 3)))
        .collect();
    assert_eq!(
        writes,
        vec![(0x50 + ch, 3, a.min(b)), (0x56 + ch, 3, a.max(b))],
        "LKN's limit frames (dry run, refusals: none)"
    );
    let homes: Vec<(u8, i32)> = frames
        .iter()
        .filter(|f| f.id == 0x01 && f.data[0] == bno && f.len == 8 && f.data[1] == 0x30 + ch)
        .map(|f| (f.data[2], i32_at(&f.data, 4)))
        .collect();
    assert_eq!(homes.len(), 1, "one home frame");
    assert_eq!(homes[0].1, counts(0.25));

    // The boards kept them: the next hubod reads them back.
    let inst = hubo_tests::unique_instance("reparams");
    let (d, _reader, config3) = can_daemon(&inst);
    let j = board_json(&inst, "LKN")["joints"][0].clone();
    assert_eq!(
        (j["read"].as_bool(), j["written"].as_bool()),
        (Some(true), Some(false)),
        "{j}"
    );
    assert!(
        close(&j["lower_rad"], -0.5) && close(&j["upper_rad"], 2.6),
        "{j}"
    );
    assert!(close(&j["home_offset_rad"], 0.25), "{j}");
    drop(d);

    // Skipped by the flag: not one request, and the CLI says so.
    let dump = Candump::start("vcan0");
    let inst = hubo_tests::unique_instance("noparams");
    let (d, _reader, config2) = can_daemon_with(&inst, &["--skip-board-params"]);
    std::thread::sleep(Duration::from_millis(500));
    let out = hubo_tests::hubo(&inst, &["board", "params"]);
    assert!(
        out.status.success()
            && String::from_utf8_lossy(&out.stdout).contains("--skip-board-params"),
        "{out:?}"
    );
    drop(d);
    let asked = dump
        .stop()
        .iter()
        .filter_map(|l| parse_candump(l))
        .filter(|(_, f)| f.id == 0x01 && f.len == 3 && f.data[1] == 0x24)
        .count();
    assert_eq!(asked, 0);
    for c in [config, config2, config3] {
        let _ = std::fs::remove_file(c);
    }
}

#[test]
fn currents_temperatures_power_and_drc_fingers_come_from_the_boards() {
    vcan();
    use hubo_drivers::can::vboards::{BOARD_TEMPERATURE_C, IDLE_CURRENT_A};
    use hubo_ipc::wire::joint_flags;
    let _boards = Boards::start(&[]);
    let inst = hubo_tests::unique_instance("current");
    let (d, reader, config) = can_daemon(&inst);
    let table = CanTable::drchubo();
    let active: Vec<usize> = table
        .joints
        .iter()
        .filter(|j| j.active)
        .map(|j| j.slot)
        .collect();
    // Currents come one board per cycle: after a round every active joint has one.
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let f = loop {
        let f = reader.next(Duration::from_secs(2)).unwrap();
        if active
            .iter()
            .all(|s| f.joints[*s].flags & joint_flags::CURRENT != 0)
            && f.power.available != 0
        {
            break f;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "currents or power never arrived:\n{}",
            d.log()
        );
    };
    for s in &active {
        let j = &f.joints[*s];
        // At rest: the idle current, to the format's resolution (1/100 A or 1/250 A).
        assert!(
            (j.current - IDLE_CURRENT_A).abs() <= 0.01,
            "{}: {} A",
            hubo_ipc::JOINT_NAMES[*s],
            j.current
        );
        assert_eq!(
            j.temperature,
            f32::from(BOARD_TEMPERATURE_C),
            "{}",
            hubo_ipc::JOINT_NAMES[*s]
        );
    }
    assert_eq!(
        (f.power.volts, f.power.amps, f.power.watts),
        (48.0, 5.0, 240.0)
    );
    let out = hubo_tests::hubo(&inst, &["read"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("power  48.00 V  5.00 A  240.0 W") && text.contains("amps"),
        "{text}"
    );

    // DRC fingers take a current; hubod still commands a position and the driver closes the loop.
    let out = hubo_tests::hubo(
        &inst,
        &[
            "pose",
            "RF1=0.6",
            "LF2=-0.15",
            "--wait",
            "--tolerance",
            "0.02",
            "--timeout",
            "15",
        ],
    );
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        d.log()
    );
    // A stall of the guest (TCG: up to a few hundred ms) leaves the last current applied, and a
    // finger can pass its target (seen in CI: RF1 0.634 just after the wait): the loop must bring
    // it back and hold it there.
    let (rf1, lf2) = (
        hubo_ipc::slot_of("RF1").unwrap(),
        hubo_ipc::slot_of("LF2").unwrap(),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let (mut settled, mut last_seq) = (0, 0);
    while settled < 50 {
        assert!(
            std::time::Instant::now() < deadline,
            "the fingers did not settle for 50 cycles within 10 s"
        );
        let f = reader.next(Duration::from_secs(2)).unwrap();
        if f.header.seq == last_seq {
            continue;
        }
        last_seq = f.header.seq;
        let (r, l) = (f.joints[rf1].position, f.joints[lf2].position);
        settled = if (r - 0.6).abs() < 0.02 && (l + 0.15).abs() < 0.02 {
            settled + 1
        } else {
            0
        };
        if settled == 0 {
            eprintln!("fingers off target: RF1 {r} LF2 {l}");
        }
    }
    let _ = std::fs::remove_file(config);
}

#[global_allocator]
static ALLOC: hubo_tests::alloc::Counting = hubo_tests::alloc::Counting;

/// The Backend contract (`hubo_tests::conformance`, the same body the kinematic and simulated
/// robots pass) on the CAN driver, against every DRC-Hubo board emulated by hubo-vboards.
#[test]
fn the_can_backend_keeps_the_backend_contract_on_the_virtual_boards() {
    vcan();
    use hubo_drivers::can::{CanBackend, CanSettings, scale};
    use hubo_tests::conformance::{Clock, Spec, check};
    let _boards = Boards::start(&[]);
    let table = hubo_model::JointTable::drchubo();
    let can = CanTable::drchubo();
    // One encoder count of the coarsest joint (the neck's 12 bits over a turn).
    let resolution = can
        .joints
        .iter()
        .filter(|j| j.active)
        .map(|j| j.scale.to_rad(1).abs())
        .fold(scale::neck_to_rad(1) - scale::neck_to_rad(0), f64::max);
    // Every joint but the DRC fingers, which take a current (their position loop closes in the
    // driver, so they creep on toward a goal instead of stepping to it).
    let moving = (0..hubo_ipc::NUM_SLOTS)
        .filter(|s| table.limits(*s).is_some())
        .filter(|s| !["RF1", "RF2", "LF1", "LF2"].contains(&hubo_ipc::JOINT_NAMES[*s]))
        .collect();
    let settings = CanSettings {
        buses: ["vcan0".into(), "vcan1".into()],
        reply_timeout_s: PERIOD_S / 2.0,
        fault_after_cycles: 10,
        ..CanSettings::default()
    };
    let spec = Spec {
        table: table.clone(),
        dt: PERIOD_S,
        moving,
        alloc_budget_per_cycle: 0.0,
        resolution,
        speed_margin: 0.0,
        clock: Clock::Real,
    };
    let mut backend = CanBackend::new(&table, can, settings);
    let r = check(&mut backend, &spec).unwrap_or_else(|e| panic!("{e}"));
    println!("can: {r:?}");
}
