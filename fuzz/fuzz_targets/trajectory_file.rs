//! Any trajectory file (CSV, TOML, JSON): parsing never panics; a trajectory that validates
//! against the robot's limits stays inside them, finite, wherever it is sampled.
#![no_main]

use std::sync::LazyLock;

use hubo_ipc::NUM_SLOTS;
use hubo_model::{JointLimits, JointTable, Trajectory};
use libfuzzer_sys::fuzz_target;

static LIMITS: LazyLock<[Option<JointLimits>; NUM_SLOTS]> = LazyLock::new(|| {
    let table = JointTable::drchubo();
    core::array::from_fn(|s| table.limits(s).copied())
});

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let start = [0.0; NUM_SLOTS];
    for file in ["fuzz.csv", "fuzz.toml", "fuzz.json"] {
        let Ok(traj) = Trajectory::parse(text, file) else { continue };
        if traj.validate(&LIMITS, &start, file).is_err() {
            continue;
        }
        let n = traj.joints.len();
        let from: Vec<f64> = traj.joints.iter().map(|s| start[*s]).collect();
        let (mut q, mut qd, mut cursor) = (vec![0.0; n], vec![0.0; n], 0);
        let end = traj.duration();
        // Validation samples each segment 64 times: between samples a joint moving within its
        // velocity limit can pass a limit by at most velocity × (longest segment) / 64.
        let longest = traj.times.windows(2).map(|w| w[1] - w[0]).fold(traj.times[0], f64::max);
        for i in 0..=200 {
            traj.sample(end * i as f64 / 200.0, &from, &mut cursor, &mut q, &mut qd);
            for (j, slot) in traj.joints.iter().enumerate() {
                let l = LIMITS[*slot].expect("validated joints exist");
                assert!(q[j].is_finite() && qd[j].is_finite(), "slot {slot}: q {} qd {}", q[j], qd[j]);
                let slack = l.velocity * longest / 64.0 + 1e-9;
                assert!(q[j] >= l.lower - slack && q[j] <= l.upper + slack, "slot {slot}: {} outside [{}, {}] at {i}/200", q[j], l.lower, l.upper);
                assert!(qd[j].abs() <= l.velocity * (1.0 + 1e-6) + 1e-9, "slot {slot}: {} rad/s over {}", qd[j], l.velocity);
            }
        }
    }
});
