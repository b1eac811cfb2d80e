//! State frames leave the loop through an outbox: the loop copies each frame into the link's state
//! ring and wakes the channel process, which publishes it on `<instance>/state` and notifies
//! `<instance>/state/event` (iceoryx2 0.10's publish-subscribe `loan` allocates per sample, which
//! the loop must not do, and its ports live in the channel process anyway). The hop costs one
//! wake-up of another process (see BENCHMARKS.md).

use std::sync::Arc;

use hubo_ipc::wire::StateFrame;

use crate::link::Link;

/// The loop's end: hand a frame over without blocking or allocating.
pub struct StateOutbox {
    link: Arc<Link>,
    /// Frames the ring had no room for (the channel process lagged or was being restarted).
    dropped: u64,
}

impl StateOutbox {
    /// The outbox of `link`.
    pub fn new(link: Arc<Link>) -> Self {
        Self { link, dropped: 0 }
    }

    /// Queues `frame` for publishing and wakes the channel process. Real-time safe.
    pub fn send(&mut self, frame: &StateFrame) {
        if !self.link.shared().state.push(frame) {
            self.dropped += 1;
        }
        self.link.wake();
    }

    /// Frames never published, since start.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}
