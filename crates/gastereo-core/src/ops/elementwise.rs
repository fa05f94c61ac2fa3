//! ReLU, addition, multiplication by a constant, concatenation along channels and reshapes: ops
//! that combine or move values element by element.

use super::{gradient_of, gradients_of_all, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Error, Result};

impl Graph {
    pub fn relu(&mut self, x: Value) -> Value {
        let shape = self.shape(x).to_vec();
        self.push(Op::Relu, &[x], shape)
    }

    pub fn scale(&mut self, x: Value, factor: f64) -> Value {
        let shape = self.shape(x).to_vec();
        self.push(Op::Scale(factor), &[x], shape)
    }

    pub fn add(&mut self, a: Value, b: Value) -> Result<Value> {
        shapes::same_shape("add", "operands", self.shape(a), self.shape(b))?;
        let shape = self.shape(a).to_vec();
        Ok(self.push(Op::Add, &[a, b], shape))
    }

    pub fn concat(&mut self, parts: &[Value]) -> Result<Value> {
        let shape = shapes::concat(&parts.iter().map(|&p| self.shape(p)).collect::<Vec<_>>())?;
        Ok(self.push(Op::Concat, parts, shape))
    }

    pub fn reshape(&mut self, x: Value, shape: &[usize]) -> Result<Value> {
        if shape.iter().product::<usize>() != self.shape(x).iter().product::<usize>() {
            return Err(Error::shape("reshape", format!("{:?} to {shape:?}", self.shape(x))));
        }
        Ok(self.push(Op::Reshape(shape.to_vec()), &[x], shape.to_vec()))
    }
}

/// One per element.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    numel(g, v)
}

pub(super) fn relu_backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    let x = g.node(v).inputs[0];
    vec![gradient_of(g, v, 0, Op::ReluBackward, &[x, gy])]
}

pub(super) fn add_backward(g: &Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    g.node(v).inputs.iter().map(|&x| (x, gy)).collect()
}

pub(super) fn scale_backward(g: &mut Graph, v: Value, factor: f64, gy: Value) -> Vec<(Value, Value)> {
    vec![gradient_of(g, v, 0, Op::Scale(factor), &[gy])]
}

pub(super) fn concat_backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    gradients_of_all(g, v, Op::ConcatBackward, &[gy])
}

pub(super) fn reshape_backward(g: &mut Graph, v: Value, gy: Value) -> Result<Vec<(Value, Value)>> {
    let x = g.node(v).inputs[0];
    let shape = g.shape(x).to_vec();
    Ok(vec![(x, g.reshape(gy, &shape)?)])
}
