//! The fusion rewrites (`gastereo_core::fusion`) run by the reference's default fused ops, which
//! compose the plain ops: every rewritten model computes its plain graph's values bit for bit,
//! and its FLOPs are the plain graph's.

use gastereo_core::fusion::{rewrite, Fused, Fusions};
use gastereo_core::ops::Op;
use gastereo_core::{interpreter, SeededRng};
use gastereo_models::ganet::Outputs;
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::{ganet, Arch};
use gastereo_ref::kernels::RefKernels;

#[test]
fn rewritten_models_compute_their_plain_graphs_values() {
    let confident = Outputs { window: Some(2), confidence: Some(2) };
    for (arch, h, w, max_disp, outputs) in [
        (Arch::Ganet1Refined, 32, 64, 16, confident),
        (Arch::Ganet1, 16, 48, 8, Outputs::default()),
        (Arch::Ganet11, 48, 48, 12, Outputs { window: None, confidence: Some(1) }),
    ] {
        let graph = ganet::build_with(arch, max_disp, 1, h, w, outputs).unwrap();
        let mut feeds = synthetic_weights(&graph, 5);
        let mut rng = SeededRng::new(9);
        for view in ["left", "right"] {
            feeds.insert(view.into(), rng.uniform(&[1, 3, h, w], -1.0, 1.0));
        }
        let plain = rewrite(&graph, Fusions::NONE);
        let fused = rewrite(&graph, Fusions::ALL);
        let mut kinds: Vec<&str> = fused
            .graph
            .nodes()
            .iter()
            .filter_map(|n| match &n.op {
                Op::Fused(Fused::Conv { epilogue: Some(_), .. }) => Some("conv epilogue"),
                Op::Fused(Fused::Conv { .. }) => Some("conv of a source"),
                Op::Fused(f) => Some(f.family()),
                _ => None,
            })
            .collect();
        kinds.sort();
        kinds.dedup();
        // GA-Net11's regression reads an LGA, not the softmin: no soft argmin there.
        let argmin = arch != Arch::Ganet11;
        assert!(kinds.contains(&"conv epilogue") && kinds.contains(&"soft_argmin") == argmin, "{arch}: {kinds:?}");
        let soft_confidence = argmin && outputs.confidence.is_some();
        assert_eq!(kinds.contains(&"soft_confidence"), soft_confidence, "{arch}: {kinds:?}");
        assert!(fused.graph.nodes().len() < plain.graph.nodes().len());
        assert_eq!(fused.flops.iter().sum::<f64>(), graph.flops(), "{arch}");
        let run = |plan| interpreter::run(&mut RefKernels::default(), plan, &feeds, &mut |_, _, _| Ok(())).unwrap();
        let (a, b) = (run(&plain), run(&fused));
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.shape(), y.shape());
            assert!(x.data() == y.data(), "{arch}: the rewritten graph's map differs from the plain graph's");
        }
        println!(
            "FUSION {arch} {h}×{w}: {} nodes → {}, fused {kinds:?}",
            plain.graph.nodes().len(),
            fused.graph.nodes().len()
        );
    }
}
