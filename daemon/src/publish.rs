//! State frames leave the loop through an outbox: the loop copies each frame into the link's state
//! ring and wakes the channel process, which publishes it on `<instance>/state` and notifies
//! `<instance>/state/event` (iceoryx2 0.10's publish-subscribe `loan` allocates per sample, which
//! the loop must not do, and its ports live in the channel process anyway). The hop costs one
//! wake-up of another process (see BENCHMARKS.md).

use std::sync::Arc;

use hubo_drivers::Backend;
use hubo_ipc::wire::{BoardParamsFrame, Header, StateFrame};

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

/// The boards' parameters leave the loop through the link's sequence-locked slot, whenever the
/// backend says they changed (read at start, limits or home written since); the channel
/// process publishes them on `<instance>/board_params`.
pub struct BoardParamsOutbox {
    link: Arc<Link>,
    generation: u64,
    started_ns: u64,
    /// Allocated once: filled in place by the backend.
    frame: Box<BoardParamsFrame>,
}

impl BoardParamsOutbox {
    /// The outbox of `link`, stamping frames with hubod's `started_ns`.
    pub fn new(link: Arc<Link>, started_ns: u64) -> Self {
        Self {
            link,
            generation: 0,
            started_ns,
            frame: Box::new(BoardParamsFrame::zeroed()),
        }
    }

    /// Hands the parameters over if they changed since the last call. Real-time safe: a
    /// comparison, and on a change a copy of a few kilobytes.
    pub fn update(&mut self, backend: &dyn Backend) {
        let g = backend.board_params_generation();
        if g == self.generation {
            return;
        }
        self.generation = g;
        backend.board_params(&mut self.frame);
        self.frame.header = Header::new(g, self.started_ns);
        self.link.shared().board_params.write(&self.frame);
        self.link.wake();
    }
}
