//! Contacts, bodies, friction pyramids and wrenches (eqs. 6.1, 6.3, 6.4, 6.11).

use nalgebra::{Vector3, Vector6};

/// A wrench: force (N) then moment (N·m) about the stance's origin.
pub type Wrench = Vector6<f64>;

/// Which force limits a per-group margin scales (Table 6.4, Fig. 6.9 scale feet or fingers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    /// Soles.
    Feet,
    /// Palms.
    Palms,
    /// Finger pads.
    Fingers,
    /// Anything else (a knee, a bar held otherwise).
    Other,
}

/// A body in contact: its contacts together take at most `force_limit` newtons of normal force.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// For reports ("l_foot", "RF1", ...).
    pub name: String,
    /// Total normal force the body can take, N (> 0; may be infinite).
    pub force_limit: f64,
    /// Group, for per-group margins.
    pub group: Group,
}

/// One point contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Position, m.
    pub position: Vector3<f64>,
    /// Unit normal pointing into the robot: the direction the surface pushes.
    pub normal: Vector3<f64>,
    /// Coulomb friction coefficient (≥ 0).
    pub mu: f64,
    /// Index into [`Stance::bodies`].
    pub body: usize,
}

/// Contacts, their bodies, and how finely friction cones are approximated.
#[derive(Debug, Clone, PartialEq)]
pub struct Stance {
    /// Bodies in contact.
    pub bodies: Vec<Body>,
    /// Point contacts.
    pub contacts: Vec<Contact>,
    /// Edges of each friction pyramid (4 in the thesis, eq. 6.4; ≥ 3).
    pub edges: usize,
}

/// A stance that cannot be evaluated; names the field, the value and the limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StanceError {
    /// A field out of range.
    #[error("{field} = {value}: {limit}")]
    Field {
        /// E.g. `contacts[3].mu`.
        field: String,
        /// As given.
        value: String,
        /// What it must be.
        limit: &'static str,
    },
}

fn field(field: String, value: impl std::fmt::Display, limit: &'static str) -> StanceError {
    StanceError::Field {
        field,
        value: value.to_string(),
        limit,
    }
}

impl Stance {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), StanceError> {
        if !(3..=64).contains(&self.edges) {
            return Err(field("edges".into(), self.edges, "must be 3-64"));
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if !(b.force_limit > 0.0) {
                return Err(field(
                    format!("bodies[{i}].force_limit"),
                    b.force_limit,
                    "must be > 0 N (may be inf)",
                ));
            }
        }
        for (i, c) in self.contacts.iter().enumerate() {
            if !c.position.iter().all(|v| v.is_finite()) {
                return Err(field(
                    format!("contacts[{i}].position"),
                    format!("{:?}", c.position.as_slice()),
                    "must be finite",
                ));
            }
            if !(c.normal.iter().all(|v| v.is_finite()) && (c.normal.norm() - 1.0).abs() < 1e-6) {
                return Err(field(
                    format!("contacts[{i}].normal"),
                    format!("{:?}", c.normal.as_slice()),
                    "must be a unit vector",
                ));
            }
            if !(c.mu.is_finite() && (0.0..=10.0).contains(&c.mu)) {
                return Err(field(format!("contacts[{i}].mu"), c.mu, "must be 0-10"));
            }
            if c.body >= self.bodies.len() {
                return Err(field(
                    format!("contacts[{i}].body"),
                    c.body,
                    "must index a body",
                ));
            }
        }
        Ok(())
    }

    /// The pyramid edges of contact `i` (eq. 6.4): `n + μ b_j`, `b_j` spaced evenly around the
    /// normal. Each has normal component 1, so a combination `Σ c_j e_j` has normal force `Σ c_j`;
    /// the edges lie on the cone, so the pyramid is inside it (conservative).
    pub fn edge(&self, i: usize, j: usize) -> Vector3<f64> {
        let c = &self.contacts[i];
        let (t1, t2) = tangents(&c.normal);
        let a = std::f64::consts::TAU * j as f64 / self.edges as f64;
        c.normal + c.mu * (a.cos() * t1 + a.sin() * t2)
    }

    /// The wrench of edge `j` of contact `i` with unit normal force (eq. 6.1): `(e, r × e)`.
    pub fn edge_wrench(&self, i: usize, j: usize) -> Wrench {
        let e = self.edge(i, j);
        let m = self.contacts[i].position.cross(&e);
        Wrench::new(e.x, e.y, e.z, m.x, m.y, m.z)
    }

    /// Number of contacts of each body.
    pub fn contacts_per_body(&self) -> Vec<usize> {
        let mut n = vec![0; self.bodies.len()];
        for c in &self.contacts {
            n[c.body] += 1;
        }
        n
    }
}

/// Two unit tangents completing `n` to a right-handed frame; for `n = +z`, they are +x and +y
/// (so the thesis's 4-edge pyramid points along the sole's axes).
fn tangents(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let seed = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = (seed - n * n.dot(&seed)).normalize();
    (t1, n.cross(&t1))
}

/// The wrench gravity applies to a robot of `mass` (kg) with its COM at `com`, gravity
/// acceleration `g` (m/s², e.g. `(0, 0, −9.81)`) (eq. 6.3). Contacts must supply its negative.
pub fn gravity_wrench(mass: f64, com: &Vector3<f64>, g: &Vector3<f64>) -> Wrench {
    let f = g * mass;
    let m = com.cross(&f);
    Wrench::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// The gravity and inertia wrench from the IMU's proper acceleration `a_imu` (m/s², what an
/// accelerometer reads: +9.81 up at rest), in the same frame as `com` (eq. 6.11, with the moment
/// about the origin kept instead of assuming the COM at the IMU).
pub fn imu_gravity_wrench(mass: f64, com: &Vector3<f64>, a_imu: &Vector3<f64>) -> Wrench {
    gravity_wrench(mass, com, &-a_imu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_edges_have_unit_normal_force_and_lie_on_the_cone() {
        let n = Vector3::new(0.3, -0.2, 0.9).normalize();
        let s = Stance {
            bodies: vec![Body {
                name: "b".into(),
                force_limit: 1.0,
                group: Group::Other,
            }],
            contacts: vec![Contact {
                position: Vector3::zeros(),
                normal: n,
                mu: 0.5,
                body: 0,
            }],
            edges: 6,
        };
        for j in 0..6 {
            let e = s.edge(0, j);
            assert!((e.dot(&n) - 1.0).abs() < 1e-12);
            assert!(((e - n).norm() - 0.5).abs() < 1e-12);
        }
        let flat = Stance {
            contacts: vec![Contact {
                normal: Vector3::z(),
                ..s.contacts[0]
            }],
            edges: 4,
            ..s
        };
        assert!((flat.edge(0, 0) - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn imu_at_rest_gives_the_gravity_wrench() {
        let com = Vector3::new(0.05, -0.01, 0.3);
        let g = Vector3::new(0.0, 0.0, -crate::G);
        assert_eq!(
            imu_gravity_wrench(48.0, &com, &-g),
            gravity_wrench(48.0, &com, &g)
        );
    }

    #[test]
    fn bad_fields_are_named() {
        let mut s = Stance {
            bodies: vec![Body {
                name: "b".into(),
                force_limit: 1.0,
                group: Group::Other,
            }],
            contacts: vec![Contact {
                position: Vector3::zeros(),
                normal: Vector3::z(),
                mu: 0.5,
                body: 0,
            }],
            edges: 4,
        };
        s.contacts[0].mu = -1.0;
        assert_eq!(
            s.validate().unwrap_err().to_string(),
            "contacts[0].mu = -1: must be 0-10"
        );
        s.contacts[0].mu = 0.5;
        s.contacts[0].body = 3;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .starts_with("contacts[0].body = 3")
        );
    }
}
