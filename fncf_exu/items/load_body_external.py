"""``LoadBodyExternal``: forces on a planar FNCF body whose values are written from outside, step by step
(a co-simulation partner such as a DEM), by their generalized parts.

Nodal world forces f_p at the deformed points x_p = t + A(X_p + Φ_p δ) do the virtual work
Σ f_p·δx_p = F·δt + τ δθ + Σ_k f_k δδ_k with F = Σ f_p (the resultant), τ = Σ (x_p − t) × f_p (the moment about
the reference point) and f_k = Σ φ_pkᵀ Aᵀ f_p (the modal, body-frame part). The item puts exactly these three
on t, on ρ (the torque of :mod:`fncf_exu.items.load_torque_vector`) and on δ: columns [F_x, F_y, τ, f_0 … f_m-1].

Values: :meth:`set` writes the current values; a :class:`~fncf_exu.system.stepper.DynamicSolver` writes them into
the tabulated row of the coming step (:meth:`~fncf_exu.system.stepper.DynamicSolver.SetLoadValues`).
"""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError
from fncf_exu.items.load_torque_vector import _torque_matrix
from fncf_exu.system.assembly import TimeFunction
from fncf_exu.system.step_kernels import external_generalized


@dataclass(eq=False)
class LoadBodyExternal:
    body: int = 0

    equivariant = True          # F on t and τ turn with nothing; f is body-frame: the frame reuse holds

    def check(self, mbs):
        obj = mbs.object_of(self.body, self)
        if getattr(obj, "kind", None) != "fncf":
            raise LoadError(f"LoadBodyExternal needs an FNCF body, body {self.body} is {type(obj).__name__}")
        return obj

    def assemble(self, mbs, asm):
        obj = self.check(mbs)
        body, lay = obj.body, obj.layout()
        if body.d != 2:
            raise LoadError(f"LoadBodyExternal is planar (compact or planar form), body {self.body} has form "
                            f"{body.form!r}")
        idx = mbs.coordinate_index(self.body)
        m = body.m
        self.n_values = 3 + m
        if getattr(self, "_values", None) is None or self._values.size != self.n_values:
            self._values = np.zeros(self.n_values)
        cols = []
        for j in range(self.n_values):
            cols.append(asm.function(TimeFunction(lambda t, j=j: self._values[j], lambda t: 0.0, lambda t: 0.0,
                                                  lambda times: np.zeros(len(times)),
                                                  f"external load {j} on body {self.body}")))
        self.columns = np.array(cols, dtype=np.int64)
        t, rho, delta = idx[lay.t], idx[lay.rho], idx[lay.delta]
        asm.load_constant(t[0], 1.0, cols[0])
        asm.load_constant(t[1], 1.0, cols[1])
        asm.load_matrix(rho, rho, _torque_matrix(body.spec, np.array([1.0]), mbs.item_number(self)), cols[2])
        for k in range(m):
            asm.load_constant(delta[k], 1.0, cols[3 + k])
            asm.modal_load(self.body, cols[3 + k], np.eye(m)[k])     # the predictive basis sees these loads

    def values(self, force=(0.0, 0.0), moment=0.0, modal=None):
        """The column values of (F, τ, f); ``modal`` all m modes (None: zero)."""
        out = np.zeros(self.n_values)
        out[:2] = force
        out[2] = moment
        if not np.isfinite(out[:3]).all():
            raise LoadError(f"force and moment must be finite, got {force!r}, {moment!r}")
        if modal is not None:
            modal = np.asarray(modal, dtype=float)
            if modal.shape != (self.n_values - 3,) or not np.isfinite(modal).all():
                raise LoadError(f"modal load must be {self.n_values - 3} finite values, got shape {modal.shape}")
            out[3:] = modal
        return out

    def set(self, values):
        self._values[:] = values

    def kernel_indices(self, mbs):
        """(t, ρ, δ indices in full numbering, the unit torque matrix): what
        :func:`~fncf_exu.system.step_kernels.external_generalized` reads, per assembled system."""
        key = (id(mbs), mbs.version)
        cached = getattr(self, "_generalized_data", None)
        if cached is None or cached[0] != key:
            obj = mbs.objects[self.body]
            body, lay = obj.body, obj.layout()
            idx = mbs.coordinate_index(self.body)
            c = np.ascontiguousarray
            cached = self._generalized_data = (key, (c(idx[lay.t], dtype=np.int64), c(idx[lay.rho], dtype=np.int64),
                                                     c(idx[lay.delta], dtype=np.int64),
                                                     c(_torque_matrix(body.spec, np.array([1.0]), 0), dtype=float)),
                                               mbs.full.nq)
        return cached[1]

    def generalized(self, mbs, q_full, values):
        """Q (full numbering) of column values ``values`` at the full coordinates ``q_full`` (an impulse's
        generalized impulse when ``values`` are impulses)."""
        indices = self.kernel_indices(mbs)
        Q = np.zeros(self._generalized_data[2])
        external_generalized(Q, np.ascontiguousarray(q_full, dtype=float), np.ascontiguousarray(values, dtype=float),
                             *indices)
        return Q
