//! The out-of-band e-stop: a path to hubod's e-stop that needs no iceoryx2 slot, segment or
//! file, so no number of other clients — and no corrupted shared memory — can refuse it.
//!
//! hubod binds a Unix datagram socket `<ipc dir>/<instance>.estop` (mode 0660 in the group-only
//! directory: the group may send, nobody else may reach it). A client sends [`REQUEST`] from
//! an autobound abstract address; hubod engages e-stop in its next cycle and answers with the
//! cycle in which it engaged. Only e-stop travels this way: release, which moves the robot again,
//! needs the command channel. hubod also engages e-stop on SIGUSR1 (`systemctl kill -s SIGUSR1
//! hubod`), for an administrator when even the socket is unreachable.

use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::channels::Instance;

/// What a client sends: the protocol's name and version, nothing else.
pub const REQUEST: &[u8] = b"hubo-estop 1";

/// hubod's reply: `engaged <cycle> <requested-at-cycle>`, the state frames' `seq` of the cycle
/// that engaged it and of the last cycle before the request arrived.
pub const REPLY_PREFIX: &str = "engaged ";

/// hubod's reply when its loop did not take the request within a second (it stays raised for
/// when the loop runs again): `stalled <requested-at-cycle>`.
pub const STALLED_PREFIX: &str = "stalled ";

/// The socket of `instance`'s e-stop.
pub fn socket_path(instance: &Instance) -> PathBuf {
    crate::access::ipc_dir().join(format!("{}.estop", instance.name()))
}

/// What hubod answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Engaged {
    /// The state frame `seq` of the cycle that engaged e-stop.
    pub cycle: u64,
    /// The `seq` of the last cycle before hubod received the request.
    pub requested_at: u64,
}

/// Why the out-of-band e-stop did not get through.
#[derive(Debug, thiserror::Error)]
pub enum EStopError {
    /// No socket (no hubod on this instance since boot), or it could not be reached.
    #[error("out-of-band e-stop socket {path}: {source}")]
    Unreachable {
        /// The socket.
        path: String,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// hubod's loop did not run: e-stop is requested, not engaged.
    #[error(
        "out-of-band e-stop socket {path}: hubod's loop has not run since cycle {since}; the \
         e-stop is requested and will be engaged when it runs again"
    )]
    Stalled {
        /// The socket.
        path: String,
        /// The last cycle the loop ran.
        since: u64,
    },
    /// hubod did not confirm in time.
    #[error("out-of-band e-stop socket {path}: no confirmation within {timeout:?}")]
    Unconfirmed {
        /// The socket.
        path: String,
        /// How long the client waited.
        timeout: Duration,
    },
}

/// Sends the e-stop request to `instance`'s hubod and waits up to `timeout` for its
/// confirmation.
pub fn send(instance: &Instance, timeout: Duration) -> Result<Engaged, EStopError> {
    let path = socket_path(instance);
    let shown = path.display().to_string();
    let unreachable = |source| EStopError::Unreachable {
        path: shown.clone(),
        source,
    };
    // An abstract, autobound address (Linux): hubod can answer it, and it leaves no file behind.
    let sock = UnixDatagram::unbound().map_err(unreachable)?;
    autobind(&sock).map_err(unreachable)?;
    sock.send_to(REQUEST, &path).map_err(unreachable)?;
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; 64];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(EStopError::Unconfirmed {
                path: shown,
                timeout,
            });
        }
        sock.set_read_timeout(Some(left)).map_err(unreachable)?;
        match sock.recv(&mut buf) {
            Ok(n) => match parse_reply(&buf[..n]) {
                Some(Reply::Engaged(e)) => return Ok(e),
                Some(Reply::Stalled(since)) => {
                    return Err(EStopError::Stalled { path: shown, since });
                }
                None => {}
            },
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(unreachable(e)),
        }
    }
}

/// What hubod answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reply {
    /// Engaged.
    Engaged(Engaged),
    /// Not engaged: the loop has not run since this cycle.
    Stalled(u64),
}

/// The reply's text.
pub fn reply_text(r: Reply) -> String {
    match r {
        Reply::Engaged(e) => format!("{REPLY_PREFIX}{} {}", e.cycle, e.requested_at),
        Reply::Stalled(since) => format!("{STALLED_PREFIX}{since}"),
    }
}

fn parse_reply(b: &[u8]) -> Option<Reply> {
    let text = std::str::from_utf8(b).ok()?;
    if let Some(since) = text.strip_prefix(STALLED_PREFIX) {
        return since.parse().ok().map(Reply::Stalled);
    }
    let mut it = text
        .strip_prefix(REPLY_PREFIX)?
        .split(' ')
        .map(str::parse::<u64>);
    let (cycle, requested_at) = (it.next()?.ok()?, it.next()?.ok()?);
    if it.next().is_some() {
        return None;
    }
    Some(Reply::Engaged(Engaged {
        cycle,
        requested_at,
    }))
}

fn autobind(sock: &UnixDatagram) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // std has no autobind: bind with only the address family, and Linux picks an abstract name.
    let addr = libc::sockaddr_un {
        sun_family: libc::AF_UNIX as libc::sa_family_t,
        sun_path: [0; 108],
    };
    let len = std::mem::size_of::<libc::sa_family_t>() as libc::socklen_t;
    // SAFETY: a valid socket and a sockaddr_un of which `len` bytes are read.
    let rc = unsafe {
        libc::bind(
            sock.as_raw_fd(),
            (&raw const addr).cast::<libc::sockaddr>(),
            len,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_parse_and_garbage_does_not() {
        let e = Reply::Engaged(Engaged {
            cycle: 12,
            requested_at: 11,
        });
        assert_eq!(parse_reply(reply_text(e).as_bytes()), Some(e));
        let s = Reply::Stalled(99);
        assert_eq!(parse_reply(reply_text(s).as_bytes()), Some(s));
        for bad in [
            &b"engaged 12"[..],
            b"engaged x 1",
            b"engaged 1 2 3",
            b"stalled",
            b"",
            b"\xff\xfe",
            b"ok 1 2",
        ] {
            assert_eq!(parse_reply(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn no_socket_is_unreachable_naming_the_path() {
        let inst = Instance::new(&format!("nosock{}", std::process::id())).unwrap();
        let e = send(&inst, Duration::from_millis(100)).unwrap_err();
        assert!(
            matches!(e, EStopError::Unreachable { .. })
                && e.to_string()
                    .contains(&format!("nosock{}.estop", std::process::id())),
            "{e}"
        );
    }
}
