"""Items' contributions summed into one problem, and that problem on an active mode set.

Every item of a system writes its equations into an :class:`Assembler` in global indices. Everything the
items here produce has the same shape, which is what makes one compiled kernel serve them all:

- constant mass, stiffness and damping matrices;
- generalized loads Q(t, q) = Σ coef·f(t)·q_j + Σ coef·f(t) (linear in q: body-frame loads turn with ρ);
- constraints c_i(q, t) = Σ coef·q_j·q_k + Σ coef·f(t)·q_j + Σ coef·f(t) (at most quadratic: natural
  coordinates keep positions linear in q, rotations make them bilinear).

f(t) are *time functions*, column 0 being the constant 1. The constraint Hessian Σ λ_i ∂²c_i/∂q² is then
constant in q and linear in λ.
"""
from dataclasses import dataclass, field

import numpy as np

from fncf_exu.errors import LoadError, SettingsError


@dataclass(eq=False)
class TimeFunction:
    """f(t) with its first two derivatives (the drive's cos θ(t), a user's offset, a table column).

    ``rate`` and ``acceleration`` default to central differences of ``value``; ``table(times)``,
    ``rate_table(times)`` and ``acceleration_table(times)`` (the same on a time array) to loops.
    """
    value: object
    rate: object = None
    acceleration: object = None
    table: object = None
    name: str = "time function"
    rate_table: object = None
    acceleration_table: object = None

    def values(self, times):
        if self.table is not None:
            return np.asarray(self.table(times), dtype=float)
        return np.array([float(self.value(t)) for t in times])

    def rates(self, times):
        if self.rate_table is not None:
            return np.asarray(self.rate_table(times), dtype=float)
        return np.array([self.d1(t) for t in times], dtype=float)

    def accelerations(self, times):
        if self.acceleration_table is not None:
            return np.asarray(self.acceleration_table(times), dtype=float)
        return np.array([self.d2(t) for t in times], dtype=float)

    def d1(self, t):
        if self.rate is not None:
            return float(self.rate(t))
        e = 1e-6 * max(1.0, abs(t))
        return (float(self.value(t + e)) - float(self.value(t - e))) / (2 * e)

    def d2(self, t):
        if self.acceleration is not None:
            return float(self.acceleration(t))
        if self.rate is not None:
            e = 1e-6 * max(1.0, abs(t))
            return (float(self.rate(t + e)) - float(self.rate(t - e))) / (2 * e)
        e = 1e-4 * max(1.0, abs(t))
        return (float(self.value(t + e)) - 2 * float(self.value(t)) + float(self.value(t - e))) / (e * e)


CONSTANT = TimeFunction(lambda t: 1.0, lambda t: 0.0, lambda t: 0.0, lambda times: np.ones(len(times)), "constant",
                        lambda times: np.zeros(len(times)), lambda times: np.zeros(len(times)))


class _Terms:
    """Growing COO lists of one kind of term."""

    def __init__(self, *names):
        self.names = names
        self.parts = {n: [] for n in names}

    def add(self, **arrays):
        n = None
        for name in self.names:
            a = np.atleast_1d(np.asarray(arrays[name]))
            n = a.size if n is None else max(n, a.size)
        for name in self.names:
            a = np.atleast_1d(np.asarray(arrays[name]))
            self.parts[name].append(np.broadcast_to(a, (n,)).copy() if a.size != n else a.ravel())

    def arrays(self, dtypes):
        out = {}
        for name in self.names:
            dt = dtypes.get(name, np.int64)
            out[name] = np.concatenate(self.parts[name]).astype(dt) if self.parts[name] else np.zeros(0, dt)
        return out


class Assembler:
    """What items write into: matrices and COO term lists in global indices."""

    def __init__(self, nq):
        self.nq = nq
        self.mass = np.zeros((nq, nq))
        self.stiffness = np.zeros((nq, nq))
        self.damping = np.zeros((nq, nq))
        self.nc = 0
        self.row_owner = []
        self.functions = [CONSTANT]
        self.c_quad = _Terms("row", "j", "k", "coef")
        self.c_lin = _Terms("row", "j", "coef", "fn")
        self.c_const = _Terms("row", "coef", "fn")
        self.q_lin = _Terms("row", "j", "coef", "fn")
        self.q_const = _Terms("row", "coef", "fn")
        self.modal_loads = []          # (body, fn, (m,) φ_kᵀ f̄ per unit magnitude): the predictive basis

    # ---- rows and time functions --------------------------------------------------------------
    def new_rows(self, n, owner):
        rows = np.arange(self.nc, self.nc + n)
        self.nc += n
        self.row_owner += [owner] * n
        return rows

    def function(self, f):
        """Column of time function ``f`` (a :class:`TimeFunction`, or a callable t -> float)."""
        if not isinstance(f, TimeFunction):
            f = TimeFunction(f)
        self.functions.append(f)
        return len(self.functions) - 1

    # ---- matrices -------------------------------------------------------------------------------
    def add_mass(self, idx, block):
        self.mass[np.ix_(idx, idx)] += block

    def add_stiffness(self, rows, cols, block):
        self.stiffness[np.ix_(rows, cols)] += block

    def add_damping(self, rows, cols, block):
        self.damping[np.ix_(rows, cols)] += block

    # ---- constraints ----------------------------------------------------------------------------
    def constraint_quadratic(self, row, j, k, coef):
        self.c_quad.add(row=row, j=j, k=k, coef=coef)

    def constraint_linear(self, row, j, coef, fn=0):
        self.c_lin.add(row=row, j=j, coef=coef, fn=fn)

    def constraint_constant(self, row, coef, fn=0):
        self.c_const.add(row=row, coef=coef, fn=fn)

    def constraint_matrix(self, rows, cols, C, fn=0):
        """c[rows] += f(t) · C @ q[cols] (dense C, zeros skipped)."""
        r, c = np.nonzero(C)
        if r.size:
            self.constraint_linear(np.asarray(rows)[r], np.asarray(cols)[c], C[r, c], fn)

    # ---- loads ----------------------------------------------------------------------------------
    def load_linear(self, row, j, coef, fn=0):
        self.q_lin.add(row=row, j=j, coef=coef, fn=fn)

    def load_constant(self, row, coef, fn=0):
        self.q_const.add(row=row, coef=coef, fn=fn)

    def load_matrix(self, rows, cols, P, fn=0):
        """Q[rows] += f(t) · P @ q[cols] (dense P, zeros skipped)."""
        r, c = np.nonzero(P)
        if r.size:
            self.load_linear(np.asarray(rows)[r], np.asarray(cols)[c], P[r, c], fn)

    def modal_load(self, body, fn, pattern):
        self.modal_loads.append((body, fn, np.asarray(pattern, dtype=float)))

    def load_vector(self, rows, f, fn=0):
        nz = np.flatnonzero(f)
        if nz.size:
            self.load_constant(np.asarray(rows)[nz], np.asarray(f, dtype=float)[nz], fn)


_FLOATS = {"coef": np.float64}


class FullProblem:
    """The summed equations of a system with every mode of every body active."""

    def __init__(self, asm, coordinate_owner):
        self.nq, self.nc = asm.nq, asm.nc
        self.mass = 0.5 * (asm.mass + asm.mass.T)
        self.stiffness, self.damping = asm.stiffness, asm.damping
        self.functions = asm.functions
        self.c_quad = asm.c_quad.arrays(_FLOATS)
        self.c_lin = asm.c_lin.arrays(_FLOATS)
        self.c_const = asm.c_const.arrays(_FLOATS)
        self.q_lin = asm.q_lin.arrays(_FLOATS)
        self.q_const = asm.q_const.arrays(_FLOATS)
        self.row_owner = list(asm.row_owner)
        self.coordinate_owner = coordinate_owner

    def reduced(self, keep_q, keep_c):
        """Index selection onto the coordinates ``keep_q`` and constraint rows ``keep_c`` (dropped ones are
        exactly zero, so every term that touches one vanishes)."""
        return ReducedArrays(self, np.asarray(keep_q, dtype=np.int64), np.asarray(keep_c, dtype=np.int64))


def _remap(table, maps):
    keep = np.ones(table[next(iter(table))].size, dtype=bool)
    for name, m in maps.items():
        keep &= m[table[name]] >= 0
    out = {}
    for name, a in table.items():
        out[name] = (maps[name][a[keep]] if name in maps else a[keep]).copy()
    return out


class ReducedArrays:
    """The full problem's arrays on one active set (reduced numbering), sorted for the kernel."""

    def __init__(self, full, keep_q, keep_c):
        qmap = np.full(full.nq, -1, dtype=np.int64)
        qmap[keep_q] = np.arange(keep_q.size)
        cmap = np.full(full.nc, -1, dtype=np.int64)
        cmap[keep_c] = np.arange(keep_c.size)
        self.keep_q, self.keep_c, self.qmap, self.cmap = keep_q, keep_c, qmap, cmap
        self.nq, self.nc = keep_q.size, keep_c.size
        ix = np.ix_(keep_q, keep_q)
        self.mass = np.ascontiguousarray(full.mass[ix])
        self.stiffness = np.ascontiguousarray(full.stiffness[ix])
        self.damping = np.ascontiguousarray(full.damping[ix])
        self.c_quad = _remap(full.c_quad, {"row": cmap, "j": qmap, "k": qmap})
        self.c_lin = _remap(full.c_lin, {"row": cmap, "j": qmap})
        self.c_const = _remap(full.c_const, {"row": cmap})
        ql = _remap(full.q_lin, {"row": qmap, "j": qmap})
        order = np.argsort(ql["fn"], kind="stable")           # grouped by time function: idle loads skipped
        self.q_lin = {k: np.ascontiguousarray(v[order]) for k, v in ql.items()}
        self.q_lin_ptr = np.searchsorted(self.q_lin["fn"], np.arange(len(full.functions) + 1)).astype(np.int64)
        qc = _remap(full.q_const, {"row": qmap})
        order = np.argsort(qc["fn"], kind="stable")
        self.q_const = {k: np.ascontiguousarray(v[order]) for k, v in qc.items()}
        self.q_const_ptr = np.searchsorted(self.q_const["fn"], np.arange(len(full.functions) + 1)).astype(np.int64)
        k_r, k_c = np.nonzero(self.stiffness)
        self.k_coo = (k_r.astype(np.int64), k_c.astype(np.int64), self.stiffness[k_r, k_c].copy())
        d_r, d_c = np.nonzero(self.damping)
        self.d_coo = (d_r.astype(np.int64), d_c.astype(np.int64), self.damping[d_r, d_c].copy())

    # ---- numpy evaluation (reference loop, iteration matrices, initial values) -------------------
    def loads(self, F, q):
        Q = np.zeros(self.nq, dtype=np.result_type(F, q))
        ql, qc = self.q_lin, self.q_const
        np.add.at(Q, ql["row"], ql["coef"] * F[ql["fn"]] * q[ql["j"]])
        np.add.at(Q, qc["row"], qc["coef"] * F[qc["fn"]])
        return Q

    def load_jacobian(self, F):
        P = np.zeros((self.nq, self.nq), dtype=np.result_type(F))
        ql = self.q_lin
        np.add.at(P, (ql["row"], ql["j"]), ql["coef"] * F[ql["fn"]])
        return P

    def constraints(self, F, q):
        c = np.zeros(self.nc, dtype=np.result_type(F, q))
        cq, cl, cc = self.c_quad, self.c_lin, self.c_const
        np.add.at(c, cq["row"], cq["coef"] * q[cq["j"]] * q[cq["k"]])
        np.add.at(c, cl["row"], cl["coef"] * F[cl["fn"]] * q[cl["j"]])
        np.add.at(c, cc["row"], cc["coef"] * F[cc["fn"]])
        return c

    def constraint_jacobian(self, F, q):
        C = np.zeros((self.nc, self.nq), dtype=np.result_type(F, q))
        cq, cl = self.c_quad, self.c_lin
        np.add.at(C, (cq["row"], cq["j"]), cq["coef"] * q[cq["k"]])
        np.add.at(C, (cq["row"], cq["k"]), cq["coef"] * q[cq["j"]])
        np.add.at(C, (cl["row"], cl["j"]), cl["coef"] * F[cl["fn"]])
        return C

    def constraint_jacobian_T_times(self, F, q, lam):
        out = np.zeros(self.nq, dtype=np.result_type(F, q, lam))
        cq, cl = self.c_quad, self.c_lin
        np.add.at(out, cq["j"], cq["coef"] * q[cq["k"]] * lam[cq["row"]])
        np.add.at(out, cq["k"], cq["coef"] * q[cq["j"]] * lam[cq["row"]])
        np.add.at(out, cl["j"], cl["coef"] * F[cl["fn"]] * lam[cl["row"]])
        return out

    def constraint_hessian(self, lam):
        """Σ_i λ_i ∂²c_i/∂q²."""
        H = np.zeros((self.nq, self.nq), dtype=np.result_type(lam))
        cq = self.c_quad
        w = cq["coef"] * lam[cq["row"]]
        np.add.at(H, (cq["j"], cq["k"]), w)
        np.add.at(H, (cq["k"], cq["j"]), w)
        return H

    def constraint_rate(self, F1, q):
        """∂c/∂t at q (F1: the time functions' first derivatives)."""
        c = np.zeros(self.nc, dtype=np.result_type(F1, q))
        cl, cc = self.c_lin, self.c_const
        np.add.at(c, cl["row"], cl["coef"] * F1[cl["fn"]] * q[cl["j"]])
        np.add.at(c, cc["row"], cc["coef"] * F1[cc["fn"]])
        return c

    def acceleration_term(self, F1, F2, q, v):
        """c̈ − C_q q̈ = q̇ᵀ H_i q̇ + 2 ∂C_q/∂t q̇ + ∂²c/∂t²."""
        out = np.zeros(self.nc, dtype=np.result_type(F1, F2, q, v))
        cq, cl, cc = self.c_quad, self.c_lin, self.c_const
        np.add.at(out, cq["row"], 2.0 * cq["coef"] * v[cq["j"]] * v[cq["k"]])
        np.add.at(out, cl["row"], cl["coef"] * (2.0 * F1[cl["fn"]] * v[cl["j"]] + F2[cl["fn"]] * q[cl["j"]]))
        np.add.at(out, cc["row"], cc["coef"] * F2[cc["fn"]])
        return out


def check_function_values(functions, times, owners):
    """Tabulate every time function on ``times``; the first non-finite value ends a run there.

    Returns (table (N, n_fn), number of valid rows, error or None)."""
    table = np.empty((len(times), len(functions)))
    for j, f in enumerate(functions):
        table[:, j] = f.values(times)
    bad = np.flatnonzero(~np.all(np.isfinite(table), axis=1))
    if not bad.size:
        return table, len(times), None
    i = int(bad[0])
    j = int(np.flatnonzero(~np.isfinite(table[i]))[0])
    what = owners.get(j, functions[j].name)
    return table, i, LoadError(f"{what} is not finite at t={float(times[i])!r}: {float(table[i, j])!r}")


def require(condition, message, error=SettingsError):
    if not condition:
        raise error(message)


class Affine:
    """x = J q[cols] + c: a marker's position or direction, linear in the system coordinates."""

    def __init__(self, cols, J, c):
        self.cols = np.asarray(cols, dtype=np.int64)
        self.J = np.asarray(J, dtype=float).reshape(len(c), self.cols.size)
        self.c = np.asarray(c, dtype=float)

    def __sub__(self, other):
        return Affine(np.concatenate([self.cols, other.cols]), np.hstack([self.J, -other.J]), self.c - other.c)

    def __neg__(self):
        return Affine(self.cols, -self.J, -self.c)

    def scaled(self, weights):
        """Rows scaled: diag(w) x."""
        w = np.asarray(weights, dtype=float)
        return Affine(self.cols, w[:, None] * self.J, w * self.c)

    def combined(self, rows):
        """R x for a (k, d) matrix R."""
        R = np.atleast_2d(np.asarray(rows, dtype=float))
        return Affine(self.cols, R @ self.J, R @ self.c)

    def value(self, q):
        return self.J @ q[self.cols] + self.c


def constrain_affine(asm, rows, x, rhs=None):
    """c[rows] = x(q) − rhs (component-wise)."""
    for i, row in enumerate(rows):
        nz = np.flatnonzero(x.J[i])
        if nz.size:
            asm.constraint_linear(row, x.cols[nz], x.J[i, nz])
        const = x.c[i] - (0.0 if rhs is None else rhs[i])
        if const != 0.0:
            asm.constraint_constant(row, const)


def constrain_dot(asm, row, a, b, rhs=0.0):
    """c[row] = a(q)·b(q) − rhs: bilinear in q."""
    for i in range(a.c.size):
        pa, pb = np.flatnonzero(a.J[i]), np.flatnonzero(b.J[i])
        if pa.size and pb.size:
            jj, kk = np.meshgrid(pa, pb, indexing="ij")
            asm.constraint_quadratic(row, a.cols[jj.ravel()], b.cols[kk.ravel()],
                                     (a.J[i, pa][:, None] * b.J[i, pb][None, :]).ravel())
        if pb.size and a.c[i] != 0.0:
            asm.constraint_linear(row, b.cols[pb], a.c[i] * b.J[i, pb])
        if pa.size and b.c[i] != 0.0:
            asm.constraint_linear(row, a.cols[pa], b.c[i] * a.J[i, pa])
    const = float(a.c @ b.c) - rhs
    if const != 0.0:
        asm.constraint_constant(row, const)
