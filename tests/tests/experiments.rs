//! The quick forms of `hubo experiment` (the real command, its simulators in-process), checked
//! against physics and the model rather than against the numbers they printed last time. One
//! thread each (`--jobs 1`, and the `simulation` test group of `.config/nextest.toml`), so they
//! do not take the cores the timing tests measure on.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Output;

use serde_json::Value;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hubo-experiment-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn experiment(args: &[&str]) -> Output {
    std::process::Command::new(hubo_tests::bin("hubo"))
        .arg("experiment")
        .args(args)
        .output()
        .expect("run hubo experiment")
}

/// Runs a quick experiment and returns its JSON results, checking every file was written.
fn quick(name: &str, jobs: &str) -> Value {
    let dir = out_dir(&format!("{name}-{jobs}"));
    let out = experiment(&[
        name,
        "--quick",
        "--json",
        "--jobs",
        jobs,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for ext in ["md", "csv", "svg", "json"] {
        let f = dir.join(format!("{name}.{ext}"));
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(text.len() > 100, "{} is nearly empty", f.display());
    }
    let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
    assert!(
        svg.starts_with("<svg") && (svg.contains("<circle") || svg.contains("<rect")),
        "no points or cells drawn"
    );
    let _ = std::fs::remove_dir_all(&dir);
    v["results"][name].clone()
}

#[test]
fn static_bounds_tips_within_ten_percent_of_the_model_and_repeats_exactly() {
    let one = quick("static-bounds", "1");
    let rows = one["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "the quick form is the ankle row, both ways");
    for r in rows {
        assert_eq!(r["model"]["kind"], "tips", "{r}");
        assert_eq!(r["simulated"]["kind"], "tipped", "{r}");
        let (model, sim) = (
            r["model"]["rad"].as_f64().unwrap(),
            r["simulated"]["rad"].as_f64().unwrap(),
        );
        assert!(
            model.signum() == sim.signum() && (sim - model).abs() < 0.1 * model.abs(),
            "ankle {}: simulated onset {sim} rad, model bound {model} rad",
            r["sign"]
        );
    }
    // Each run owns its simulator: two threads give the very same numbers as one.
    let two = quick("static-bounds", "2");
    assert_eq!(one["rows"], two["rows"]);
}

#[test]
fn zmp_lean_falls_where_the_online_exact_method_says_and_the_flat_methods_agree() {
    let v = quick("zmp-lean", "1");
    let lean = &v["leans"][0];
    assert_eq!(lean["lean_deg"], 9.1, "the quick form is Table 6.2's lean");
    let (stood, fell) = (
        lean["simulated"]["stood_at_rad"].as_f64().unwrap(),
        lean["simulated"]["fell_at_rad"].as_f64().unwrap(),
    );
    assert!(stood < fell && fell - stood < 0.02, "{lean}");
    let fall = 0.5 * (stood + fell);
    // The exact method on the simulated state (FT-loaded soles, as the robot has them) calls
    // the fall within 5 %, and never calls a run stable that fell.
    let online = lean["online_unstable_at_rad"]["exact, online (FT soles)"]
        .as_f64()
        .unwrap();
    assert!(
        (online - fall).abs() < 0.05 * fall,
        "online exact said unstable at {online} rad; the robot fell at {fall} rad"
    );
    for run in lean["runs"].as_array().unwrap() {
        if run["outcome"] == "Fell" {
            assert_eq!(
                run["verdicts"]["exact, online (FT soles)"], "Falls",
                "{run}"
            );
        }
    }
    // On two flat feet with ample friction and force limits, the exact LP is the support
    // polygon test: its planned limit is the ZMP's.
    let p = &lean["predicted_rad"];
    let (exact, zmp) = (p["exact"].as_f64().unwrap(), p["zmp"].as_f64().unwrap());
    assert!((exact - zmp).abs() < 2e-3, "exact {exact} vs zmp {zmp}");
}

#[test]
fn unknown_experiments_and_bad_jobs_are_refused_by_name() {
    let out = experiment(&["ladder-foo", "--quick"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for name in [
        "ladder-foo",
        "static-bounds",
        "zmp-lean",
        "ladder-four-point",
        "ladder-distance",
    ] {
        assert!(err.contains(name), "{err}");
    }
    let out = experiment(&["static-bounds", "--jobs", "0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--jobs") && err.contains('0'), "{err}");
}

/// The exact method watching the simulated state called a run that fell unstable before the
/// pelvis dropped 1 cm.
fn online_called_it_before_the_drop(run: &Value) {
    assert_eq!(
        run["verdicts"]["exact, online (sim contact points)"], "Falls",
        "an online false positive: {run}"
    );
    let (warned, dropped) = (
        run["online_unstable_s"].as_f64().unwrap(),
        run["dropped_s"].as_f64().unwrap(),
    );
    assert!(warned < dropped, "{run}");
}

#[test]
fn ladder_four_point_brackets_the_grip_and_the_exact_method_calls_no_fall_stable() {
    let v = quick("ladder-four-point", "1");
    let d = &v["distances"][0];
    assert!(d["failed"].is_null(), "{d}");
    let (held, failed) = (
        d["held_nm"].as_f64().unwrap(),
        d["failed_nm"].as_f64().unwrap(),
    );
    assert!(failed < held, "{d}");
    // The exact method against every simulated run (its stance: the simulator's own contacts,
    // the finger limit of eq. 6.7): a grip that let go is never called stable; the strongest
    // grip, which held, is.
    let runs = d["runs"].as_array().unwrap();
    for run in runs {
        if !run["held"].as_bool().unwrap() {
            assert_eq!(run["verdicts"]["exact"], "Falls", "a false positive: {run}");
            online_called_it_before_the_drop(run);
        }
    }
    assert!(runs[0]["held"].as_bool().unwrap(), "{}", runs[0]);
    assert_eq!(runs[0]["verdicts"]["exact"], "Stable", "{}", runs[0]);
    // Table 6.4's finding: the linear combination cannot call the barely held stance stable
    // with the limits as they are; it needs the hands' forces scaled up.
    let linear = &d["table_6_4"]["linear hull"];
    assert!(linear[0].is_null(), "{linear}");
    // Deeper partial sums are larger sets, the full sum (exact) the largest: on every computed
    // row each needs at most the foot scale of the shallower one (– = more than 10).
    let t = &d["table_6_4"];
    let need = |m: &str, i: usize| t[m][i].as_f64().unwrap_or(f64::INFINITY);
    let order = [
        "linear hull",
        "minkowski depth 2",
        "minkowski depth 3",
        "minkowski depth 4",
        "exact",
    ];
    for i in 0..9 {
        if t["exact"][i].is_null() && t["linear hull"][i].is_null() {
            continue; // a row the quick form does not compute, or none calls stable
        }
        for w in order.windows(2) {
            // The bisection's resolution is 0.01.
            assert!(
                need(w[1], i) <= need(w[0], i) + 0.011,
                "row {i}: {w:?} in {t}"
            );
        }
    }
}

#[test]
fn ladder_distance_the_exact_methods_least_grip_lies_between_a_grip_that_failed_and_one_that_held()
{
    let v = quick("ladder-distance", "1");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "the quick form: two distances, two grips");
    for r in runs {
        assert!(r["no_pose"].is_null(), "{r}");
        let (held, drop) = (r["held"].as_bool().unwrap(), r["drop_m"].as_f64().unwrap());
        // The thesis's criterion, as the run applied it.
        assert_eq!(held, drop < 0.01, "{r}");
        if !held {
            assert_eq!(r["verdicts"]["exact"], "Falls", "a false positive: {r}");
            online_called_it_before_the_drop(r);
        }
    }
    // Where the weaker grip fell and the thesis's held, the exact method's least grip (from the
    // stance at the thesis's grip) lies between them.
    let mut bracketed = 0;
    for f in v["fig_6_9"].as_array().unwrap() {
        let at = |torque: f64| {
            runs.iter()
                .find(|r| {
                    r["torso_m"] == f["torso_m"]
                        && (r["finger_torque_nm"].as_f64().unwrap() - torque).abs() < 1e-9
                })
                .map(|r| r["held"].as_bool().unwrap())
        };
        if at(0.75) == Some(false) && at(1.5) == Some(true) {
            let grip = f["exact_least_grip_nm"].as_f64().unwrap();
            assert!(grip > 0.75 && grip <= 1.5, "{f}");
            bracketed += 1;
        }
    }
    assert!(
        bracketed > 0,
        "no distance where 0.75 N·m fell and 1.5 N·m held: {runs:?}"
    );
}

/// The quick walk map (issue 16): the issue's walk (10 × 0.25 m at 0.8 s) and the thesis's stair
/// (4 treads of 19.5 cm) each end standing, about as far as planned.
#[test]
fn walk_map_the_issue_walk_and_the_thesis_stair_end_standing_where_planned() {
    let v = quick("walk-map", "1");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2, "{v}");
    for r in runs {
        assert_eq!(r["stood"], true, "{r}");
    }
    // The issue's limits: within 5 % of the planned distance, 5 cm sideways.
    let (forward, planned) = (
        runs[0]["forward_m"].as_f64().unwrap(),
        runs[0]["planned_m"].as_f64().unwrap(),
    );
    assert!(
        planned > 2.0 && (forward - planned).abs() <= 0.05 * planned,
        "flat: {forward} of {planned} m"
    );
    assert!(
        runs[0]["left_m"].as_f64().unwrap().abs() < 0.05,
        "{}",
        runs[0]
    );
    // Four rises, less the knees' bend from standing (0.891 m) to walking height (0.8 m).
    let climbed = runs[1]["climbed_m"].as_f64().unwrap();
    assert!(
        (climbed - (4.0 * 0.195 - 0.091)).abs() < 0.05,
        "stairs: {climbed} m"
    );
    assert!(
        (v["fastest_m_per_s"].as_f64().unwrap() - 0.3125).abs() < 1e-9,
        "{v}"
    );
}

/// The quick feedback table: the issue's walk ends standing with the stabilizer and falls
/// without it (the pattern alone, open loop).
#[test]
fn walk_feedback_the_stabilized_walk_stands_where_the_open_loop_one_falls() {
    let v = quick("walk-feedback", "1");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2, "{v}");
    assert_eq!(
        (&runs[0]["stabilized"], &runs[0]["stood"]),
        (&Value::Bool(true), &Value::Bool(true)),
        "{v}"
    );
    assert_eq!(
        (&runs[1]["stabilized"], &runs[1]["stood"]),
        (&Value::Bool(false), &Value::Bool(false)),
        "{v}"
    );
}

/// The quick push: standing, a gentle frontal push (5 N·s) is survived, the largest (80 N·s)
/// fells the robot.
#[test]
fn walk_push_a_gentle_push_is_survived_and_the_largest_is_not() {
    let v = quick("walk-push", "1");
    let s = &v["searches"][0];
    assert_eq!(s["held_ns"].as_f64(), Some(5.0), "{v}");
    assert_eq!(s["fell_ns"].as_f64(), Some(80.0), "{v}");
}
