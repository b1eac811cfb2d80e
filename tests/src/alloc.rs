//! The workspace's one counting allocator: how often a piece of code allocates, on the thread
//! that runs it. A test binary installs it once,
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: hubo_tests::alloc::Counting = hubo_tests::alloc::Counting;
//! ```
//!
//! and measures with [`count`]. Other threads (iceoryx2's, a client's) are not counted, so a
//! count is the work of the code under test alone.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The counting global allocator: the system allocator, plus a per-thread tally while
/// [`count`] runs on that thread.
pub struct Counting;

thread_local! {
    // Const-initialised and without destructors: reading them never allocates.
    static ON: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static FREES: Cell<u64> = const { Cell::new(0) };
}

fn tally(which: &'static std::thread::LocalKey<Cell<u64>>) {
    // `try_with`: during thread teardown the keys may be gone; nothing is counted then.
    if ON.try_with(Cell::get).unwrap_or(false) {
        let _ = which.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every method forwards to the system allocator with the same arguments; the tally
// touches only thread-local counters and never the memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        tally(&ALLOCATIONS);
        // SAFETY: the caller's contract for `alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        tally(&ALLOCATIONS);
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        tally(&ALLOCATIONS);
        // SAFETY: the caller's contract for `realloc` is passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        tally(&FREES);
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// What [`count`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Allocations and reallocations.
    pub allocations: u64,
    /// Frees.
    pub frees: u64,
}

/// Runs `f` and counts the allocations and frees it made on this thread. Counts are 0 unless
/// [`Counting`] is the binary's global allocator (see the module docs; [`installed`] tells).
pub fn count<R>(f: impl FnOnce() -> R) -> (R, Counts) {
    ALLOCATIONS.with(|n| n.set(0));
    FREES.with(|n| n.set(0));
    ON.with(|on| on.set(true));
    let r = f();
    ON.with(|on| on.set(false));
    let counts = Counts {
        allocations: ALLOCATIONS.with(Cell::get),
        frees: FREES.with(Cell::get),
    };
    (r, counts)
}

/// Whether [`Counting`] is the global allocator of this binary: a count of 0 means nothing then.
pub fn installed() -> bool {
    let ((), c) = count(|| drop(std::hint::black_box(Box::new(1u8))));
    c.allocations == 1
}
