//! The test-only fault switch `HUBOD_TEST_STALL_AFTER_CYCLES=N`: a backend wrapper whose read
//! blocks after N cycles until hubod is stopped, so the loop stalls (publishes nothing, answers no
//! command, reports no health) as a hung driver would make it — to test that the watchdog and the
//! command timeout notice. main.rs installs it from the environment; nothing of it is in the
//! production loop's path.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hubo_drivers::{Backend, BackendError, BoardCommand, Command, HoldAt, Measured, Refusal};

/// See the module docs.
pub struct StallAfter {
    inner: Box<dyn Backend>,
    reads_left: u64,
    stop: Arc<AtomicBool>,
}

impl StallAfter {
    /// `inner`, whose reads after the first `cycles` block until `stop` is set.
    pub fn new(inner: Box<dyn Backend>, cycles: u64, stop: Arc<AtomicBool>) -> Self {
        Self {
            inner,
            reads_left: cycles,
            stop,
        }
    }
}

impl Backend for StallAfter {
    fn kind(&self) -> u32 {
        self.inner.kind()
    }

    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
        self.inner.start(out)
    }

    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
        if self.reads_left == 0 {
            while !self.stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(10));
            }
        } else {
            self.reads_left -= 1;
        }
        self.inner.read(dt, out)
    }

    fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
        self.inner.write(cmd)
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        self.inner.stop()
    }

    fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        self.inner.board_command(cmd)
    }
}
