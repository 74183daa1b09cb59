//! The one setting the binaries (`npr`, `xtask`) give their global allocator, mimalloc.
//!
//! mimalloc hands memory that stayed free for its purge delay back to the operating system
//! (`madvise`), and the next allocation of it faults in fresh pages the kernel must zero. The
//! networks free and re-allocate their whole autograd graph at every latent, so an α fit on the
//! 84,638-face elephant spent a fifth of its CPU time in the kernel's `clear_page_erms`
//! (perf, docs/benchmarks.md): with purging off, 8 fit steps took 20.5–26.1 s instead of
//! 36.5–39.4 s.
//! The price is that a process keeps its peak memory until it exits (the fit: 2.95 GB instead of
//! 2.87 GB at the end), which for these batch programs is what they use anyway.
//!
//! The option has a C API only (`mi_option_set`), hence this module's one `unsafe` call; the
//! environment variable `MIMALLOC_PURGE_DELAY` is read before `main` runs.

/// mimalloc's `mi_option_purge_delay` (its position in `mi_option_t` of mimalloc v3's
/// `mimalloc.h`; libmimalloc-sys exports no constant for it).
const PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Turns mimalloc's purging of freed memory off (purge delay −1), unless the environment sets
/// `MIMALLOC_PURGE_DELAY` itself. Call it first in `main`, before any other thread exists
/// (`mi_option_set` is not thread safe).
pub fn keep_freed_memory() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_some() {
        return;
    }
    #[allow(unsafe_code)]
    // SAFETY: `mi_option_set` stores an integer in mimalloc's option table; it takes no
    // pointers, and the caller runs it before any other thread could read that table.
    unsafe {
        libmimalloc_sys::mi_option_set(PURGE_DELAY, -1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn purge_delay_is_the_option_mimalloc_reads() {
        // SAFETY: as above; the test reads back the option it set, on this thread.
        #[allow(unsafe_code)]
        let (before, after) = unsafe {
            let before = libmimalloc_sys::mi_option_get(PURGE_DELAY);
            libmimalloc_sys::mi_option_set(PURGE_DELAY, -1);
            (before, libmimalloc_sys::mi_option_get(PURGE_DELAY))
        };
        // mimalloc v3's default purge delay is 1000 ms; a different index would read another
        // option's default.
        assert_eq!(before, 1000);
        assert_eq!(after, -1);
    }
}
