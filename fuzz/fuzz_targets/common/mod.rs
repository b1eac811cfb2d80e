//! The oracle both trajectory targets share.

use hubo_ipc::NUM_SLOTS;
use hubo_model::{JointLimits, Trajectory};

/// A validated trajectory, sampled `samples + 1` times from `start`, stays finite, inside the
/// limits and under the velocity limits. Validation samples each segment 64 times, so between
/// its samples a joint within its velocity limit can pass a limit by at most
/// velocity × (longest segment) / 64: that much slack is allowed.
pub fn assert_stays_inside_limits(
    traj: &Trajectory,
    limits: &[Option<JointLimits>; NUM_SLOTS],
    start: &[f64; NUM_SLOTS],
    samples: usize,
) {
    let from: Vec<f64> = traj.joints.iter().map(|s| start[*s]).collect();
    let (mut q, mut qd, mut cursor) = (vec![0.0; from.len()], vec![0.0; from.len()], 0);
    let longest = traj
        .times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(traj.times[0], f64::max);
    for i in 0..=samples {
        traj.sample(
            traj.duration() * i as f64 / samples as f64,
            &from,
            &mut cursor,
            &mut q,
            &mut qd,
        );
        for (j, slot) in traj.joints.iter().enumerate() {
            let l = limits[*slot].expect("validated joints exist");
            assert!(
                q[j].is_finite() && qd[j].is_finite(),
                "slot {slot}: q {} qd {}",
                q[j],
                qd[j]
            );
            let slack = l.velocity * longest / 64.0 + 1e-9;
            assert!(
                q[j] >= l.lower - slack && q[j] <= l.upper + slack,
                "slot {slot}: {} outside [{}, {}] at {i}/{samples}",
                q[j],
                l.lower,
                l.upper
            );
            assert!(
                qd[j].abs() <= l.velocity * (1.0 + 1e-6) + 1e-9,
                "slot {slot}: {} rad/s over {}",
                qd[j],
                l.velocity
            );
        }
    }
}
