//! A model function traced once in Python (`steer.trace`) and evaluated in Rust: the
//! operations the function applied to its arguments, recorded in order, run again on any
//! [`Scalar`]: `f64` for values, dual numbers for exact derivatives. A traced function costs
//! no Python call per evaluation and gets the core's automatic differentiation
//! (docs/guides/python.md, "Traced models").

use num_dual::{Dual64, DualNum};
use pyo3::prelude::*;
use steer_framework::{ModelError, Scalar};

use crate::errors::invalid;

/// A function of one argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unary {
    Neg,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Asinh,
    Acosh,
    Atanh,
    Exp,
    Expm1,
    Ln,
    Ln1p,
    Log2,
    Log10,
    Sqrt,
    Cbrt,
    Abs,
    /// Round to the nearest integer (ties to even, numpy's `rint`): piecewise constant, so its
    /// derivative is zero wherever it exists.
    Rint,
    Floor,
    Ceil,
}

/// A function of two arguments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Binary {
    Add,
    Sub,
    Mul,
    Div,
    /// `a^b` with a traced exponent (`exp(b ln a)`: a must be positive).
    Pow,
    Atan2,
    Hypot,
}

/// One recorded operation; its operands are earlier nodes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Node {
    Input(usize),
    Constant(f64),
    Unary(Unary, usize),
    Binary(Binary, usize, usize),
    Powi(usize, i32),
    Powf(usize, f64),
}

/// A traced function: `inputs` arguments in, `outputs` node values out.
#[pyclass(module = "steer._native", frozen, name = "Tape")]
#[derive(Debug, Clone)]
pub(crate) struct Tape {
    name: String,
    inputs: usize,
    nodes: Vec<Node>,
    outputs: Vec<usize>,
    /// The arguments it was traced with, `(name, size)` (`None`: a scalar), when known.
    layout: Option<Vec<(String, Option<usize>)>>,
}

fn unary(name: &str) -> Option<Unary> {
    Some(match name {
        "neg" => Unary::Neg,
        "sin" => Unary::Sin,
        "cos" => Unary::Cos,
        "tan" => Unary::Tan,
        "arcsin" => Unary::Asin,
        "arccos" => Unary::Acos,
        "arctan" => Unary::Atan,
        "sinh" => Unary::Sinh,
        "cosh" => Unary::Cosh,
        "tanh" => Unary::Tanh,
        "arcsinh" => Unary::Asinh,
        "arccosh" => Unary::Acosh,
        "arctanh" => Unary::Atanh,
        "exp" => Unary::Exp,
        "expm1" => Unary::Expm1,
        "log" => Unary::Ln,
        "log1p" => Unary::Ln1p,
        "log2" => Unary::Log2,
        "log10" => Unary::Log10,
        "sqrt" => Unary::Sqrt,
        "cbrt" => Unary::Cbrt,
        "abs" => Unary::Abs,
        "rint" => Unary::Rint,
        "floor" => Unary::Floor,
        "ceil" => Unary::Ceil,
        _ => return None,
    })
}

fn binary(name: &str) -> Option<Binary> {
    Some(match name {
        "add" => Binary::Add,
        "sub" => Binary::Sub,
        "mul" => Binary::Mul,
        "div" => Binary::Div,
        "pow" => Binary::Pow,
        "arctan2" => Binary::Atan2,
        "hypot" => Binary::Hypot,
        _ => return None,
    })
}

#[pymethods]
impl Tape {
    /// `Tape(name, inputs, nodes, outputs)`: what `steer.trace` recorded. `nodes` are
    /// `(op, a, b, value)` in order: `("input", i, 0, 0.0)`, `("const", 0, 0, c)`, a unary op on
    /// node `a`, a binary op on nodes `a` and `b`, `("powi", a, n, 0.0)` or
    /// `("powf", a, 0, exponent)`. An operand must be an earlier node.
    #[new]
    #[pyo3(signature = (name, inputs, nodes, outputs, layout=None))]
    fn new(
        name: String,
        inputs: usize,
        nodes: Vec<(String, usize, i64, f64)>,
        outputs: Vec<usize>,
        layout: Option<Vec<(String, Option<usize>)>>,
    ) -> PyResult<Self> {
        if let Some(l) = &layout {
            let total: usize = l.iter().map(|(_, size)| size.unwrap_or(1)).sum();
            if total != inputs {
                return Err(invalid(
                    &name,
                    format!("a layout of {total} values for a tape of {inputs} inputs"),
                ));
            }
        }
        let mut parsed = Vec::with_capacity(nodes.len());
        for (k, (op, a, b, value)) in nodes.iter().enumerate() {
            let earlier = |i: usize| -> PyResult<usize> {
                if i < k {
                    Ok(i)
                } else {
                    Err(invalid(
                        &name,
                        format!("tape node {k} (`{op}`) uses node {i}, which is not earlier"),
                    ))
                }
            };
            let b_node = || -> PyResult<usize> {
                usize::try_from(*b)
                    .map_err(|_| invalid(&name, format!("tape node {k} (`{op}`): operand {b} < 0")))
            };
            let node = match op.as_str() {
                "input" if *a < inputs => Node::Input(*a),
                "input" => {
                    return Err(invalid(
                        &name,
                        format!("tape node {k} reads input {a} of {inputs}"),
                    ));
                }
                "const" => Node::Constant(*value),
                "powi" => Node::Powi(
                    earlier(*a)?,
                    i32::try_from(*b).map_err(|_| {
                        invalid(&name, format!("tape node {k}: integer power {b} too large"))
                    })?,
                ),
                "powf" => Node::Powf(earlier(*a)?, *value),
                other => match (unary(other), binary(other)) {
                    (Some(u), _) => Node::Unary(u, earlier(*a)?),
                    (None, Some(f)) => Node::Binary(f, earlier(*a)?, earlier(b_node()?)?),
                    (None, None) => {
                        return Err(invalid(
                            &name,
                            format!("tape node {k}: unknown operation `{other}`"),
                        ));
                    }
                },
            };
            parsed.push(node);
        }
        if let Some(bad) = outputs.iter().find(|&&o| o >= parsed.len()) {
            return Err(invalid(
                &name,
                format!("output node {bad} of a tape of {} nodes", parsed.len()),
            ));
        }
        let (nodes, outputs) = simplify(&parsed, &outputs);
        Ok(Self {
            name,
            inputs,
            nodes,
            outputs,
            layout,
        })
    }

    /// The number of operations kept (after [`simplify`]).
    fn __len__(&self) -> usize {
        self.nodes.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Tape({:?}: {} inputs, {} operations, {} outputs)",
            self.name,
            self.inputs,
            self.nodes.len(),
            self.outputs.len()
        )
    }

    /// Evaluates the tape at `inputs` (floats): its outputs, as the traced function would
    /// return them.
    fn __call__(&self, inputs: Vec<f64>) -> PyResult<Vec<f64>> {
        let mut work = Vec::new();
        self.check_inputs(inputs.len())
            .map_err(|e| crate::errors::steer_error(&e))?;
        Ok(self.evaluate(&inputs, &mut work).collect())
    }

    /// The Jacobian of the outputs in the inputs at `inputs`, by dual numbers (the derivatives
    /// every traced model gets): a list of rows, one per output.
    fn jacobian(&self, inputs: Vec<f64>) -> PyResult<Vec<Vec<f64>>> {
        self.check_inputs(inputs.len())
            .map_err(|e| crate::errors::steer_error(&e))?;
        let mut rows = vec![vec![0.0; inputs.len()]; self.outputs.len()];
        let mut work = Vec::new();
        for j in 0..inputs.len() {
            let seeded: Vec<Dual64> = inputs
                .iter()
                .enumerate()
                .map(|(i, &v)| Dual64::new(v, if i == j { 1.0 } else { 0.0 }))
                .collect();
            for (row, d) in rows.iter_mut().zip(self.evaluate(&seeded, &mut work)) {
                row[j] = d.eps;
            }
        }
        Ok(rows)
    }
}

impl Tape {
    /// A `PyErr` naming `what` unless the tape takes `inputs` arguments (`arguments` lists
    /// them, e.g. `"x, u, p, t"`) and returns `outputs` values.
    pub(crate) fn check_signature(
        &self,
        what: &str,
        arguments: &str,
        inputs: usize,
        outputs: usize,
    ) -> PyResult<()> {
        if self.inputs == inputs && self.outputs.len() == outputs {
            return Ok(());
        }
        Err(invalid(
            what,
            format!(
                "traced with {} arguments and {} outputs; expected {inputs} ({arguments}) and {outputs}",
                self.inputs,
                self.outputs.len()
            ),
        ))
    }

    /// A `PyErr` naming `what` when the tape was traced with a layout whose sizes are not
    /// `expected` (`None`: a scalar), in order; a tape without a layout is not checked here.
    pub(crate) fn check_layout(
        &self,
        what: &str,
        expected: &[(&str, Option<usize>)],
    ) -> PyResult<()> {
        let Some(layout) = &self.layout else {
            return Ok(());
        };
        let sizes: Vec<Option<usize>> = layout.iter().map(|(_, s)| *s).collect();
        let wanted: Vec<Option<usize>> = expected.iter().map(|(_, s)| *s).collect();
        if sizes == wanted {
            return Ok(());
        }
        let show = |l: &mut dyn Iterator<Item = (&str, Option<usize>)>| {
            l.map(|(n, s)| s.map_or(format!("{n}: scalar"), |s| format!("{n}: {s}")))
                .collect::<Vec<_>>()
                .join(", ")
        };
        Err(invalid(
            what,
            format!(
                "traced with ({}); this model needs ({})",
                show(&mut layout.iter().map(|(n, s)| (n.as_str(), *s))),
                show(&mut expected.iter().copied())
            ),
        ))
    }

    /// A [`ModelError`] unless `given` arguments are the tape's.
    pub(crate) fn check_inputs(&self, given: usize) -> Result<(), ModelError> {
        if given == self.inputs {
            return Ok(());
        }
        Err(ModelError::Dimension {
            what: "traced function's arguments",
            expected: self.inputs,
            got: given,
        })
    }

    /// The outputs at `inputs` (as many as the tape's arguments; the caller checks), computed
    /// in `work` (reused between calls to spare the allocation). This loop is the traced
    /// solve's hot path and its speed depends on how it inlines: a variant that copied the
    /// inputs into `work` and returned a `Result` made the cart-pole's solve 1.5× slower.
    pub(crate) fn evaluate<'w, D: Scalar>(
        &'w self,
        inputs: &[D],
        work: &'w mut Vec<D>,
    ) -> impl Iterator<Item = D> + 'w {
        work.clear();
        work.reserve(self.nodes.len());
        for node in &self.nodes {
            let value = match *node {
                Node::Input(i) => inputs.get(i).copied().unwrap_or_else(D::zero),
                Node::Constant(c) => D::from(c),
                Node::Unary(op, a) => apply(op, work[a]),
                Node::Binary(op, a, b) => combine(op, work[a], work[b]),
                Node::Powi(a, n) => work[a].powi(n),
                Node::Powf(a, e) => DualNum::powf(&work[a], e),
            };
            work.push(value);
        }
        self.outputs.iter().map(|&o| work[o])
    }

    /// The outputs at `inputs`, each checked finite: a [`ModelError::Solver`] names the
    /// function, the output and the time otherwise.
    pub(crate) fn evaluate_finite<D: Scalar>(
        &self,
        inputs: &[D],
        t: f64,
        out: &mut [D],
    ) -> Result<(), ModelError> {
        self.evaluate_finite_in(inputs, t, out, &mut Vec::new())
    }

    /// [`Tape::evaluate_finite`] computed in `work` (kept by a caller that evaluates the tape
    /// again and again, [`TapeCall`]).
    fn evaluate_finite_in<D: Scalar>(
        &self,
        inputs: &[D],
        t: f64,
        out: &mut [D],
        work: &mut Vec<D>,
    ) -> Result<(), ModelError> {
        self.check_inputs(inputs.len())?;
        for (k, (slot, v)) in out.iter_mut().zip(self.evaluate(inputs, work)).enumerate() {
            if !v.re().is_finite() {
                return Err(ModelError::Solver {
                    model: "traced function",
                    reason: format!("{}'s output {k} is {}", self.name, v.re()),
                    t,
                });
            }
            *slot = v;
        }
        Ok(())
    }
}

/// A tape applied to one point after another, `f(x)` or `f(x, trailing)` (a filter's sigma
/// points through `hx(x)` or `fx(x, dt)`), with its argument and work buffers kept between
/// calls.
pub(crate) struct TapeCall<'a> {
    tape: &'a Tape,
    trailing: Option<f64>,
    args: Vec<f64>,
    work: Vec<f64>,
}

impl<'a> TapeCall<'a> {
    /// Calls of `tape` with `trailing` after each point's values.
    pub(crate) fn new(tape: &'a Tape, trailing: Option<f64>) -> Self {
        Self {
            tape,
            trailing,
            args: Vec::new(),
            work: Vec::new(),
        }
    }

    /// The outputs at `x` into `out`, each checked finite (as [`Tape::evaluate_finite`], with
    /// `t` for the error).
    pub(crate) fn run(&mut self, x: &[f64], t: f64, out: &mut [f64]) -> Result<(), ModelError> {
        self.args.clear();
        self.args.extend_from_slice(x);
        self.args.extend(self.trailing);
        self.tape
            .evaluate_finite_in(&self.args, t, out, &mut self.work)
    }
}

/// The tape without work that does not change a finite value or derivative: products with the
/// constant 1 (and quotients by it) and sums with the constant 0 become their other operand,
/// products with the constant 0 the constant 0, unary and binary operations on constants
/// alone their value (integer and real powers of constants are left as they are), and nodes
/// that no output reads are dropped. A matrix product `F @ x` with a constant `F` records
/// every entry's product; its zeros and ones go here (docs/guides/python.md, "Traced models").
/// `x · 1` and `x + 0` are `x` in value and derivative up to the sign of a zero result; `x · 0`
/// is 0 with a zero derivative, also where `x` (or its derivative) is not finite, which the
/// unfolded tape would have reported.
fn simplify(nodes: &[Node], outputs: &[usize]) -> (Vec<Node>, Vec<usize>) {
    let constant = |n: &Node| match n {
        Node::Constant(c) => Some(*c),
        _ => None,
    };
    let one = |c: f64| c.to_bits() == 1.0f64.to_bits();
    let zero = |c: f64| c.to_bits() << 1 == 0; // ±0
    // pass 1: each node rewritten over earlier rewritten nodes, or an alias of one
    let mut kept: Vec<Node> = Vec::with_capacity(nodes.len());
    let mut alias: Vec<usize> = Vec::with_capacity(nodes.len());
    for node in nodes {
        let node = match *node {
            Node::Unary(op, a) => Node::Unary(op, alias[a]),
            Node::Binary(op, a, b) => Node::Binary(op, alias[a], alias[b]),
            Node::Powi(a, n) => Node::Powi(alias[a], n),
            Node::Powf(a, e) => Node::Powf(alias[a], e),
            other => other,
        };
        let same_as = match node {
            Node::Binary(op, a, b) => {
                let (ca, cb) = (constant(&kept[a]), constant(&kept[b]));
                match (op, ca, cb) {
                    (_, Some(x), Some(y)) => {
                        kept.push(Node::Constant(combine(op, x, y)));
                        alias.push(kept.len() - 1);
                        continue;
                    }
                    (Binary::Mul, Some(c), _) if one(c) => Some(b),
                    (Binary::Mul | Binary::Div, _, Some(c)) if one(c) => Some(a),
                    (Binary::Add, Some(c), _) if zero(c) => Some(b),
                    (Binary::Add | Binary::Sub, _, Some(c)) if zero(c) => Some(a),
                    (Binary::Mul, Some(c), _) if zero(c) => Some(a),
                    (Binary::Mul, _, Some(c)) if zero(c) => Some(b),
                    _ => None,
                }
            }
            Node::Unary(op, a) => constant(&kept[a]).map(|c| {
                kept.push(Node::Constant(apply(op, c)));
                kept.len() - 1
            }),
            _ => None,
        };
        match same_as {
            Some(i) => alias.push(i),
            None => {
                kept.push(node);
                alias.push(kept.len() - 1);
            }
        }
    }
    // pass 2: only what the outputs read, renumbered in order
    let mut live = vec![false; kept.len()];
    for &o in outputs {
        live[alias[o]] = true;
    }
    for i in (0..kept.len()).rev() {
        if live[i] {
            match kept[i] {
                Node::Unary(_, a) | Node::Powi(a, _) | Node::Powf(a, _) => live[a] = true,
                Node::Binary(_, a, b) => {
                    live[a] = true;
                    live[b] = true;
                }
                Node::Input(_) | Node::Constant(_) => {}
            }
        }
    }
    let mut index = vec![0; kept.len()];
    let mut out = Vec::with_capacity(kept.len());
    for (i, node) in kept.iter().enumerate() {
        if !live[i] {
            continue;
        }
        index[i] = out.len();
        out.push(match *node {
            Node::Unary(op, a) => Node::Unary(op, index[a]),
            Node::Binary(op, a, b) => Node::Binary(op, index[a], index[b]),
            Node::Powi(a, n) => Node::Powi(index[a], n),
            Node::Powf(a, e) => Node::Powf(index[a], e),
            other => other,
        });
    }
    let outputs = outputs.iter().map(|&o| index[alias[o]]).collect();
    (out, outputs)
}

/// A unary operation on any scalar.
fn apply<D: Scalar>(op: Unary, a: D) -> D {
    match op {
        Unary::Neg => -a,
        Unary::Sin => a.sin(),
        Unary::Cos => a.cos(),
        Unary::Tan => a.tan(),
        Unary::Asin => a.asin(),
        Unary::Acos => a.acos(),
        Unary::Atan => a.atan(),
        Unary::Sinh => a.sinh(),
        Unary::Cosh => a.cosh(),
        Unary::Tanh => a.tanh(),
        Unary::Asinh => a.asinh(),
        Unary::Acosh => a.acosh(),
        Unary::Atanh => a.atanh(),
        Unary::Exp => a.exp(),
        Unary::Expm1 => a.exp_m1(),
        Unary::Ln => a.ln(),
        Unary::Ln1p => a.ln_1p(),
        Unary::Log2 => a.log2(),
        Unary::Log10 => a.log10(),
        Unary::Sqrt => a.sqrt(),
        Unary::Cbrt => a.cbrt(),
        // the derivative is sign(a) (+1 at 0)
        Unary::Abs => {
            if a.re() < 0.0 {
                -a
            } else {
                a
            }
        }
        // piecewise constant: the value, no derivative
        Unary::Rint => D::from(a.re().round_ties_even()),
        Unary::Floor => D::from(a.re().floor()),
        Unary::Ceil => D::from(a.re().ceil()),
    }
}

/// A binary operation on any scalar.
fn combine<D: Scalar>(op: Binary, a: D, b: D) -> D {
    match op {
        Binary::Add => a + b,
        Binary::Sub => a - b,
        Binary::Mul => a * b,
        Binary::Div => a / b,
        Binary::Pow => a.powd(b),
        Binary::Atan2 => a.atan2(b),
        Binary::Hypot => (a * a + b * b).sqrt(),
    }
}
