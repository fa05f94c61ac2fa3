//! The fast native CPU backend: every gastereo op forward and backward in f32 on all cores.
//!
//! Module names match the CPU reference (`gastereo-ref`, the specification these ops are tested
//! against), the GPU launchers and `shaders/`. Ops run on the current rayon pool; [`Cpu`] owns one
//! with a chosen number of threads. Results do not depend on the number of threads: every output
//! element is computed by one task in a fixed order, and reductions are split into a fixed number
//! of parts added in order.

pub mod batch_norm;
pub mod bf16;
pub mod conv;
pub mod conv_transpose;
pub mod cost_volume;
pub mod cost_volume_conv;
pub mod disparity_confidence;
pub mod disparity_regression;
pub mod elementwise;
pub mod executor;
pub mod im2col;
pub mod kernels;
pub mod l1_normalize;
pub mod lga;
mod parallel;

pub use bf16::Precision;
pub use executor::CpuExecutor;
pub mod resize;
pub mod sga;
pub mod smooth_l1;
pub mod softmin;
pub mod warp;

/// A pool of worker threads that the ops run on, and the precision of their convolutions.
pub struct Cpu {
    pool: rayon::ThreadPool,
    precision: Precision,
}

impl Cpu {
    /// `threads` workers; 0 means one per core.
    pub fn new(threads: usize) -> Cpu {
        Cpu::with_precision(threads, Precision::F32)
    }

    /// [`Cpu::new`] whose convolutions run in `precision`.
    pub fn with_precision(threads: usize, precision: Precision) -> Cpu {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("gastereo-cpu-{i}"))
            .start_handler(move |_| bf16::set(precision))
            .build()
            .expect("a thread pool");
        Cpu { pool, precision }
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Runs `f` with this pool's threads serving the ops it calls, and the caller's collective
    /// (a data-parallel run's) installed on the thread it runs on.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        let collective = gastereo_core::collective::current();
        self.pool.install(move || {
            let _on = collective.map(gastereo_core::collective::install);
            f()
        })
    }
}
