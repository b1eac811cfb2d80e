//! The exact method: can forces inside each contact's friction pyramid, under each body's (or
//! each contact's) normal-force limit, supply the required wrench? That set of wrenches is the
//! full Minkowski sum of the bodies' wrench sets (thesis §6.5.1) — decided here as one small LP
//! instead of enumerating 96 M points. Variables: `c_ij ≥ 0`, the normal force carried by edge j
//! of contact i (its force is `c_ij e_ij`), and a scale `s ≥ 0` on the force limits:
//!
//! ```text
//! minimise s   subject to   Σ c_ij (e_ij, r_i × e_ij) = required,   Σ_{ij ∈ cap} c_ij ≤ s F_cap
//! ```
//!
//! `s*` is the smallest limit scale that keeps the pose stable (stable ⇔ `s* ≤ 1`), which
//! replaces Algorithm 6.1's bisection; scaling only one group's caps gives Table 6.4's per-group
//! scale; a variant maximises a disturbance along a direction.
//!
//! The thesis's partial Minkowski sums of depth k (§6.5.1) are the same LP with one more row,
//! `Σ_b (Σ_{ij ∈ b} c_ij) / F_b ≤ k` ([`Exact::within_partial_sum`]). Why that is exactly the
//! hull of the enumerated sums: the rows on `c` (one per body, plus that one over all bodies) are
//! a laminar family, so the constraint matrix is totally unimodular and every vertex of
//! `{c ≥ 0, Σ_b c ≤ F_b, Σ_b c / F_b ≤ k}` (in units of `F_b`) is integral — at most one edge of
//! each body at its full limit, at most k bodies: precisely the points `hull::minkowski_points`
//! enumerates (with the origin). A linear map takes a polytope to the hull of its vertices'
//! images, so membership is one LP at any depth, with no enumeration and no point budget.

use nalgebra::Vector3;

use crate::simplex::{LpError, Simplex};
use crate::stance::{Group, Stance, Wrench};

/// What one cap bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Caps {
    /// A body's contacts share its limit (the thesis's per-body sets).
    PerBody,
    /// Every contact may take its body's whole limit on its own.
    PerContact,
}

/// The outcome of a check.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The smallest scale of the (selected) force limits that still balances the required
    /// wrench; `None` when no scale does (friction or geometry cannot supply it at all).
    pub scale: Option<f64>,
    /// `scale ≤ 1`: the pose is stable with the limits as given.
    pub stable: bool,
    /// A supporting force per contact, N (at `scale`; empty when `scale` is `None`).
    pub forces: Vec<Vector3<f64>>,
}

/// What the LP scales.
#[derive(Clone, Copy)]
enum Scaled {
    /// Every cap: `Σ c ≤ s F`.
    All,
    /// Only the caps of bodies in this group; the rest are fixed at `F`.
    Group(Group),
    /// None: caps fixed at `k F` and the objective is 0 (a feasibility check).
    Fixed(f64),
}

/// The exact method, with its LP workspace (reused: no allocation once warmed up).
#[derive(Debug, Default, Clone)]
pub struct Exact {
    lp: Simplex,
    c: Vec<f64>,
    a_eq: Vec<f64>,
    b_eq: Vec<f64>,
    a_le: Vec<f64>,
    b_le: Vec<f64>,
}

impl Exact {
    /// A new workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// `s*` for all force limits, and whether the pose is stable.
    pub fn check(&mut self, stance: &Stance, required: &Wrench, caps: Caps) -> Solution {
        self.solve(stance, required, caps, Scaled::All, None, None)
    }

    /// `s*` when only the limits of `group` are scaled (the others as given); `scale` is 0 when
    /// the other bodies alone suffice.
    pub fn group_scale(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        caps: Caps,
        group: Group,
    ) -> Solution {
        self.solve(stance, required, caps, Scaled::Group(group), None, None)
    }

    /// Whether the pose is stable with every limit multiplied by `k` (Algorithm 6.1's check).
    pub fn feasible_at(&mut self, stance: &Stance, required: &Wrench, caps: Caps, k: f64) -> bool {
        self.solve(stance, required, caps, Scaled::Fixed(k), None, None)
            .scale
            .is_some()
    }

    /// The largest `α` such that `required + α·direction` can still be supplied with the limits
    /// as given (`direction` a wrench, e.g. a unit push `(1, 0, 0, 0, 0, 0)` N); `None` when even
    /// `required` cannot; infinite when nothing bounds it.
    pub fn max_disturbance(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        caps: Caps,
        direction: &Wrench,
    ) -> Option<f64> {
        // A push can also rescue an unstable pose: the α that work need not include 0.
        if !self.feasible_at(stance, required, caps, 1.0) {
            return None;
        }
        self.disturbance(stance, required, caps, direction)
    }

    /// [`Exact::check`], and for a stable pose also [`Exact::max_disturbance`] (two LPs, not three).
    pub fn check_with_margin(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        caps: Caps,
        direction: &Wrench,
    ) -> (Solution, Option<f64>) {
        let s = self.check(stance, required, caps);
        let margin = if s.stable {
            self.disturbance(stance, required, caps, direction)
        } else {
            None
        };
        (s, margin)
    }

    /// The largest `α` along `direction` with the limits as given (the LP alone, no check first).
    fn disturbance(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        caps: Caps,
        direction: &Wrench,
    ) -> Option<f64> {
        self.solve(
            stance,
            required,
            caps,
            Scaled::Fixed(1.0),
            Some(direction),
            None,
        )
        .scale
    }

    /// Whether `required` is inside the thesis's partial Minkowski sum of depth `depth` (≥ 1):
    /// the hull of every sum of one limit-scaled edge wrench from each of at most `depth`
    /// distinct bodies, and the origin (depth 1 is the linear combination; depth ≥ the number of
    /// bodies is [`Exact::check`] with per-body caps). `None` when a body's limit is infinite
    /// (its set has no vertices, as for the hull methods) or `depth` is 0.
    pub fn within_partial_sum(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        depth: usize,
    ) -> Option<bool> {
        if depth == 0 || stance.bodies.iter().any(|b| !b.force_limit.is_finite()) {
            return None;
        }
        let s = self.solve(
            stance,
            required,
            Caps::PerBody,
            Scaled::Fixed(1.0),
            None,
            Some(depth as f64),
        );
        Some(s.stable)
    }

    /// Pivots of the last LP (for benchmarks).
    pub fn last_pivots(&self) -> usize {
        self.lp.pivots
    }

    fn solve(
        &mut self,
        stance: &Stance,
        required: &Wrench,
        caps: Caps,
        scaled: Scaled,
        direction: Option<&Wrench>,
        depth: Option<f64>,
    ) -> Solution {
        let e = stance.edges;
        let nc = stance.contacts.len() * e;
        let n = nc + 1; // edges, then s (or α)
        // Work in units of the required wrench (forces of order 1), so tolerances are relative.
        let unit = required
            .fixed_rows::<3>(0)
            .norm()
            .max(required.fixed_rows::<3>(3).norm())
            .max(1e-9);
        self.c.clear();
        self.c.resize(n, 0.0);
        self.a_eq.clear();
        self.a_eq.resize(6 * n, 0.0);
        self.b_eq.clear();
        self.b_eq.extend(required.iter().map(|v| v / unit));
        for i in 0..stance.contacts.len() {
            for j in 0..e {
                let w = stance.edge_wrench(i, j);
                for r in 0..6 {
                    self.a_eq[r * n + i * e + j] = w[r];
                }
            }
        }
        match (scaled, direction) {
            (_, Some(d)) => {
                // Contacts supply required + α d: Σ c w − α d = required; maximise α.
                for r in 0..6 {
                    self.a_eq[r * n + nc] = -d[r] / unit;
                }
                self.c[nc] = -1.0;
            }
            (Scaled::Fixed(_), None) => {}
            _ => self.c[nc] = 1.0,
        }
        // One cap row per body (or per contact) with a finite limit.
        self.a_le.clear();
        self.b_le.clear();
        let rows = match caps {
            Caps::PerBody => stance.bodies.len(),
            Caps::PerContact => stance.contacts.len(),
        };
        for k in 0..rows {
            let body = match caps {
                Caps::PerBody => k,
                Caps::PerContact => stance.contacts[k].body,
            };
            let b = &stance.bodies[body];
            if !b.force_limit.is_finite() {
                continue;
            }
            let limit = b.force_limit / unit;
            let start = self.a_le.len();
            self.a_le.resize(start + n, 0.0);
            for (i, c) in stance.contacts.iter().enumerate() {
                let member = match caps {
                    Caps::PerBody => c.body == k,
                    Caps::PerContact => i == k,
                };
                if member {
                    self.a_le[start + i * e..start + (i + 1) * e].fill(1.0);
                }
            }
            let scales = match scaled {
                Scaled::All => true,
                Scaled::Group(g) => b.group == g,
                Scaled::Fixed(_) => false,
            };
            if scales && direction.is_none() {
                self.a_le[start + nc] = -limit;
                self.b_le.push(0.0);
            } else {
                let k = if let Scaled::Fixed(k) = scaled {
                    k
                } else {
                    1.0
                };
                self.b_le.push(k * limit);
            }
        }
        if let Some(k) = depth {
            // The partial sum's row: each body's load as a fraction of its limit, summed ≤ k.
            let start = self.a_le.len();
            self.a_le.resize(start + n, 0.0);
            for (i, c) in stance.contacts.iter().enumerate() {
                let fraction = unit / stance.bodies[c.body].force_limit;
                self.a_le[start + i * e..start + (i + 1) * e].fill(fraction);
            }
            self.b_le.push(k);
        }
        let result = self
            .lp
            .solve(&self.c, &self.a_eq, &self.b_eq, &self.a_le, &self.b_le);
        let scale = match (result, direction, scaled) {
            (Ok(_), Some(_), _) => Some(self.lp.x[nc]), // α is in the units of `direction`
            (Err(LpError::Unbounded), Some(_), _) => Some(f64::INFINITY),
            (Ok(_), None, Scaled::Fixed(k)) => Some(k),
            (Ok(z), None, _) => Some(z.max(0.0) + 0.0), // + 0.0: never −0
            (Err(_), _, _) => None,
        };
        let forces = match scale {
            Some(v) if v.is_finite() => (0..stance.contacts.len())
                .map(|i| {
                    (0..e)
                        .map(|j| stance.edge(i, j) * self.lp.x[i * e + j] * unit)
                        .sum()
                })
                .collect(),
            _ => Vec::new(),
        };
        // A tolerance for the LP's own rounding at the boundary.
        let stable = matches!(scaled, Scaled::Fixed(_)) && scale.is_some()
            || scale.is_some_and(|s| s <= 1.0 + 1e-9);
        Solution {
            scale,
            stable,
            forces,
        }
    }
}
