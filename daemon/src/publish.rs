//! State frames leave the loop through an outbox: the loop copies each frame into a bounded
//! lock-free queue and wakes a normal thread that publishes it on `<instance>/state` and notifies
//! `<instance>/state/event`. iceoryx2 0.10's publish-subscribe `loan` allocates per sample, which
//! the loop must not do; the hop costs one thread wake-up (see BENCHMARKS.md).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use anyhow::{Context, Result};
use crossbeam::queue::ArrayQueue;
use hubo_ipc::channels::{Endpoint, Instance, IpcError};
use hubo_ipc::wire::StateFrame;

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

/// The publisher thread; finishes publishing what is queued and stops when dropped.
pub struct StatePublisherThread {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for StatePublisherThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Starts the publisher thread with its own iceoryx2 node; returns once `<instance>/state`
/// exists. Fails if another hubod already publishes on this instance.
pub fn start(instance: &Instance) -> Result<(StatePublisherThread, StateOutbox)> {
    let queue = Arc::new(ArrayQueue::new(QUEUE));
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let thread = std::thread::Builder::new().name("hubod-state".into()).spawn({
        let (instance, stop, queue) = (instance.clone(), stop.clone(), queue.clone());
        move || {
            let opened = Endpoint::new(&instance, "hubod-state").and_then(|ep| ep.state_publisher().map(|p| (ep, p)));
            let (_ep, publisher) = match opened {
                Ok(p) => {
                    let _ = ready_tx.send(Ok(()));
                    p
                }
                Err(IpcError::Transport { what: "state publisher", .. }) => {
                    let _ = ready_tx.send(Err(format!(
                        "another hubod is already running on instance '{}' (stop it, or use --instance)",
                        instance.name()
                    )));
                    return;
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return;
                }
            };
            loop {
                let stopping = stop.load(Ordering::Relaxed);
                while let Some(frame) = queue.pop() {
                    // Connect readers that appeared meanwhile, so they get the history frame.
                    publisher.update_connections();
                    if publisher.publish(&frame).is_err() {
                        tracing::error!(cycle = frame.header.seq, "publishing state failed");
                    }
                }
                if stopping {
                    return;
                }
                std::thread::park_timeout(Duration::from_millis(100));
            }
        }
    })?;
    ready_rx.recv().context("state publisher thread died")?.map_err(anyhow::Error::msg)?;
    let outbox = StateOutbox { queue, publisher: thread.thread().clone(), dropped: 0 };
    Ok((StatePublisherThread { stop, thread: Some(thread) }, outbox))
}
