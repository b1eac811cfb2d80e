//! Hostile and careless clients (issue 13): with every slot of every channel taken by another
//! process, `hubo cmd estop` still engages e-stop (through the out-of-band socket, within two
//! cycles by hubod's own count), and a client that finds a channel full is told the limit and who
//! holds it, exit 1; SIGUSR1 engages e-stop while the shared memory is out of every client's reach.
//! One test: it gives hubod a private shared-memory directory (through the environment) and hides
//! it for a moment.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use hubo_ipc::wire::daemon_flags;
use hubo_ipc::{Endpoint, Instance, IpcError};
use hubo_tests::{Daemon, Reader, hubo, unique_instance};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Opens ports with `open` until the channel is full; returns them and the refusal.
fn fill<T>(mut open: impl FnMut() -> Result<T, IpcError>) -> (Vec<T>, IpcError) {
    let mut held = Vec::new();
    loop {
        match open() {
            Ok(p) => held.push(p),
            Err(e) => return (held, e),
        }
        assert!(held.len() < 1000, "a channel without a limit");
    }
}

/// Whether the state shows e-stop `engaged` within the next 50 frames.
fn shows_estop(reader: &Reader, engaged: bool) -> bool {
    (0..50).any(|_| {
        reader
            .next(Duration::from_millis(100))
            .is_some_and(|f| (f.daemon_flags & daemon_flags::ESTOP != 0) == engaged)
    })
}

#[test]
fn estop_gets_through_every_full_channel_and_full_channels_name_their_holders() {
    let dir = std::path::PathBuf::from(format!("/dev/shm/hubo-hostile-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // SAFETY: the only test of this binary: no other thread reads the environment meanwhile.
    unsafe { std::env::set_var(hubo_ipc::access::IPC_DIR_ENV, &dir) };
    let inst = unique_instance("hostile");
    // Limits set in the config (`[channels]`), two of them below their defaults.
    let config = dir.with_extension("toml");
    std::fs::write(
        &config,
        "[channels]\nmax_command_clients = 3\nmax_ref_senders = 5\n",
    )
    .unwrap();
    let (mut d, reader) = Daemon::start_with_reader(&inst, &["--config", config.to_str().unwrap()]);

    // Another process (this one) takes every slot of every channel.
    let ep = Endpoint::new(&Instance::new(&inst).unwrap(), "hog").unwrap();
    let me = format!("pid {}", std::process::id());
    let (cmds, full) = fill(|| ep.command_client());
    let (trajs, _) = fill(|| ep.traj_client());
    let (refs, _) = fill(|| ep.ref_sender());
    let (states, _) = fill(|| ep.state_reader());
    // As configured; the trajectory and state channels at their defaults (this process's own
    // reader takes one state slot).
    assert_eq!(
        (cmds.len(), refs.len(), trajs.len(), states.len()),
        (3, 5, 16, 31)
    );
    let IpcError::ChannelFull {
        ports, in_use, max, ..
    } = &full
    else {
        panic!("{full}");
    };
    assert_eq!((*ports, *in_use, *max), ("clients", 3, 3));
    let shown = full.to_string();
    assert!(
        shown.contains(&me) && shown.contains("/hog)") && shown.contains("×3"),
        "{shown}"
    );

    // A client that finds its channel full: the limit and the holders, exit 1.
    for args in [&["pose", "WST=0.1"][..], &["cmd", "release"], &["read"]] {
        let out = hubo(&inst, args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("is full") && err.contains(&me),
            "{args:?}: {err}"
        );
    }

    // E-stop all the same, through the socket, within two cycles by hubod's count.
    let out = hubo(&inst, &["cmd", "estop"]);
    let said = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{said}{}", text(&out.stderr));
    assert!(said.contains("out-of-band"), "{said}");
    let numbers: Vec<u64> = said
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .take(2)
        .collect();
    let (cycle, requested_after) = (numbers[0], numbers[1]);
    assert!(
        cycle > requested_after && cycle - requested_after <= 2,
        "{said}"
    );
    assert!(
        shows_estop(&reader, true),
        "the state does not show the e-stop"
    );
    // The console takes the same path.
    let mut console = std::process::Command::new(hubo_tests::bin("hubo"))
        .args(["--instance", &inst, "console"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    console.stdin.take().unwrap().write_all(b"estop\n").unwrap();
    let out = console.wait_with_output().unwrap();
    let said = text(&out.stdout);
    assert!(said.contains("through the out-of-band socket"), "{said}");

    // Slots given back: the command channel works again, release goes through it.
    drop((cmds, trajs, refs, states));
    let out = hubo(&inst, &["cmd", "release"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        shows_estop(&reader, false),
        "release did not clear the e-stop"
    );

    // SIGUSR1 while no client can reach the shared memory at all (the directory moved away;
    // hubod and this reader keep their mappings).
    let hidden = dir.with_extension("hidden");
    std::fs::rename(&dir, &hidden).unwrap();
    let out = hubo(&inst, &["read"]);
    assert!(
        !out.status.success(),
        "hubo read worked without the directory"
    );
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(d.child.id() as i32, libc::SIGUSR1) }, 0);
    std::thread::sleep(Duration::from_millis(300));
    std::fs::rename(&hidden, &dir).unwrap();
    assert!(
        shows_estop(&reader, true),
        "SIGUSR1 did not engage the e-stop"
    );
    assert!(d.alive(), "{}", d.log());
    assert!(d.log().contains("by SIGUSR1"), "{}", d.log());
    drop(d);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&config);
}
