//! Sums across the processes of a data-parallel run (synchronized batch norm, the loss's pixel
//! count): the kernels call [`sum`], which does nothing unless a run installed a [`Collective`] on
//! this thread. It is per thread so that tests running side by side do not see each other's; an
//! executor that runs kernels on other threads installs its caller's there ([`current`]). MPI
//! itself lives in `gastereo-train` (feature `mpi`); the kernels need only this.

use std::cell::RefCell;
use std::sync::{Arc, Mutex};

/// The ranks of a run, seen from one of them. Every method is called by every rank in the same
/// order (MPI's collective semantics), never by two threads at once; the results are the same
/// bits on every rank.
pub trait Collective: Send + Sync {
    fn rank(&self) -> usize;
    fn ranks(&self) -> usize;
    /// Element-wise sums over the ranks, in place.
    fn sum_f64(&self, values: &mut [f64]);
    fn sum_f32(&self, values: &mut [f32]);
    /// Rank 0's values, in place on every rank.
    fn broadcast_f32(&self, values: &mut [f32]);
    /// Seconds spent in these calls so far, waiting for the other ranks included.
    fn seconds(&self) -> f64;
}

thread_local! {
    static CURRENT: RefCell<Option<Arc<dyn Collective>>> = const { RefCell::new(None) };
}

/// Installs `c` for this thread (the one that runs the executor) until the guard drops.
pub fn install(c: Arc<dyn Collective>) -> Installed {
    Installed(CURRENT.with(|cur| cur.borrow_mut().replace(c)))
}

/// Puts back what was installed before when dropped.
pub struct Installed(Option<Arc<dyn Collective>>);

impl Drop for Installed {
    fn drop(&mut self) {
        let before = self.0.take();
        CURRENT.with(|cur| *cur.borrow_mut() = before);
    }
}

/// The installed collective, if any.
pub fn current() -> Option<Arc<dyn Collective>> {
    CURRENT.with(|cur| cur.borrow().clone())
}

/// Sums `values` over the ranks; unchanged in a single process.
pub fn sum(values: &mut [f64]) {
    if let Some(c) = current() {
        c.sum_f64(values);
    }
}

/// [`sum`] for values of either precision (summed in f64 across the ranks).
pub fn sum_reals<T: crate::Real>(values: &mut [T]) {
    if current().is_none() {
        return;
    }
    let mut wide: Vec<f64> = values.iter().map(|v| v.to_f64().expect("a real number")).collect();
    sum(&mut wide);
    values.iter_mut().zip(wide).for_each(|(v, w)| *v = T::of(w));
}

/// `count` summed over the ranks (a batch's element count, for example).
pub fn total(count: usize) -> usize {
    let mut v = [count as f64];
    sum(&mut v);
    v[0] as usize
}

/// Ranks simulated in one process, all holding this rank's data: every sum multiplies by the
/// number of ranks. A synchronized kernel under it computes what the plain kernel computes on the
/// batch repeated that many times, which is how the backend tests check them without MPI.
pub struct Mirror {
    pub ranks: usize,
    /// The length of each sum it took, in order: ranks on different backends must call the same
    /// sequence, or MPI pairs the wrong calls.
    pub lengths: Mutex<Vec<usize>>,
}

impl Mirror {
    pub fn new(ranks: usize) -> Mirror {
        Mirror { ranks, lengths: Mutex::new(Vec::new()) }
    }

    fn took(&self, n: usize) {
        self.lengths.lock().unwrap_or_else(|e| e.into_inner()).push(n);
    }
}

impl Collective for Mirror {
    fn rank(&self) -> usize {
        0
    }
    fn ranks(&self) -> usize {
        self.ranks
    }
    fn sum_f64(&self, values: &mut [f64]) {
        self.took(values.len());
        values.iter_mut().for_each(|v| *v *= self.ranks as f64);
    }
    fn sum_f32(&self, values: &mut [f32]) {
        self.took(values.len());
        values.iter_mut().for_each(|v| *v *= self.ranks as f32);
    }
    fn broadcast_f32(&self, _: &mut [f32]) {}
    fn seconds(&self) -> f64 {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_go_through_the_installed_collective_and_only_while_it_is_installed() {
        let mut v = [1.5, 2.0];
        sum(&mut v);
        assert_eq!(v, [1.5, 2.0], "no collective: unchanged");
        let mirror = Arc::new(Mirror::new(3));
        {
            let _on = install(mirror.clone());
            sum(&mut v);
            assert_eq!(v, [4.5, 6.0]);
            assert_eq!(total(7), 21);
        }
        assert_eq!(*mirror.lengths.lock().unwrap(), [2, 1]);
        assert_eq!(total(7), 7, "uninstalled with its guard");
    }
}
