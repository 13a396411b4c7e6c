"""Whitened residual rows of the smoother's least squares, assembled as sparse COO blocks."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["NG", "Rows", "rot"]

NG = 4  # globals: compass bias, deviation cos, deviation sin (rad), speed factor - 1


class Rows:
    """COO triplets and right-hand sides of whitened residual rows, added in vectorised blocks."""

    def __init__(self):
        self.r, self.c, self.v, self.b = [], [], [], []
        self.m = 0

    def new(self, k: int) -> np.ndarray:
        rows = np.arange(self.m, self.m + k)
        self.m += k
        self.b.append(np.zeros(k))
        return rows

    def add(self, rows, cols, vals):
        rows, cols, vals = np.broadcast_arrays(np.asarray(rows), np.asarray(cols), np.asarray(vals, "float64"))
        self.r.append(rows.ravel())
        self.c.append(cols.ravel())
        self.v.append(vals.ravel())

    def rhs(self, rows, vals):
        b = np.concatenate(self.b) if len(self.b) > 1 else self.b[0]
        self.b = [b]
        b[rows] += vals

    def matrix(self, n):
        a = sp.csr_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                          shape=(self.m, n))
        return a, np.concatenate(self.b)


def rot(e, n, ang):
    """(e, n) turned counter-clockwise by ang (rad): the heading reduced by ang."""
    c, s = np.cos(ang), np.sin(ang)
    return e * c - n * s, e * s + n * c
