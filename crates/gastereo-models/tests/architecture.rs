//! The graphs hold exactly the official parameters (counts from the unmodified model definitions).

use gastereo_models::{ganet, Arch};

fn trainable(arch: Arch) -> (usize, usize) {
    let g = ganet::build(arch, 12, 1, 48, 96).unwrap();
    let params = g.params();
    let weights: usize = params
        .iter()
        .filter(|(n, _)| !n.ends_with("running_mean") && !n.ends_with("running_var"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum();
    (weights, params.len())
}

#[test]
fn ganet_deep_has_the_official_parameters() {
    // 6,580,112 in the state_dict, less the unused training heads disp0, disp1 (864 each) and deconv0b (6,560).
    let (weights, tensors) = trainable(Arch::GanetDeep);
    assert_eq!(weights, 6_580_112 - 2 * 864 - 6_560);
    // 479 keys = 84 conv weights + 79 BNs × 5 (the reference notes say 95 BNs, but 479 only adds up
    // with 79, which is what the module list holds); less num_batches_tracked, disp0/disp1 (1 each)
    // and deconv0b (2 convs + 2 BNs of 4).
    assert_eq!(tensors, 479 - 79 - 2 - 10);
}

#[test]
fn ganet11_has_the_official_parameters() {
    let (weights, _) = trainable(Arch::Ganet11);
    assert_eq!(weights, 4_483_728 - 864);
}

#[test]
fn ganet_rejects_sizes_the_official_code_cannot_run() {
    let err = ganet::build(Arch::GanetDeep, 192, 1, 50, 96).unwrap_err().to_string();
    assert!(err.contains("50×96") && err.contains("48"), "{err}");
    let err = ganet::build(Arch::Ganet11, 100, 1, 48, 96).unwrap_err().to_string();
    assert!(err.contains("100"), "{err}");
}

/// The learned parameters of a graph (not the batch norms' running statistics).
fn learned(g: &gastereo_core::graph::Graph) -> usize {
    g.params()
        .iter()
        .filter(|(n, _)| !n.ends_with("running_mean") && !n.ends_with("running_var"))
        .map(|(_, s)| s.iter().product::<usize>())
        .sum()
}

#[test]
fn ganet1_is_light_enough_for_real_time() {
    // 1000×300 pads to 1008×304 (multiples of 16).
    let g = ganet::build(Arch::Ganet1, 192, 1, 304, 1008).unwrap();
    let params = learned(&g);
    let gflop = g.flops() * 1e-9;
    println!("GA-Net-1: {params} parameters, {gflop:.1} GFLOP at 1000x300");
    let refined = ganet::build(Arch::Ganet1Refined, 192, 1, 304, 1008).unwrap().flops() * 1e-9;
    println!("GA-Net-1r: {refined:.1} GFLOP at 1000x300");
    assert!(refined > gflop && refined <= 1.25 * gflop, "the refinement takes {:.1} GFLOP", refined - gflop);
    let second = ganet::build(Arch::Ganet1Refined2, 192, 1, 304, 1008).unwrap();
    let second_params = learned(&second);
    let second_gflop = second.flops() * 1e-9;
    println!("GA-Net-1r2: {second_params} parameters, {second_gflop:.1} GFLOP at 1000x300");
    // The second SGA and its guidance: a tenth more work, still real-time.
    assert!(second_gflop > refined && second_gflop <= 1.15 * refined, "{second_gflop} GFLOP");
    let third = ganet::build(Arch::Ganet1Refined3, 192, 1, 304, 1008).unwrap();
    let (third_params, third_gflop) = (learned(&third), third.flops() * 1e-9);
    println!("GA-Net-1r3: {third_params} parameters, {third_gflop:.1} GFLOP at 1000x300");
    // The matching refinement: a few thousand weights, a fifth more work at most.
    assert!((5_000..20_000).contains(&(third_params - second_params)), "{third_params} parameters");
    assert!(third_gflop > second_gflop && third_gflop <= 1.2 * second_gflop, "{third_gflop} GFLOP");
    assert!((250_000..600_000).contains(&params), "{params} parameters (the paper: about 0.5 M)");
    assert!(gflop <= 50.0, "{gflop} GFLOP");
    let deep = ganet::build(Arch::GanetDeep, 192, 1, 384, 1248).unwrap().flops() * 1e-9;
    println!("GA-Net-deep: {deep:.0} GFLOP at 1248x384");
    assert!(deep > 10.0 * gflop);
}

/// How many 3D convolutions (not the heads' 32→1), SGA and LGA layers `g` runs.
fn layers(g: &gastereo_core::graph::Graph) -> (usize, usize, usize) {
    use gastereo_core::ops::Op;
    let count = |f: &dyn Fn(&gastereo_core::graph::Node) -> bool| g.nodes().iter().filter(|n| f(n)).count();
    let conv3d = count(&|n| matches!(n.op, Op::Conv(_) | Op::ConvTranspose(_)) && n.shape.len() == 5 && n.shape[1] > 1);
    (conv3d, count(&|n| matches!(n.op, Op::Sga)), count(&|n| matches!(n.op, Op::Lga)))
}

#[test]
fn ganet_n_family_has_its_layers_and_grows_as_the_papers() {
    // 1000×300 pads to 1008×336 (multiples of 48).
    let (mut params, mut gflop) = (0, 0.0);
    // (arch, 3D convolutions, SGA layers, the paper's parameters in millions)
    let family = [(Arch::Ganet2, 2, 1, 0.7), (Arch::Ganet3, 3, 2, 0.8), (Arch::Ganet7, 7, 2, 1.3)];
    for (arch, convs, sgas, paper) in family {
        let g = ganet::build(arch, 192, 1, 336, 1008).unwrap();
        let (p, f) = (learned(&g), g.flops() * 1e-9);
        let aggregation: usize = g
            .params()
            .iter()
            .filter(|(n, _)| n.starts_with("cost_agg.") && !n.ends_with("running_mean") && !n.ends_with("running_var"))
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        println!("{arch}: {p} parameters, {aggregation} in cost_agg (the paper: {paper} M), {f:.0} GFLOP at 1000x300");
        // LGA twice before the softmin and twice after (the official `DispAgg`).
        assert_eq!(layers(&g), (convs, sgas, 4), "{arch}");
        assert!(p > params && f > gflop, "{arch} is no larger than the one before it");
        (params, gflop) = (p, f);
    }
    let eleven = ganet::build(Arch::Ganet11, 192, 1, 336, 1008).unwrap();
    println!(
        "ganet11: {} parameters (the paper's GA-Net-11: 1.8 M), {:.0} GFLOP",
        learned(&eleven),
        eleven.flops() * 1e-9
    );
    // The official models' own counts: GANet11's 11 3D convolutions, 4 SGA.
    assert_eq!(layers(&eleven), (11, 4, 4));
    assert!(learned(&eleven) > params && eleven.flops() * 1e-9 > gflop);
    // What the paper's GA-Net-7 adds to GA-Net-2 (0.6 M) is what the hourglass adds here, within 2×.
    let added = params - learned(&ganet::build(Arch::Ganet2, 192, 1, 336, 1008).unwrap());
    assert!((300_000..1_200_000).contains(&added), "GA-Net-7 adds {added} parameters to GA-Net-2");
}
