//! Transparent huge pages for the arrays a step streams (`docs/performance.md`, "Huge pages").
//!
//! A step reads and writes its node arrays and the bars' flags from one end of the lattice to
//! the other; with 4 KiB pages, each of its streams needs a new address translation every 4 KiB,
//! and at 12 M bars those arrays are some hundreds of megabytes. Where the system backs memory
//! with 2 MiB transparent huge pages only on request (Linux's `madvise` mode, the default of
//! many distributions), these arrays are requested to be: each is allocated, advised
//! (`madvise(MADV_HUGEPAGE)` on its whole pages) and only then written, so that its pages are
//! faulted in as huge pages. The advice changes neither the memory nor its contents; in the
//! `always` mode it changes nothing, in `never` it is ignored, and elsewhere than on Linux it is
//! not given. Only these arrays are advised: the case's preparation, whose arrays are written
//! once, took more system time to fault its memory in as huge pages than it gained.

/// Arrays of fewer bytes are not advised (less than two huge pages).
pub(crate) const LARGE: usize = 4 << 20;

/// Advises huge pages for the whole pages of `v`'s allocation (its capacity) when it holds
/// [`LARGE`] bytes or more. Pages already written keep their size: the advice takes effect
/// where `v` is written after it.
pub(crate) fn advise<T>(v: &Vec<T>) {
    #[cfg(target_os = "linux")]
    {
        let bytes = v.capacity() * size_of::<T>();
        if bytes < LARGE {
            return;
        }
        // SAFETY: `sysconf` reads a constant of the system.
        let page = match unsafe { libc::sysconf(libc::_SC_PAGESIZE) } {
            n if n > 0 => n as usize,
            _ => return,
        };
        let at = v.as_ptr() as usize;
        let (start, end) = (at.next_multiple_of(page), (at + bytes) / page * page);
        if end > start {
            // SAFETY: advice on whole pages of `v`'s own allocation, which reads and writes none
            // of their bytes; its result is ignored (without transparent huge pages it fails and
            // changes nothing).
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = v;
}

/// The elements of `it`, `n` of them at most, in an advised allocation of `n`.
pub(crate) fn collected<T>(n: usize, it: impl IntoIterator<Item = T>) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise(&v);
    v.extend(it.into_iter().take(n));
    v
}

/// `f(0), f(1), ..., f(n - 1)` in an advised allocation of `n`, written in parallel: the
/// first writes to new pages (the system zeroing each, most of the time of so simple a fill)
/// then take every thread. The same values in the same places as [`collected`].
pub(crate) fn collected_with<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use rayon::prelude::*;
    let mut v = Vec::with_capacity(n);
    advise(&v);
    // Pieces of at least 64 KiB, so that a piece is many pages.
    let piece = (65536 / size_of::<T>().max(1)).max(1);
    v.spare_capacity_mut()[..n]
        .par_chunks_mut(piece)
        .enumerate()
        .for_each(|(c, out)| {
            for (k, e) in out.iter_mut().enumerate() {
                e.write(f(c * piece + k));
            }
        });
    // SAFETY: the first `n` elements of the capacity were all written just above.
    unsafe { v.set_len(n) };
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collected_arrays_hold_their_elements_large_or_small() {
        for n in [0, 3, LARGE / 8 + 5] {
            let v = collected(n, (0..).map(|k: u64| k * 3));
            assert_eq!(v.len(), n);
            assert!(v.iter().enumerate().all(|(k, &x)| x == 3 * k as u64));
        }
        // No more than `n`, from a longer iterator.
        assert_eq!(collected(2, [1, 2, 3]), vec![1, 2]);
    }

    #[test]
    fn arrays_collected_in_parallel_hold_the_values_of_one_pass() {
        // Lengths below, at and past a piece (65536 bytes: 8192 u64s) and of several pieces.
        for n in [0, 1, 8191, 8192, 8193, LARGE / 8 + 5] {
            let v = collected_with(n, |k| (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            assert_eq!(
                v,
                collected(
                    n,
                    (0..n as u64).map(|k| k.wrapping_mul(0x9e37_79b9_7f4a_7c15))
                )
            );
        }
    }
}
