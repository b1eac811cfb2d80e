//! Real-time set-up of the process and the loop thread. Every step that is not permitted is
//! reported once with the fix; `realtime.required` turns that into an error.

use std::fs::File;
use std::io::Write;

use crate::config::RealtimeConfig;

/// What could be set up; kept alive while the loop runs (the DMA-latency file must stay open).
#[derive(Debug, Default)]
pub struct RealtimeState {
    /// mlockall succeeded.
    pub memory_locked: bool,
    /// The loop thread runs under SCHED_FIFO.
    pub sched_fifo: bool,
    /// /dev/cpu_dma_latency is held at 0 while this is `Some`.
    dma_latency: Option<File>,
    /// One line per step that failed, with its fix.
    pub warnings: Vec<String>,
}

impl RealtimeState {
    /// Whether /dev/cpu_dma_latency is held.
    pub fn dma_latency(&self) -> bool {
        self.dma_latency.is_some()
    }
}

/// Process-wide steps: lock memory, hold DMA latency. Call before allocating the loop's buffers.
pub fn setup_process(cfg: &RealtimeConfig) -> RealtimeState {
    let mut st = RealtimeState::default();
    if cfg.lock_memory {
        // SAFETY: plain syscall with constant flags.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            st.memory_locked = true;
        } else {
            st.warnings.push(format!(
                "mlockall not permitted ({}): page faults may delay the loop; run as root, give hubod \
                 CAP_IPC_LOCK, or set LimitMEMLOCK=infinity",
                std::io::Error::last_os_error()
            ));
        }
    }
    if cfg.cpu_dma_latency {
        match std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency") {
            Ok(mut f) => match f.write_all(&0i32.to_ne_bytes()) {
                Ok(()) => st.dma_latency = Some(f),
                Err(e) => st.warnings.push(format!("cannot write /dev/cpu_dma_latency ({e}): wake-ups may be slower")),
            },
            Err(e) => st.warnings.push(format!(
                "cannot open /dev/cpu_dma_latency ({e}): CPUs may sleep deeply and wake the loop late; \
                 run as root or give the hubo user write access to it"
            )),
        }
    }
    st
}

/// Puts the calling thread under SCHED_FIFO at `priority`. Returns a warning with the fix if not
/// permitted.
pub fn setup_loop_thread(cfg: &RealtimeConfig) -> Result<(), String> {
    if !cfg.sched_fifo {
        return Ok(());
    }
    let param = libc::sched_param {
        sched_priority: cfg.priority,
    };
    // SAFETY: pthread_self() is the calling thread; param is a valid pointer.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {} not permitted ({}): the loop runs as a normal thread and may be \
             delayed by other work; run as root, `setcap cap_sys_nice+ep $(which hubod)`, or set \
             LimitRTPRIO={} / AmbientCapabilities=CAP_SYS_NICE in the systemd unit",
            cfg.priority,
            std::io::Error::from_raw_os_error(rc),
            cfg.priority
        ))
    }
}

/// Puts the calling thread back under the normal scheduler: threads inherit SCHED_FIFO from the
/// thread that starts them (the loop thread builds the daemon), and only the loop may have it.
pub fn normal_scheduling() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pthread_self() is the calling thread; param is a valid pointer. Going down needs no
    // permission, so the result is not checked.
    let _ = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
}

/// Touches `bytes` of stack so the loop never faults on a new stack page.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 64 * 1024;
    fn touch(left: usize) {
        let mut buf = [0u8; CHUNK];
        // Keep the compiler from eliding the buffer.
        std::hint::black_box(&mut buf);
        if left > CHUNK {
            touch(left - CHUNK);
        }
    }
    touch(bytes);
}
