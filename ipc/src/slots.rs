//! The 42 joint slots of Hubo-ACH, in its order and with its names.
//!
//! Slot order is part of the wire format: slot `i` of every reference and state frame is the joint
//! `JOINT_NAMES[i]`. Hubo-ACH's names are canonical (they are what state and `--json` show);
//! OpenHubo's names for the same joints are accepted as aliases wherever a person types a name, and
//! all names are case-insensitive on input.

/// Number of joint slots in every frame (Hubo-ACH's `HUBO_JOINT_COUNT`).
pub const NUM_SLOTS: usize = 42;

/// Name of an unused slot (Hubo-ACH leaves 18 and 25 empty).
pub const UNUSED: &str = "N/A";

/// Hubo-ACH's `jointNames[]`, slot by slot.
pub const JOINT_NAMES: [&str; NUM_SLOTS] = [
    "WST", "NKY", "NK1", "NK2", // 0-3 waist, neck
    "LSP", "LSR", "LSY", "LEB", "LWY", "LWR", "LWP", // 4-10 left arm
    "RSP", "RSR", "RSY", "REB", "RWY", "RWR", "RWP",  // 11-17 right arm
    UNUSED, // 18
    "LHY", "LHR", "LHP", "LKN", "LAP", "LAR",  // 19-24 left leg
    UNUSED, // 25
    "RHY", "RHR", "RHP", "RKN", "RAP", "RAR", // 26-31 right leg
    "RF1", "RF2", "RF3", "RF4", "RF5", // 32-36 right fingers
    "LF1", "LF2", "LF3", "LF4", "LF5", // 37-41 left fingers
];

/// OpenHubo's names that differ from Hubo-ACH's: (alias, canonical).
///
/// OpenHubo (and the thesis) call the elbows and knees "pitch" joints and the waist a torso/hip yaw.
pub const ALIASES: [(&str, &str); 6] = [
    ("REP", "REB"),
    ("LEP", "LEB"),
    ("RKP", "RKN"),
    ("LKP", "LKN"),
    ("TSY", "WST"),
    ("HPY", "WST"),
];

/// The slot of a joint name or alias (case-insensitive); `None` for unknown names and for "N/A".
pub fn slot_of(name: &str) -> Option<usize> {
    let name = name.trim();
    if name.eq_ignore_ascii_case(UNUSED) {
        return None;
    }
    let canonical = ALIASES
        .iter()
        .find(|(alias, _)| alias.eq_ignore_ascii_case(name))
        .map_or(name, |(_, canonical)| *canonical);
    JOINT_NAMES
        .iter()
        .position(|n| n.eq_ignore_ascii_case(canonical))
}

/// The slot of a joint name, or an error that suggests the closest known names: the one
/// "did you mean" of hubo-rs (the CLI, trajectory files, joint and CAN tables all use it).
pub fn joint_slot(name: &str) -> Result<usize, UnknownJoint> {
    slot_of(name).ok_or_else(|| UnknownJoint::new(name))
}

/// A joint name that is neither a Hubo-ACH name nor an OpenHubo alias.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{name}' is not a joint name ({})", suggestion(.closest))]
pub struct UnknownJoint {
    /// The name given.
    pub name: String,
    /// Known names closest to it, best first.
    pub closest: Vec<&'static str>,
}

impl UnknownJoint {
    /// The error for `name`, with suggestions.
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            closest: closest_names(name, 3),
        }
    }
}

fn suggestion(closest: &[&str]) -> String {
    if closest.is_empty() {
        "`hubo read --all` lists the joints".to_owned()
    } else {
        format!("did you mean {}?", closest.join(", "))
    }
}

/// The known names (canonical and aliases) closest to a mistyped one, best first, at most `max`.
pub fn closest_names(typo: &str, max: usize) -> Vec<&'static str> {
    let typo = typo.to_ascii_uppercase();
    let mut scored: Vec<(usize, &'static str)> = JOINT_NAMES
        .iter()
        .copied()
        .filter(|n| *n != UNUSED)
        .chain(ALIASES.iter().map(|(a, _)| *a))
        .map(|n| (strsim::damerau_levenshtein(&typo, n), n))
        .collect();
    scored.sort();
    let best = scored.first().map_or(0, |(d, _)| *d);
    // Only names about as close as the best one: a typo of "REB" should not list "LF5".
    scored
        .into_iter()
        .filter(|(d, _)| *d <= best.max(1) + 1 && *d <= 2)
        .take(max)
        .map(|(_, n)| n)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_hubo_ach_order() {
        assert_eq!(slot_of("WST"), Some(0));
        assert_eq!(slot_of("REB"), Some(14));
        assert_eq!(slot_of("LKN"), Some(22));
        assert_eq!(slot_of("RAR"), Some(31));
        assert_eq!(slot_of("LF5"), Some(41));
        assert_eq!(JOINT_NAMES[18], UNUSED);
        assert_eq!(JOINT_NAMES[25], UNUSED);
    }

    #[test]
    fn aliases_and_case() {
        assert_eq!(slot_of("rep"), Some(14));
        assert_eq!(slot_of("LEP"), Some(7));
        assert_eq!(slot_of("lkp"), Some(22));
        assert_eq!(slot_of(" tsy "), Some(0));
        assert_eq!(slot_of("n/a"), None);
        assert_eq!(slot_of("XYZ"), None);
    }

    #[test]
    fn suggestions_for_typos() {
        let s = closest_names("RBE", 3);
        assert!(s.contains(&"REB"), "{s:?}");
        let s = closest_names("LKX", 3);
        assert!(s.contains(&"LKN") && s.contains(&"LKP"), "{s:?}");
        assert!(closest_names("QQQQQQQ", 3).is_empty());
    }
}
