//! The board console (issue 6): every `hubo cmd` command, one per line through `hubo console`,
//! each with its reply; refusals carry their reason (the board commands against the CAN backend
//! are in `vcan.rs`).

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::io::Write;
use std::process::{Command, Stdio};

use hubo_tests::{Daemon, unique_instance};

fn console(inst: &str, lines: &str) -> (Option<i32>, String) {
    let mut child = Command::new(hubo_tests::bin("hubo"))
        .args(["--instance", inst, "console"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(lines.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

#[test]
fn each_console_command_gets_its_reply_and_refusals_say_why() {
    let inst = unique_instance("console");
    let _d = Daemon::start(&inst, &[]);
    let (code, text) = console(&inst, "estop\nrelease\nstatus REB\n");
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("e-stop engaged") && text.contains("e-stop released"),
        "{text}"
    );
    assert!(
        text.lines()
            .any(|l| l.starts_with("REB ") && l.contains("active")),
        "{text}"
    );
    // The kinematic robot has no boards: each board command is refused, saying so.
    for cmd in [
        "home all",
        "ctrl RKN on",
        "ctrl all off",
        "zero RKN",
        "null-ft RFFT",
        "null-imu",
        "init all",
        "fet LEB on",
        "null-tilt all",
        "beep LSP",
        "alarm RKN 2",
        "gains RKN --kp 900 --ki 0 --kd 30",
        "comply LSP on",
    ] {
        let (code, text) = console(&inst, &format!("{cmd}\n"));
        assert_eq!(code, Some(1), "{cmd}: {text}");
        assert!(
            text.contains("refused") && text.contains("no boards"),
            "{cmd}: {text}"
        );
    }
    // Bad lines never reach hubod, and say what is wrong.
    for (line, why) in [
        ("home RKX", "did you mean"),
        ("ctrl RKN maybe", "maybe"),
        ("null-ft XYZ", "not an FT sensor"),
        ("launch", "unrecognized subcommand"),
    ] {
        let (code, text) = console(&inst, &format!("{line}\n"));
        assert_eq!(code, Some(1), "{line}: {text}");
        assert!(text.contains(why), "{line}: {text}");
    }
    // `status all` lists every active joint; `quit` ends the session before later lines.
    let (code, text) = console(&inst, "status all\nquit\nestop\n");
    assert_eq!(code, Some(0));
    assert!(
        text.lines().filter(|l| l.contains(" active")).count() >= 30
            && !text.contains("e-stop engaged"),
        "{text}"
    );
}

#[test]
fn top_shows_the_loop_the_joints_and_their_holds() {
    let inst = unique_instance("top");
    let _d = Daemon::start(&inst, &[]);
    assert!(hubo_tests::hubo(&inst, &["cmd", "estop"]).status.success());
    let out = hubo_tests::hubo(&inst, &["top", "--iterations", "2", "--interval", "0.2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.matches("hubod '").count(), 2, "{text}");
    assert!(
        text.contains("loop ")
            && text.contains("wake-up p50")
            && text.contains("no hubo-stability running"),
        "{text}"
    );
    // Every joint holds for the e-stop: marked E.
    assert!(
        text.lines()
            .any(|l| l.starts_with("WST") && l.contains(" E")),
        "{text}"
    );
}
