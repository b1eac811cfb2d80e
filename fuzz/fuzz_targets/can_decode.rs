//! Any CAN frame off the bus: decoding never panics, and whatever decodes re-encodes to a frame
//! that decodes to the same value (the codec has one reading of every frame it accepts).
#![no_main]

use std::sync::LazyLock;

use hubo_drivers::can::{BoardFrame, CanFrame, CanTable, PcFrame};
use libfuzzer_sys::fuzz_target;

static TABLES: LazyLock<Vec<CanTable>> = LazyLock::new(|| {
    ["huboplus", "drchubo"]
        .iter()
        .map(|v| CanTable::builtin(v).expect("built-in table"))
        .collect()
});

fuzz_target!(|data: &[u8]| {
    let [lo, hi, len, rest @ ..] = data else {
        return;
    };
    let id = u16::from_le_bytes([*lo, *hi]) & 0x7FF;
    let mut bytes = [0u8; 8];
    let n = rest.len().min(8);
    bytes[..n].copy_from_slice(&rest[..n]);
    // A length byte the frame does not back (over 8, or past the data) must be refused, not trusted.
    let frame = CanFrame {
        id,
        len: len % 16,
        data: bytes,
    };
    for t in TABLES.iter() {
        let kind = |b: u8| t.board_kind(b);
        let sensor = |s: u8| t.sensor_exists(s);
        if let Ok(reply) = BoardFrame::decode(&frame, kind, sensor) {
            assert!(
                frame.len <= 8,
                "a {}-byte frame decoded: {reply:?}",
                frame.len
            );
            let again = BoardFrame::decode(&reply.encode(), kind, sensor)
                .expect("a decoded reply re-encodes to a valid frame");
            assert_eq!(again, reply, "reply {frame:?}");
        }
        if let Ok(request) = PcFrame::decode(&frame, kind) {
            assert!(
                frame.len <= 8,
                "a {}-byte frame decoded: {request:?}",
                frame.len
            );
            let encoded = request.encode().expect("a decoded request re-encodes");
            assert_eq!(
                PcFrame::decode(&encoded, kind).expect("re-encoded request decodes"),
                request,
                "request {frame:?}"
            );
        }
    }
});
