//! Random stances for the stability tests (seeded: every run sees the same cases).

#![allow(dead_code)] // each test file uses part of it

use hubo_stability::{Body, Contact, G, Group, Stance, Wrench, gravity_wrench};
use nalgebra::{Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub const MASS: f64 = 50.0;

/// The sole's corners of a 0.22 × 0.11 m foot at `(x, y)` turned by `yaw`.
pub fn sole(x: f64, y: f64, yaw: f64) -> [Vector2<f64>; 4] {
    let r = nalgebra::Rotation2::new(yaw);
    [
        (0.11, 0.055),
        (0.11, -0.055),
        (-0.11, -0.055),
        (-0.11, 0.055),
    ]
    .map(|(a, b)| Vector2::new(x, y) + r * Vector2::new(a, b))
}

/// Two feet on flat ground (z = 0), placed and turned at random, friction 1, limits `limit` N.
pub fn two_feet(r: &mut impl Rng, limit: f64) -> (Stance, Vec<Vector2<f64>>) {
    let mut contacts = Vec::new();
    let mut corners = Vec::new();
    let bodies = vec![
        Body {
            name: "r_foot".into(),
            force_limit: limit,
            group: Group::Feet,
        },
        Body {
            name: "l_foot".into(),
            force_limit: limit,
            group: Group::Feet,
        },
    ];
    for (b, side) in [(0usize, -1.0), (1, 1.0)] {
        let (x, y, yaw) = (
            r.random_range(-0.15..0.15),
            side * r.random_range(0.06..0.2),
            r.random_range(-0.5..0.5),
        );
        for p in sole(x, y, yaw) {
            corners.push(p);
            contacts.push(Contact {
                position: Vector3::new(p.x, p.y, 0.0),
                normal: Vector3::z(),
                mu: 1.0,
                body: b,
            });
        }
    }
    (
        Stance {
            bodies,
            contacts,
            edges: 4,
        },
        corners,
    )
}

/// What the contacts must supply for a robot of `MASS` with its COM at `com` (gravity −z).
pub fn required_for(com: Vector3<f64>) -> Wrench {
    -gravity_wrench(MASS, &com, &Vector3::new(0.0, 0.0, -G))
}

/// `bodies` bodies of 1-4 contacts each around the origin, normals tilted up to 60° from a random
/// direction per body, friction 0.2-1, limits 50-600 N.
pub fn random_stance(r: &mut impl Rng, bodies: usize, max_contacts: usize) -> Stance {
    let mut s = Stance {
        bodies: Vec::new(),
        contacts: Vec::new(),
        edges: 4,
    };
    for b in 0..bodies {
        s.bodies.push(Body {
            name: format!("b{b}"),
            force_limit: r.random_range(50.0..600.0),
            group: if b % 2 == 0 {
                Group::Feet
            } else {
                Group::Fingers
            },
        });
        let centre = Vector3::new(
            r.random_range(-0.5..0.5),
            r.random_range(-0.5..0.5),
            r.random_range(-0.8..0.3),
        );
        let axis = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(0.2..1.0),
        )
        .normalize();
        let mu = r.random_range(0.2..1.0);
        for _ in 0..r.random_range(1..=max_contacts) {
            let tilt = Rotation3::new(Vector3::new(
                r.random_range(-0.5..0.5),
                r.random_range(-0.5..0.5),
                0.0,
            ));
            let offset = Vector3::new(
                r.random_range(-0.1..0.1),
                r.random_range(-0.1..0.1),
                r.random_range(-0.05..0.05),
            );
            s.contacts.push(Contact {
                position: centre + offset,
                normal: (tilt * axis).normalize(),
                mu,
                body: b,
            });
        }
    }
    s
}

/// A wrench near the edge of what `stance` can supply: a random non-negative combination of its
/// scaled edge wrenches, rescaled by 0.3-1.7 of a sum that uses each body about once.
pub fn random_required(r: &mut impl Rng, stance: &Stance) -> Wrench {
    let mut w = Wrench::zeros();
    let per_body = stance.contacts_per_body();
    for (i, c) in stance.contacts.iter().enumerate() {
        for j in 0..stance.edges {
            let share = r.random_range(0.0..1.0) / (per_body[c.body] * stance.edges) as f64 * 2.0;
            w += stance.edge_wrench(i, j) * stance.bodies[c.body].force_limit * share;
        }
    }
    w * r.random_range(0.3..1.7)
}
