//! Stability of a humanoid in multi-contact stances (thesis ch. 6), as pure functions: no I/O.
//!
//! A [`Stance`] is a set of point contacts (position, inward normal, friction coefficient) grouped
//! into bodies (a foot, a palm, a finger), each body with a limit on the total normal force its
//! contacts can take. The question is whether those contacts can supply the wrench gravity (and
//! inertia) asks for, `required = −w_g` (eqs. 6.2–6.3, 6.11). Methods:
//!
//! - [`exact`]: the force-limited static equilibrium as one linear program — the full Minkowski
//!   sum of the bodies' wrench sets, decided without enumerating it — with margins: the smallest
//!   force-limit scale that keeps the pose stable, per group, and the largest disturbance along a
//!   direction;
//! - [`hull`]: the thesis's linear combination (a 6-D convex hull of the scaled contact wrenches,
//!   interior test eq. 6.6) and its partial Minkowski sums of depth k (eq. 6.10);
//! - [`zmp`]: ZMP and support polygon for coplanar contacts, CoP from foot FT sensors.
//!
//! Wrenches are `[fx, fy, fz, mx, my, mz]` in N and N·m about the stance's origin (hip
//! coordinates on the robot). [`robot`] builds the stance from a state frame (Algorithm 6.2);
//! [`methods`] runs the selected methods on it; the `hubo-stability` process does that for every
//! state and publishes the results.

pub mod exact;
pub mod file;
pub mod gate;
#[cfg(feature = "hull")]
pub mod hull;
pub mod methods;
pub mod robot;
pub mod simplex;
pub mod stance;
pub mod zmp;

pub use exact::{Caps, Exact, Solution};
pub use stance::{
    Body, Contact, Group, Stance, StanceError, Wrench, gravity_wrench, imu_gravity_wrench,
};

/// Standard gravity, m/s².
pub const G: f64 = 9.81;
