//! Bus load of the `can` backend, from the frames it actually puts on the bus: drives
//! `CanBackend` for a number of cycles against `hubo-vboards` (already running on the same
//! buses), while a third socket on each bus records every frame and its length. Reports frames
//! per cycle and the load at 1 Mbit/s for 100 Hz and 200 Hz, counting bit stuffing at its worst.
//! Needs vcan (run it through tests/vcan/run.sh; `scripts/bench-can.sh` does).
//!
//!     cargo run --release -p hubo-drivers --example can_load -- [drchubo|huboplus] [CYCLES] [--json]

use std::time::{Duration, Instant};

use hubo_drivers::can::bus::{CanBus, Received};
use hubo_drivers::can::{CanBackend, CanSettings, CanTable};
use hubo_drivers::{Backend, Command, Measured};

/// Bits of a classic CAN data frame with an 11-bit identifier and `len` data bytes, with the
/// worst-case stuff bits: 34 + 8·len bits from start-of-frame to the CRC can take one stuff bit
/// per 4 after the first, then CRC delimiter, ACK slot and delimiter, end of frame (7) and the
/// interframe space (3).
fn frame_bits(len: u8) -> u32 {
    let stuffed = 34 + 8 * u32::from(len);
    stuffed + (stuffed - 1) / 4 + 13
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json = args.iter().any(|a| a == "--json");
    let rest: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let variant = rest.first().map_or("drchubo", |s| s.as_str());
    let cycles: u32 = rest.get(1).map_or(200, |s| s.parse().expect("cycles"));
    let table = CanTable::builtin(variant).expect("drchubo or huboplus");
    let settings = CanSettings {
        buses: ["vcan0".into(), "vcan1".into()],
        reply_timeout_s: 0.05,
        ..CanSettings::default()
    };
    let mut backend = CanBackend::new(&hubo_model::JointTable::drchubo(), table.clone(), settings);
    let mut m = Measured::default();
    backend
        .start(&mut m)
        .expect("open vcan0/vcan1 (run through tests/vcan/run.sh)");
    let taps = [
        CanBus::open("vcan0").expect("vcan0 (sudo ip link add dev vcan0 type vcan)"),
        CanBus::open("vcan1").expect("vcan1 (sudo ip link add dev vcan1 type vcan)"),
    ];
    // Drain what start-up put on the bus.
    for t in &taps {
        while t.recv(Duration::from_millis(20)).expect("bus").is_some() {}
    }
    let mut cmd = Command::default();
    for j in table.joints.iter().filter(|j| j.active) {
        cmd.active[j.slot] = true;
    }
    cmd.position = m.position;
    let (mut frames, mut bits) = ([0u64; 2], [0u64; 2]);
    let started = Instant::now();
    for _ in 0..cycles {
        backend.write(&cmd).expect("write");
        backend.read(0.01, &mut m).expect("read");
        for (b, t) in taps.iter().enumerate() {
            while let Some(r) = t.recv(Duration::ZERO).expect("bus") {
                if let Received::Frame(f) = r {
                    frames[b] += 1;
                    bits[b] += u64::from(frame_bits(f.len));
                }
            }
        }
    }
    let wall = started.elapsed().as_secs_f64();
    for t in &taps {
        while let Some(Received::Frame(f)) = t.recv(Duration::from_millis(50)).expect("bus") {
            let b = usize::from(t.name().as_str() == "vcan1");
            frames[b] += 1;
            bits[b] += u64::from(frame_bits(f.len));
        }
    }
    let per_cycle = |x: u64| x as f64 / f64::from(cycles);
    let load = |b: usize, hz: f64| per_cycle(bits[b]) * hz / 1e6 * 100.0;
    let c = backend.counters();
    if json {
        println!(
            "{{\"table\": \"{variant}\", \"cycles\": {cycles}, \"frames_per_cycle\": [{:.2}, {:.2}], \"bits_per_cycle\": [{:.0}, {:.0}], \"load_percent_100hz\": [{:.1}, {:.1}], \"load_percent_200hz\": [{:.1}, {:.1}], \"missed_replies\": {}, \"wall_ms_per_cycle\": {:.3}}}",
            per_cycle(frames[0]),
            per_cycle(frames[1]),
            per_cycle(bits[0]),
            per_cycle(bits[1]),
            load(0, 100.0),
            load(1, 100.0),
            load(0, 200.0),
            load(1, 200.0),
            c.missed_replies,
            wall * 1e3 / f64::from(cycles)
        );
    } else {
        println!("{variant}: {cycles} cycles");
        for (b, name) in ["can0", "can1"].iter().enumerate() {
            println!(
                "  {name}: {:.2} frames/cycle, {:.0} bits/cycle (worst-case stuffing): {:.1} % of 1 Mbit/s at 100 Hz, {:.1} % at 200 Hz",
                per_cycle(frames[b]),
                per_cycle(bits[b]),
                load(b, 100.0),
                load(b, 200.0)
            );
        }
        println!(
            "  missed replies {} (the boards' emulator, not the bus); {:.3} ms per cycle wall (an emulated guest: not a timing figure)",
            c.missed_replies,
            wall * 1e3 / f64::from(cycles)
        );
    }
}
