//! ZMP and support polygon for coplanar (flat-ground) contacts, and CoP from foot FT sensors.

use nalgebra::{Vector2, Vector3};

use crate::stance::Wrench;

/// The ZMP on the horizontal plane `z = ground_z`: the point about which the `required` contact
/// wrench (about the origin) has no horizontal moment. `None` when it asks for no upward force
/// (the robot would have to be pulled down, or is falling freely).
pub fn zmp(required: &Wrench, ground_z: f64) -> Option<Vector2<f64>> {
    let (f, m) = (required.fixed_rows::<3>(0), required.fixed_rows::<3>(3));
    if f.z <= 1e-9 {
        return None;
    }
    // m = p × f + (0, 0, τz) with p = (x, y, ground_z), solved for x and y.
    Some(Vector2::new(
        (ground_z * f.x - m.y) / f.z,
        (m.x + ground_z * f.y) / f.z,
    ))
}

/// The convex hull of `points`, counter-clockwise, without collinear points (Andrew's monotone
/// chain: a dozen lines, so no geometry crate for it).
pub fn support_polygon(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop(); // the last point starts the other chain
    }
    hull
}

/// The signed distance from `p` to the polygon's boundary, m: positive inside, negative outside
/// (the stability margin of the ZMP). A polygon of fewer than 3 points has no inside.
pub fn polygon_margin(polygon: &[Vector2<f64>], p: &Vector2<f64>) -> f64 {
    if polygon.len() < 3 {
        return polygon
            .iter()
            .map(|q| -(q - p).norm())
            .fold(f64::NEG_INFINITY, f64::max)
            .min(0.0);
    }
    let mut inside = f64::INFINITY;
    let mut outside: f64 = 0.0;
    for k in 0..polygon.len() {
        let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
        let edge = b - a;
        let d = edge.perp(&(p - a)) / edge.norm(); // > 0: left of the edge, inside a CCW polygon
        inside = inside.min(d);
        if d < 0.0 {
            // Outside this edge: the distance to the segment.
            let t = ((p - a).dot(&edge) / edge.norm_squared()).clamp(0.0, 1.0);
            outside = outside.max((a + edge * t - p).norm());
        }
    }
    if inside >= 0.0 { inside } else { -outside }
}

/// The centre of pressure under a foot from its FT sensor: `force` and `torque` as the sensor
/// measures them (N, N·m, what the ground applies, in the sensor's frame), the sole `depth`
/// below the sensor, m. Returns the CoP in the sensor's frame on the sole plane, or `None` when
/// the foot carries (almost) no load.
pub fn cop_from_ft(
    force: &Vector3<f64>,
    torque: &Vector3<f64>,
    depth: f64,
    min_load: f64,
) -> Option<Vector3<f64>> {
    if force.z <= min_load {
        return None;
    }
    // The moment about the sensor of a force f at p = (x, y, −depth) plus a free moment about z.
    let x = (-torque.y - depth * force.x) / force.z;
    let y = (torque.x - depth * force.y) / force.z;
    Some(Vector3::new(x, y, -depth))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stance::gravity_wrench;

    #[test]
    fn the_static_zmp_is_the_com_projection() {
        let com = Vector3::new(0.04, -0.02, 0.8);
        let req = -gravity_wrench(50.0, &com, &Vector3::new(0.0, 0.0, -crate::G));
        let z = zmp(&req, 0.0).unwrap();
        assert!((z - Vector2::new(0.04, -0.02)).norm() < 1e-12);
        // On a plane 0.1 m down, the same (gravity is vertical).
        assert!((zmp(&req, -0.1).unwrap() - z).norm() < 1e-12);
    }

    #[test]
    fn polygon_hull_and_margin() {
        let pts: Vec<Vector2<f64>> = [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (0.5, 0.0),
        ]
        .iter()
        .map(|(x, y)| Vector2::new(*x, *y))
        .collect();
        let h = support_polygon(&pts);
        assert_eq!(h.len(), 4);
        assert!((polygon_margin(&h, &Vector2::new(0.5, 0.4)) - 0.4).abs() < 1e-12);
        assert!((polygon_margin(&h, &Vector2::new(1.5, 0.5)) + 0.5).abs() < 1e-12);
        assert!((polygon_margin(&h, &Vector2::new(2.0, 2.0)) + 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn cop_of_a_point_load() {
        // 100 N pushing up at (0.03, −0.01) on a sole 0.05 m below the sensor.
        let (p, f) = (
            Vector3::new(0.03, -0.01, -0.05),
            Vector3::new(2.0, 1.0, 100.0),
        );
        let cop = cop_from_ft(&f, &p.cross(&f), 0.05, 5.0).unwrap();
        assert!((cop - p).norm() < 1e-12);
        assert_eq!(
            cop_from_ft(&Vector3::new(0.0, 0.0, 1.0), &Vector3::zeros(), 0.05, 5.0),
            None
        );
    }
}
