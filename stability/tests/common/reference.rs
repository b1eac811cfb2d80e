//! The exact LP through clarabel (a well-kept interior-point solver), formulated here from the
//! stance on its own: the reference the dedicated simplex is tested against (`tests/exact.rs`)
//! and timed beside (`examples/bench_methods.rs`, which includes this file).

use hubo_stability::{Caps, Stance, Wrench};

/// s* by clarabel: `None` when infeasible at any scale. `tolerance`: clarabel's gap and
/// feasibility tolerances (`None`: its defaults).
pub fn clarabel_scale(
    stance: &Stance,
    req: &Wrench,
    caps: Caps,
    tolerance: Option<f64>,
) -> Option<f64> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
        SupportedConeT, ZeroConeT,
    };
    let e = stance.edges;
    let n = stance.contacts.len() * e + 1;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    for k in 0..6 {
        rows.push(
            (0..n)
                .map(|c| {
                    if c + 1 < n {
                        stance.edge_wrench(c / e, c % e)[k]
                    } else {
                        0.0
                    }
                })
                .collect(),
        );
        b.push(req[k]);
    }
    let groups: Vec<(Vec<usize>, f64)> = match caps {
        Caps::PerBody => (0..stance.bodies.len())
            .map(|bi| {
                (
                    (0..stance.contacts.len())
                        .filter(|i| stance.contacts[*i].body == bi)
                        .collect(),
                    stance.bodies[bi].force_limit,
                )
            })
            .collect(),
        Caps::PerContact => (0..stance.contacts.len())
            .map(|i| (vec![i], stance.bodies[stance.contacts[i].body].force_limit))
            .collect(),
    };
    for (members, limit) in &groups {
        let mut row = vec![0.0; n];
        for i in members {
            row[i * e..(i + 1) * e].fill(1.0);
        }
        row[n - 1] = -limit;
        rows.push(row);
        b.push(0.0);
    }
    for v in 0..n {
        let mut row = vec![0.0; n];
        row[v] = -1.0;
        rows.push(row);
        b.push(0.0);
    }
    let mut q = vec![0.0; n];
    q[n - 1] = 1.0;
    let cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(6), NonnegativeConeT(groups.len() + n)];
    let mut settings = DefaultSettingsBuilder::default();
    settings.verbose(false);
    if let Some(t) = tolerance {
        settings.tol_gap_abs(t).tol_gap_rel(t).tol_feas(t);
    }
    let mut solver = DefaultSolver::new(
        &CscMatrix::<f64>::zeros((n, n)),
        &q,
        &CscMatrix::from(&rows),
        &b,
        &cones,
        settings.build().expect("valid settings"),
    )
    .expect("a well-formed problem");
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved => Some(solver.solution.x[n - 1]),
        SolverStatus::PrimalInfeasible => None,
        other => panic!("clarabel: {other:?}"),
    }
}
