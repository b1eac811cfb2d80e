//! The quick forms of `hubo experiment` (the real command, its simulators in-process), checked
//! against physics and the model rather than against the numbers they printed last time.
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
        svg.starts_with("<svg") && svg.contains("<circle"),
        "no points drawn"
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
    let v = quick("zmp-lean", "2");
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
    assert!(
        err.contains("ladder-foo") && err.contains("static-bounds") && err.contains("zmp-lean"),
        "{err}"
    );
    let out = experiment(&["static-bounds", "--jobs", "0"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--jobs") && err.contains('0'), "{err}");
}
