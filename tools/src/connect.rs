//! Connecting to hubod, with errors a person can act on.

use std::time::Duration;

use anyhow::{Result, bail};
use hubo_ipc::wire::{StateFrame, daemon_flags};
use hubo_ipc::{Endpoint, Instance, StateReader, monotonic_ns};

/// A state frame older than this means hubod is not running any more (or is stalled).
pub const STALE_AFTER: Duration = Duration::from_secs(1);

/// A client's connection: its node and a state reader.
pub struct Client {
    /// The node (keep it alive as long as the ports).
    pub endpoint: Endpoint,
    /// The state reader.
    pub state: StateReader,
}

impl Client {
    /// Joins `instance` as `role` and opens the state channel.
    pub fn connect(instance: &Instance, role: &str) -> Result<Self> {
        let endpoint = Endpoint::new(instance, &format!("{role}-{}", std::process::id()))?;
        let state = endpoint.state_reader()?;
        Ok(Self { endpoint, state })
    }

    /// The current state: waits up to `timeout` for a frame and refuses frames of a daemon that is
    /// gone (stopping, or older than [`STALE_AFTER`]).
    pub fn current(&self, timeout: Duration) -> Result<StateFrame> {
        match self.state.wait(timeout)? {
            Some(f) => {
                check_live(&f, self.endpoint.instance())?;
                Ok(f)
            }
            None => bail!(
                "no hubod is running on instance '{}' (its channels exist, but no state came within {timeout:?}); \
                 start it with `hubod`",
                self.endpoint.instance().name()
            ),
        }
    }

    /// The next frame newer than `after_seq`, waiting up to `timeout`.
    pub fn next(&self, after_seq: u64, timeout: Duration) -> Result<StateFrame> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if let Some(f) = self.state.wait(left.min(Duration::from_millis(100)))? {
                check_live(&f, self.endpoint.instance())?;
                if f.header.seq != after_seq {
                    return Ok(f);
                }
            }
            if left.is_zero() {
                bail!("no new state from hubod on instance '{}' within {timeout:?}", self.endpoint.instance().name());
            }
        }
    }
}

/// Refuses a frame from a daemon that stopped or died.
pub fn check_live(f: &StateFrame, instance: &Instance) -> Result<()> {
    if f.daemon_flags & daemon_flags::STOPPING != 0 {
        bail!("hubod on instance '{}' has stopped", instance.name());
    }
    let age = monotonic_ns().saturating_sub(f.header.stamp_ns);
    if age > STALE_AFTER.as_nanos() as u64 {
        bail!(
            "hubod on instance '{}' is not running: its last state is {:.1} s old",
            instance.name(),
            age as f64 * 1e-9
        );
    }
    Ok(())
}
