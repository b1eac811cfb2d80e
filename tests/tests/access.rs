//! Access control (issue 7): hubod's shared memory is for its user and group only. A process of
//! another user in the group may use the `hubo` CLI; one outside it is refused with "permission
//! denied: join the hubo group" and moves nothing. Runs as root (as CI does): it switches user
//! with util-linux's `setpriv`.

#![allow(clippy::unwrap_used)] // helpers of a test crate: a panic is the failed test

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::process::Command;

use hubo_ipc::slot_of;
use hubo_tests::{Daemon, bin, unique_instance};

/// A group and a user id no account uses.
const GROUP: u32 = 54321;
const OTHER_USER: u32 = 54322;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `hubo ARGS` as user OTHER_USER, in GROUP or not.
fn hubo_as_other(inst: &str, in_group: bool, args: &[&str]) -> std::process::Output {
    let (uid, gid) = (OTHER_USER.to_string(), OTHER_USER.to_string());
    let mut c = Command::new("setpriv");
    c.args(["--reuid", &uid, "--regid", &gid]);
    if in_group {
        c.args(["--groups", &GROUP.to_string()]);
    } else {
        c.arg("--clear-groups");
    }
    c.arg(bin("hubo"))
        .args(["--instance", inst])
        .args(args)
        .output()
        .expect("setpriv (util-linux)")
}

#[test]
fn only_the_group_reaches_hubod_others_are_told_to_join_it_and_an_open_directory_is_refused() {
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    assert_eq!(
        euid, 0,
        "this test switches users with setpriv: run it as root (CI does)"
    );
    open_directory_is_refused();
    // This test binary's own directory, of the test group (as install.sh makes /dev/shm/hubo).
    let dir = std::path::PathBuf::from(format!("/dev/shm/hubo-access-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::os::unix::fs::chown(&dir, Some(0), Some(GROUP)).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o770)).unwrap();
    // SAFETY: the only test of this binary: no other thread reads the environment meanwhile.
    unsafe { std::env::set_var(hubo_ipc::access::IPC_DIR_ENV, &dir) };

    let inst = unique_instance("access");
    let (_d, reader) = Daemon::start_with_reader(&inst, &[]);
    let wst = slot_of("WST").unwrap();
    let goal = || {
        reader
            .next(std::time::Duration::from_secs(2))
            .expect("state")
            .joints[wst]
            .goal
    };
    let before = goal();

    // Outside the group: refused, clearly, and nothing moves.
    let out = hubo_as_other(&inst, false, &["pose", "WST=0.3"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("permission denied: join the hubo group")
            && err.contains(&dir.display().to_string()),
        "{err}"
    );
    let out = hubo_as_other(&inst, false, &["read"]);
    assert!(
        !out.status.success() && text(&out.stderr).contains("join the hubo group"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(goal(), before, "a refused client moved a joint");

    // Another user in the group: the CLI works against root's daemon.
    let out = hubo_as_other(
        &inst,
        true,
        &["pose", "WST=0.3", "--wait", "--timeout", "10"],
    );
    assert!(
        out.status.success(),
        "a group member was refused: {}",
        text(&out.stderr)
    );
    assert_eq!(goal(), 0.3);
    let out = hubo_as_other(&inst, true, &["read", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));

    // hubod's data segments (state, replies): the group member reads them, cannot write them.
    let segments: Vec<_> = std::fs::read_dir(dir.join(&inst))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "data"))
        .collect();
    assert!(segments.len() >= 3, "{segments:?}");
    for seg in &segments {
        let mode = std::fs::metadata(seg).unwrap().mode() & 0o7777;
        assert_eq!(
            mode,
            hubo_ipc::owner_writable::SEGMENT_MODE,
            "{}",
            seg.display()
        );
        assert!(
            opens_as_other(seg, false),
            "{} is not readable",
            seg.display()
        );
        assert!(!opens_as_other(seg, true), "{} is writable", seg.display());
    }
    drop(_d);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Whether OTHER_USER, in GROUP, can open `path` for reading (or reading and writing).
fn opens_as_other(path: &std::path::Path, write: bool) -> bool {
    let redirect = if write {
        "exec 3<>\"$1\""
    } else {
        "exec 3<\"$1\""
    };
    Command::new("setpriv")
        .args([
            "--reuid",
            &OTHER_USER.to_string(),
            "--regid",
            &OTHER_USER.to_string(),
        ])
        .args(["--groups", &GROUP.to_string()])
        .args(["sh", "-c", redirect, "sh"])
        .arg(path)
        .stderr(std::process::Stdio::null())
        .status()
        .expect("setpriv (util-linux)")
        .success()
}

/// hubod refuses a shared-memory directory anyone could enter.
fn open_directory_is_refused() {
    let dir = std::path::PathBuf::from(format!("/dev/shm/hubo-open-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    let out = Command::new(bin("hubod"))
        .env(hubo_ipc::access::IPC_DIR_ENV, &dir)
        .args(["--instance", &unique_instance("open"), "--no-rt"])
        .output()
        .unwrap();
    let err = text(&out.stderr);
    assert!(
        !out.status.success(),
        "hubod started on a world-open directory:\n{err}"
    );
    assert!(
        err.contains("mode is 0777") && err.contains("chmod 770"),
        "{err}"
    );
    // Nothing was created in it.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}
