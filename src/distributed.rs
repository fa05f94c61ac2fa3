//! `mpirun -n N gastereo train …` (feature `mpi`): every rank trains on its share of each batch
//! with MPI's world installed as the kernels' collective. A rank whose run fails says so, naming
//! itself, and ends the job (MPI_Abort): the others would wait for it forever. Rank 0 writes
//! checkpoints by renaming a finished file, so the last complete one survives.

use crate::training::{run_as, Ranks, TrainArgs};
use gastereo_core::collective::{self, Collective};
use gastereo_core::Result;
use gastereo_train::mpi::Mpi;
use std::sync::Arc;

pub fn run(args: TrainArgs, mpi: Mpi) -> Result<()> {
    let ranks = Ranks { rank: mpi.rank(), count: mpi.ranks(), local: mpi.local_rank(), on_node: mpi.local_ranks() };
    let mpi = Arc::new(mpi);
    let result = {
        let _on = collective::install(mpi.clone());
        run_as(args, ranks)
    };
    result.inspect_err(|e| {
        eprintln!("error: rank {} of {}: {e}", ranks.rank, ranks.count);
        mpi.abort(1)
    })
}
