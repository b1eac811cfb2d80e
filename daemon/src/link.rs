//! The link between hubod's loop process and its channel process ([`crate::host`]): fixed-size
//! single-producer single-consumer rings in one private memfd that only the two processes map (it
//! has no name; the child inherits its descriptor), plus an eventfd that wakes the channel process
//! when a state frame is queued.
//!
//! Every iceoryx2 port of hubod lives in the channel process, so memory another process of the
//! group can scribble on is never mapped where the loop runs. The loop process still treats what
//! comes over the link as untrusted: each slot is a [`Pod`] wire type (any bits are a value), the
//! indices are checked on every read, and every frame is validated as it would be from a client.
//!
//! Written here rather than taken from `shmem-ipc` (the one crate for memfd rings between untrusted
//! processes): it is unmaintained since 2022 and would need zerocopy-0.3 derives on every wire type.

use std::cell::UnsafeCell;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use anyhow::{Context, Result, bail};
use bytemuck::{Pod, Zeroable};
use hubo_ipc::Instance;
use hubo_ipc::wire::{
    BoardParamsFrame, CommandReply, CommandRequest, RefFrame, SceneFrame, StateFrame, TrajRequest,
};

/// One ring: the producer owns `head`, the consumer owns `tail`; slot `i % N` holds item `i`.
#[repr(C)]
pub struct Ring<T: Pod, const N: usize> {
    head: AtomicU64,
    tail: AtomicU64,
    slots: [UnsafeCell<T>; N],
}

// SAFETY: the producer writes a slot only while it is outside `tail..head` and publishes it with
// a Release store of `head`; the consumer reads it only inside and frees it with a Release store
// of `tail`. A peer that breaks this can only make us read a torn `Pod` value, which is still a
// value, and every one is validated.
unsafe impl<T: Pod, const N: usize> Sync for Ring<T, N> {}

impl<T: Pod, const N: usize> Ring<T, N> {
    /// Items waiting; `None` if the indices are impossible (a corrupted peer).
    fn waiting(&self) -> Option<u64> {
        let (head, tail) = (
            self.head.load(Ordering::Acquire),
            self.tail.load(Ordering::Acquire),
        );
        let n = head.wrapping_sub(tail);
        (n <= N as u64).then_some(n)
    }

    /// Free slots (0 if the indices are impossible).
    pub fn space(&self) -> usize {
        self.waiting().map_or(0, |n| N - n as usize)
    }

    /// Queues `item` unless the ring is full. Real-time safe (a copy and two atomics).
    pub fn push(&self, item: &T) -> bool {
        if self.space() == 0 {
            return false;
        }
        let head = self.head.load(Ordering::Relaxed);
        // SAFETY: slot `head % N` is outside `tail..head`, so the consumer does not read it.
        unsafe { std::ptr::write_volatile(self.slots[(head % N as u64) as usize].get(), *item) };
        self.head.store(head.wrapping_add(1), Ordering::Release);
        true
    }

    /// Copies the oldest item into `out` and frees its slot; false if there is none. If the peer
    /// left impossible indices, everything waiting is dropped and counted in `corrupt`.
    pub fn pop_into(&self, out: &mut T, corrupt: &AtomicU64) -> bool {
        match self.waiting() {
            Some(0) => false,
            Some(_) => {
                let tail = self.tail.load(Ordering::Relaxed);
                // SAFETY: slot `tail % N` is inside `tail..head`, written and published by the
                // producer; any bits are a `T`.
                *out = unsafe {
                    std::ptr::read_volatile(self.slots[(tail % N as u64) as usize].get())
                };
                self.tail.store(tail.wrapping_add(1), Ordering::Release);
                true
            }
            None => {
                self.tail
                    .store(self.head.load(Ordering::Acquire), Ordering::Release);
                corrupt.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// The oldest item, if any (see [`Self::pop_into`]).
    pub fn pop(&self, corrupt: &AtomicU64) -> Option<T> {
        let mut out = T::zeroed();
        self.pop_into(&mut out, corrupt).then_some(out)
    }
}

/// A value one process writes now and then and another reads (a sequence lock): `seq` is odd
/// while it is being written, and a reader keeps its copy only if `seq` was even and did not
/// change meanwhile. 0: never written.
#[repr(C)]
pub struct SeqSlot<T: Pod> {
    seq: AtomicU64,
    value: UnsafeCell<T>,
}

// SAFETY: one writer (the loop process); a reader that races with it sees `seq` change and drops
// its copy, and a torn copy of a `Pod` is still a value (validated like any other).
unsafe impl<T: Pod> Sync for SeqSlot<T> {}

impl<T: Pod> SeqSlot<T> {
    /// Writes `value`. Real-time safe (a copy and three atomics); one writer only.
    pub fn write(&self, value: &T) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s | 1, Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        // SAFETY: the writer is alone; readers drop what they copy while `seq` is odd.
        unsafe { std::ptr::write_volatile(self.value.get(), *value) };
        self.seq.store((s | 1) + 1, Ordering::Release);
    }

    /// The value and its sequence number, if one was written and none is being written.
    pub fn read(&self) -> Option<(u64, T)> {
        let s = self.seq.load(Ordering::Acquire);
        if s == 0 || s & 1 == 1 {
            return None;
        }
        // SAFETY: any bits are a `T`; a racing write is detected below.
        let v = unsafe { std::ptr::read_volatile(self.value.get()) };
        std::sync::atomic::fence(Ordering::Acquire);
        (self.seq.load(Ordering::Relaxed) == s).then_some((s, v))
    }
}

/// A reference frame with the identity of its sender (iceoryx2's unique publisher id).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SourcedRef {
    /// The sender's id, low and high halves of the u128 (a `u128` field would align the struct
    /// to 16 bytes and pad it, which `Pod` refuses).
    source: [u64; 2],
    /// The frame as the sender wrote it.
    pub frame: RefFrame,
}

impl SourcedRef {
    /// `frame` from sender `source`.
    pub fn new(source: u128, frame: RefFrame) -> Self {
        Self {
            source: [source as u64, (source >> 64) as u64],
            frame,
        }
    }

    /// The sender's id.
    pub fn source(&self) -> u128 {
        u128::from(self.source[0]) | (u128::from(self.source[1]) << 64)
    }
}

/// Room for the instance name (`Instance` allows 32 bytes).
const MAX_INSTANCE_LEN: usize = 64;

/// What the channel process serves, written by the loop process before it starts one.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Params {
    /// Instance name, UTF-8, `instance_len` bytes.
    pub instance: [u8; MAX_INSTANCE_LEN],
    /// Bytes of `instance` in use.
    pub instance_len: u32,
    /// `[channels]` limits.
    pub max_state_readers: u32,
    /// Reference senders.
    pub max_ref_senders: u32,
    /// Command clients.
    pub max_command_clients: u32,
    /// Trajectory clients.
    pub max_traj_clients: u32,
    /// 1 if the loop runs a lock-step clock (the channel process then takes lock-step joins).
    pub lockstep: u32,
    /// How long a command or trajectory request waits for the loop process, ns.
    pub request_timeout_ns: u64,
    /// The scene the channel process publishes (checked again there: it came through memory).
    pub scene: SceneFrame,
}

impl Params {
    /// What to serve: `instance` with `limits`, requests answered within `request_timeout_s`,
    /// and `scene` on the scene channel.
    pub fn new(
        instance: &Instance,
        limits: &crate::config::ChannelLimits,
        request_timeout_s: f64,
        scene: SceneFrame,
    ) -> Self {
        let mut p = Self::zeroed();
        let name = instance.name().as_bytes();
        let n = name.len().min(MAX_INSTANCE_LEN);
        p.instance[..n].copy_from_slice(&name[..n]);
        p.instance_len = n as u32;
        p.max_state_readers = limits.max_state_readers as u32;
        p.max_ref_senders = limits.max_ref_senders as u32;
        p.max_command_clients = limits.max_command_clients as u32;
        p.max_traj_clients = limits.max_traj_clients as u32;
        p.request_timeout_ns = (request_timeout_s * 1e9) as u64;
        p.scene = scene;
        p
    }

    /// The instance to serve (validated again: the bytes came through shared memory).
    pub fn instance(&self) -> Result<Instance> {
        let n = (self.instance_len as usize).min(MAX_INSTANCE_LEN);
        Ok(Instance::new(&String::from_utf8_lossy(
            &self.instance[..n],
        ))?)
    }
}

/// A line of text from the channel process (why it could not start).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Text {
    /// Bytes of `bytes` in use.
    pub len: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// UTF-8 (cut at 1 KiB).
    pub bytes: [u8; 1024],
}

impl Text {
    /// `s`, cut at a character boundary to fit.
    pub fn new(s: &str) -> Self {
        let mut t = Self::zeroed();
        let mut n = s.len().min(t.bytes.len());
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        t.bytes[..n].copy_from_slice(&s.as_bytes()[..n]);
        t.len = n as u32;
        t
    }

    /// The text (lossy: it came from another process).
    pub fn to_string_lossy(&self) -> String {
        let n = (self.len as usize).min(self.bytes.len());
        String::from_utf8_lossy(&self.bytes[..n]).into_owned()
    }
}

/// The channel process's phase, in [`Shared::phase`].
pub mod phase {
    /// Opening its ports.
    pub const STARTING: u32 = 0;
    /// Serving.
    pub const SERVING: u32 = 1;
    /// Could not open its ports; the reason is in `errors`.
    pub const FAILED: u32 = 2;
}

/// Everything in the memfd. All-zero is a valid value (empty rings, no flags).
#[repr(C)]
pub struct Shared {
    /// Set by the loop process before it starts a channel process.
    pub params: UnsafeCell<Params>,
    /// Set by the loop process: the channel process publishes what is queued and exits.
    pub stop: AtomicU32,
    /// Set by the channel process: [`phase`].
    pub phase: AtomicU32,
    /// Bumped by the channel process on every pass of its loop (its liveness).
    pub heartbeat: AtomicU64,
    /// Loop → channel process: state frames to publish.
    pub state: Ring<StateFrame, 8>,
    /// Channel process → loop: reference frames.
    pub refs: Ring<SourcedRef, { 2 * crate::update::MAX_REFS_PER_CYCLE }>,
    /// Channel process → loop: command requests (`header.seq` = the channel process's token).
    pub commands: Ring<CommandRequest, { 4 * crate::update::MAX_COMMANDS_PER_CYCLE }>,
    /// Loop → channel process: their replies (`header.seq` = the token).
    pub replies: Ring<CommandReply, { 4 * crate::update::MAX_COMMANDS_PER_CYCLE }>,
    /// Channel process → trajectory worker: raw requests (`header.seq` = the token).
    pub trajs: Ring<TrajRequest, 2>,
    /// Trajectory worker → channel process: replies (`header.seq` = the token).
    pub traj_replies: Ring<CommandReply, 4>,
    /// Channel process → loop process: why it could not start.
    pub errors: Ring<Text, 2>,
    /// Loop → channel process: the boards' parameters (CAN), republished when they change.
    pub board_params: SeqSlot<BoardParamsFrame>,
    /// Lock-step clients: written by the channel process (joins, leaves, answers), read by the
    /// loop (which waits for them) and cleared by it (a client that timed out).
    pub lockstep: [LockstepSlot; hubo_ipc::wire::MAX_LOCKSTEP_CLIENTS],
    /// Bumped by the channel process after every change of `lockstep`; the loop sleeps on it
    /// (a futex: the word lives in memory both processes map).
    pub lockstep_bell: AtomicU32,
}

/// One lock-step client.
#[repr(C)]
#[derive(Default)]
pub struct LockstepSlot {
    /// Its token; 0 = a free slot.
    pub token: AtomicU64,
    /// The newest state it answered (0: none since it joined).
    pub answered: AtomicU64,
}

/// Wakes every waiter on `word` (another process's too: the futex is not process-private).
pub fn futex_wake(word: &AtomicU32) {
    // SAFETY: FUTEX_WAKE on a valid, aligned u32 of a shared mapping; no memory is written.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            i32::MAX,
            std::ptr::null::<libc::timespec>(),
        );
    }
}

/// Sleeps while `word` still holds `seen`, at most `timeout` (a wake, a change or a signal
/// ends it early; the caller checks again).
pub fn futex_wait(word: &AtomicU32, seen: u32, timeout: std::time::Duration) {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: FUTEX_WAIT on a valid, aligned u32 of a shared mapping with a relative timeout;
    // the kernel only reads the word and the timespec.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            seen,
            &ts as *const libc::timespec,
        );
    }
}

// SAFETY: `params` is written by the loop process only while no channel process runs; the rest is
// atomics and rings (see `Ring`).
unsafe impl Sync for Shared {}

/// The descriptors a channel process finds the link at (set up by [`Link::prepare_child`]).
pub const CHILD_MEMFD: RawFd = 3;
/// The eventfd.
pub const CHILD_EVENTFD: RawFd = 4;

/// One end of the link: the mapping and the eventfd.
pub struct Link {
    shared: *const Shared,
    memfd: OwnedFd,
    eventfd: OwnedFd,
    /// Impossible ring indices seen (a corrupted peer), since start.
    pub corrupt: AtomicU64,
}

// SAFETY: `Shared` is Sync and the mapping lives as long as the Link.
unsafe impl Send for Link {}
// SAFETY: as above.
unsafe impl Sync for Link {}

impl Link {
    /// A new link (the loop process's end), zeroed, with `params` set.
    pub fn create(params: Params) -> Result<Self> {
        // SAFETY: plain syscalls; each result is checked.
        let memfd = unsafe { libc::memfd_create(c"hubod-link".as_ptr(), libc::MFD_CLOEXEC) };
        if memfd < 0 {
            return Err(std::io::Error::last_os_error()).context("memfd_create for the link");
        }
        // SAFETY: a descriptor we just got and own.
        let memfd = unsafe { OwnedFd::from_raw_fd(memfd) };
        let size = std::mem::size_of::<Shared>() as libc::off_t;
        // SAFETY: as above.
        if unsafe { libc::ftruncate(memfd.as_raw_fd(), size) } != 0 {
            return Err(std::io::Error::last_os_error()).context("sizing the link");
        }
        // SAFETY: as above.
        let efd = unsafe { libc::eventfd(0, libc::EFD_CLOEXEC | libc::EFD_NONBLOCK) };
        if efd < 0 {
            return Err(std::io::Error::last_os_error()).context("eventfd for the link");
        }
        // SAFETY: a descriptor we just got and own.
        let eventfd = unsafe { OwnedFd::from_raw_fd(efd) };
        let link = Self::map(memfd, eventfd)?;
        // SAFETY: no channel process runs yet.
        unsafe { *link.shared().params.get() = params };
        Ok(link)
    }

    /// The channel process's end: the descriptors it inherited.
    pub fn inherited() -> Result<Self> {
        let size = std::mem::size_of::<Shared>() as libc::off_t;
        // SAFETY: plain syscalls on descriptor numbers; a closed one fails.
        let ok = unsafe {
            libc::fcntl(CHILD_EVENTFD, libc::F_GETFD) >= 0
                && libc::lseek(CHILD_MEMFD, 0, libc::SEEK_END) == size
        };
        if !ok {
            bail!(
                "no link at descriptors {CHILD_MEMFD} and {CHILD_EVENTFD}: the channel process is started by hubod only"
            );
        }
        // SAFETY: both are open, and were set up for us by the loop process (prepare_child).
        let (memfd, eventfd) = unsafe {
            (
                OwnedFd::from_raw_fd(CHILD_MEMFD),
                OwnedFd::from_raw_fd(CHILD_EVENTFD),
            )
        };
        Self::map(memfd, eventfd)
    }

    fn map(memfd: OwnedFd, eventfd: OwnedFd) -> Result<Self> {
        let size = std::mem::size_of::<Shared>();
        // SAFETY: a shared mapping of a file of exactly `size` bytes; checked for failure.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                size,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                memfd.as_raw_fd(),
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error()).context("mapping the link");
        }
        Ok(Self {
            shared: p.cast(),
            memfd,
            eventfd,
            corrupt: AtomicU64::new(0),
        })
    }

    /// The shared part.
    pub fn shared(&self) -> &Shared {
        // SAFETY: mapped for our lifetime; all-zero (a fresh memfd) is a valid `Shared`, and every
        // field is an atomic, a ring or `Pod`.
        unsafe { &*self.shared }
    }

    /// What to serve (in the channel process).
    pub fn params(&self) -> Params {
        // SAFETY: not written while a channel process runs.
        unsafe { *self.shared().params.get() }
    }

    /// Wakes the channel process. Real-time safe (one non-blocking write).
    pub fn wake(&self) {
        let one = 1u64.to_ne_bytes();
        // SAFETY: writes 8 bytes from a local buffer; a full counter (EAGAIN) is fine to ignore.
        let _ = unsafe { libc::write(self.eventfd.as_raw_fd(), one.as_ptr().cast(), 8) };
    }

    /// Waits up to `timeout_ms` for [`Self::wake`], then clears it.
    pub fn wait(&self, timeout_ms: i32) {
        let mut fds = libc::pollfd {
            fd: self.eventfd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one pollfd on the stack.
        if unsafe { libc::poll(&mut fds, 1, timeout_ms) } > 0 {
            let mut buf = [0u8; 8];
            // SAFETY: reads 8 bytes into a local buffer (non-blocking).
            let _ = unsafe { libc::read(self.eventfd.as_raw_fd(), buf.as_mut_ptr().cast(), 8) };
        }
    }

    /// Makes `cmd`'s child find the link at descriptors 3 and 4.
    pub fn prepare_child(&self, cmd: &mut std::process::Command) {
        use std::os::unix::process::CommandExt;
        let (m, e) = (self.memfd.as_raw_fd(), self.eventfd.as_raw_fd());
        // SAFETY: only async-signal-safe calls between fork and exec (dup2, prctl, getppid).
        unsafe {
            cmd.pre_exec(move || {
                // Copies above 4 first (an original may sit at 3 or 4, and dup2 onto itself would
                // keep close-on-exec), then onto 3 and 4, which clears close-on-exec there.
                let (m, e) = (
                    libc::fcntl(m, libc::F_DUPFD_CLOEXEC, 10),
                    libc::fcntl(e, libc::F_DUPFD_CLOEXEC, 10),
                );
                if m < 0
                    || e < 0
                    || libc::dup2(m, CHILD_MEMFD) < 0
                    || libc::dup2(e, CHILD_EVENTFD) < 0
                {
                    return Err(std::io::Error::last_os_error());
                }
                // The channel process must not outlive hubod: its ports would keep the instance.
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() == 1 {
                    return Err(std::io::Error::other("hubod exited"));
                }
                Ok(())
            });
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, of that size; nothing borrows it past the Link.
        unsafe { libc::munmap(self.shared as *mut _, std::mem::size_of::<Shared>()) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ring_keeps_order_refuses_when_full_and_survives_impossible_indices() {
        let link = Link::create(Params::zeroed()).expect("link");
        let ring = &link.shared().traj_replies;
        let corrupt = AtomicU64::new(0);
        for id in 0..4 {
            assert!(ring.push(&CommandReply::new(
                id,
                hubo_ipc::wire::CommandStatus::Ok,
                ""
            )));
        }
        assert!(!ring.push(&CommandReply::new(9, hubo_ipc::wire::CommandStatus::Ok, "")));
        for id in 0..2 {
            assert_eq!(ring.pop(&corrupt).map(|r| r.id), Some(id));
        }
        // A peer scribbles its index: nothing is read past it, the ring is emptied and counted.
        ring.head.store(u64::MAX / 3, Ordering::Relaxed);
        assert!(ring.pop(&corrupt).is_none());
        assert_eq!(corrupt.load(Ordering::Relaxed), 1);
        assert!(ring.push(&CommandReply::new(5, hubo_ipc::wire::CommandStatus::Ok, "")));
        assert_eq!(ring.pop(&corrupt).map(|r| r.id), Some(5));
    }

    #[test]
    fn a_seq_slot_gives_nothing_until_written_and_never_a_value_being_written() {
        let link = Link::create(Params::zeroed()).expect("link");
        let slot = &link.shared().board_params;
        assert!(slot.read().is_none(), "never written");
        let mut f = BoardParamsFrame::zeroed();
        f.asked = 1;
        slot.write(&f);
        let (s1, got) = slot.read().expect("written");
        assert_eq!(got.asked, 1);
        f.asked = 0;
        slot.write(&f);
        let (s2, got) = slot.read().expect("written again");
        assert!(s2 > s1 && got.asked == 0);
        // A writer caught in the middle (odd sequence): the reader takes nothing.
        slot.seq.store(s2 + 1, Ordering::Relaxed);
        assert!(slot.read().is_none());
    }

    #[test]
    fn a_text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(600);
        let t = Text::new(&long);
        assert_eq!(t.len, 1024);
        assert_eq!(t.to_string_lossy(), "é".repeat(512));
    }
}
