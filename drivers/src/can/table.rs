//! CAN joint tables as data: which board and channel drives each joint, on which bus, with which
//! drive train (`drivers/data/{drchubo,huboplus}-can.toml`). Checked at load: a duplicate board
//! or channel, an unknown name or a channel the board does not have is an error with the line.

use std::path::Path;

use hubo_ipc::wire::NUM_SLOTS;
use hubo_model::{FileError, line_of};
use serde::Deserialize;
use toml::Spanned;

use super::codec::{BoardKind, MAX_BOARD};
use super::scale::JointScale;
use crate::ComplyGains;

/// One board on the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct Board {
    /// Name (JMC0, EJMC4, ...).
    pub name: String,
    /// Board number (BNO).
    pub number: u8,
    /// Bus index: 0 = can0, 1 = can1.
    pub bus: u8,
    /// How it packs its frames.
    pub kind: BoardKind,
}

/// One joint's place on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanJoint {
    /// Hubo-ACH slot.
    pub slot: usize,
    /// Index into [`CanTable::boards`].
    pub board: usize,
    /// Channel on the board.
    pub channel: u8,
    /// Drive train (counts per radian).
    pub scale: JointScale,
    /// Frames are sent for active joints only.
    pub active: bool,
    /// +1 if the joint turns the way its board counts, −1 if the other way: every value to and
    /// from the board (reference, encoder, finger current or duty) is multiplied by it. Hubo-ACH's
    /// `dir` column, which it applied to the DRC finger current only.
    pub dir: f64,
    /// Compliance gains, if the joint may comply (`hubo cmd comply`).
    pub comply: Option<ComplyGains>,
}

/// What a sensor board measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    /// Force/torque (Mx, My, Fz) and, for the feet, tilt.
    Ft,
    /// The IMU.
    Imu,
}

/// One sensor board.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Name (RFFT, IMU0, ...).
    pub name: String,
    /// Sensor number (1–7).
    pub number: u8,
    /// Bus index.
    pub bus: u8,
    /// What it measures.
    pub kind: SensorKind,
    /// Requests go to active sensors only.
    pub active: bool,
}

/// A robot variant's CAN table.
#[derive(Debug, Clone, PartialEq)]
pub struct CanTable {
    /// Variant name.
    pub variant: String,
    /// Boards.
    pub boards: Vec<Board>,
    /// Joints, in file order.
    pub joints: Vec<CanJoint>,
    /// Sensor boards.
    pub sensors: Vec<Sensor>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRepr {
    variant: String,
    #[serde(default)]
    board: Vec<Spanned<BoardRepr>>,
    #[serde(default)]
    joint: Vec<Spanned<JointRepr>>,
    #[serde(default)]
    sensor: Vec<Spanned<SensorRepr>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoardRepr {
    name: String,
    number: u32,
    bus: u32,
    kind: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointRepr {
    name: String,
    board: String,
    channel: u32,
    drive: f64,
    driven: f64,
    harmonic: f64,
    encoder: f64,
    dir: i64,
    active: bool,
    #[serde(default)]
    comply: Option<ComplyGains>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorRepr {
    name: String,
    number: u32,
    bus: u32,
    kind: String,
    active: bool,
}

const DRCHUBO: &str = include_str!("../../data/drchubo-can.toml");
const HUBOPLUS: &str = include_str!("../../data/huboplus-can.toml");

impl CanTable {
    /// The DRC-Hubo table (`drivers/data/drchubo-can.toml`, built in).
    pub fn drchubo() -> Self {
        Self::parse(DRCHUBO, "drivers/data/drchubo-can.toml")
            .expect("the shipped drchubo CAN table is valid")
    }

    /// The Hubo2+ table (`drivers/data/huboplus-can.toml`, built in).
    pub fn huboplus() -> Self {
        Self::parse(HUBOPLUS, "drivers/data/huboplus-can.toml")
            .expect("the shipped huboplus CAN table is valid")
    }

    /// A built-in table by variant name.
    pub fn builtin(variant: &str) -> Option<Self> {
        match variant {
            "drchubo" => Some(Self::drchubo()),
            "huboplus" => Some(Self::huboplus()),
            _ => None,
        }
    }

    /// Loads a table file.
    pub fn load(path: &Path) -> Result<Self, FileError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::unreadable(&file, &e))?;
        Self::parse(&text, &file)
    }

    /// Parses and checks a table; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, FileError> {
        let repr: FileRepr = toml::from_str(text).map_err(|e| FileError::toml(file, text, &e))?;
        let err = |line: usize, entry: String, field: &'static str, message: String| {
            FileError::new(file, line, message).field(format!("{entry}, field '{field}'"))
        };

        let mut boards: Vec<Board> = Vec::new();
        for e in &repr.board {
            let (line, b) = (line_of(text, e.span().start), e.get_ref());
            let entry = format!("board '{}'", b.name);
            let kind = match b.kind.as_str() {
                "jmc1" => BoardKind::Jmc { channels: 1 },
                "jmc2" => BoardKind::Jmc { channels: 2 },
                "drc_neck" => BoardKind::DrcNeck,
                "drc_wrist_fingers" => BoardKind::DrcWristFingers,
                "huboplus_fingers" => BoardKind::HuboPlusFingers,
                "power" => BoardKind::Power,
                other => {
                    return Err(err(
                        line,
                        entry,
                        "kind",
                        format!(
                            "'{other}' is not one of jmc1, jmc2, drc_neck, drc_wrist_fingers, huboplus_fingers, power"
                        ),
                    ));
                }
            };
            if b.number > u32::from(MAX_BOARD) {
                return Err(err(
                    line,
                    entry,
                    "number",
                    format!(
                        "{:#x} is above the highest board number {MAX_BOARD:#x}",
                        b.number
                    ),
                ));
            }
            if b.bus > 1 {
                return Err(err(
                    line,
                    entry,
                    "bus",
                    format!("{} is not 0 (can0) or 1 (can1)", b.bus),
                ));
            }
            if let Some(other) = boards
                .iter()
                .find(|o| o.name == b.name || u32::from(o.number) == b.number)
            {
                return Err(err(
                    line,
                    entry,
                    if other.name == b.name {
                        "name"
                    } else {
                        "number"
                    },
                    format!(
                        "board '{}' already has this name or number {:#04x}",
                        other.name, other.number
                    ),
                ));
            }
            boards.push(Board {
                name: b.name.clone(),
                number: b.number as u8,
                bus: b.bus as u8,
                kind,
            });
        }

        let mut joints: Vec<CanJoint> = Vec::new();
        let mut seen = [false; NUM_SLOTS];
        for e in &repr.joint {
            let (line, j) = (line_of(text, e.span().start), e.get_ref());
            let entry = format!("joint '{}'", j.name);
            let slot = hubo_ipc::joint_slot(&j.name)
                .map_err(|e| err(line, entry.clone(), "name", e.to_string()))?;
            if seen[slot] {
                return Err(err(line, entry, "name", "listed twice".into()));
            }
            seen[slot] = true;
            let board = boards
                .iter()
                .position(|b| b.name == j.board)
                .ok_or_else(|| {
                    err(
                        line,
                        entry.clone(),
                        "board",
                        format!("no board named '{}' in this table", j.board),
                    )
                })?;
            let channels = boards[board].kind.channels();
            if j.channel >= u32::from(channels) {
                return Err(err(
                    line,
                    entry,
                    "channel",
                    format!(
                        "{} does not exist on {} ({} channel(s))",
                        j.channel, j.board, channels
                    ),
                ));
            }
            if let Some(other) = joints
                .iter()
                .find(|o| o.board == board && u32::from(o.channel) == j.channel)
            {
                return Err(err(
                    line,
                    entry,
                    "channel",
                    format!(
                        "{} channel {} already drives {}",
                        j.board,
                        j.channel,
                        hubo_ipc::JOINT_NAMES[other.slot]
                    ),
                ));
            }
            for (field, v) in [
                ("drive", j.drive),
                ("driven", j.driven),
                ("harmonic", j.harmonic),
                ("encoder", j.encoder),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(err(
                        line,
                        entry,
                        field,
                        format!("{v} must be a positive number"),
                    ));
                }
            }
            if j.dir != 1 && j.dir != -1 {
                return Err(err(
                    line,
                    entry,
                    "dir",
                    format!("{} must be 1 or -1", j.dir),
                ));
            }
            if let Some(c) = &j.comply {
                c.check().map_err(|(field, why)| {
                    err(line, entry.clone(), "comply", format!("{field} {why}"))
                })?;
                if !matches!(boards[board].kind, BoardKind::Jmc { .. }) {
                    return Err(err(
                        line,
                        entry,
                        "comply",
                        format!(
                            "{} cannot run open-loop PWM (only 1- and 2-channel JMCs can)",
                            j.board
                        ),
                    ));
                }
            }
            let scale = JointScale {
                drive: j.drive,
                driven: j.driven,
                harmonic: j.harmonic,
                encoder: j.encoder,
            };
            joints.push(CanJoint {
                slot,
                board,
                channel: j.channel as u8,
                scale,
                active: j.active,
                dir: j.dir as f64,
                comply: j.comply,
            });
        }

        let mut sensors: Vec<Sensor> = Vec::new();
        for e in &repr.sensor {
            let (line, s) = (line_of(text, e.span().start), e.get_ref());
            let entry = format!("sensor '{}'", s.name);
            let kind = match s.kind.as_str() {
                "ft" => SensorKind::Ft,
                "imu" => SensorKind::Imu,
                other => {
                    return Err(err(
                        line,
                        entry,
                        "kind",
                        format!("'{other}' is not ft or imu"),
                    ));
                }
            };
            if !(1..=7).contains(&s.number) {
                return Err(err(
                    line,
                    entry,
                    "number",
                    format!("{} is not a sensor number (1-7)", s.number),
                ));
            }
            if s.bus > 1 {
                return Err(err(
                    line,
                    entry,
                    "bus",
                    format!("{} is not 0 (can0) or 1 (can1)", s.bus),
                ));
            }
            if let Some(other) = sensors
                .iter()
                .find(|o| o.name == s.name || u32::from(o.number) == s.number)
            {
                return Err(err(
                    line,
                    entry,
                    "number",
                    format!(
                        "sensor '{}' already has this name or number {}",
                        other.name, other.number
                    ),
                ));
            }
            sensors.push(Sensor {
                name: s.name.clone(),
                number: s.number as u8,
                bus: s.bus as u8,
                kind,
                active: s.active,
            });
        }
        Ok(Self {
            variant: repr.variant,
            boards,
            joints,
            sensors,
        })
    }

    /// The kind of board `number`, if this robot has it.
    pub fn board_kind(&self, number: u8) -> Option<BoardKind> {
        self.boards
            .iter()
            .find(|b| b.number == number)
            .map(|b| b.kind)
    }

    /// Whether sensor `number` exists on this robot.
    pub fn sensor_exists(&self, number: u8) -> bool {
        self.sensors.iter().any(|s| s.number == number)
    }

    /// The joint in `slot`, if the table has it.
    pub fn joint(&self, slot: usize) -> Option<&CanJoint> {
        self.joints.iter().find(|j| j.slot == slot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_tables_load_and_agree_with_the_protocol_reference() {
        let drc = CanTable::drchubo();
        assert_eq!(drc.joints.len(), 34);
        let counts = |t: &CanTable, name: &str| {
            t.joint(hubo_ipc::slot_of(name).unwrap())
                .unwrap()
                .scale
                .counts_per_rad()
        };
        // Protocol reference §2: counts/rad of the DRC differences and of common joints.
        for (name, want) in [
            ("LSP", 159154.9),
            ("LEB", 127324.0),
            ("LKN", 195883.0),
            ("LWP", 127324.0),
            ("LWR", 4074.4),
            ("LHR", 321925.3),
            ("WST", 159154.9),
        ] {
            assert!(
                (counts(&drc, name) - want).abs() < 0.1,
                "drchubo {name}: {}",
                counts(&drc, name)
            );
        }
        let plus = CanTable::huboplus();
        for (name, want) in [
            ("LSP", 92599.2),
            ("LEB", 63662.0),
            ("LKN", 101859.2),
            ("RF1", 5215.2),
        ] {
            assert!(
                (counts(&plus, name) - want).abs() < 0.1,
                "huboplus {name}: {}",
                counts(&plus, name)
            );
        }
        // Boards where the reference puts them.
        fn board_of<'t>(t: &'t CanTable, name: &str) -> &'t Board {
            &t.boards[t.joint(hubo_ipc::slot_of(name).unwrap()).unwrap().board]
        }
        assert_eq!(
            (board_of(&drc, "WST").number, board_of(&drc, "WST").bus),
            (0x23, 0)
        );
        assert_eq!(board_of(&drc, "RF2").kind, BoardKind::DrcWristFingers);
        assert_eq!(board_of(&plus, "RF5").kind, BoardKind::HuboPlusFingers);
        assert_eq!(drc.board_kind(0x0E), Some(BoardKind::Power));
        assert!(drc.sensor_exists(6) && !drc.sensor_exists(8));
        // Every joint of the model's DRC-Hubo joint table has a board.
        let model = hubo_model::JointTable::drchubo();
        for slot in 0..NUM_SLOTS {
            assert_eq!(
                model.limits(slot).is_some(),
                drc.joint(slot).is_some(),
                "{}",
                hubo_ipc::JOINT_NAMES[slot]
            );
        }
    }

    #[test]
    fn bad_tables_name_the_line_entry_and_field() {
        let base = |extra: &str| {
            format!(
                "variant = \"t\"\n[[board]]\nname = \"A\"\nnumber = 1\nbus = 0\nkind = \"jmc2\"\n{extra}\n[[sensor]]\nname = \"S\"\nnumber = 1\nbus = 0\nkind = \"ft\"\nactive = true\n"
            )
        };
        let joint_dir = |name: &str, board: &str, channel: u32, dir: i32| {
            format!(
                "[[joint]]\nname = \"{name}\"\nboard = \"{board}\"\nchannel = {channel}\ndrive = 1\ndriven = 1\nharmonic = 100\nencoder = 4000\ndir = {dir}\nactive = true\n"
            )
        };
        let joint = |name: &str, board: &str, channel: u32| joint_dir(name, board, channel, 1);
        let cases = [
            (base(&joint("RXX", "A", 0)), 7, "joint 'RXX', field 'name'"),
            (
                base(&joint("RHY", "B", 0)),
                7,
                "joint 'RHY', field 'board': no board named 'B'",
            ),
            (
                base(&joint("RHY", "A", 2)),
                7,
                "joint 'RHY', field 'channel': 2 does not exist on A (2 channel(s))",
            ),
            (
                base(&(joint("RHY", "A", 0) + &joint("RHR", "A", 0))),
                17,
                "joint 'RHR', field 'channel': A channel 0 already drives RHY",
            ),
            (
                base(&(joint("RHY", "A", 0) + &joint("RHY", "A", 1))),
                17,
                "joint 'RHY', field 'name': listed twice",
            ),
            (
                base(&joint_dir("RHY", "A", 0, 0)),
                7,
                "joint 'RHY', field 'dir': 0 must be 1 or -1",
            ),
            (
                base("[[board]]\nname = \"B\"\nnumber = 1\nbus = 0\nkind = \"jmc1\"\n"),
                7,
                "board 'B', field 'number'",
            ),
            (
                base("[[board]]\nname = \"B\"\nnumber = 2\nbus = 3\nkind = \"jmc1\"\n"),
                7,
                "board 'B', field 'bus'",
            ),
        ];
        for (text, line, want) in cases {
            let e = CanTable::parse(&text, "t.toml").unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("t.toml:{line}: {want}")),
                "{e}\n--- for ---\n{text}"
            );
        }
        let e = CanTable::parse("variant = 1\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:1:"), "{e}");
    }
}
