//! State frames leave the loop through an outbox: the loop copies each frame into a bounded
//! lock-free queue and wakes a normal thread that publishes it on `<instance>/state` and notifies
//! `<instance>/state/event`. iceoryx2 0.10's publish-subscribe `loan` allocates per sample, which
//! the loop must not do; the hop costs one thread wake-up (see BENCHMARKS.md).

use std::sync::Arc;
use std::thread::Thread;
use std::time::Duration;

use anyhow::Result;
use crossbeam::queue::ArrayQueue;
use hubo_ipc::channels::{Endpoint, Instance};
use hubo_ipc::wire::StateFrame;

use crate::worker::Worker;

/// Frames that can wait for the publisher thread; when it lags, the oldest are replaced.
const QUEUE: usize = 8;

/// The loop's end: hand a frame over without blocking or allocating.
pub struct StateOutbox {
    queue: Arc<ArrayQueue<StateFrame>>,
    publisher: Thread,
    /// Frames replaced before the publisher thread took them, since start.
    dropped: u64,
}

impl StateOutbox {
    /// Queues `frame` for publishing and wakes the publisher thread. Real-time safe.
    pub fn send(&mut self, frame: &StateFrame) {
        if self.queue.force_push(*frame).is_some() {
            self.dropped += 1;
        }
        self.publisher.unpark();
    }

    /// Frames the publisher thread never took.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Starts the publisher thread with its own iceoryx2 node; returns once `<instance>/state`
/// exists. Fails if another hubod already publishes on this instance. Dropping the worker
/// publishes what is still queued (the STOPPING frame), then stops it.
pub fn start(instance: &Instance, max_readers: usize) -> Result<(Worker, StateOutbox)> {
    let queue = Arc::new(ArrayQueue::new(QUEUE));
    let setup = {
        let instance = instance.clone();
        move || {
            Endpoint::new(&instance, "hubod-state")
                .and_then(|ep| ep.state_publisher(max_readers).map(|p| (ep, p)))
                .map_err(|e| e.to_string())
        }
    };
    let step = {
        let queue = queue.clone();
        move |(_endpoint, publisher): &mut (Endpoint, hubo_ipc::StatePublisher)| {
            while let Some(frame) = queue.pop() {
                // Connect readers that appeared meanwhile, so they get the history frame.
                publisher.update_connections();
                if publisher.publish(&frame).is_err() {
                    tracing::error!(cycle = frame.header.seq, "publishing state failed");
                }
            }
        }
    };
    // Woken by the loop every cycle; the timeout only bounds how long a stop request waits.
    let (worker, thread) = Worker::spawn("hubod-state", Duration::from_millis(100), setup, step)?;
    Ok((
        worker,
        StateOutbox {
            queue,
            publisher: thread,
            dropped: 0,
        },
    ))
}
