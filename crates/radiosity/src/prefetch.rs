//! Software prefetch hints for loops whose next items sit at random places in memory (the
//! BVH's child nodes, the refinement's elements and primitives).
//!
//! Role: `lines(x)` asks the CPU to start loading every cache line of `x` while the current
//! item is worked on, so that the loads of several items overlap instead of each one stalling
//! in turn. A hint only: it never faults, never changes a result, and does nothing on targets
//! other than x86-64.

/// Hints the CPU to fetch every 64-byte cache line that `x` spans.
#[inline(always)]
pub(crate) fn lines<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = x as *const T as *const i8;
        // From the line that holds the first byte to the one that holds the last. Wrapping
        // pointer arithmetic: the line start may lie before the object.
        let first = p.wrapping_sub(p as usize % 64);
        let end = p as usize + std::mem::size_of::<T>();
        let mut line = first;
        while (line as usize) < end {
            // SAFETY: a prefetch is a hint; it never faults, whatever the address.
            unsafe { _mm_prefetch(line, _MM_HINT_T0) };
            line = line.wrapping_add(64);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}
