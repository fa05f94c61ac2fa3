//! The one walk over a graph that every backend runs: inputs and weights fed by name, each node
//! computed by the backend's [`Kernels`], every value freed after its last use, a reshape or an
//! addition taking over an operand's buffer at its last use, the extra values of a node handed
//! to its [`Op::Output`] nodes, and the FLOPs done told after every node.

use crate::fusion::{Fused, Plan};
use crate::graph::{fed, Graph};
use crate::kernels::{eval, Kernels};
use crate::ops::Op;
use crate::Result;
use std::collections::HashMap;

enum Held<'a, T> {
    Own(T),
    Fed(&'a T),
}

impl<T> Held<'_, T> {
    fn get(&self) -> &T {
        match self {
            Held::Own(t) => t,
            Held::Fed(t) => t,
        }
    }
}

/// The value `v` at node `i`'s reading of it, owned, if `i` is its last reader and nothing else
/// holds it.
fn owned_at_last_use<T>(values: &mut [Option<Held<T>>], last_use: &[usize], v: usize, i: usize) -> Option<T> {
    if last_use[v] != i || !matches!(values[v], Some(Held::Own(_))) {
        return None;
    }
    match values[v].take() {
        Some(Held::Own(t)) => Some(t),
        _ => unreachable!("checked"),
    }
}

/// The operand (0 or 1) an addition `i` may write into: its own buffer, at its last use, of the
/// sum's shape.
fn in_place_operand<K: Kernels>(
    graph: &Graph,
    values: &[Option<Held<K::Tensor>>],
    last_use: &[usize],
    i: usize,
) -> Option<usize> {
    let node = graph.node(i);
    if !matches!(node.op, Op::Add | Op::Fused(Fused::AddRelu)) || node.inputs[0] == node.inputs[1] {
        return None;
    }
    (0..2).find(|&k| {
        let v = node.inputs[k];
        last_use[v] == i && matches!(&values[v], Some(Held::Own(t)) if K::shape(t) == node.shape.as_slice())
    })
}

/// Runs `plan` on `k`, with `feeds` holding its inputs and weights by name; returns its outputs.
/// `after(k, i, done)` is called after node `i` with the fraction of the FLOPs done (0…1).
pub fn run<K: Kernels>(
    k: &mut K,
    plan: &Plan,
    feeds: &HashMap<String, K::Tensor>,
    after: &mut dyn FnMut(&mut K, usize, f64) -> Result<()>,
) -> Result<Vec<K::Tensor>> {
    let graph = &plan.graph;
    let total = plan.flops.iter().sum::<f64>().max(1.0);
    let mut done = 0.0;
    let last_use = graph.last_uses();
    let mut values: Vec<Option<Held<K::Tensor>>> = (0..graph.nodes().len()).map(|_| None).collect();
    // The extra values of a multi-value node, until their `Output` node takes them.
    let mut extras: HashMap<usize, K::Tensor> = HashMap::new();
    for (i, node) in graph.nodes().iter().enumerate() {
        let reshaped = match &node.op {
            Op::Reshape(shape) => owned_at_last_use(&mut values, &last_use, node.inputs[0], i).map(|t| (t, shape)),
            _ => None,
        };
        let out = match (&node.op, reshaped) {
            (_, Some((t, shape))) => Held::Own(k.reshape_owned(t, shape)),
            (Op::Input(name) | Op::Param(name), _) => Held::Fed(fed(feeds, name, &node.shape, K::shape)?),
            (Op::Output(_), _) => Held::Own(extras.remove(&i).expect("made by its node")),
            _ => match in_place_operand::<K>(graph, &values, &last_use, i) {
                Some(j) => {
                    let mine = owned_at_last_use(&mut values, &last_use, node.inputs[j], i).expect("checked");
                    let other = values[node.inputs[1 - j]].as_ref().expect("inputs are computed before use").get();
                    Held::Own(k.add_into(mine, other, matches!(node.op, Op::Fused(_)))?)
                }
                None => {
                    let args: Vec<&K::Tensor> = node
                        .inputs
                        .iter()
                        .map(|&v| values[v].as_ref().expect("inputs are computed before use").get())
                        .collect();
                    let mut made = eval(k, graph, i, &args)?.into_iter();
                    let out = made.next().expect("a node makes a value");
                    extras.extend(graph.extras(i).into_iter().zip(made));
                    Held::Own(out)
                }
            },
        };
        for &v in &node.inputs {
            if last_use[v] == i {
                values[v] = None;
            }
        }
        // A value nothing reads (a gradient the training does not need) goes at once.
        if last_use[i] != i {
            values[i] = Some(out);
        }
        done += plan.flops[i];
        after(k, i, done / total)?;
    }
    graph
        .outputs()
        .iter()
        .map(|&o| match values[o].take().expect("outputs are kept") {
            Held::Own(t) => Ok(t),
            Held::Fed(t) => k.reshape(t, K::shape(t)),
        })
        .collect()
}
