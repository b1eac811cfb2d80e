//! The thesis's hull methods: the CWS as the 6-D convex hull (qhull) of contact wrenches, with the
//! interior test `V·x + b ≤ 0` (eq. 6.6).
//!
//! - [`linear_points`]: the linear combination of every contact's pyramid edges, each scaled by its
//!   body's force limit (§6.3; needs limits scaled ×6–7 on a ladder, Table 6.4);
//! - [`minkowski_points`]: partial Minkowski sums of depth k over bodies (§6.5.1, §6.6 "sum
//!   depth"): every sum of one scaled edge wrench from each of at most k distinct bodies. Depth 1 is
//!   the linear method; depth = number of bodies is the full Minkowski sum, the same set the exact
//!   LP decides with per-body caps. A point budget stops the enumeration early, giving a subset
//!   (a conservative estimate), as the thesis's sequential sum could be aborted.

use crate::stance::{Stance, Wrench};

/// Why a hull cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HullError {
    /// A body's force limit is infinite: its wrench set has no finite vertices.
    #[error("body '{0}' has an infinite force limit: the hull methods need finite limits")]
    InfiniteLimit(String),
    /// The wrenches do not span 6-D (e.g. no friction on flat ground): the set has no interior,
    /// so no wrench is strictly inside.
    #[error("the contact wrenches do not span 6-D: {0}")]
    Degenerate(String),
    /// qhull gave up on a set that does span 6-D: its floating point could not resolve it (seen
    /// on ladder stances, whose soles' limits are 50× the phalanges': a "wide facet", #8). The
    /// LP form (`Exact::within_partial_sum`) decides the same set without it.
    #[error("qhull could not build the hull: {0}")]
    Qhull(String),
}

/// A 6-D convex hull as its facet planes `n·x + offset ≤ 0` (outward unit normals).
#[derive(Debug, Clone)]
pub struct Hull {
    planes: Vec<([f64; 6], f64)>,
    /// Points it was built from.
    pub points: usize,
}

impl Hull {
    /// The hull of `points` (qhull, with "Qt": triangulated output).
    pub fn new(points: &[Wrench]) -> Result<Self, HullError> {
        let qh = qhull::Qh::builder()
            .compute(true)
            .capture_stderr(true)
            .capture_stdout(true)
            .build_from_iter(
                points
                    .iter()
                    .map(|p| p.iter().copied().collect::<Vec<f64>>()),
            )
            .map_err(|e| {
                let what = e.to_string().lines().next().unwrap_or("").to_owned();
                match e.kind.error_code() {
                    // qh_ERRinput (no initial simplex: a flat set), qh_ERRsingular.
                    1 | 2 => HullError::Degenerate(what),
                    3 => HullError::Qhull(format!("a precision error ({what})")),
                    8 => HullError::Qhull(format!(
                        "a wide facet, from nearly adjacent points ({what})"
                    )),
                    _ => HullError::Qhull(what),
                }
            })?;
        let planes = qh
            .facets()
            .filter_map(|f| {
                let n = f.normal()?;
                let mut a = [0.0; 6];
                a.copy_from_slice(&n[..6]);
                Some((a, f.offset()))
            })
            .collect();
        Ok(Self {
            planes,
            points: points.len(),
        })
    }

    /// Facets.
    pub fn facets(&self) -> usize {
        self.planes.len()
    }

    /// The smallest distance from `w` to a facet plane, positive inside (eq. 6.6 with a margin):
    /// `w` is interior when it is > 0. Mixed units (N and N·m), as the thesis's test.
    pub fn margin(&self, w: &Wrench) -> f64 {
        self.planes
            .iter()
            .map(|(n, off)| -(n.iter().zip(w.iter()).map(|(a, b)| a * b).sum::<f64>() + off))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether `w` is strictly inside.
    pub fn contains(&self, w: &Wrench) -> bool {
        self.margin(w) > 0.0
    }
}

/// The scaled edge wrenches of every contact of each body: `F_b · (e_ij, r_i × e_ij)`.
fn body_wrenches(stance: &Stance) -> Result<Vec<Vec<Wrench>>, HullError> {
    let mut out = vec![Vec::new(); stance.bodies.len()];
    for (i, c) in stance.contacts.iter().enumerate() {
        let b = &stance.bodies[c.body];
        if !b.force_limit.is_finite() {
            return Err(HullError::InfiniteLimit(b.name.clone()));
        }
        for j in 0..stance.edges {
            out[c.body].push(stance.edge_wrench(i, j) * b.force_limit);
        }
    }
    Ok(out)
}

/// The linear method's points: the origin and every scaled edge wrench.
pub fn linear_points(stance: &Stance) -> Result<Vec<Wrench>, HullError> {
    let mut pts = vec![Wrench::zeros()];
    pts.extend(body_wrenches(stance)?.into_iter().flatten());
    Ok(pts)
}

/// Points of the partial Minkowski sum of depth `depth`, at most `budget` of them; `complete` is
/// false when the budget stopped it (the points are then a subset).
pub fn minkowski_points(
    stance: &Stance,
    depth: usize,
    budget: usize,
) -> Result<(Vec<Wrench>, bool), HullError> {
    let sets: Vec<Vec<Wrench>> = body_wrenches(stance)?
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect();
    let mut pts = vec![Wrench::zeros()];
    // Depth-first over increasing body indices: each partial sum extended by one point of a
    // later body, while fewer than `depth` bodies are in it.
    fn extend(
        sets: &[Vec<Wrench>],
        from: usize,
        sum: Wrench,
        used: usize,
        depth: usize,
        budget: usize,
        pts: &mut Vec<Wrench>,
    ) -> bool {
        for b in from..sets.len() {
            for w in &sets[b] {
                if pts.len() >= budget {
                    return false;
                }
                let s = sum + w;
                pts.push(s);
                if used + 1 < depth && !extend(sets, b + 1, s, used + 1, depth, budget, pts) {
                    return false;
                }
            }
        }
        true
    }
    let complete = extend(&sets, 0, Wrench::zeros(), 0, depth.max(1), budget, &mut pts);
    Ok((pts, complete))
}

/// How many points the partial sum of depth `depth` has (without the budget), saturating.
pub fn minkowski_size(stance: &Stance, depth: usize) -> u64 {
    let sizes: Vec<u64> = stance
        .contacts_per_body()
        .iter()
        .filter(|n| **n > 0)
        .map(|n| (n * stance.edges) as u64)
        .collect();
    // Elementary symmetric sums e_1..e_depth of the set sizes, plus the origin.
    let mut e = vec![0u64; depth.max(1) + 1];
    e[0] = 1;
    for s in sizes {
        for k in (1..e.len()).rev() {
            e[k] = e[k].saturating_add(e[k - 1].saturating_mul(s));
        }
    }
    e.iter().fold(0u64, |a, b| a.saturating_add(*b))
}
