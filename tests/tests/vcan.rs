//! CAN tests on the kernel's real vcan (issue 4). Run through `tests/vcan/run.sh`, which brings
//! up vcan0 and vcan1 natively or in a QEMU guest and sets HUBO_VCAN=1; `scripts/test.sh` does
//! that. Outside it these tests fail, on purpose: a CAN test that quietly passes without a bus
//! would prove nothing.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use hubo_drivers::can::bus::{CanBus, Received};
use hubo_drivers::can::codec::{BoardFrame, JointStatus, NullKind, PcFrame};
use hubo_drivers::can::{CanFrame, CanTable};

fn vcan() {
    assert_eq!(std::env::var("HUBO_VCAN").as_deref(), Ok("1"), "run the CAN tests with tests/vcan/run.sh (it provides vcan0/vcan1)");
}

/// One of each frame the PC sends, for the DRC-Hubo's boards.
fn pc_frames() -> Vec<PcFrame> {
    vec![
        PcFrame::RefJmc { board: 0x03, counts: [123_456, -7] },
        PcFrame::RefDrcNeck { board: 0x22, raw: [0, 2048, 4095] },
        PcFrame::RefDrcWristFingers { board: 0x24, wrist_counts: -4074, finger_current: [10, -3] },
        PcFrame::GetEncoder { board: 0x08, choice: 0 },
        PcFrame::GetStatus { board: 0x09 },
        PcFrame::GetCurrent { board: 0x0A },
        PcFrame::Home { board: 0x00, channel: 1 },
        PcFrame::CtrlOn { board: 0x01 },
        PcFrame::CtrlOff { board: 0x01 },
        PcFrame::Fet { board: 0x02, on: true },
        PcFrame::NullSensor { sensor: 1, kind: NullKind::Ft },
        PcFrame::RequestFt { sensor: 6 },
        PcFrame::RequestImu { sensor: 3 },
        PcFrame::ReadPower,
    ]
}

fn homed_first_channel() -> [JointStatus; 5] {
    let mut flags = [JointStatus::default(); 5];
    flags[0] = JointStatus { home_flag: 6, ctrl_on: true, driver_on: true, ..JointStatus::default() };
    flags
}

#[test]
fn every_frame_kind_crosses_the_kernel_bus_intact() {
    vcan();
    let table = CanTable::drchubo();
    let (pc, board) = (CanBus::open("vcan0").unwrap(), CanBus::open("vcan0").unwrap());
    for f in pc_frames() {
        pc.send(&f.encode().unwrap()).unwrap();
        let Some(Received::Frame(got)) = board.recv(Duration::from_secs(2)).unwrap() else { panic!("{f:?} did not arrive") };
        assert_eq!(PcFrame::decode(&got, |b| table.board_kind(b)), Ok(f));
    }
    let replies = [
        BoardFrame::EncoderJmc { board: 0x03, channels: 2, counts: [99, -99] },
        BoardFrame::Status { board: 0x01, channels: 1, flags: homed_first_channel() },
        BoardFrame::Ft { sensor: 1, mx: 150, my: -20, fz: 2400 },
        BoardFrame::Imu { sensor: 3, ax: 1, ay: -1, wx: 30, wy: -30 },
        BoardFrame::Power { volts: 4810, amps: 512, watts: 2463 },
    ];
    for r in replies {
        board.send(&r.encode()).unwrap();
        let Some(Received::Frame(got)) = pc.recv(Duration::from_secs(2)).unwrap() else { panic!("{r:?} did not arrive") };
        assert_eq!(BoardFrame::decode(&got, |b| table.board_kind(b), |s| table.sensor_exists(s)), Ok(r));
    }
    // Nothing else is on the bus.
    assert_eq!(pc.recv(Duration::from_millis(50)).unwrap(), None);
}

/// Parses one line of `candump -L` ("(1700000000.123456) vcan1 013#E80300010080").
fn parse_candump(line: &str) -> Option<(String, CanFrame)> {
    let mut parts = line.split_whitespace().skip(1);
    let iface = parts.next()?.to_owned();
    let (id, data) = parts.next()?.split_once('#')?;
    let id = u16::from_str_radix(id, 16).ok()?;
    let bytes: Vec<u8> = (0..data.len() / 2).map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16)).collect::<Result<_, _>>().ok()?;
    Some((iface, CanFrame::new(id, &bytes)))
}

#[test]
fn a_candump_capture_shows_exactly_the_frames_sent() {
    vcan();
    // can-utils' candump, an independent reader of the same kernel bus.
    let mut dump = Command::new("candump").args(["-L", "vcan1"]).stdout(Stdio::piped()).spawn().expect("candump (apt-get install can-utils)");
    std::thread::sleep(Duration::from_millis(300)); // let it bind
    let bus = CanBus::open("vcan1").unwrap();
    let sent: Vec<CanFrame> = pc_frames().iter().map(|f| f.encode().unwrap()).collect();
    for f in &sent {
        bus.send(f).unwrap();
    }
    std::thread::sleep(Duration::from_millis(300));
    dump.kill().unwrap();
    let lines: Vec<String> = BufReader::new(dump.stdout.take().unwrap()).lines().map_while(Result::ok).collect();
    let _ = dump.wait();
    let captured: Vec<CanFrame> = lines.iter().filter_map(|l| parse_candump(l)).map(|(iface, f)| {
        assert_eq!(iface, "vcan1");
        f
    }).collect();
    assert_eq!(captured, sent, "candump saw:\n{}", lines.join("\n"));
}
