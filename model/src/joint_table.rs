//! The joint table: per slot, whether the variant has the joint and its limits.

use std::path::Path;

use hubo_ipc::slots::{JOINT_NAMES, NUM_SLOTS, slot_of};
use serde::Deserialize;
use toml::Spanned;

use crate::errors::{FileError, line_of};

/// The limits hubod enforces for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position, rad.
    pub lower: f64,
    /// Highest position, rad.
    pub upper: f64,
    /// Highest speed, rad/s.
    pub velocity: f64,
    /// Highest torque, N·m.
    pub torque: f64,
}

impl JointLimits {
    /// `x` moved inside `[lower, upper]`.
    pub fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.lower, self.upper)
    }

    /// Whether `x` is inside `[lower, upper]`.
    pub fn contains(&self, x: f64) -> bool {
        (self.lower..=self.upper).contains(&x)
    }
}

/// Which part of the body a joint moves: what code asks instead of reading a joint's name
/// (the simulator's gain groups, Hubo-ACH's wrist homing rule, ...). `part` in the table file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointPart {
    /// The waist (WST).
    Waist,
    /// The neck (NKY, NK1, NK2).
    Neck,
    /// Shoulder pitch, roll and yaw.
    Shoulder,
    /// The elbow.
    Elbow,
    /// Wrist yaw, roll and pitch.
    Wrist,
    /// A finger (or a DRC hand's finger channel).
    Finger,
    /// Hip yaw, roll and pitch.
    Hip,
    /// The knee.
    Knee,
    /// Ankle pitch and roll.
    Ankle,
}

/// A robot variant's joints, indexed by slot. `None` = the variant does not have that joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTable {
    variant: String,
    joints: [Option<JointLimits>; NUM_SLOTS],
    parts: [Option<JointPart>; NUM_SLOTS],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRepr {
    variant: String,
    joint: Vec<Spanned<JointRepr>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointRepr {
    name: String,
    part: JointPart,
    lower: f64,
    upper: f64,
    velocity: f64,
    torque: f64,
    /// Where the figures come from; documentation only.
    #[allow(dead_code)]
    source: Option<String>,
}

const DRCHUBO: &str = include_str!("../data/drchubo.toml");
const HUBOPLUS: &str = include_str!("../data/huboplus.toml");

/// The variants whose tables ship in the binary.
pub const BUILTIN_VARIANTS: [&str; 2] = ["drchubo", "huboplus"];

impl JointTable {
    /// The table shipped for DRC-Hubo (`model/data/drchubo.toml`, built into the binary).
    pub fn drchubo() -> Self {
        Self::parse(DRCHUBO, "model/data/drchubo.toml").expect("the shipped drchubo table is valid")
    }

    /// The table shipped for Hubo2+ (`model/data/huboplus.toml`, built into the binary).
    pub fn huboplus() -> Self {
        Self::parse(HUBOPLUS, "model/data/huboplus.toml")
            .expect("the shipped huboplus table is valid")
    }

    /// A shipped table by variant name ([`BUILTIN_VARIANTS`]), `None` for any other name.
    pub fn builtin(variant: &str) -> Option<Self> {
        match variant {
            "drchubo" => Some(Self::drchubo()),
            "huboplus" => Some(Self::huboplus()),
            _ => None,
        }
    }

    /// Loads a table from a file.
    pub fn load(path: &Path) -> Result<Self, FileError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::unreadable(&file, &e))?;
        Self::parse(&text, &file)
    }

    /// Parses a table; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, FileError> {
        let repr: FileRepr = toml::from_str(text).map_err(|e| FileError::toml(file, text, &e))?;
        let mut joints = [None; NUM_SLOTS];
        let mut parts = [None; NUM_SLOTS];
        for entry in &repr.joint {
            let line = line_of(text, entry.span().start);
            let j = entry.get_ref();
            let err = |field: &str, message: String| {
                FileError::new(file, line, message)
                    .field(format!("joint '{}', field '{field}'", j.name))
            };
            // Canonical names only: a data file should say exactly which slot it means.
            let slot = slot_of(&j.name)
                .filter(|s| JOINT_NAMES[*s].eq_ignore_ascii_case(j.name.trim()))
                .ok_or_else(|| err("name", format!("'{}' is not a Hubo-ACH joint name", j.name)))?;
            if joints[slot].is_some() {
                return Err(err("name", format!("'{}' is listed twice", j.name)));
            }
            for (field, v) in [
                ("lower", j.lower),
                ("upper", j.upper),
                ("velocity", j.velocity),
                ("torque", j.torque),
            ] {
                if !v.is_finite() {
                    return Err(err(field, format!("{v} is not a finite number")));
                }
            }
            if j.lower >= j.upper {
                return Err(err(
                    "upper",
                    format!("{} must be greater than lower ({})", j.upper, j.lower),
                ));
            }
            if j.lower < -2.0 * std::f64::consts::PI || j.upper > 2.0 * std::f64::consts::PI {
                return Err(err(
                    "lower",
                    format!(
                        "[{}, {}] exceeds one turn either way (±6.283 rad)",
                        j.lower, j.upper
                    ),
                ));
            }
            if j.velocity <= 0.0 {
                return Err(err("velocity", format!("{} must be > 0 rad/s", j.velocity)));
            }
            if j.torque <= 0.0 {
                return Err(err("torque", format!("{} must be > 0 N·m", j.torque)));
            }
            joints[slot] = Some(JointLimits {
                lower: j.lower,
                upper: j.upper,
                velocity: j.velocity,
                torque: j.torque,
            });
            parts[slot] = Some(j.part);
        }
        Ok(Self {
            variant: repr.variant,
            joints,
            parts,
        })
    }

    /// The variant's name (`drchubo`, ...).
    pub fn variant(&self) -> &str {
        &self.variant
    }

    /// The limits of a slot, `None` if the variant does not have that joint.
    pub fn limits(&self, slot: usize) -> Option<&JointLimits> {
        self.joints.get(slot).and_then(Option::as_ref)
    }

    /// The part of the body a slot's joint moves, `None` if the variant does not have it.
    pub fn part(&self, slot: usize) -> Option<JointPart> {
        self.parts.get(slot).copied().flatten()
    }

    /// Per slot, `Some(limits)` for the variant's joints.
    pub fn slots(&self) -> &[Option<JointLimits>; NUM_SLOTS] {
        &self.joints
    }

    /// Number of joints the variant drives.
    pub fn active_count(&self) -> usize {
        self.joints.iter().filter(|j| j.is_some()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_table_loads() {
        let t = JointTable::drchubo();
        assert_eq!(t.variant(), "drchubo");
        assert_eq!(t.active_count(), 34);
        let leb = t.limits(slot_of("LEB").unwrap()).unwrap();
        assert_eq!((leb.lower, leb.upper), (-2.66, 0.35));
        assert!(t.limits(18).is_none() && t.limits(25).is_none());
        assert!(t.limits(slot_of("RF3").unwrap()).is_none());
    }

    #[test]
    fn the_huboplus_table_has_five_fingers_and_no_neck_or_wrist_roll() {
        let t = JointTable::builtin("huboplus").unwrap();
        assert_eq!(t.variant(), "huboplus");
        assert_eq!(t.active_count(), 35);
        for gone in ["NKY", "NK1", "NK2", "LWR", "RWR"] {
            assert!(t.limits(slot_of(gone).unwrap()).is_none(), "{gone}");
        }
        for f in ["RF1", "RF5", "LF1", "LF5"] {
            assert_eq!(t.part(slot_of(f).unwrap()), Some(JointPart::Finger), "{f}");
        }
        // Every Hubo2+ limit lies inside DRC-Hubo's or motion-rt's: nothing is wider than both.
        let lkn = t.limits(slot_of("LKN").unwrap()).unwrap();
        assert_eq!((lkn.lower, lkn.upper, lkn.velocity), (0.0, 2.609, 2.5));
        assert!(JointTable::builtin("hubo3").is_none());
    }

    fn one(body: &str) -> String {
        format!("variant = \"x\"\n\n[[joint]]\n{body}\n")
    }

    #[test]
    fn bad_files_name_line_and_field() {
        let e = JointTable::parse(
            &one("name = \"REB\"\npart = \"elbow\"\nlower = 1.0\nupper = 0.5\nvelocity = 1.0\ntorque = 1.0"),
            "f.toml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.toml:3: joint 'REB', field 'upper': 0.5 must be greater than lower (1)"
        );

        let e = JointTable::parse(
            &one("name = \"RBE\"\npart = \"elbow\"\nlower = -1.0\nupper = 0.5\nvelocity = 1.0\ntorque = 1.0"),
            "f.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("field 'name'"), "{e}");

        let e = JointTable::parse(
            &one("name = \"REB\"\npart = \"elbow\"\nlower = -1.0\nupper = 0.5\nvelocity = -1.0\ntorque = 1.0"),
            "f.toml",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("field 'velocity': -1 must be > 0"),
            "{e}"
        );

        let e = JointTable::parse(
            &one("name = \"REB\"\npart = \"elbow\"\nlower = -1.0\nupper = \"high\"\nvelocity = 1.0\ntorque = 1.0"),
            "f.toml",
        )
        .unwrap_err();
        // `upper` is line 7 of the file `one` makes (header, blank, [[joint]], name, part, lower).
        assert_eq!(e.line, 7, "{e}");
        assert!(e.reason.contains("invalid type"), "{e}");

        let e = JointTable::parse(&one("name = \"REB\"\npart = \"elbow\"\nlower = -1.0\nupper = 0.5\nvelocity = 1.0\ntorque = 1.0\nspeed = 3"), "f.toml").unwrap_err();
        assert!(e.to_string().contains("speed"), "{e}");

        let text = format!(
            "{}\n[[joint]]\nname = \"REB\"\npart = \"elbow\"\nlower = -1.0\nupper = 0.5\nvelocity = 1.0\ntorque = 1.0\n",
            one(
                "name = \"REB\"\npart = \"elbow\"\nlower = -1.0\nupper = 0.5\nvelocity = 1.0\ntorque = 1.0"
            )
        );
        let e = JointTable::parse(&text, "f.toml").unwrap_err();
        assert!(e.to_string().contains("listed twice"), "{e}");
    }
}
