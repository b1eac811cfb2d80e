//! `hubo jitter` against a running hubod (issue 6): the statistics, the cyclictest-format file
//! checked by the format's own rules (here, not by the tool's parser), the picture, and the run
//! beside cyclictest.

use hubo_tests::{Daemon, unique_instance};

#[test]
fn jitter_reports_every_cycle_and_writes_a_cyclictest_histogram_and_a_picture() {
    let inst = unique_instance("jitter");
    let _d = Daemon::start(&inst, &[]);
    let dir = std::env::temp_dir();
    let (hist, plot) = (
        dir.join(format!("{inst}-hist.txt")),
        dir.join(format!("{inst}.svg")),
    );
    let out = hubo_tests::hubo(
        &inst,
        &[
            "jitter",
            "--duration",
            "2",
            "--json",
            "--vs-cyclictest",
            "--cyclictest-hist",
            hist.to_str().unwrap(),
            "--plot",
            plot.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cycles = v["cycles"].as_u64().unwrap();
    assert!(
        (150..=260).contains(&cycles),
        "{cycles} cycles in 2 s at 100 Hz: {v}"
    );
    assert_eq!(v["histogram"]["n"].as_u64(), Some(cycles));
    for k in [
        "wake_up_latency",
        "cycle_period",
        "backend_read",
        "estimate",
        "update",
        "backend_write",
    ] {
        let s = &v[k];
        assert!(
            s["min"].as_f64().unwrap() <= s["p50"].as_f64().unwrap()
                && s["p50"].as_f64().unwrap() <= s["p99"].as_f64().unwrap()
                && s["p99"].as_f64().unwrap() <= s["max"].as_f64().unwrap(),
            "{k}: {s}"
        );
    }
    let p50 = v["cycle_period"]["p50"].as_f64().unwrap();
    assert!(
        (9000.0..11000.0).contains(&p50),
        "the median period is the loop's 10 ms: {p50} µs"
    );
    // cyclictest ran over the same interval, at the same period.
    let ct = v["cyclictest"]["n"].as_u64().unwrap();
    assert!(ct >= 150, "cyclictest counted {ct} cycles");

    // The file by cyclictest's rules: `#` lines are comments or summaries; data lines a six-digit
    // bin and six-digit counts; the counts plus the overflows are the total.
    let text = std::fs::read_to_string(&hist).unwrap();
    let (mut sum, mut total, mut overflows) = (0u64, None, None);
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Total:") {
            total = Some(rest.trim().parse::<u64>().unwrap());
        } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = Some(rest.trim().parse::<u64>().unwrap());
        } else if !line.starts_with('#') {
            let fields: Vec<&str> = line.split('\t').collect();
            assert!(
                fields.len() == 2
                    && fields
                        .iter()
                        .all(|f| f.len() == 6 && f.bytes().all(|b| b.is_ascii_digit())),
                "not a histogram line: {line:?}"
            );
            sum += fields[1].parse::<u64>().unwrap();
        }
    }
    assert_eq!(total, Some(cycles));
    assert_eq!(sum + overflows.unwrap(), cycles);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("hubod: p50") && svg.contains("cyclictest: p50"),
        "{svg}"
    );
    let _ = (std::fs::remove_file(hist), std::fs::remove_file(plot));
}

#[test]
fn jitter_refuses_bad_arguments_and_says_so() {
    let inst = unique_instance("jitterbad");
    let out = hubo_tests::hubo(&inst, &["jitter", "--duration=-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--duration -1"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = hubo_tests::hubo(&inst, &["jitter", "--bin-us", "10", "--max-us", "5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--bin-us 10"));
}
