//! The thesis's hull methods against the exact LP: the set relations between them.

mod common;

use common::*;
use hubo_stability::hull::{Hull, linear_points, minkowski_points, minkowski_size};
use hubo_stability::{Caps, Exact, Stance};
use rand::Rng;

/// The exact per-body check with the scale `s*` known: stable with margin (not on the boundary).
fn exact_scale(
    exact: &mut Exact,
    stance: &Stance,
    req: &hubo_stability::Wrench,
    caps: Caps,
) -> Option<f64> {
    exact.check(stance, req, caps).scale
}

#[test]
fn linear_within_exact_per_body_within_per_contact_within_n_times_linear() {
    let mut r = rng(5);
    let mut exact = Exact::new();
    let mut seen = [0usize; 4]; // wrenches inside: linear, per body, per contact, N × linear
    for case in 0..200 {
        let bodies = r.random_range(2..=3);
        let stance = random_stance(&mut r, bodies, 2);
        let n = stance.contacts.len() as f64;
        let pts = linear_points(&stance).unwrap();
        let Ok(linear) = Hull::new(&pts) else {
            continue;
        };
        let big = Hull::new(&pts.iter().map(|p| p * n).collect::<Vec<_>>()).unwrap();
        for _ in 0..20 {
            let req = random_required(&mut r, &stance) * r.random_range(0.2..1.5);
            let (lin, nlin) = (linear.margin(&req), big.margin(&req));
            let body = exact_scale(&mut exact, &stance, &req, Caps::PerBody);
            let contact = exact_scale(&mut exact, &stance, &req, Caps::PerContact);
            // Compare away from boundaries (a relative tolerance on each side).
            let inside = |s: Option<f64>| s.is_some_and(|s| s < 1.0 - 1e-6);
            let outside = |s: Option<f64>| s.is_none_or(|s| s > 1.0 + 1e-6);
            if lin > 1e-6 * req.norm() {
                assert!(
                    inside(body),
                    "case {case}: inside the linear hull, but per-body s* = {body:?}"
                );
            }
            if inside(body) {
                assert!(
                    !outside(contact),
                    "case {case}: per-body stable, per-contact s* = {contact:?}"
                );
            }
            if inside(contact) {
                assert!(
                    nlin > -1e-6 * req.norm(),
                    "case {case}: per-contact stable, outside N × linear ({nlin})"
                );
            }
            for (k, yes) in [lin > 0.0, inside(body), inside(contact), nlin > 0.0]
                .into_iter()
                .enumerate()
            {
                seen[k] += usize::from(yes);
            }
        }
    }
    eprintln!(
        "inside: linear {}, per body {}, per contact {}, N × linear {}",
        seen[0], seen[1], seen[2], seen[3]
    );
    // The sets differ: each is reached by some wrench the smaller one misses.
    assert!(
        seen[0] < seen[1] && seen[1] < seen[2] && seen[2] < seen[3],
        "{seen:?}"
    );
}

#[test]
fn partial_minkowski_sums_grow_with_depth_and_reach_exact_at_full_depth() {
    let mut r = rng(6);
    let mut exact = Exact::new();
    let mut inside_by_depth = [0usize; 3];
    let mut compared = 0;
    for case in 0..60 {
        // Three bodies of one or two contacts: the full sum has at most 9³ points.
        let stance = random_stance(&mut r, 3, 2);
        let hulls: Vec<Hull> = match (1..=3)
            .map(|k| Hull::new(&minkowski_points(&stance, k, 1_000_000).unwrap().0))
            .collect::<Result<Vec<_>, _>>()
        {
            Ok(h) => h,
            Err(_) => continue,
        };
        assert_eq!(
            minkowski_points(&stance, 3, 1_000_000).unwrap().0.len() as u64,
            minkowski_size(&stance, 3)
        );
        for _ in 0..30 {
            let req = random_required(&mut r, &stance);
            let m: Vec<f64> = hulls.iter().map(|h| h.margin(&req)).collect();
            let tol = 1e-7 * req.norm();
            // Monotone in depth.
            assert!(
                !((m[0] > tol && m[1] < -tol) || (m[1] > tol && m[2] < -tol)),
                "case {case}: margins by depth {m:?}"
            );
            // Full depth is the exact per-body set.
            let s = exact.check(&stance, &req, Caps::PerBody).scale;
            if m[2] > tol {
                assert!(
                    s.is_some_and(|s| s <= 1.0 + 1e-6),
                    "case {case}: in the full sum, exact s* = {s:?}"
                );
            }
            if m[2] < -tol {
                assert!(
                    s.is_none_or(|s| s >= 1.0 - 1e-6),
                    "case {case}: outside the full sum, exact s* = {s:?}"
                );
            }
            for (k, v) in m.iter().enumerate() {
                inside_by_depth[k] += usize::from(*v > 0.0);
            }
            compared += 1;
        }
    }
    eprintln!("inside by depth 1, 2, 3: {inside_by_depth:?} of {compared}");
    assert!(compared > 1000, "only {compared} compared");
    assert!(
        inside_by_depth[0] < inside_by_depth[1] && inside_by_depth[1] < inside_by_depth[2],
        "{inside_by_depth:?}"
    );
}

#[test]
fn a_point_budget_stops_the_sum_early_with_a_subset() {
    let mut r = rng(7);
    let stance = random_stance(&mut r, 4, 2);
    let (all, complete) = minkowski_points(&stance, 4, usize::MAX).unwrap();
    assert!(complete);
    let (some, complete) = minkowski_points(&stance, 4, 100).unwrap();
    assert!(!complete && some.len() == 100);
    assert!(some.iter().all(|p| all.contains(p)));
}

#[test]
fn the_partial_sum_lp_decides_what_the_enumerated_hull_does_at_every_depth() {
    let mut r = rng(8);
    let mut exact = Exact::new();
    // [depth-1][inside, outside] agreements, and cases too near a facet to compare.
    let mut agreed = [[0usize; 2]; 4];
    let mut near = 0;
    for case in 0..30 {
        // Four bodies of one contact each: the full sum has 5⁴ points (qhull is quick on them).
        let stance = random_stance(&mut r, 4, 1);
        let Ok(hulls) = (1..=4)
            .map(|k| Hull::new(&minkowski_points(&stance, k, usize::MAX).unwrap().0))
            .collect::<Result<Vec<_>, _>>()
        else {
            continue;
        };
        for _ in 0..25 {
            let req = random_required(&mut r, &stance);
            for (k, hull) in hulls.iter().enumerate() {
                let margin = hull.margin(&req);
                if margin.abs() < 1e-6 * req.norm() {
                    near += 1;
                    continue;
                }
                let lp = exact.within_partial_sum(&stance, &req, k + 1);
                assert_eq!(
                    lp,
                    Some(margin > 0.0),
                    "case {case}, depth {}: hull margin {margin}",
                    k + 1
                );
                agreed[k][usize::from(margin < 0.0)] += 1;
            }
            // At full depth it is the exact per-body check.
            let full = exact.within_partial_sum(&stance, &req, 4);
            let s = exact.check(&stance, &req, Caps::PerBody).scale;
            if s.is_none_or(|s| (s - 1.0).abs() > 1e-6) {
                assert_eq!(
                    full,
                    Some(s.is_some_and(|s| s < 1.0)),
                    "case {case}: s* {s:?}"
                );
            }
        }
    }
    eprintln!("agreed by depth [inside, outside]: {agreed:?}; {near} too near a facet");
    // Both answers occur at every depth, so the comparison can fail either way.
    assert!(
        agreed.iter().all(|a| a[0] >= 20 && a[1] >= 20),
        "{agreed:?}"
    );
}

#[test]
fn a_partial_sum_needs_finite_limits_and_a_depth() {
    let mut r = rng(9);
    let mut stance = random_stance(&mut r, 2, 2);
    let req = random_required(&mut r, &stance);
    let mut exact = Exact::new();
    assert_eq!(exact.within_partial_sum(&stance, &req, 0), None);
    stance.bodies[1].force_limit = f64::INFINITY;
    assert_eq!(exact.within_partial_sum(&stance, &req, 2), None);
}

#[test]
fn a_frictionless_flat_stance_is_named_degenerate_not_a_qhull_failure() {
    let mut r = rng(10);
    let (mut stance, _) = two_feet(&mut r, 500.0);
    for c in &mut stance.contacts {
        c.mu = 0.0; // every wrench is a vertical force: a 3-D set in 6-D
    }
    let err = Hull::new(&linear_points(&stance).unwrap()).unwrap_err();
    assert!(
        matches!(err, hubo_stability::hull::HullError::Degenerate(_)),
        "{err}"
    );
}
