//! Activity analysis: which values carry derivatives.
//!
//! A value is *varied* if it depends (through a non-zero partial) on a
//! differentiated argument, and *useful* if the result depends on it. Only
//! values that are both get a tangent (`dot_x`) or a cotangent (`bar_x`):
//! constants get no tangents, and no cotangent accumulator is emitted for a
//! value that cannot reach the result. Branches merge their arms; loops
//! iterate to a fixed point over their carried variables.

use crate::ir::{Body, Header, Node, Op, Operand, Region, VarId};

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
pub fn carriers(op: &Op) -> Vec<&Operand> {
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

fn var_op(v: &[bool], o: &Operand) -> bool {
    o.root().is_some_and(|r| v[r])
}

fn mark(v: &mut [bool], o: &Operand) -> bool {
    match o.root() {
        Some(r) if !v[r] => {
            v[r] = true;
            true
        }
        _ => false,
    }
}

/// Forward propagation of "varied"; returns whether anything changed.
fn forward(r: &Region, v: &mut Vec<bool>) -> bool {
    let mut changed = false;
    for n in &r.nodes {
        match n {
            Node::Def(s) => {
                if !v[s.lhs] && carriers(&s.op).iter().any(|o| var_op(v, o)) {
                    v[s.lhs] = true;
                    changed = true;
                }
            }
            Node::Branch(b) => {
                for a in &b.arms {
                    changed |= forward(a, v);
                }
                for (k, &out) in b.outs.iter().enumerate() {
                    if !v[out] && b.arms.iter().any(|a| var_op(v, &a.yields[k])) {
                        v[out] = true;
                        changed = true;
                    }
                }
            }
            Node::Loop(l) => loop {
                let mut again = false;
                for (k, c) in l.carried.iter().enumerate() {
                    let x = var_op(v, &c.pre) || var_op(v, &l.body.yields[k]);
                    for id in [c.param, c.post] {
                        if x && !v[id] {
                            v[id] = true;
                            again = true;
                        }
                    }
                }
                if let Header::While { cond, .. } = &l.header {
                    again |= forward(cond, v);
                }
                again |= forward(&l.body, v);
                changed |= again;
                if !again {
                    break;
                }
            },
        }
    }
    changed
}

/// Backward propagation of "useful" (the region's yields are marked by
/// the caller); returns whether anything changed.
fn backward(r: &Region, u: &mut Vec<bool>) -> bool {
    let mut changed = false;
    for n in r.nodes.iter().rev() {
        match n {
            Node::Def(s) => {
                if u[s.lhs] {
                    for o in carriers(&s.op) {
                        changed |= mark(u, o);
                    }
                }
            }
            Node::Branch(b) => {
                for (k, &out) in b.outs.iter().enumerate() {
                    if u[out] {
                        for a in &b.arms {
                            changed |= mark(u, &a.yields[k]);
                        }
                    }
                }
                for a in &b.arms {
                    changed |= backward(a, u);
                }
            }
            Node::Loop(l) => loop {
                let mut again = false;
                for (k, c) in l.carried.iter().enumerate() {
                    // The value after an iteration feeds the next one (its
                    // param) or leaves the loop (post).
                    if u[c.post] || u[c.param] {
                        again |= mark(u, &l.body.yields[k]);
                        if !u[c.param] {
                            u[c.param] = true;
                            again = true;
                        }
                    }
                }
                again |= backward(&l.body, u);
                changed |= again;
                if !again {
                    // The values before the loop enter the first iteration
                    // (or leave directly, after no iteration).
                    for c in &l.carried {
                        if u[c.param] || u[c.post] {
                            changed |= mark(u, &c.pre);
                        }
                    }
                    break;
                }
            },
        }
    }
    changed
}

/// `seeds[v]`: variable v is a differentiated argument.
pub fn analyse(body: &Body, seeds: &[bool]) -> Activity {
    let n = body.vars.len();
    let mut varied = seeds.to_vec();
    varied.resize(n, false);
    while forward(&body.root, &mut varied) {}
    let mut useful = vec![false; n];
    mark(&mut useful, body.ret());
    while backward(&body.root, &mut useful) {}
    Activity { varied, useful }
}
