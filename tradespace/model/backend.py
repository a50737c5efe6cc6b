"""Math that works on floats, numpy arrays and CasADi symbols alike.

Physics functions in tradespace are written in scalar component arithmetic
(vectors are tuples of components) and call the elementary functions below, so
one implementation serves the optimizer (CasADi SX/MX), the re-integration
check (floats) and the reports (numpy arrays, vectorised over samples).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_casadi(*args) -> bool:
    """True if any argument is a CasADi SX, MX or DM value."""
    return any(isinstance(a, _CASADI_TYPES) for a in args)


def _unary(np_fun, ca_fun, math_fun=None):
    def f(x):
        # plain floats take the math module: ~10x less overhead than numpy's ufuncs
        # on scalars, which matters in the re-integration's right-hand side
        if math_fun is not None and isinstance(x, float):
            try:
                return math_fun(x)
            except ValueError:  # domain error: numpy's NaN semantics instead
                return np_fun(x)
        if isinstance(x, _CASADI_TYPES):
            return ca_fun(x)
        return np_fun(x)

    f.__name__ = np_fun.__name__
    f.__doc__ = f"{np_fun.__name__} for float, numpy or CasADi arguments."
    return f


sin = _unary(np.sin, ca.sin, math.sin)
cos = _unary(np.cos, ca.cos, math.cos)
tan = _unary(np.tan, ca.tan, math.tan)
sqrt = _unary(np.sqrt, ca.sqrt, math.sqrt)
exp = _unary(np.exp, ca.exp)
log = _unary(np.log, ca.log)
arccos = _unary(np.arccos, ca.acos, math.acos)
arcsin = _unary(np.arcsin, ca.asin, math.asin)
tanh = _unary(np.tanh, ca.tanh, math.tanh)


def arctan2(y, x):
    """atan2 for float, numpy or CasADi arguments."""
    if is_casadi(y, x):
        return ca.atan2(y, x)
    return np.arctan2(y, x)


def fmax(a, b):
    """Elementwise max (non-smooth: only for post-processing, never inside an NLP)."""
    if is_casadi(a, b):
        return ca.fmax(a, b)
    return np.maximum(a, b)


def fmin(a, b):
    """Elementwise min (non-smooth: only for post-processing, never inside an NLP)."""
    if is_casadi(a, b):
        return ca.fmin(a, b)
    return np.minimum(a, b)


def where(cond, a, b):
    """if_else / np.where for float, numpy or CasADi arguments."""
    if is_casadi(cond, a, b):
        return ca.if_else(cond, a, b)
    return np.where(cond, a, b)


# --- 3-vectors as tuples of components -------------------------------------------------


def dot(a, b):
    """Dot product of two 3-vectors given as component tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """Cross product of two 3-vectors given as component tuples."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def norm(a):
    """Euclidean norm of a 3-vector given as a component tuple."""
    return sqrt(dot(a, a))


def scale(k, a):
    """k · a for a scalar k and a 3-vector a."""
    return (k * a[0], k * a[1], k * a[2])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])
