//! Large per-texel buffers. A 2048 map's buffers are tens of megabytes;
//! touched first in 4 KiB pages they cost one page fault each, which on a
//! bunny bake at 2048 was a fifth of the whole process's CPU time. On
//! Linux the buffers ask for transparent huge pages (where the system
//! leaves that to programs, `madvise` mode), 512 times fewer faults, and
//! they are filled in parallel so that the first touches are shared
//! among the threads. [`HugePageAlloc`] gives the same advice to every
//! large allocation of a program that installs it (the command line does),
//! the encoders' buffers among them.

use std::alloc::{GlobalAlloc, Layout, System};

use rayon::prelude::*;

/// Blocks below this many bytes are not worth the advice (and hold at
/// most one whole huge page).
const ADVISE_BYTES: usize = 4 << 20;

/// A vector of `n` copies of `value`, filled in parallel: in `v`'s memory
/// where it has room for `n` (the buffer of an earlier bake, handed back:
/// its pages are in memory already, where fresh ones are faulted in and
/// zeroed by the system one by one), else in a fresh vector, on huge
/// pages where the system gives them.
pub(crate) fn refilled<T: Copy + Send + Sync>(v: Option<Vec<T>>, n: usize, value: T) -> Vec<T> {
    filled_by_chunks(v, n, 1 << 16, value, |_, _| ()).0
}

/// [`refilled`], and more work on each chunk while it is in cache: chunk
/// `k` (the vector's elements from `k * chunk`, `chunk` of them but the
/// last) is filled with `value` and handed to `work(k, chunk)` by the
/// thread that filled it. A buffer filled first and worked on in a second
/// pass is read from memory twice. Returns the vector and what `work`
/// returned for each chunk, in order.
pub(crate) fn filled_by_chunks<T, R, F>(
    v: Option<Vec<T>>,
    n: usize,
    chunk: usize,
    value: T,
    work: F,
) -> (Vec<T>, Vec<R>)
where
    T: Copy + Send + Sync,
    R: Send,
    F: Fn(usize, &mut [T]) -> R + Sync,
{
    let mut v = room(v, n);
    let results = v.spare_capacity_mut()[..n]
        .par_chunks_mut(chunk.max(1))
        .enumerate()
        .map(|(k, part)| {
            for slot in part.iter_mut() {
                slot.write(value);
            }
            // SAFETY: every element of `part` was written just above, and
            // `MaybeUninit<T>` has the layout of `T`.
            let part = unsafe { &mut *(std::ptr::from_mut(part) as *mut [T]) };
            work(k, part)
        })
        .collect();
    // SAFETY: the chunks cover the first `n` elements, each written above
    // (had `work` panicked, the length would have stayed 0).
    unsafe { v.set_len(n) };
    (v, results)
}

/// `v` emptied, where it has room for `n`; else an empty vector of that
/// capacity, on huge pages where the system gives them.
fn room<T>(v: Option<Vec<T>>, n: usize) -> Vec<T> {
    match v.filter(|v| v.capacity() >= n) {
        Some(mut v) => {
            v.clear();
            v
        }
        None => {
            let mut v = Vec::with_capacity(n);
            advise_huge_pages(&mut v);
            v
        }
    }
}

/// Advises the kernel to back `v`'s (untouched) capacity with huge pages.
/// Only advice: the contents and the program's behaviour do not change.
fn advise_huge_pages<T>(v: &mut Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    // SAFETY: the range is the vector's own allocation.
    unsafe { advise(v.as_mut_ptr().cast(), bytes) };
}

/// Asks for huge pages over the whole 2 MiB pages within `bytes` from
/// `start`, when there are at least `ADVISE_BYTES` (4 MiB).
///
/// # Safety
/// `start..start + bytes` must lie within one live allocation.
unsafe fn advise(start: *mut u8, bytes: usize) {
    if bytes < ADVISE_BYTES {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = start as usize;
        let first = start.next_multiple_of(HUGE);
        let end = (start + bytes) / HUGE * HUGE;
        if end > first {
            // SAFETY: within the allocation (the caller's promise);
            // MADV_HUGEPAGE changes how pages are backed, never their
            // contents, and a failure (a kernel without THP) is harmless.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
}

/// Blocks from this many bytes on look at the C heap's growth.
const HEAP_BLOCK_BYTES: usize = 64 << 10;

/// The end of the C heap (`brk`) that [`advise_heap`] has advised so far;
/// 0 before the first block of the heap it saw.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
static HEAP_ADVISED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Asks for huge pages over the C heap as it grows, from the first block
/// of [`HEAP_BLOCK_BYTES`] or more in it on, as glibc's own
/// `glibc.malloc.hugetlb=1` tunable does (which a program cannot set for
/// itself): glibc keeps blocks below its mmap threshold (raised by the
/// command line to 32 MiB) in that heap, where 4 KiB pages each cost a
/// fault. A block above the heap's end was mapped on its own (`advise`
/// covers those).
///
/// # Safety
/// `block` was just returned by the system allocator, `bytes` long.
#[inline]
unsafe fn advise_heap(block: *mut u8, bytes: usize) {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::sync::atomic::Ordering::Relaxed;
        if bytes < HEAP_BLOCK_BYTES {
            return;
        }
        // SAFETY: `sbrk(0)` only reads the current end of the heap.
        let end = unsafe { libc::sbrk(0) } as usize;
        let mut done = HEAP_ADVISED.load(Relaxed);
        while let Some(from) = heap_to_advise(block as usize, end, done) {
            match HEAP_ADVISED.compare_exchange_weak(done, end, Relaxed, Relaxed) {
                Ok(_) => {
                    // SAFETY: `from..end` lies within the heap's pages;
                    // MADV_HUGEPAGE changes how pages are backed, never
                    // their contents.
                    unsafe {
                        libc::madvise(from as *mut libc::c_void, end - from, libc::MADV_HUGEPAGE);
                    }
                    return;
                }
                Err(now) => done = now,
            }
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    let _ = (block, bytes);
}

/// Where [`advise_heap`]'s advice for a block at `at` starts, the heap
/// ending at `end` and advised up to `done` (0: not yet): from the first
/// heap block's page, then from where the last advice ended (a multiple of
/// the page size, as the heap's end is); `None` for a block mapped on its
/// own (above the heap) or a heap advised to its end.
#[cfg_attr(not(all(target_os = "linux", target_env = "gnu")), allow(dead_code))]
fn heap_to_advise(at: usize, end: usize, done: usize) -> Option<usize> {
    (at < end && done < end).then_some(if done == 0 { at & !4095 } else { done })
}

/// The system allocator, with huge pages asked for every block of
/// `ADVISE_BYTES` (4 MiB) or more (and for a block grown to that size), and
/// with glibc, for its heap as it grows (`advise_heap`). A bake at 2048
/// allocates over 100 MB that it touches once; in 4 KiB pages the kernel's
/// page faults took a quarter of the whole process's CPU time on the
/// benchmark machine, in 2 MiB pages a fifth of that. Install it with
/// `#[global_allocator]`; the contents of memory never change.
pub struct HugePageAlloc;

// SAFETY: every call is passed to `System` as it came; the advice only
// changes how the returned pages are backed.
unsafe impl GlobalAlloc for HugePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's promises are System's.
        unsafe {
            let p = System.alloc(layout);
            if !p.is_null() {
                advise(p, layout.size());
                advise_heap(p, layout.size());
            }
            p
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        unsafe {
            let p = System.alloc_zeroed(layout);
            if !p.is_null() {
                advise(p, layout.size());
                advise_heap(p, layout.size());
            }
            p
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as for `alloc`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `alloc`.
        unsafe {
            let p = System.realloc(ptr, layout, new_size);
            if !p.is_null() {
                advise(p, new_size);
                advise_heap(p, new_size);
            }
            p
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heap_is_advised_from_its_first_block_as_it_grows() {
        let (heap_end, block) = (0x5000_0000, 0x4000_1234);
        // The first block: from its page to the heap's end.
        assert_eq!(heap_to_advise(block, heap_end, 0), Some(0x4000_1000));
        // Grown since: from where the last advice ended.
        assert_eq!(
            heap_to_advise(block, heap_end + 0x10_0000, heap_end),
            Some(heap_end)
        );
        // Nothing new, or a block mapped on its own above the heap.
        assert_eq!(heap_to_advise(block, heap_end, heap_end), None);
        assert_eq!(heap_to_advise(0x7f00_0000_0000, heap_end, 0), None);
    }

    #[test]
    fn filled_holds_its_values_small_and_large() {
        for n in [0, 1, 1000, 3 << 20] {
            let v = refilled(None, n, 7u32);
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|&x| x == 7));
            // Again in the same memory, and in fresh memory where it has
            // no room.
            let (ptr, cap) = (v.as_ptr(), v.capacity());
            let v = refilled(Some(v), n / 2, 9u32);
            assert_eq!((v.len(), v.as_ptr(), v.capacity()), (n / 2, ptr, cap));
            assert!(v.iter().all(|&x| x == 9));
            let v = refilled(Some(v), cap + 1, 5u32);
            assert_eq!(v.len(), cap + 1);
            assert!(v.iter().all(|&x| x == 5));
        }
    }
}
