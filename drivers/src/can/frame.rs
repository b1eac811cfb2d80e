//! A classic CAN frame as plain data, and the byte packings the Hubo boards use. No I/O: the
//! socket layer converts to and from `socketcan` frames at the edge.

/// A classic CAN frame with an 11-bit identifier and up to 8 data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    /// Standard (11-bit) identifier.
    pub id: u16,
    /// Data length, 0–8.
    pub len: u8,
    /// Data; bytes past `len` are zero.
    pub data: [u8; 8],
}

impl CanFrame {
    /// A frame with `id` and `bytes` (at most 8; panics otherwise — a bug in the caller, never
    /// input from the bus).
    pub fn new(id: u16, bytes: &[u8]) -> Self {
        assert!(
            id <= 0x7FF && bytes.len() <= 8,
            "CAN frame id {id:#x}, {} bytes",
            bytes.len()
        );
        let mut data = [0; 8];
        data[..bytes.len()].copy_from_slice(bytes);
        Self {
            id,
            len: bytes.len() as u8,
            data,
        }
    }

    /// The data bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..usize::from(self.len.min(8))]
    }
}

/// Largest magnitude of a 24-bit sign-magnitude value.
pub const MAX_SIGN_MAGNITUDE_24: i32 = 0x7F_FFFF;

/// Packs `x` as Hubo's 24-bit sign-magnitude (bit 23 = sign), LSB first; `None` if it does not fit.
pub fn sign_magnitude_24(x: i32) -> Option<[u8; 3]> {
    let magnitude = x.unsigned_abs();
    if magnitude > MAX_SIGN_MAGNITUDE_24 as u32 {
        return None;
    }
    let v = magnitude | if x < 0 { 1 << 23 } else { 0 };
    Some([v as u8, (v >> 8) as u8, (v >> 16) as u8])
}

/// Unpacks a 24-bit sign-magnitude value (negative zero reads as 0).
pub fn from_sign_magnitude_24(b: [u8; 3]) -> i32 {
    let v = u32::from(b[0]) | u32::from(b[1]) << 8 | u32::from(b[2]) << 16;
    let magnitude = (v & 0x7F_FFFF) as i32;
    if v & (1 << 23) != 0 {
        -magnitude
    } else {
        magnitude
    }
}

/// Packs `x` (|x| ≤ 127) as a sign bit (bit 7) and a 7-bit magnitude; `None` if it does not fit.
pub fn sign_magnitude_8(x: i16) -> Option<u8> {
    let magnitude = x.unsigned_abs();
    (magnitude <= 0x7F).then_some(magnitude as u8 | if x < 0 { 0x80 } else { 0 })
}

/// Unpacks a sign-and-7-bit-magnitude byte.
pub fn from_sign_magnitude_8(b: u8) -> i16 {
    let magnitude = i16::from(b & 0x7F);
    if b & 0x80 != 0 { -magnitude } else { magnitude }
}

pub(crate) fn i16_at(d: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([d[at], d[at + 1]])
}

pub(crate) fn u16_at(d: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([d[at], d[at + 1]])
}

pub(crate) fn i32_at(d: &[u8], at: usize) -> i32 {
    i32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sign_magnitude_24_matches_the_boards_convention() {
        assert_eq!(sign_magnitude_24(1), Some([1, 0, 0]));
        assert_eq!(sign_magnitude_24(-1), Some([1, 0, 0x80]));
        assert_eq!(sign_magnitude_24(0x12_3456), Some([0x56, 0x34, 0x12]));
        assert_eq!(sign_magnitude_24(MAX_SIGN_MAGNITUDE_24 + 1), None);
        assert_eq!(sign_magnitude_24(i32::MIN), None);
        assert_eq!(from_sign_magnitude_24([0, 0, 0x80]), 0);
    }

    proptest! {
        #[test]
        fn sign_magnitude_24_round_trips(x in -MAX_SIGN_MAGNITUDE_24..=MAX_SIGN_MAGNITUDE_24) {
            prop_assert_eq!(from_sign_magnitude_24(sign_magnitude_24(x).unwrap()), x);
        }

        #[test]
        fn sign_magnitude_8_round_trips(x in -127i16..=127) {
            prop_assert_eq!(from_sign_magnitude_8(sign_magnitude_8(x).unwrap()), x);
        }
    }
}
