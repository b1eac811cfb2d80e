//! The short soak of issue 7, as CI runs it: hubod (sim backend), hubo-stability and four
//! clients (pose loop, trajectory loop, recorder, jitter) for 60 s, each killed with SIGKILL once
//! and restarted, the daemon last. 60 s is what its points need: seven kills about 7 s apart,
//! each client resumed and working again before the next, the recorder and jitter tool across
//! the daemon's restart. How it holds up over hours is the long soak's question (RELIABILITY.md:
//! the same command for longer).

use std::process::Command;

use hubo_tests::bin;
use serde_json::Value;

#[test]
fn short_soak_survives_a_kill_of_every_process_and_clients_resume_within_a_second() {
    let out = std::env::temp_dir().join(format!("hubo-soak-{}", std::process::id()));
    let run = Command::new(bin("hubo-soak"))
        .args([
            "--duration",
            "60",
            "--kills",
            "--json",
            "--resume-limit",
            "1.0",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run hubo-soak");
    let stderr = String::from_utf8_lossy(&run.stderr);
    let v: Value = serde_json::from_slice(&run.stdout)
        .unwrap_or_else(|e| panic!("hubo-soak --json: {e}\n{stderr}"));
    assert!(
        run.status.success() && v["pass"] == true,
        "soak failed: {:#}\n{stderr}",
        v["problems"]
    );
    // The daemon ran twice (killed once), and every client followed it to the second run.
    assert_eq!(v["daemon"]["runs"], 2, "{v:#}");
    let restart = &v["restarts"][0];
    for who in ["stability", "record", "jitter"] {
        let s = restart[format!("{who}_resume_s")]
            .as_f64()
            .unwrap_or_else(|| panic!("{who} did not resume: {restart}"));
        assert!(s <= 1.0, "{who} resumed {s} s after the restart");
    }
    for p in v["processes"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        assert_eq!(p["crashes"], 0, "{name} crashed: {p}");
        assert_eq!(p["failed"], 0, "{name} failed while hubod ran: {p}");
        // Each was killed once and restarted (the loops restart after every command).
        assert!(p["starts"].as_u64().unwrap() >= 2, "{name}: {p}");
    }
    let by_name = |n: &str| {
        v["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == n)
            .unwrap()
            .clone()
    };
    assert!(
        by_name("pose")["ok"].as_u64().unwrap() > 10
            && by_name("trajectory")["ok"].as_u64().unwrap() > 5,
        "{v:#}"
    );
    // The restarted recorder's file holds the daemon's second run, from its first cycle on, and
    // counts what it missed.
    let rec = &by_name("record")["report"];
    assert!(
        rec["frames"].as_u64().unwrap() > 1000 && rec["restarts"] == 1 && rec["missed"].is_u64(),
        "{rec}"
    );
    let jit = &by_name("jitter")["report"];
    assert!(
        jit["cycles"].as_u64().unwrap() > 1000 && jit["restarts"] == 1,
        "{jit}"
    );
    assert!(out.join("rss.svg").exists() && out.join("soak.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}
