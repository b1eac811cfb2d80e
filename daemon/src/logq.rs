//! Logging from the loop without formatting or I/O on it: the loop pushes fixed-size records into
//! a bounded lock-free queue; a normal thread pops them and writes them through `tracing`. A full
//! queue drops the record and counts it (the count rides in every state frame).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use crossbeam::queue::ArrayQueue;
use hubo_drivers::BackendError;
use hubo_ipc::wire::Rejection;

/// Something the loop wants said.
#[derive(Debug, Clone, Copy)]
pub enum LogRecord {
    /// A cycle overran; `latency_ns` was its wake-up latency, `skipped` the deadlines it missed.
    Overrun {
        /// Cycle number.
        seq: u64,
        /// Deadlines skipped.
        skipped: u64,
    },
    /// The backend failed to read or write.
    Backend {
        /// `"read"` or `"write"`.
        op: &'static str,
        /// The error.
        error: BackendError,
    },
    /// Input was refused; logged at counts 1, 2, 4, 8, ... so a flood stays a trickle.
    Rejected {
        /// Why.
        why: Rejection,
        /// The counter after this one.
        total: u64,
    },
    /// E-stop engaged or released.
    EStop {
        /// true = engaged.
        engaged: bool,
    },
    /// E-stop engaged by SIGUSR1 or the e-stop socket.
    EStopOutOfBand {
        /// Which.
        via: crate::estop::Via,
    },
    /// A lock-step client did not answer a state in time: dropped, and the loop runs in real time.
    LockstepTimeout {
        /// Its token.
        token: u64,
        /// The state it did not answer.
        seq: u64,
        /// How long the loop waited, ms.
        waited_ms: u64,
    },
    /// Fewer lock-step clients than `lockstep.clients` joined in time: the loop runs in real time.
    LockstepNoClients {
        /// `lockstep.clients`.
        needed: u32,
        /// How many joined.
        joined: u32,
    },
    /// A lock-step client joined while the loop ran in real time: lock-step again.
    LockstepResumed,
}

/// The loop's end of the log queue.
#[derive(Clone)]
pub struct LogQueue {
    queue: Arc<ArrayQueue<LogRecord>>,
    dropped: Arc<AtomicU64>,
}

impl LogQueue {
    /// A queue of `capacity` records.
    pub fn new(capacity: usize) -> Self {
        Self {
            queue: Arc::new(ArrayQueue::new(capacity)),
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Real-time safe: never blocks, never allocates.
    pub fn push(&self, r: LogRecord) {
        if self.queue.push(r).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Writes every queued record through `tracing`.
    pub fn drain(&self) {
        while let Some(r) = self.queue.pop() {
            match r {
                LogRecord::Overrun { seq, skipped } => tracing::warn!(
                    cycle = seq,
                    skipped,
                    "loop overrun: missed {skipped} deadline(s)"
                ),
                LogRecord::Backend { op, error } => {
                    tracing::error!(op, "backend {op} failed: {error}")
                }
                LogRecord::Rejected { why, total } => tracing::warn!(
                    reason = why.name(),
                    total,
                    "refused input: {} (total {total})",
                    why.name()
                ),
                LogRecord::EStop { engaged: true } => {
                    tracing::warn!("e-stop engaged: holding position, references refused")
                }
                LogRecord::EStop { engaged: false } => tracing::info!("e-stop released"),
                LogRecord::LockstepTimeout {
                    token,
                    seq,
                    waited_ms,
                } => tracing::error!(
                    token,
                    cycle = seq,
                    "lock-step client {token} did not answer state {seq} within {waited_ms} ms (lockstep.answer_timeout_s): dropped; its streams hold, and the loop runs in real time until a client joins"
                ),
                LogRecord::LockstepNoClients { needed, joined } => tracing::error!(
                    "{joined} of {needed} lock-step client(s) joined within lockstep.join_timeout_s: the loop runs in real time, holding, until one joins"
                ),
                LogRecord::LockstepResumed => {
                    tracing::info!("a lock-step client joined: lock-step again")
                }
                LogRecord::EStopOutOfBand { via } => tracing::warn!(
                    "e-stop engaged (by {}): holding position, references refused",
                    match via {
                        crate::estop::Via::Signal => "SIGUSR1",
                        crate::estop::Via::Socket => "the e-stop socket",
                    }
                ),
            }
        }
    }

    /// Starts the thread that drains the queue every 20 ms until `stop` is set (then drains once
    /// more and exits).
    pub fn spawn_drain(&self, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
        let q = self.clone();
        std::thread::Builder::new()
            .name("hubod-log".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    q.drain();
                    std::thread::sleep(Duration::from_millis(20));
                }
                q.drain();
            })
            .expect("spawn log thread")
    }
}
