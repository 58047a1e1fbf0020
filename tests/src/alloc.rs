//! A counting global allocator for tests and benchmarks: allocations, live
//! bytes and their peak, per thread (so tests running in parallel do not
//! see each other's allocations). Memory is pinned by these counts, not by
//! timings.
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: adrift_tests::alloc::Counting = adrift_tests::alloc::Counting;
//! let (_, usage) = adrift_tests::alloc::measure(|| vec![0u8; 100]);
//! assert_eq!(usage.allocations, 1);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Delegates to the system allocator and counts on the calling thread.
pub struct Counting;

#[derive(Clone, Copy)]
struct State {
    allocations: usize,
    live: isize,
    peak: isize,
}

thread_local! {
    static STATE: Cell<State> = const { Cell::new(State { allocations: 0, live: 0, peak: 0 }) };
}

fn note(bytes: isize, allocation: bool) {
    let _ = STATE.try_with(|s| {
        let mut st = s.get();
        st.allocations += usize::from(allocation);
        st.live += bytes;
        st.peak = st.peak.max(st.live);
        s.set(st);
    });
}

// SAFETY: every call is forwarded unchanged to `System`; the counters are
// thread-local cells touched with `try_with`, which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize, true);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(-(layout.size() as isize), false);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size as isize - layout.size() as isize, true);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// What a computation allocated on this thread.
#[derive(Clone, Copy, Debug)]
pub struct Usage {
    /// Calls to `alloc` and `realloc`.
    pub allocations: usize,
    /// The most bytes live at once beyond those live at the start.
    pub peak_bytes: usize,
}

/// Runs `f` and reports its allocations (needs [`Counting`] as the global
/// allocator; without it the counts stay zero).
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, Usage) {
    let start = STATE.with(|s| {
        let mut st = s.get();
        st.peak = st.live;
        s.set(st);
        st
    });
    let r = f();
    let end = STATE.with(|s| s.get());
    (
        r,
        Usage {
            allocations: end.allocations - start.allocations,
            peak_bytes: (end.peak - start.live).max(0) as usize,
        },
    )
}
