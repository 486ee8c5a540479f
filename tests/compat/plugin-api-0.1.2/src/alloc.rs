//! Allocation counting, so the runtime can audit the hot path: no heap
//! allocation inside a tick, in the runtime or in any bundle. The runtime's
//! own allocator cannot see a bundle's (each `cdylib` has its own), so
//! [`export_bundle!`](crate::export_bundle) installs [`CountingAllocator`]
//! as the bundle's global allocator and exports its count.

use std::{
    alloc::{GlobalAlloc, Layout, System},
    cell::Cell,
};

thread_local! {
    // Per thread: the audit is of the control thread, whatever the recorder
    // or the control socket's threads allocate meanwhile.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

#[inline]
fn count() {
    // `try_with`: during a thread's teardown the counter may be gone.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// The system allocator, counting every allocation (and reallocation) of
/// each thread.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator; the
// counter is a const-initialised thread-local cell, which allocates nothing.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract for `alloc` is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: `ptr` was allocated by this allocator, that is by `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by this allocator, that is by `System`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// How many allocations this binary's [`CountingAllocator`] has made on the
/// calling thread (0 if it is not the global allocator).
pub fn allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// The name of the symbol through which a bundle reports its count.
pub const BUNDLE_ALLOCATIONS_SYMBOL: &str = "eima_bundle_allocations";

/// The signature of that symbol.
pub type BundleAllocationsFn = extern "C" fn() -> u64;
