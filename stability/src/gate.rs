//! The climbing gate (issue 17, thesis ch. 5–6): before a limb leaves its contact, the exact
//! method judges the stance that will remain — the contacts left, at their force limits — and the
//! change goes ahead only with a margin: the smallest scale of the force limits that still
//! balances the required wrench, `s*`, must be at most [`GateSettings::max_scale`] (0.8: the
//! remaining contacts could lose a fifth of their strength and still hold). A transition the gate
//! refuses is never attempted; the refusal says why, with `s*`.
//!
//! Pure: a [`Stance`] and its required wrench in, a verdict out (the LP's workspace is reused).

use serde::{Deserialize, Serialize};

use crate::exact::{Caps, Exact};
use crate::stance::{Stance, Wrench};

pub use hubo_model::climb::Limb;

/// The gate's settings (`[gate]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateSettings {
    /// The largest `s*` of the stance that remains for which a limb may leave (≤ 1; 1: no margin).
    pub max_scale: f64,
}

impl Default for GateSettings {
    fn default() -> Self {
        Self { max_scale: 0.8 }
    }
}

impl GateSettings {
    /// Checks the settings; the error names the key, the value and the limit.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        if self.max_scale.is_finite() && self.max_scale > 0.0 && self.max_scale <= 1.0 {
            Ok(())
        } else {
            Err((
                "gate.max_scale",
                self.max_scale,
                "must be above 0 and at most 1",
            ))
        }
    }
}

/// What the gate says about a limb leaving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// It may leave: the stance that remains holds with `s*` within the margin.
    Go {
        /// `s*` of the stance that remains.
        s_star: f64,
    },
    /// It must stay.
    Refuse {
        /// `s*` of the stance that remains, if any scale of the limits balances it.
        s_star: Option<f64>,
        /// Why, in words.
        reason: &'static str,
    },
}

impl Verdict {
    /// Whether the limb may leave.
    pub fn go(&self) -> bool {
        matches!(self, Verdict::Go { .. })
    }
}

/// See the module docs.
#[derive(Debug, Default, Clone)]
pub struct Gate {
    settings: GateSettings,
    exact: Exact,
    remaining: Option<Stance>,
}

impl Gate {
    /// A gate with `settings` (checked by [`GateSettings::validate`] before).
    pub fn new(settings: GateSettings) -> Self {
        Self {
            settings,
            exact: Exact::new(),
            remaining: None,
        }
    }

    /// Its settings.
    pub fn settings(&self) -> GateSettings {
        self.settings
    }

    /// Whether `limb` may leave `stance` (which must balance `required`, the wrench the contacts
    /// must supply): the exact method on the contacts of every other limb.
    pub fn may_leave(&mut self, stance: &Stance, required: &Wrench, limb: Limb) -> Verdict {
        if !stance.bodies.iter().any(|b| limb.owns(&b.name)) {
            return Verdict::Refuse {
                s_star: None,
                reason: "that limb is not in contact: nothing to leave",
            };
        }
        let remaining = self.remaining.get_or_insert_with(|| Stance {
            bodies: Vec::new(),
            contacts: Vec::new(),
            edges: stance.edges,
        });
        without(stance, limb, remaining);
        if remaining.contacts.is_empty() {
            return Verdict::Refuse {
                s_star: None,
                reason: "no contact would remain",
            };
        }
        let s = self.exact.check(remaining, required, Caps::PerBody);
        match s.scale {
            None => Verdict::Refuse {
                s_star: None,
                reason: "the contacts that remain cannot balance the robot at any strength (friction or geometry)",
            },
            Some(k) if k > 1.0 => Verdict::Refuse {
                s_star: Some(k),
                reason: "the contacts that remain are too weak to hold the robot (s* above 1)",
            },
            Some(k) if k > self.settings.max_scale => Verdict::Refuse {
                s_star: Some(k),
                reason: "the contacts that remain would hold, but without the gate's margin",
            },
            Some(k) => Verdict::Go { s_star: k },
        }
    }
}

/// `stance` without the bodies (and contacts) of `limb`, into `out` (its buffers reused).
pub fn without(stance: &Stance, limb: Limb, out: &mut Stance) {
    out.bodies.clear();
    out.contacts.clear();
    out.edges = stance.edges;
    let mut index = vec![usize::MAX; stance.bodies.len()];
    for (i, b) in stance.bodies.iter().enumerate() {
        if !limb.owns(&b.name) {
            index[i] = out.bodies.len();
            out.bodies.push(b.clone());
        }
    }
    for c in &stance.contacts {
        let i = index[c.body];
        if i != usize::MAX {
            out.contacts.push(crate::stance::Contact { body: i, ..*c });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stance::{Body, Contact, Group, gravity_wrench};
    use nalgebra::Vector3;

    /// Two soles 0.18 m apart (corners 220 × 110 mm), each 1000 N strong, a 50 kg robot whose COM
    /// is 0.8 m up at `com_y`, and a right palm pressing on a rung ahead of it (`palm_limit` N, or
    /// none).
    fn stance(com_y: f64, palm_limit: Option<f64>) -> (Stance, Wrench) {
        let mut s = Stance {
            bodies: Vec::new(),
            contacts: Vec::new(),
            edges: 4,
        };
        for (name, y) in [("r_foot", -0.09), ("l_foot", 0.09)] {
            let body = s.bodies.len();
            s.bodies.push(Body {
                name: name.into(),
                force_limit: 1000.0,
                group: Group::Feet,
            });
            for (dx, dy) in [
                (0.11, 0.055),
                (0.11, -0.055),
                (-0.11, -0.055),
                (-0.11, 0.055),
            ] {
                s.contacts.push(Contact {
                    position: Vector3::new(dx, y + dy, -0.8),
                    normal: Vector3::z(),
                    mu: 0.8,
                    body,
                });
            }
        }
        if let Some(limit) = palm_limit {
            let body = s.bodies.len();
            s.bodies.push(Body {
                name: "r_palm".into(),
                force_limit: limit,
                group: Group::Palms,
            });
            s.contacts.push(Contact {
                position: Vector3::new(0.4, -0.2, 0.3),
                normal: -Vector3::x(),
                mu: 0.5,
                body,
            });
        }
        let required = -gravity_wrench(
            50.0,
            &Vector3::new(0.0, com_y, 0.0),
            &Vector3::new(0.0, 0.0, -9.81),
        );
        (s, required)
    }

    #[test]
    fn a_foot_may_leave_only_when_the_com_is_over_the_other() {
        let mut gate = Gate::new(GateSettings::default());
        // On the feet alone, the COM between them: neither may leave.
        let (s, w) = stance(0.0, None);
        assert!(!gate.may_leave(&s, &w, Limb::RightFoot).go());
        assert!(!gate.may_leave(&s, &w, Limb::LeftFoot).go());
        // A palm on a rung (its friction takes the moment): now the right foot may leave.
        let (s, w) = stance(0.0, Some(150.0));
        assert!(gate.may_leave(&s, &w, Limb::RightFoot).go());
        // Over the left foot: the right may go, with s* = weight / limit ≈ 0.49.
        let (s, w) = stance(0.09, None);
        match gate.may_leave(&s, &w, Limb::RightFoot) {
            Verdict::Go { s_star } => assert!((s_star - 490.5 / 1000.0).abs() < 0.02, "{s_star}"),
            v => panic!("{v:?}"),
        }
        assert!(!gate.may_leave(&s, &w, Limb::LeftFoot).go());
    }

    #[test]
    fn the_margin_refuses_a_stance_that_would_barely_hold() {
        // Over the left foot, which can take only 550 N: s* ≈ 0.89 — it holds, below the margin.
        let (mut s, w) = stance(0.09, Some(150.0));
        s.bodies[1].force_limit = 550.0;
        let mut gate = Gate::new(GateSettings::default());
        match gate.may_leave(&s, &w, Limb::RightFoot) {
            Verdict::Refuse {
                s_star: Some(k),
                reason,
            } => {
                assert!(k > 0.8 && k <= 1.0, "{k}");
                assert!(reason.contains("margin"), "{reason}");
            }
            v => panic!("{v:?}"),
        }
        // With no margin asked for, it goes.
        let mut lax = Gate::new(GateSettings { max_scale: 1.0 });
        assert!(lax.may_leave(&s, &w, Limb::RightFoot).go());
        // Too weak at all: refused as such.
        s.bodies[1].force_limit = 300.0;
        match gate.may_leave(&s, &w, Limb::RightFoot) {
            Verdict::Refuse {
                s_star: Some(k),
                reason,
            } => {
                assert!(k > 1.0 && reason.contains("too weak"), "{k} {reason}")
            }
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn a_hand_is_its_palm_and_fingers_and_a_limb_not_in_contact_is_refused() {
        assert!(Limb::RightHand.owns("r_palm") && Limb::RightHand.owns("r_thumb_distal"));
        assert!(Limb::RightHand.owns("r_finger_a_proximal"));
        assert!(!Limb::RightHand.owns("l_palm") && !Limb::RightHand.owns("r_foot"));
        let (s, w) = stance(0.09, Some(150.0));
        let mut out = s.clone();
        without(&s, Limb::RightHand, &mut out);
        assert_eq!((out.bodies.len(), out.contacts.len()), (2, 8));
        assert!(out.contacts.iter().all(|c| c.body < 2));
        let mut gate = Gate::new(GateSettings::default());
        match gate.may_leave(&s, &w, Limb::LeftHand) {
            Verdict::Refuse { reason, .. } => assert!(reason.contains("not in contact")),
            v => panic!("{v:?}"),
        }
        assert!(GateSettings { max_scale: 1.5 }.validate().is_err());
        assert!(
            GateSettings {
                max_scale: f64::NAN
            }
            .validate()
            .is_err()
        );
    }
}
