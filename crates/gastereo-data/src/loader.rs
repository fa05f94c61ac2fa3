//! Batches made on background threads, in step order, so the device never waits for data. What a
//! step gets depends only on the seed and the step: sample `k = (step − 1)·batch + j` is pair
//! `perm_epoch[k mod len]` of a list (a seeded shuffle per epoch) or scene `k` of the generator,
//! and its crop is drawn from a generator seeded by `k`. A resumed run gets the same batches, and
//! rank r of a data-parallel run of N gets the r-th N-th of each step's samples.

use crate::dataset::Dataset;
use crate::sample::Sample;
use gastereo_core::{Result, SeededRng};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The pair index of sample `k` of a dataset of `len` pairs.
fn pair_index(seed: u64, k: u64, len: Option<usize>) -> u64 {
    let Some(len) = len else { return k };
    let (epoch, pos) = (k / len as u64, (k % len as u64) as usize);
    let mut order: Vec<u64> = (0..len as u64).collect();
    let mut rng = SeededRng::new(mix(seed, epoch));
    for i in (1..len).rev() {
        order.swap(i, rng.usize(0..=i));
    }
    order[pos]
}

/// How batches are made.
#[derive(Clone, Copy, Debug)]
pub struct Plan {
    /// The step's batch, over all ranks.
    pub batch: usize,
    pub crop: (usize, usize),
    pub seed: u64,
    /// Photometric augmentation ([`crate::synth::augment`]), before standardizing.
    pub augment: bool,
    /// This process's share of each batch: (rank, ranks); (0, 1) alone.
    pub share: (usize, usize),
}

impl Plan {
    /// The samples of each step this process takes.
    pub fn per_rank(&self) -> usize {
        self.batch / self.share.1.max(1)
    }
}

/// Sample `k`: augmented if the plan says so, standardized over the whole image, then cropped.
pub fn sample(ds: &dyn Dataset, plan: Plan, k: u64) -> Result<Sample> {
    let mut s = ds.get(pair_index(plan.seed, k, ds.pairs()))?;
    if plan.augment {
        crate::synth::augment(&mut s, &mut SeededRng::new(mix(plan.seed ^ 0xA06, k)));
    }
    let s = s.standardized()?;
    let mut rng = SeededRng::new(mix(plan.seed ^ 0xC409, k));
    Ok(if (s.height, s.width) == plan.crop { s } else { s.crop(plan.crop.0, plan.crop.1, &mut rng) })
}

pub struct Loader {
    rx: Receiver<(u64, Result<Vec<Sample>>)>,
    ready: BTreeMap<u64, Result<Vec<Sample>>>,
    next: u64,
}

impl Loader {
    /// Batches (this rank's share) for steps `first`, `first + 1`, … on `workers` threads, a few
    /// steps ahead.
    pub fn start(ds: Arc<dyn Dataset>, plan: Plan, first: u64, workers: usize) -> Loader {
        let (tx, rx) = sync_channel(workers + 1);
        let counter = Arc::new(AtomicU64::new(first));
        for i in 0..workers.max(1) {
            let (tx, ds, counter) = (tx.clone(), ds.clone(), counter.clone());
            std::thread::Builder::new()
                .name(format!("gastereo-data-{i}"))
                .spawn(move || loop {
                    let step = counter.fetch_add(1, Ordering::SeqCst);
                    let first = (step - 1) * plan.batch as u64 + (plan.share.0 * plan.per_rank()) as u64;
                    let ks = (0..plan.per_rank() as u64).map(|j| first + j);
                    let batch = ks.map(|k| sample(ds.as_ref(), plan, k)).collect();
                    if tx.send((step, batch)).is_err() {
                        return;
                    }
                })
                .expect("a data thread");
        }
        Loader { rx, ready: BTreeMap::new(), next: first }
    }

    /// The batch of the next step.
    pub fn next_batch(&mut self) -> Result<Vec<Sample>> {
        while !self.ready.contains_key(&self.next) {
            let (step, batch) = self.rx.recv().expect("the data threads run until the loader goes");
            self.ready.insert(step, batch);
        }
        let batch = self.ready.remove(&self.next).expect("checked");
        self.next += 1;
        batch
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Synthetic;
    use crate::synth::Mix;

    #[test]
    fn augmentation_changes_each_view_its_own_way_and_not_the_ground_truth() {
        let ds = Synthetic { seed: 3, height: 32, width: 48, max_disp: 16.0, zoom: 1.0, mix: Mix::default() };
        let plan = Plan { batch: 1, crop: (32, 48), seed: 5, augment: false, share: (0, 1) };
        let augmented = Plan { augment: true, ..plan };
        let (plain, aug) = (sample(&ds, plan, 7).unwrap(), sample(&ds, augmented, 7).unwrap());
        assert_eq!(aug, sample(&ds, augmented, 7).unwrap(), "the same (seed, sample), the same pair");
        assert_eq!(aug.disp, plain.disp);
        let change = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<_>>();
        let (dl, dr) = (change(&aug.left, &plain.left), change(&aug.right, &plain.right));
        assert!(dl.iter().any(|d| d.abs() > 1e-3) && dr.iter().any(|d| d.abs() > 1e-3));
        assert_ne!(dl, dr, "both views changed alike");
        assert_ne!(aug, sample(&ds, augmented, 8).unwrap());
    }

    #[test]
    fn the_ranks_shares_make_up_the_batch_one_process_takes() {
        let ds: Arc<dyn Dataset> =
            Arc::new(Synthetic { seed: 2, height: 16, width: 24, max_disp: 8.0, zoom: 1.0, mix: Mix::default() });
        let plan = Plan { batch: 4, crop: (16, 24), seed: 9, augment: true, share: (0, 1) };
        let step = |plan: Plan| Loader::start(ds.clone(), plan, 3, 1).next_batch().unwrap();
        let whole = step(plan);
        let shares: Vec<Sample> = (0..2).flat_map(|rank| step(Plan { share: (rank, 2), ..plan })).collect();
        assert_eq!(whole.len(), 4);
        assert_eq!(shares, whole);
        assert_ne!(step(plan), Loader::start(ds.clone(), plan, 4, 1).next_batch().unwrap(), "another step");
    }
}
