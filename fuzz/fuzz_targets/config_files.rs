//! Any text as each of the files hubo-rs loads: hubod's config, CAN and joint tables, scenes and
//! stance files (and the stance's LP). Parsing and validation return an error or a value, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(config) = hubod::Config::parse(text, "fuzz.toml") {
        let _ = config.validate();
    }
    let _ = hubo_drivers::can::CanTable::parse(text, "fuzz.toml");
    let _ = hubo_model::JointTable::parse(text, "fuzz.toml");
    let _ = hubo_model::Scene::parse(text, "fuzz.toml");
    // A stance that parses is solved: the exact LP ends, with finite forces.
    if let Ok(file) = hubo_stability::file::StanceFile::parse(text, "fuzz.toml") {
        let mut exact = hubo_stability::Exact::new();
        for caps in [
            hubo_stability::Caps::PerContact,
            hubo_stability::Caps::PerBody,
        ] {
            let s = exact.check(&file.stance, &file.required(), caps);
            assert!(
                s.scale.is_none_or(|k| k.is_finite() && k >= 0.0),
                "scale {:?}",
                s.scale
            );
            assert!(
                s.forces.iter().all(|f| f.iter().all(|v| v.is_finite())),
                "{:?}",
                s.forces
            );
        }
    }
});
