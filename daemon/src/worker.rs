//! A helper thread of hubod (the state publisher, the command relay): built on its own thread —
//! iceoryx2 ports cannot move between threads — and stopped and joined when dropped.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use anyhow::{Context, Result};

/// See the module docs.
pub struct Worker {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts thread `name`: `setup` runs on it and its error, if any, is returned here; then
    /// `step` runs until the worker is dropped, sleeping up to `idle` between steps (or until
    /// [`Thread::unpark`] on the returned handle). After the stop request `step` runs once more,
    /// so that work queued before it is done.
    pub fn spawn<S>(
        name: &str,
        idle: Duration,
        setup: impl FnOnce() -> Result<S, String> + Send + 'static,
        mut step: impl FnMut(&mut S) + Send + 'static,
    ) -> Result<(Self, Thread)> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let thread = std::thread::Builder::new().name(name.into()).spawn({
            let stop = stop.clone();
            move || {
                crate::rt::normal_scheduling();
                let mut state = match setup() {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(()));
                        s
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                loop {
                    let stopping = stop.load(Ordering::Relaxed);
                    step(&mut state);
                    if stopping {
                        return;
                    }
                    std::thread::park_timeout(idle);
                }
            }
        })?;
        ready_rx
            .recv()
            .with_context(|| format!("thread {name} died during set-up"))?
            .map_err(anyhow::Error::msg)?;
        let handle = thread.thread().clone();
        Ok((
            Self {
                stop,
                thread: Some(thread),
            },
            handle,
        ))
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}
