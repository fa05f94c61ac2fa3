//! The ranks of an MPI job (`mpirun`, Slurm's `srun`) as a [`Collective`]. Sums are reduced to
//! rank 0 and broadcast from it, rather than all-reduced, so that every rank holds the same bits
//! whatever order an implementation adds in: ranks whose weights drifted apart by a rounding
//! would no longer train one model.

use gastereo_core::collective::Collective;
use gastereo_core::{Error, Result};
use mpi::collective::SystemOperation;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Threading;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// MPI's world, from the thread that runs the step or from the executor's (never both at once:
/// MPI is initialized for serialized calls, and the lock makes them so).
pub struct Mpi {
    world: Mutex<SimpleCommunicator>,
    rank: usize,
    ranks: usize,
    /// The rank on its node (which GPU it takes), and the ranks there (how many cores are its).
    local_rank: usize,
    local_ranks: usize,
    /// Nanoseconds spent in MPI calls, waiting for the other ranks included.
    nanos: AtomicU64,
}

// SAFETY: MPI is initialized with MPI_THREAD_SERIALIZED, which allows calls from any thread one
// at a time; every call goes through the mutex.
unsafe impl Send for Mpi {}
unsafe impl Sync for Mpi {}

/// Initializes MPI. Without `mpirun` a process is rank 0 of 1 (MPI's singleton start).
pub fn init() -> Result<(Universe, Mpi)> {
    let (universe, threading) = mpi::initialize_with_threading(Threading::Serialized)
        .ok_or_else(|| Error::Invalid("MPI was initialized already".into()))?;
    if threading < Threading::Serialized {
        return Err(Error::Invalid(format!("this MPI offers {threading:?} threading; gastereo needs Serialized")));
    }
    let world = universe.world();
    let (rank, ranks) = (world.rank() as usize, world.size() as usize);
    let node = world.split_shared(world.rank());
    let (local_rank, local_ranks) = (node.rank() as usize, node.size() as usize);
    let world = Mutex::new(world);
    Ok((universe, Mpi { world, rank, ranks, local_rank, local_ranks, nanos: AtomicU64::new(0) }))
}

impl Mpi {
    pub fn local_rank(&self) -> usize {
        self.local_rank
    }

    pub fn local_ranks(&self) -> usize {
        self.local_ranks
    }

    /// Ends every rank of the job (MPI_Abort): for an error on one rank, which the others,
    /// waiting in a collective for it, would never see.
    pub fn abort(&self, code: i32) -> ! {
        self.world.lock().unwrap_or_else(|e| e.into_inner()).abort(code)
    }

    fn timed<R>(&self, f: impl FnOnce(&SimpleCommunicator) -> R) -> R {
        let started = Instant::now();
        let r = f(&self.world.lock().unwrap_or_else(|e| e.into_inner()));
        self.nanos.fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
        r
    }

    fn reduce_then_broadcast<T: Equivalence + Copy + Default>(&self, values: &mut [T]) {
        self.timed(|world| {
            let root = world.process_at_rank(0);
            if self.rank == 0 {
                let mut total = vec![T::default(); values.len()];
                root.reduce_into_root(&values[..], &mut total[..], SystemOperation::sum());
                values.copy_from_slice(&total);
            } else {
                root.reduce_into(&values[..], SystemOperation::sum());
            }
            root.broadcast_into(values);
        })
    }
}

impl Collective for Mpi {
    fn rank(&self) -> usize {
        self.rank
    }
    fn ranks(&self) -> usize {
        self.ranks
    }
    fn sum_f64(&self, values: &mut [f64]) {
        self.reduce_then_broadcast(values)
    }
    fn sum_f32(&self, values: &mut [f32]) {
        self.reduce_then_broadcast(values)
    }
    fn broadcast_f32(&self, values: &mut [f32]) {
        self.timed(|world| world.process_at_rank(0).broadcast_into(values))
    }
    fn seconds(&self) -> f64 {
        self.nanos.load(Ordering::Relaxed) as f64 * 1e-9
    }
}
