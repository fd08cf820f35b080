//! Large per-texel buffers. A 2048 map's buffers are tens of megabytes;
//! touched first in 4 KiB pages they cost one page fault each, which on a
//! bunny bake at 2048 was a fifth of the whole process's CPU time. On
//! Linux the buffers ask for transparent huge pages (where the system
//! leaves that to programs, `madvise` mode), 512 times fewer faults, and
//! they are filled in parallel so that the first touches are shared
//! among the threads.

use rayon::prelude::*;

/// Buffers below this many bytes are not worth the advice.
const ADVISE_BYTES: usize = 4 << 20;

/// A vector of `n` copies of `value`, filled in parallel, on huge pages
/// where the system gives them.
pub(crate) fn filled<T: Copy + Send + Sync>(n: usize, value: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge_pages(&mut v);
    v.par_extend(rayon::iter::repeat_n(value, n));
    v
}

/// Advises the kernel to back `v`'s (untouched) capacity with huge pages.
/// Only advice: the contents and the program's behaviour do not change.
fn advise_huge_pages<T>(v: &mut Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes < ADVISE_BYTES {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = v.as_mut_ptr() as usize;
        let first = start.next_multiple_of(HUGE);
        let end = (start + bytes) / HUGE * HUGE;
        if end > first {
            // SAFETY: the range lies within the vector's own allocation;
            // MADV_HUGEPAGE changes how pages are backed, never their
            // contents, and a failure (a kernel without THP) is harmless.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filled_holds_its_values_small_and_large() {
        for n in [0, 1, 1000, 3 << 20] {
            let v = filled(n, 7u32);
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|&x| x == 7));
        }
    }
}
