//! Time per check of each stability method on the shipped stances (BENCHMARKS.md §6): a two-foot
//! flat stance and a four-point ladder stance (20 contacts, 16 bodies). The exact method is also
//! solved by clarabel (a well-kept interior-point solver) in the same run, as the baseline.
//!
//!     cargo run --release -p hubo-stability --example bench_methods -- [--json]

use std::time::Instant;

use hubo_stability::exact::{Caps, Exact};
use hubo_stability::file::StanceFile;
use hubo_stability::hull::{Hull, linear_points, minkowski_points};
use hubo_stability::methods::zmp_of;
use hubo_stability::{Stance, Wrench};

/// p50 and p99 of `n` timed runs of `f`, µs, and its last verdict.
fn time(n: usize, mut f: impl FnMut() -> bool) -> (f64, f64, bool) {
    let mut t = Vec::with_capacity(n);
    let mut verdict = false;
    for _ in 0..n {
        let start = Instant::now();
        verdict = std::hint::black_box(f());
        t.push(start.elapsed().as_secs_f64() * 1e6);
    }
    t.sort_by(f64::total_cmp);
    (t[n / 2], t[(n * 99 / 100).min(n - 1)], verdict)
}

/// The reference solver, shared with the tests.
#[path = "../tests/common/reference.rs"]
mod reference;

/// The exact check through clarabel (its default tolerances).
fn clarabel_check(stance: &Stance, req: &Wrench) -> bool {
    reference::clarabel_scale(stance, req, Caps::PerBody, None).is_some_and(|s| s <= 1.0)
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/stances");
    let mut rows = Vec::new();
    for name in ["two-feet", "ladder-four-point"] {
        let file = StanceFile::load(std::path::Path::new(&format!("{dir}/{name}.toml")))
            .expect("stance file");
        let (stance, req) = (&file.stance, file.required());
        let mut exact = Exact::new();
        let push = -Wrench::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut results = vec![
            (
                "exact (s*)",
                time(5000, || exact.check(stance, &req, Caps::PerBody).stable),
            ),
            (
                "exact (s* + push margin, as the process)",
                time(5000, || {
                    exact
                        .check_with_margin(stance, &req, Caps::PerBody, &push)
                        .1
                        .is_some()
                }),
            ),
            (
                "exact by clarabel (baseline)",
                time(500, || clarabel_check(stance, &req)),
            ),
            (
                "linear hull (thesis)",
                time(50, || {
                    Hull::new(&linear_points(stance).expect("points"))
                        .is_ok_and(|h| h.contains(&req))
                }),
            ),
            (
                "minkowski depth 2 (thesis)",
                time(if stance.bodies.len() > 4 { 5 } else { 50 }, || {
                    Hull::new(&minkowski_points(stance, 2, 100_000).expect("points").0)
                        .is_ok_and(|h| h.contains(&req))
                }),
            ),
        ];
        if zmp_of(stance, &req).is_some() {
            results.push((
                "zmp + support polygon",
                time(5000, || {
                    zmp_of(stance, &req).is_some_and(|z| z.margin > 0.0)
                }),
            ));
        }
        exact.check(stance, &req, Caps::PerBody);
        eprintln!(
            "{name}: {} contacts, {} bodies; the exact LP took {} pivots",
            stance.contacts.len(),
            stance.bodies.len(),
            exact.last_pivots()
        );
        let exact_p50 = results[0].1.0;
        for (method, (p50, p99, stable)) in results {
            rows.push((name, method, p50, p99, stable, p50 / exact_p50));
        }
    }
    if json {
        let items: Vec<String> = rows.iter().map(|(s, m, p50, p99, st, r)| format!("{{\"stance\": \"{s}\", \"method\": \"{m}\", \"p50_us\": {p50:.2}, \"p99_us\": {p99:.2}, \"stable\": {st}, \"p50_over_exact\": {r:.2}}}")).collect();
        println!("[{}]", items.join(", "));
    } else {
        println!(
            "{:<18} {:<42} {:>10} {:>10} {:>9} {:>12}",
            "stance", "method", "p50 µs", "p99 µs", "verdict", "p50 / exact"
        );
        for (s, m, p50, p99, st, r) in rows {
            println!(
                "{s:<18} {m:<42} {p50:>10.1} {p99:>10.1} {:>9} {r:>12.1}",
                if st { "stable" } else { "unstable" }
            );
        }
    }
}
