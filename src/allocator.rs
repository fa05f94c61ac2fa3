//! The global allocator of the `gastereo` command and the CPU benchmarks (a library leaves the
//! choice to the program; `benches/` include this file by path).
//!
//! jemalloc with transparent huge pages, and large blocks kept for reuse: every large tensor of
//! the native CPU backend would otherwise be fresh memory, and first touching it cost more than
//! the ops themselves (on a 2-core VM, 12 µs a 4 KiB page: a trilinear up-sampling to
//! 193 × 304 × 1008 took 1 s, 0.07 s with huge pages). jemalloc returns blocks over 8 MiB to the
//! system at once unless `oversize_threshold` is 0 (LGA at 193 × 64 × 1248: 0.29 s, 0.24 s).
//! One arena, never purged: a training step frees on one thread what another allocated, and with
//! an arena per thread that memory was faulted in afresh every step (GA-Net-1, 240×576, batch 4:
//! 7.0 s a step and 4.7 GB resident; 5.4 s and 3.6 GB with one arena; inference is unchanged).

#[global_allocator]
static ALLOCATOR: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

/// jemalloc reads its options from this symbol (a C string) when it starts.
#[used]
#[export_name = "_rjem_malloc_conf"]
static MALLOC_CONF: &[u8] = b"thp:always,oversize_threshold:0,dirty_decay_ms:-1,narenas:1\0";
