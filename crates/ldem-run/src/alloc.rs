//! The allocator of ldem's programs: the system's, with every large allocation (the lattice's
//! and the solver's arrays) advised to be backed by transparent huge pages.
//!
//! A step streams its arrays from one end of the lattice to the other; with 4 KiB pages, a
//! 12 M-bar lattice's hundreds of megabytes need a page-table walk every few hundred nodes of
//! each stream. Where the kernel's transparent huge pages are in `madvise` mode (the default of
//! many distributions), memory is backed by 2 MiB pages only where a program asks for them:
//! `LargePages` asks, for each allocation of [`LARGE`] bytes or more, right after it is made
//! (before its pages are first touched, so that they are faulted in as huge pages). Nothing
//! else changes: the memory and its contents are the system allocator's. In `always` mode the
//! advice changes nothing, in `never` mode it is ignored, and elsewhere than on Linux it is not
//! given (`docs/performance.md`, "Huge pages").
//!
//! ```no_run
//! #[global_allocator]
//! static ALLOCATOR: ldem_run::alloc::LargePages = ldem_run::alloc::LargePages;
//! ```

use std::alloc::{GlobalAlloc, Layout, System};

/// Allocations of at least this many bytes are advised to use huge pages (two of them).
pub const LARGE: usize = 4 << 20;

/// The system allocator, advising huge pages for allocations of [`LARGE`] bytes or more.
#[derive(Clone, Copy, Debug, Default)]
pub struct LargePages;

// SAFETY: every call is the system allocator's with the same arguments; the advice given after
// it reads and writes no memory.
unsafe impl GlobalAlloc for LargePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on (`ptr` came from `System` through us).
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

/// Advises huge pages for the whole pages within `size` bytes from `p` (none if `p` is null
/// or `size` below [`LARGE`]).
fn advise(p: *mut u8, size: usize) {
    #[cfg(target_os = "linux")]
    if size >= LARGE && !p.is_null() {
        // SAFETY: `sysconf` reads a constant of the system.
        let page = match unsafe { libc::sysconf(libc::_SC_PAGESIZE) } {
            n if n > 0 => n as usize,
            _ => return,
        };
        let start = (p as usize).next_multiple_of(page);
        let end = (p as usize + size) / page * page;
        if end > start {
            // SAFETY: advice on whole pages of this allocation alone, which reads and writes
            // none of their bytes; its result is ignored (without transparent huge pages it
            // fails and changes nothing).
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, size);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_pages_allocates_as_the_system_does() {
        for (size, align) in [(8, 8), (LARGE - 8, 8), (LARGE, 8), (3 * LARGE + 5, 64)] {
            let layout = Layout::from_size_align(size, align).unwrap();
            // SAFETY: a non-zero size; the block is written within its size, grown, read and
            // freed with its layouts.
            unsafe {
                let p = LargePages.alloc_zeroed(layout);
                assert!(!p.is_null() && (p as usize).is_multiple_of(align));
                assert!((0..size).step_by(4093).all(|k| *p.add(k) == 0), "zeroed");
                *p.add(size - 1) = 7;
                let q = LargePages.realloc(p, layout, 2 * size);
                assert!(!q.is_null() && *q.add(size - 1) == 7, "contents kept");
                LargePages.dealloc(q, Layout::from_size_align(2 * size, align).unwrap());
            }
        }
    }
}
