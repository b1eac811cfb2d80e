//! systemd's notify protocol (`Type=notify`, `WatchdogSec=`), a no-op when not under systemd
//! (no `NOTIFY_SOCKET`). READY=1 once the loop has run a cycle (its channels exist and the first
//! state frame is out); WATCHDOG=1 from the loop's health — a thread pings only while the loop
//! keeps cycling, so a stalled loop stops the pings and systemd restarts hubod; STOPPING=1 when
//! the daemon is asked to stop. The loop only stores a timestamp (one atomic store per cycle).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use sd_notify::NotifyState;

/// What the loop tells the notifier: when it last finished a cycle (CLOCK_MONOTONIC ns; 0 = not yet).
#[derive(Debug, Default)]
pub struct Health {
    last_cycle_ns: AtomicU64,
}

impl Health {
    /// Called by the loop after each published cycle. Real-time safe.
    pub fn cycled(&self, now_ns: u64) {
        self.last_cycle_ns.store(now_ns, Ordering::Relaxed);
    }
}

/// Starts the notifier thread if systemd (or a test) listens; `None` otherwise.
pub fn spawn(health: Arc<Health>, stop: Arc<AtomicBool>) -> Option<JoinHandle<()>> {
    std::env::var_os("NOTIFY_SOCKET")?;
    let watchdog = sd_notify::watchdog_enabled();
    let thread = std::thread::Builder::new()
        .name("hubod-notify".into())
        .spawn(move || {
            // Ping three times per watchdog interval while the loop cycled in the last half of one.
            let tick = watchdog.map_or(Duration::from_millis(100), |w| {
                (w / 3).max(Duration::from_millis(1))
            });
            let fresh = watchdog.map_or(u64::MAX, |w| (w / 2).as_nanos() as u64);
            let mut ready = false;
            loop {
                if stop.load(Ordering::Relaxed) {
                    let _ = sd_notify::notify(&[NotifyState::Stopping]);
                    return;
                }
                let last = health.last_cycle_ns.load(Ordering::Relaxed);
                if last != 0 {
                    if !ready {
                        let _ = sd_notify::notify(&[NotifyState::Ready]);
                        ready = true;
                    }
                    if watchdog.is_some() && hubo_ipc::monotonic_ns().saturating_sub(last) < fresh {
                        let _ = sd_notify::notify(&[NotifyState::Watchdog]);
                    }
                }
                std::thread::sleep(tick.min(Duration::from_millis(100)));
            }
        });
    thread.ok()
}
