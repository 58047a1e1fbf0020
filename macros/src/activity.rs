//! Activity analysis: which values carry derivatives.
//!
//! A value is *varied* if it depends (through a non-zero partial) on a
//! differentiated argument, and *useful* if the result depends on it. Only
//! values that are both get a tangent (`dot_x`) or a cotangent (`bar_x`):
//! constants get no tangents, and no cotangent accumulator is emitted for a
//! value that cannot reach the result.

use crate::ir::{Body, Op, Operand, VarId};

pub struct Activity {
    pub varied: Vec<bool>,
    pub useful: Vec<bool>,
}

impl Activity {
    pub fn active(&self, v: VarId) -> bool {
        self.varied[v] && self.useful[v]
    }

    /// Whether the operand carries a tangent.
    pub fn varied_op(&self, o: &Operand) -> bool {
        o.root().is_some_and(|r| self.varied[r])
    }
}

/// Operands of `op` that propagate a derivative to its result.
fn carriers(op: &Op) -> Vec<&Operand> {
    match op {
        Op::Prim { rule, args, .. } => args
            .iter()
            .enumerate()
            .filter(|(i, _)| rule.depends_on(*i))
            .map(|(_, o)| o)
            .collect(),
        other => other.operands(),
    }
}

/// `seeds[v]`: variable v is a differentiated argument.
pub fn analyse(body: &Body, seeds: &[bool]) -> Activity {
    let n = body.vars.len();
    let mut varied = seeds.to_vec();
    varied.resize(n, false);
    for s in &body.stmts {
        if carriers(&s.op)
            .iter()
            .any(|o| o.root().is_some_and(|r| varied[r]))
        {
            varied[s.lhs] = true;
        }
    }
    let mut useful = vec![false; n];
    if let Some(r) = body.ret.root() {
        useful[r] = true;
    }
    for s in body.stmts.iter().rev() {
        if useful[s.lhs] {
            for o in carriers(&s.op) {
                if let Some(r) = o.root() {
                    useful[r] = true;
                }
            }
        }
    }
    Activity { varied, useful }
}
