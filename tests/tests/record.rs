//! `hubo record` → `hubo record export` round trip (issue 6): the CSV holds the frames hubod
//! published, sequence numbers continuous or the gaps counted in the file.

use std::collections::HashMap;

use hubo_tests::{Daemon, unique_instance};

#[test]
fn a_recording_exports_to_the_frames_the_daemon_published() {
    let inst = unique_instance("record");
    let (_d, reader) = Daemon::start_with_reader(&inst, &[]);
    let dir = std::env::temp_dir().join(format!("{inst}-rec"));
    let file = dir.with_extension("mcap");
    let (inst2, file2) = (inst.clone(), file.clone());
    let recorder = std::thread::spawn(move || {
        hubo_tests::hubo(
            &inst2,
            &[
                "record",
                "--out",
                file2.to_str().unwrap(),
                "--duration",
                "2",
            ],
        )
    });
    // Meanwhile something moves, and this test keeps its own copy of the frames.
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(
        hubo_tests::hubo(&inst, &["pose", "REB=-0.6"])
            .status
            .success()
    );
    let seen = reader.collect(std::time::Duration::from_secs(2));
    let out = recorder.join().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The file: valid MCAP (read by Foxglove's own reader), its metadata counts what was missed.
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    assert!(topics.contains(&"/hubo/state".to_owned()), "{topics:?}");
    let meta_index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "hubo.recording")
        .expect("recording metadata");
    let meta = mcap::read::metadata(&bytes, meta_index).unwrap().metadata;
    let n = |k: &str| meta[k].parse::<u64>().unwrap();
    let (frames, missed, first, last) = (n("frames"), n("missed"), n("first_seq"), n("last_seq"));
    assert_eq!(frames + missed, last - first + 1, "{meta:?}");
    assert!(frames > 150, "{meta:?}");

    let out = hubo_tests::hubo(
        &inst,
        &[
            "record",
            "export",
            file.to_str().unwrap(),
            "--csv",
            dir.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("state.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let (c_seq, c_reb) = (
        col("seq"),
        col(&format!(
            "joints.{}.position",
            seen[0]
                .joints
                .iter()
                .take(hubo_ipc::slot_of("REB").unwrap())
                .filter(|j| j.flags & hubo_ipc::wire::joint_flags::ACTIVE != 0)
                .count()
        )),
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, frames);
    // Sequence numbers: increasing; the gaps add up to the count in the file.
    let seqs: Vec<u64> = rows.iter().map(|r| r[c_seq].parse().unwrap()).collect();
    let gaps: u64 = seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]));
    assert_eq!(
        (seqs[0], *seqs.last().unwrap(), gaps),
        (first, last, missed)
    );
    // Every frame both saw is the same frame: REB's position per sequence number.
    let mine: HashMap<u64, f64> = seen
        .iter()
        .map(|f| {
            (
                f.header.seq,
                f.joints[hubo_ipc::slot_of("REB").unwrap()].position,
            )
        })
        .collect();
    let mut compared = 0;
    for (s, r) in seqs.iter().zip(&rows) {
        if let Some(p) = mine.get(s) {
            let v: f64 = r[c_reb].parse().unwrap();
            assert!(
                (v - p).abs() < 1e-12,
                "cycle {s}: REB {v} in the file, {p} published"
            );
            compared += 1;
        }
    }
    assert!(compared > 100, "only {compared} frames in common");
    assert!(
        rows.iter().any(|r| r[c_reb].parse::<f64>().unwrap() < -0.1),
        "the move is in the recording"
    );
    let _ = (std::fs::remove_file(&file), std::fs::remove_dir_all(&dir));
}
