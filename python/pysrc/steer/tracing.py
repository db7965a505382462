"""Tracing: a model function called once with symbolic arguments, its operations recorded on a
tape that steer then runs in Rust, with exact derivatives from dual numbers and no Python call
per evaluation.

A traceable function computes its outputs from its arguments with arithmetic (``+ - * / **``,
``abs``) and numpy's functions (``np.sin``, ``np.tanh``, ``np.sqrt``, ``np.exp``, ``np.log``,
``np.arctan2``, ``np.hypot``, ``np.round``, ``np.floor``, ...), on the arguments, numbers and
numpy arrays; indexing, slicing, ``np.array``, ``np.concatenate``, ``@`` with constant matrices
and Python loops of fixed length all work. It must not branch on the values (``if x[0] > 0``),
convert them to floats (``float(x[0])``, ``math.sin``) or index with them: tracing records one
path, so these raise :class:`TraceError` at once, naming what to write instead.

Example::

    import numpy as np
    from steer.tracing import trace
    tape = trace(lambda x, u, p, t: np.array([x[0] + 0.1 * np.sin(x[1]), u[0]]),
                 "f", [("x", 2), ("u", 1), ("p", 0), ("t", None)], 2)
    tape([1.0, 0.0, 3.0, 0.0])   # [1.0, 3.0]
"""

from __future__ import annotations

import numbers

import numpy as np

from . import _native

__all__ = ["Traced", "TraceError", "trace"]


class TraceError(_native.SteerError):
    """A function cannot be traced: it branches on, converts or indexes with a traced value."""


def _refuse(what, instead):
    raise TraceError(f"a traced function {what}: tracing records one path of operations, so "
                     f"{instead} (or pass trace=False to call the function at each step)")


class _Recorder:
    """The tape being recorded: nodes ``(op, a, b, value)`` in order."""

    def __init__(self, name):
        self.name = name
        self.nodes = []
        self.constants = {}

    def node(self, op, a=0, b=0, value=0.0):
        self.nodes.append((op, a, b, value))
        return Traced(self, len(self.nodes) - 1)

    def constant(self, c):
        key = float(c).hex()
        index = self.constants.get(key)
        if index is None:
            index = self.node("const", value=float(c))._index
            self.constants[key] = index
        return Traced(self, index)


def _number(value):
    """A plain number (Python or numpy, 0-d arrays included), or None."""
    if isinstance(value, (numbers.Real, np.bool_)):
        return float(value)
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "biuf":
        return float(value)
    return None


class Traced:
    """A symbolic number: a node of the tape being recorded."""

    __slots__ = ("_recorder", "_index")

    def __init__(self, recorder, index):
        self._recorder = recorder
        self._index = index

    def __repr__(self):
        return f"Traced({self._recorder.name}, node {self._index})"

    # operands

    def _operand(self, other):
        if isinstance(other, Traced):
            if other._recorder is not self._recorder:
                raise TraceError("a traced value of another function was mixed into this one")
            return other
        c = _number(other)
        return None if c is None else self._recorder.constant(c)

    def _binary(self, op, other, reverse=False):
        o = self._operand(other)
        if o is None:
            return NotImplemented
        a, b = (o, self) if reverse else (self, o)
        return self._recorder.node(op, a._index, b._index)

    def _unary(self, op):
        return self._recorder.node(op, self._index)

    def __add__(self, o):
        return self._binary("add", o)

    def __radd__(self, o):
        return self._binary("add", o, True)

    def __sub__(self, o):
        return self._binary("sub", o)

    def __rsub__(self, o):
        return self._binary("sub", o, True)

    def __mul__(self, o):
        return self._binary("mul", o)

    def __rmul__(self, o):
        return self._binary("mul", o, True)

    def __truediv__(self, o):
        return self._binary("div", o)

    def __rtruediv__(self, o):
        return self._binary("div", o, True)

    def __pow__(self, o):
        c = _number(o)
        if c is not None:
            if c == int(c) and abs(c) < 2**31:
                return self._recorder.node("powi", self._index, int(c))
            return self._recorder.node("powf", self._index, value=c)
        return self._binary("pow", o)

    def __rpow__(self, o):
        return self._binary("pow", o, True)

    def __neg__(self):
        return self._unary("neg")

    def __pos__(self):
        return self

    def __abs__(self):
        return self._unary("abs")

    # numpy's functions on object arrays and on a traced value call these methods

    def sin(self):
        return self._unary("sin")

    def cos(self):
        return self._unary("cos")

    def tan(self):
        return self._unary("tan")

    def arcsin(self):
        return self._unary("arcsin")

    def arccos(self):
        return self._unary("arccos")

    def arctan(self):
        return self._unary("arctan")

    def sinh(self):
        return self._unary("sinh")

    def cosh(self):
        return self._unary("cosh")

    def tanh(self):
        return self._unary("tanh")

    def arcsinh(self):
        return self._unary("arcsinh")

    def arccosh(self):
        return self._unary("arccosh")

    def arctanh(self):
        return self._unary("arctanh")

    def exp(self):
        return self._unary("exp")

    def expm1(self):
        return self._unary("expm1")

    def log(self):
        return self._unary("log")

    def log1p(self):
        return self._unary("log1p")

    def log2(self):
        return self._unary("log2")

    def log10(self):
        return self._unary("log10")

    def sqrt(self):
        return self._unary("sqrt")

    def cbrt(self):
        return self._unary("cbrt")

    def rint(self):
        return self._unary("rint")

    def __round__(self, ndigits=None):
        if ndigits:
            _refuse("rounds to decimals", "round to an integer (np.round(x)) or scale first")
        return self._unary("rint")

    def round(self, decimals=0):
        return self.__round__(decimals)

    def __floor__(self):
        return self._unary("floor")

    def __ceil__(self):
        return self._unary("ceil")

    def arctan2(self, other):
        return self._binary("arctan2", other)

    def hypot(self, other):
        return self._binary("hypot", other)

    def square(self):
        return self._binary("mul", self)

    def conjugate(self):
        return self

    # what tracing cannot record

    def __bool__(self):
        _refuse("branches on a traced value (if, while, and, or, min, max, np.clip, np.where)",
                "write the branch smoothly (np.tanh, np.abs, np.hypot)")

    def _compare(self, _other):
        _refuse("compares a traced value", "write the comparison smoothly (np.tanh, np.abs)")

    __lt__ = __le__ = __gt__ = __ge__ = _compare

    def __eq__(self, other):
        self._compare(other)

    def __ne__(self, other):
        self._compare(other)

    __hash__ = object.__hash__

    def __float__(self):
        _refuse("converts a traced value to a float (float(), math.sin, np.asarray(x, float))",
                "use numpy's functions on the values themselves (np.sin, not math.sin)")

    def __int__(self):
        _refuse("converts a traced value to an integer", "index only with fixed integers")

    def __index__(self):
        _refuse("indexes with a traced value", "index only with fixed integers")


def _arguments(recorder, layout):
    """The traced arguments: an object array per vector argument, a traced scalar per scalar."""
    args, offset = [], 0
    for _name, size in layout:
        if size is None:
            args.append(recorder.node("input", offset))
            offset += 1
        else:
            args.append(np.array([recorder.node("input", offset + i) for i in range(size)] or [],
                                 dtype=object))
            offset += size
    return args, offset


def _outputs(recorder, result, n_outputs):
    flat = np.asarray(result, dtype=object).reshape(-1)
    if n_outputs is None:
        if np.ndim(result) != 0 and flat.size != 1:
            raise TraceError(f"{recorder.name} returned {flat.size} values, expected one number")
    elif flat.size != n_outputs:
        raise TraceError(f"{recorder.name} returned {flat.size} values, expected {n_outputs}")
    indices = []
    for k, v in enumerate(flat):
        if isinstance(v, Traced):
            if v._recorder is not recorder:
                raise TraceError(f"{recorder.name}'s output {k} belongs to another traced function")
            indices.append(v._index)
        else:
            c = _number(v)
            if c is None:
                raise TraceError(f"{recorder.name}'s output {k} is {v!r}, not a number")
            indices.append(recorder.constant(c)._index)
    return indices


def trace(function, name, layout, n_outputs):
    """Traces ``function`` once: ``layout`` lists its arguments as ``(name, size)``, a size for
    a 1-D array and ``None`` for a scalar; ``n_outputs`` is the length of the 1-D result, or
    ``None`` for one number. Returns the tape (``steer._native.Tape``); calling it with the
    arguments' values, concatenated, evaluates it.

    Raises :class:`TraceError` when the function branches on, converts or indexes with its
    arguments' values.
    """
    if not callable(function):
        raise TraceError(f"{name} must be callable")
    recorder = _Recorder(name)
    args, inputs = _arguments(recorder, layout)
    result = function(*args)
    outputs = _outputs(recorder, result, n_outputs)
    return _native.Tape(name, inputs, recorder.nodes, outputs, [(n, s) for n, s in layout])

