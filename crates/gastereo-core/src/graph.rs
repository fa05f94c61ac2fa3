//! A model as a graph of ops over shaped values, written once and run by either executor (the CPU
//! reference or the GPU). Every node makes one value; node ids are value ids, in a valid order.
//! Shapes are inferred when a node is added, so a graph that builds is a graph that runs.

use crate::ops::Op;
use crate::{Error, Result};
use std::collections::HashMap;

pub type Value = usize;

/// The tensor fed for input or weight `name`, checked against the shape the graph expects;
/// `shape_of` reads the shape of a backend's tensor.
pub fn fed<'a, T>(
    feeds: &'a HashMap<String, T>,
    name: &str,
    want: &[usize],
    shape_of: impl Fn(&T) -> &[usize],
) -> Result<&'a T> {
    let t = feeds.get(name).ok_or_else(|| Error::shape("graph", format!("nothing given for {name}")))?;
    if shape_of(t) != want {
        return Err(Error::shape("graph", format!("{name} is {:?}, expected {want:?}", shape_of(t))));
    }
    Ok(t)
}

#[derive(Clone, Debug)]
pub struct Node {
    pub op: Op,
    pub inputs: Vec<Value>,
    pub shape: Vec<usize>,
}

#[derive(Clone, Debug, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    outputs: Vec<Value>,
}

impl Graph {
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    pub fn node(&self, v: Value) -> &Node {
        &self.nodes[v]
    }

    pub fn shape(&self, v: Value) -> &[usize] {
        &self.nodes[v].shape
    }

    pub fn outputs(&self) -> &[Value] {
        &self.outputs
    }

    pub fn set_outputs(&mut self, outputs: &[Value]) {
        self.outputs = outputs.to_vec();
    }

    /// The `(name, shape)` of every weight, in the order the graph first uses them.
    pub fn params(&self) -> Vec<(&str, &[usize])> {
        self.nodes
            .iter()
            .filter_map(|n| match &n.op {
                Op::Param(name) => Some((name.as_str(), n.shape.as_slice())),
                _ => None,
            })
            .collect()
    }

    /// For every value, the index of the last node that reads it (outputs live to the end).
    pub fn last_uses(&self) -> Vec<usize> {
        let mut last: Vec<usize> = (0..self.nodes.len()).collect();
        for (i, n) in self.nodes.iter().enumerate() {
            for &v in &n.inputs {
                last[v] = i;
            }
        }
        for &o in &self.outputs {
            last[o] = usize::MAX;
        }
        last
    }

    /// The nodes that read each value, in order.
    pub fn readers(&self) -> HashMap<Value, Vec<Value>> {
        let mut readers: HashMap<Value, Vec<Value>> = HashMap::new();
        for (j, n) in self.nodes.iter().enumerate() {
            for &v in &n.inputs {
                readers.entry(v).or_default().push(j);
            }
        }
        readers
    }

    /// Floating-point operations of one run: 2 per multiply-add of the (transposed) convolutions,
    /// and the few per element of the other ops (SGA: 4 directions × 10; LGA: 75 taps × 2).
    pub fn flops(&self) -> f64 {
        (0..self.nodes.len()).map(|i| self.node_flops(i)).sum()
    }

    /// The share of [`Graph::flops`] of node `v` (its family's rule, [`crate::ops::flops`]).
    pub fn node_flops(&self, v: Value) -> f64 {
        crate::ops::flops(self, v)
    }

    /// Appends `node` as it is (for rewrites, whose nodes were checked when first built).
    pub(crate) fn push_node(&mut self, node: Node) -> Value {
        self.nodes.push(node);
        self.nodes.len() - 1
    }

    pub(crate) fn push(&mut self, op: Op, inputs: &[Value], shape: Vec<usize>) -> Value {
        self.push_node(Node { op, inputs: inputs.to_vec(), shape })
    }

    /// A node making one value per shape: the node itself, then an `Output(k)` node for each after
    /// the first.
    pub(crate) fn push_multi(&mut self, op: Op, inputs: &[Value], shapes: Vec<Vec<usize>>) -> Vec<Value> {
        let mut shapes = shapes.into_iter();
        let first = self.push(op, inputs, shapes.next().expect("a node makes a value"));
        let mut values = vec![first];
        values.extend(shapes.enumerate().map(|(k, s)| self.push(Op::Output(k + 1), &[first], s)));
        values
    }

    /// The `Output` nodes of node `v`'s extra values, in order (none for a node of one value).
    pub fn extras(&self, v: Value) -> Vec<Value> {
        (v + 1..self.nodes.len())
            .take_while(|&u| matches!(self.nodes[u].op, Op::Output(_)) && self.nodes[u].inputs[0] == v)
            .collect()
    }

    /// The channels of each part a [`Op::ConcatBackward`] node `v` splits its gradient into.
    pub fn part_channels(&self, v: Value) -> Vec<usize> {
        std::iter::once(v).chain(self.extras(v)).map(|u| self.shape(u)[1]).collect()
    }

    /// A backward node (see [`Op`]) making values of `shapes`: the gradients of a forward node's
    /// inputs, whose shapes the caller takes from that node.
    pub fn gradient(&mut self, op: Op, inputs: &[Value], shapes: Vec<Vec<usize>>) -> Vec<Value> {
        self.push_multi(op, inputs, shapes)
    }

    pub fn input(&mut self, name: &str, shape: &[usize]) -> Value {
        self.push(Op::Input(name.into()), &[], shape.to_vec())
    }

    pub fn param(&mut self, name: &str, shape: &[usize]) -> Value {
        self.push(Op::Param(name.into()), &[], shape.to_vec())
    }
}
