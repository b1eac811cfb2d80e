//! The exact method against the ZMP criterion, against clarabel, and against Algorithm 6.1.

mod common;
#[path = "common/reference.rs"]
mod reference;

use common::*;
use hubo_stability::zmp::{polygon_margin, support_polygon, zmp};
use hubo_stability::{Caps, Exact, Group, Wrench};
use nalgebra::Vector3;
use rand::Rng;
use reference::clarabel_scale;

#[test]
fn on_flat_ground_exact_is_the_zmp_inside_the_support_polygon() {
    let mut r = rng(1);
    let mut exact = Exact::new();
    let (mut inside, mut outside) = (0, 0);
    for case in 0..2000 {
        // Ample friction and strength: only geometry decides.
        let (stance, corners) = two_feet(&mut r, 1e5);
        let com = Vector3::new(
            r.random_range(-0.3..0.3),
            r.random_range(-0.35..0.35),
            r.random_range(0.5..1.0),
        );
        let req = required_for(com);
        let polygon = support_polygon(&corners);
        let margin = polygon_margin(&polygon, &zmp(&req, 0.0).unwrap());
        if margin.abs() < 1e-6 {
            continue; // on the edge: either answer is right
        }
        let s = exact.check(&stance, &req, Caps::PerBody);
        assert_eq!(
            s.stable,
            margin > 0.0,
            "case {case}: COM {com:?}, ZMP margin {margin} m, exact {s:?}"
        );
        if margin > 0.0 {
            inside += 1
        } else {
            outside += 1
        }
    }
    assert!(
        inside > 300 && outside > 300,
        "{inside} inside, {outside} outside: too few of one kind"
    );
}

#[test]
fn the_dedicated_simplex_agrees_with_clarabel_on_thousands_of_random_stances() {
    let mut r = rng(2);
    let mut exact = Exact::new();
    let (mut stable, mut unstable, mut impossible) = (0, 0, 0);
    for case in 0..3000 {
        let bodies = r.random_range(1..=5);
        let stance = random_stance(&mut r, bodies, 4);
        // Mostly near the edge of what the contacts can do; every fifth wrench from anywhere
        // (often one no contact force can give).
        let req = if case % 5 == 4 {
            Wrench::from_fn(|_, _| r.random_range(-300.0..300.0))
        } else {
            random_required(&mut r, &stance)
        };
        let caps = if case % 2 == 0 {
            Caps::PerBody
        } else {
            Caps::PerContact
        };
        let ours = exact.check(&stance, &req, caps);
        let reference = clarabel_scale(&stance, &req, caps, Some(1e-10));
        match (ours.scale, reference) {
            (Some(a), Some(b)) => assert!(
                (a - b).abs() <= 1e-5 * b.max(1.0),
                "case {case}: s* {a} vs clarabel {b}\n{stance:?}\n{req:?}"
            ),
            (None, None) => {}
            (a, b) => panic!("case {case}: s* {a:?} vs clarabel {b:?}\n{stance:?}\n{req:?}"),
        }
        match ours.scale {
            Some(s) if s <= 1.0 => stable += 1,
            Some(_) => unstable += 1,
            None => impossible += 1,
        }
        // The forces found support the wrench: each inside its pyramid, summing to `req`.
        if let Some(s) = ours.scale {
            let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
            for (c, force) in stance.contacts.iter().zip(&ours.forces) {
                f += force;
                m += c.position.cross(force);
                let normal = force.dot(&c.normal);
                assert!(
                    normal >= -1e-6
                        && (force - c.normal * normal).norm()
                            <= c.mu * normal * (1.0 + 1e-6) + 1e-6,
                    "case {case}: a force outside its cone"
                );
            }
            let total = Wrench::new(f.x, f.y, f.z, m.x, m.y, m.z);
            assert!(
                (total - req).norm() <= 1e-6 * req.norm().max(1.0),
                "case {case}: forces sum to {total:?}, not {req:?}"
            );
            for (bi, b) in stance.bodies.iter().enumerate() {
                let load: f64 = stance
                    .contacts
                    .iter()
                    .zip(&ours.forces)
                    .filter(|(c, _)| c.body == bi)
                    .map(|(c, f)| f.dot(&c.normal))
                    .sum();
                if caps == Caps::PerBody {
                    assert!(
                        load <= s * b.force_limit * (1.0 + 1e-6) + 1e-6,
                        "case {case}: body {bi} carries {load} N > {s} × {}",
                        b.force_limit
                    );
                }
            }
        }
    }
    eprintln!("{stable} stable, {unstable} unstable, {impossible} impossible at any scale");
    assert!(
        stable > 300 && unstable > 300 && impossible > 30,
        "{stable} / {unstable} / {impossible}: the cases do not cover every outcome"
    );
}

#[test]
fn one_lp_gives_the_scale_algorithm_6_1_bisects_for() {
    let mut r = rng(3);
    let mut exact = Exact::new();
    let mut compared = 0;
    for case in 0..300 {
        let bodies = r.random_range(2..=4);
        let stance = random_stance(&mut r, bodies, 3);
        let req = random_required(&mut r, &stance);
        let Some(s) = exact.check(&stance, &req, Caps::PerBody).scale else {
            continue;
        };
        // Algorithm 6.1: bisection on the scale between 0 and 50 with the feasibility check.
        if s > 50.0 {
            continue;
        }
        let (mut lo, mut hi, tol) = (0.0, 50.0, 1e-6);
        while hi - lo >= tol {
            let mid = (lo + hi) / 2.0;
            if exact.feasible_at(&stance, &req, Caps::PerBody, mid) {
                hi = mid
            } else {
                lo = mid
            }
        }
        assert!(
            (s - hi).abs() <= 2.0 * tol,
            "case {case}: LP s* {s}, bisection {hi}"
        );
        compared += 1;
    }
    assert!(compared > 200, "only {compared} cases compared");
}

#[test]
fn per_group_scales_and_disturbances_are_consistent() {
    let mut r = rng(4);
    let mut exact = Exact::new();
    for case in 0..500 {
        let stance = random_stance(&mut r, 4, 3);
        let req = random_required(&mut r, &stance);
        let all = exact.check(&stance, &req, Caps::PerBody);
        let feet = exact.group_scale(&stance, &req, Caps::PerBody, Group::Feet);
        let per_contact = exact.check(&stance, &req, Caps::PerContact);
        // Per-contact caps allow more: never a larger scale.
        if let Some(a) = all.scale {
            let b = per_contact.scale.expect("per-contact at least as strong");
            assert!(
                b <= a * (1.0 + 1e-7) + 1e-9,
                "case {case}: per-contact {b} > per-body {a}"
            );
        }
        // Scaling the feet alone: when the pose is stable as given, they need at most scale 1,
        // and when it is unstable, scaling only the feet needs at least what scaling all needs.
        match (all.scale, feet.scale) {
            (Some(a), Some(f)) if a <= 1.0 => {
                assert!(f <= 1.0 + 1e-7, "case {case}: stable, yet feet need {f}")
            }
            (Some(a), Some(f)) => assert!(
                f >= a * (1.0 - 1e-7),
                "case {case}: feet alone {f} < all {a}"
            ),
            _ => {}
        }
        // The largest disturbance: positive exactly when stable; at it, stability is marginal.
        let d = Wrench::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        match exact.max_disturbance(&stance, &req, Caps::PerBody, &d) {
            Some(alpha) if alpha.is_finite() => {
                assert!(
                    all.stable,
                    "case {case}: a disturbance margin {alpha} for an unstable pose"
                );
                // Just short of it the pose holds; just past it, it does not (the force limits or
                // the friction cones run out).
                assert!(
                    exact
                        .check(&stance, &(req + d * alpha * (1.0 - 1e-6)), Caps::PerBody)
                        .stable,
                    "case {case}: unstable short of the largest push {alpha}"
                );
                assert!(
                    !exact
                        .check(
                            &stance,
                            &(req + d * (alpha * (1.0 + 1e-6) + 1e-6)),
                            Caps::PerBody
                        )
                        .stable,
                    "case {case}: still stable past the largest push {alpha}"
                );
            }
            Some(_) => assert!(all.stable),
            None => assert!(
                !all.stable,
                "case {case}: stable, but no disturbance margin"
            ),
        }
    }
}
