//! A dense two-phase simplex for the exact method's small LPs (6 equality rows, one cap row per
//! body, tens to a hundred columns). Written here, not taken from an LP crate, for speed: those
//! build sparse factorizations and allocate on every solve, while this reuses one tableau. It is
//! tested against clarabel on thousands of random stances (`tests/exact.rs`).
//!
//! Problem: minimise `c·x` subject to `A_eq x = b_eq`, `A_le x ≤ b_le` (with `b_le ≥ 0`), `x ≥ 0`.

/// Why there is no optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LpError {
    /// No `x` satisfies the constraints.
    #[error("infeasible")]
    Infeasible,
    /// The objective decreases without bound.
    #[error("unbounded")]
    Unbounded,
    /// Too many pivots (a numerical problem; should not happen).
    #[error("iteration limit")]
    IterationLimit,
    /// A `≤` row with a negative right-hand side (not supported here).
    #[error("negative right-hand side of a ≤ row")]
    NegativeBound,
}

/// Pivot tolerance, in the problem's (normalised) units.
const EPS: f64 = 1e-10;
/// Phase-1 residual above which the problem counts as infeasible.
const FEASIBILITY_TOL: f64 = 1e-8;

/// The reusable workspace; its buffers grow to the largest problem seen and are kept.
#[derive(Debug, Default, Clone)]
pub struct Simplex {
    t: Vec<f64>,
    basis: Vec<usize>,
    /// The optimum of the last solve (structural columns).
    pub x: Vec<f64>,
    /// Pivots of the last solve (both phases).
    pub pivots: usize,
    width: usize,
}

impl Simplex {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves the problem; `a_eq` is `b_eq.len() × n` and `a_le` is `b_le.len() × n`, row-major.
    /// Returns the optimal objective; the optimum is in `self.x`.
    pub fn solve(
        &mut self,
        c: &[f64],
        a_eq: &[f64],
        b_eq: &[f64],
        a_le: &[f64],
        b_le: &[f64],
    ) -> Result<f64, LpError> {
        let n = c.len();
        let (me, ml) = (b_eq.len(), b_le.len());
        debug_assert_eq!(a_eq.len(), me * n);
        debug_assert_eq!(a_le.len(), ml * n);
        if b_le.iter().any(|b| *b < 0.0) {
            return Err(LpError::NegativeBound);
        }
        let m = ml + me;
        // Columns: structural, slacks (≤ rows), artificials (= rows), right-hand side.
        let cols = n + ml + me;
        let w = cols + 1;
        self.width = w;
        self.pivots = 0;
        self.t.clear();
        self.t.resize((m + 1) * w, 0.0);
        self.basis.clear();
        self.basis.resize(m, 0);
        for r in 0..ml {
            let row = &mut self.t[r * w..(r + 1) * w];
            row[..n].copy_from_slice(&a_le[r * n..(r + 1) * n]);
            row[n + r] = 1.0;
            row[cols] = b_le[r];
            self.basis[r] = n + r;
        }
        for k in 0..me {
            let r = ml + k;
            let sign = if b_eq[k] < 0.0 { -1.0 } else { 1.0 };
            let row = &mut self.t[r * w..(r + 1) * w];
            for (dst, src) in row[..n].iter_mut().zip(&a_eq[k * n..(k + 1) * n]) {
                *dst = sign * src;
            }
            row[n + ml + k] = 1.0;
            row[cols] = sign * b_eq[k];
            self.basis[r] = n + ml + k;
        }
        // Phase 1: minimise the sum of the artificials.
        let obj = m * w;
        for r in ml..m {
            for j in 0..n + ml {
                self.t[obj + j] -= self.t[r * w + j];
            }
            self.t[obj + cols] -= self.t[r * w + cols];
        }
        self.iterate(m, n + ml)?;
        if -self.t[obj + cols] > FEASIBILITY_TOL {
            return Err(LpError::Infeasible);
        }
        // Drive artificials out of the basis where a real column can replace them (a row where
        // none can is redundant and stays at 0).
        for r in 0..m {
            if self.basis[r] >= n + ml
                && let Some(j) = (0..n + ml).find(|&j| self.t[r * w + j].abs() > 1e-7)
            {
                self.pivot(m, r, j);
            }
        }
        // Phase 2: the real objective, in reduced costs of the current basis.
        for j in 0..w {
            self.t[obj + j] = if j < n { c[j] } else { 0.0 };
        }
        for r in 0..m {
            let b = self.basis[r];
            let cb = if b < n { c[b] } else { 0.0 };
            if cb != 0.0 {
                for j in 0..w {
                    self.t[obj + j] -= cb * self.t[r * w + j];
                }
            }
        }
        self.iterate(m, n + ml)?;
        self.x.clear();
        self.x.resize(n, 0.0);
        for r in 0..m {
            if self.basis[r] < n {
                self.x[self.basis[r]] = self.t[r * w + cols].max(0.0);
            }
        }
        Ok(-self.t[obj + cols])
    }

    /// Pivots until no column among the first `enter` has a negative reduced cost. Dantzig's
    /// rule, switching to Bland's (which cannot cycle) while pivots are degenerate.
    fn iterate(&mut self, m: usize, enter: usize) -> Result<(), LpError> {
        let w = self.width;
        let cols = w - 1;
        let obj = m * w;
        let mut degenerate = 0;
        for _ in 0..50 * (m + w) + 100 {
            let bland = degenerate > 8;
            let mut j_in = None;
            let mut best = -EPS;
            for j in 0..enter {
                let d = self.t[obj + j];
                if d < best {
                    j_in = Some(j);
                    if bland {
                        break;
                    }
                    best = d;
                }
            }
            let Some(j) = j_in else { return Ok(()) };
            let mut r_out = None;
            let mut ratio = f64::INFINITY;
            for r in 0..m {
                let a = self.t[r * w + j];
                if a > EPS {
                    let q = self.t[r * w + cols] / a;
                    let better = match r_out {
                        None => true,
                        Some(o) => {
                            q < ratio - 1e-12
                                || (q <= ratio + 1e-12 && self.basis[r] < self.basis[o])
                        }
                    };
                    if better {
                        r_out = Some(r);
                        ratio = q;
                    }
                }
            }
            let Some(r) = r_out else {
                return Err(LpError::Unbounded);
            };
            degenerate = if ratio < 1e-12 { degenerate + 1 } else { 0 };
            self.pivot(m, r, j);
        }
        Err(LpError::IterationLimit)
    }

    fn pivot(&mut self, m: usize, r: usize, j: usize) {
        let w = self.width;
        self.pivots += 1;
        let p = self.t[r * w + j];
        for v in &mut self.t[r * w..(r + 1) * w] {
            *v /= p;
        }
        // Dense row updates: straight loops over whole rows vectorise; the tableau is small.
        let (before, rest) = self.t.split_at_mut(r * w);
        let (pivot_row, after) = rest.split_at_mut(w);
        for row in before
            .chunks_exact_mut(w)
            .chain(after.chunks_exact_mut(w))
            .take(m)
        {
            let f = row[j];
            if f != 0.0 {
                for (a, b) in row.iter_mut().zip(pivot_row.iter()) {
                    *a -= f * b;
                }
            }
        }
        self.basis[r] = j;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_lp_is_solved() {
        // max x + y (min −x − y) s.t. x + 2y ≤ 4, 3x + y ≤ 6: optimum (1.6, 1.2), −2.8.
        let mut s = Simplex::new();
        let z = s
            .solve(&[-1.0, -1.0], &[], &[], &[1.0, 2.0, 3.0, 1.0], &[4.0, 6.0])
            .unwrap();
        assert!(
            (z + 2.8).abs() < 1e-12 && (s.x[0] - 1.6).abs() < 1e-12 && (s.x[1] - 1.2).abs() < 1e-12
        );
    }

    #[test]
    fn equalities_infeasibility_and_unboundedness() {
        let mut s = Simplex::new();
        // min x0 s.t. x0 + x1 = 1, x1 ≤ 0.25: x0 = 0.75.
        assert!(
            (s.solve(&[1.0, 0.0], &[1.0, 1.0], &[1.0], &[0.0, 1.0], &[0.25])
                .unwrap()
                - 0.75)
                .abs()
                < 1e-12
        );
        // x0 = −1 with x0 ≥ 0.
        assert_eq!(
            s.solve(&[0.0], &[1.0], &[-1.0], &[], &[]),
            Err(LpError::Infeasible)
        );
        // min −x0, no bound.
        assert_eq!(
            s.solve(&[-1.0], &[], &[], &[], &[]),
            Err(LpError::Unbounded)
        );
        // A redundant equality (twice the same row) is fine.
        assert!(
            (s.solve(&[1.0, 1.0], &[1.0, 1.0, 1.0, 1.0], &[2.0, 2.0], &[], &[])
                .unwrap()
                - 2.0)
                .abs()
                < 1e-12
        );
    }
}
