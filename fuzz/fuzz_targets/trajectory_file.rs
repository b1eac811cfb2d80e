//! Any trajectory file (CSV, TOML, JSON): parsing never panics; a trajectory that validates
//! against the robot's limits stays inside them, finite, wherever it is sampled.
#![no_main]

use std::sync::LazyLock;

use hubo_ipc::NUM_SLOTS;
use hubo_model::{JointLimits, JointTable, Trajectory};
use libfuzzer_sys::fuzz_target;

mod common;

static LIMITS: LazyLock<[Option<JointLimits>; NUM_SLOTS]> = LazyLock::new(|| {
    let table = JointTable::drchubo();
    core::array::from_fn(|s| table.limits(s).copied())
});

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let start = [0.0; NUM_SLOTS];
    for file in ["fuzz.csv", "fuzz.toml", "fuzz.json"] {
        let Ok(traj) = Trajectory::parse(text, file) else {
            continue;
        };
        if traj.validate(&LIMITS, &start, file).is_err() {
            continue;
        }
        common::assert_stays_inside_limits(&traj, &LIMITS, &start, 200);
    }
});
