//! hubod's end of the out-of-band e-stop ([`hubo_ipc::estop`]): SIGUSR1 and the e-stop socket
//! each raise a flag; the loop takes them at the top of its next update stage. Nothing here
//! touches iceoryx2, so a full or corrupted channel cannot stop an e-stop.

use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use hubo_ipc::Instance;
use hubo_ipc::estop::{Engaged, REQUEST, Reply, reply_text, socket_path};

use crate::worker::Worker;

/// How long the socket's thread waits for the loop to take a request before it stops waiting
/// (the loop is stalled then; the flag stays raised for when it runs again).
const CONFIRM_WITHIN: Duration = Duration::from_secs(1);

#[derive(Default)]
struct Shared {
    /// Its own Arc: the signal handler holds it.
    by_signal: Arc<AtomicBool>,
    by_socket: AtomicBool,
    /// How many times the loop took a request, and the cycle it last did.
    taken: AtomicU64,
    engaged_at: AtomicU64,
    /// The last cycle that looked for a request.
    last_cycle: AtomicU64,
}

/// The loop's end.
pub struct Requests(Arc<Shared>);

/// Which path asked for the e-stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Via {
    /// SIGUSR1.
    Signal,
    /// The e-stop socket.
    Socket,
}

impl Requests {
    /// In cycle `seq`: whether an e-stop was requested since the last call, and by which path.
    /// Real-time safe (atomics only).
    pub fn take(&self, seq: u64) -> Option<Via> {
        let s = &self.0;
        s.last_cycle.store(seq, Ordering::Release);
        let via = if s.by_signal.swap(false, Ordering::AcqRel) {
            Via::Signal
        } else if s.by_socket.swap(false, Ordering::AcqRel) {
            Via::Socket
        } else {
            return None;
        };
        s.engaged_at.store(seq, Ordering::Release);
        s.taken.fetch_add(1, Ordering::AcqRel);
        Some(via)
    }
}

/// The socket's thread; removes the socket file when dropped.
pub struct Listener {
    _worker: Worker,
    path: PathBuf,
    signal: signal_hook::SigId,
}

impl Drop for Listener {
    fn drop(&mut self) {
        signal_hook::low_level::unregister(self.signal);
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Installs the SIGUSR1 handler and binds `instance`'s e-stop socket (replacing one a dead
/// hubod left: call this after the state channel proved no other hubod serves the instance).
pub fn start(instance: &Instance) -> Result<(Listener, Requests)> {
    let shared = Arc::new(Shared::default());
    let signal =
        signal_hook::flag::register(signal_hook::consts::SIGUSR1, shared.by_signal.clone())
            .context("installing the SIGUSR1 (e-stop) handler")?;
    let path = socket_path(instance);
    let shown = path.display().to_string();
    let _ = std::fs::remove_file(&path);
    let sock =
        UnixDatagram::bind(&path).with_context(|| format!("binding e-stop socket {shown}"))?;
    // The group may send; the directory already keeps everyone else out.
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o660))
        .with_context(|| format!("chmod 660 {shown}"))?;
    sock.set_nonblocking(true)?;
    let setup = move || Ok(sock);
    let step = {
        let shared = shared.clone();
        move |sock: &mut UnixDatagram| serve(sock, &shared)
    };
    let (worker, _) = Worker::spawn("hubod-estop", Duration::from_millis(1), setup, step)?;
    Ok((
        Listener {
            _worker: worker,
            path,
            signal,
        },
        Requests(shared),
    ))
}

/// Takes every waiting datagram; answers each valid request once the loop has engaged.
fn serve(sock: &UnixDatagram, s: &Shared) {
    let mut buf = [0u8; 32];
    while let Ok((n, from)) = sock.recv_from(&mut buf) {
        if &buf[..n] != REQUEST {
            continue; // not ours: nothing to answer
        }
        let (before, requested_at) = (
            s.taken.load(Ordering::Acquire),
            s.last_cycle.load(Ordering::Acquire),
        );
        s.by_socket.store(true, Ordering::Release);
        let deadline = Instant::now() + CONFIRM_WITHIN;
        while s.taken.load(Ordering::Acquire) == before && Instant::now() < deadline {
            std::thread::sleep(Duration::from_micros(200));
        }
        let reply = if s.taken.load(Ordering::Acquire) == before {
            // The flag stays raised: the loop engages e-stop when it runs again.
            Reply::Stalled(requested_at)
        } else {
            Reply::Engaged(Engaged {
                cycle: s.engaged_at.load(Ordering::Acquire),
                requested_at,
            })
        };
        let _ = sock.send_to_addr(reply_text(reply).as_bytes(), &from);
    }
}
