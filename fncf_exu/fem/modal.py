"""FE model of a 2D plane-stress body and its free-free modal basis.

DOF order everywhere in this package: node-major xy, i.e. [x0, y0, x1, y1, ...].
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fncf_exu.errors import MaterialError, ModeCountError


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material in plane stress. SI units."""
    E: float = 2.5e9          # polyamide, SPEC §1
    nu: float = 0.39
    rho: float = 1140.0
    thickness: float = 0.020

    def __post_init__(self):
        for name in ("E", "rho", "thickness"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise MaterialError(f"{name} must be finite and > 0, got {value!r}")
        if not np.isfinite(self.nu) or not -1.0 < self.nu < 0.5:
            raise MaterialError(f"nu must lie in (-1, 0.5), got {self.nu!r}")


@dataclass(frozen=True, eq=False)
class ModalModel:
    """A meshed body with its FE matrices and mass-normalised free-free modes."""
    nodes: np.ndarray          # (n, 2) undeformed body-frame positions
    triangles: np.ndarray      # (t, 3) int, counter-clockwise
    material: Material
    mass: sp.csr_matrix        # (2n, 2n) consistent mass, node-major xy
    stiffness: sp.csr_matrix   # (2n, 2n)
    Phi: np.ndarray            # (2n, m), Phi.T @ mass @ Phi = I
    omega: np.ndarray          # (m,) rad/s, ascending
    rigid: np.ndarray = field(default=None)  # (2n, 3) mass-normalised rigid-body modes

    @property
    def n_nodes(self):
        return self.nodes.shape[0]

    @property
    def n_modes(self):
        return self.Phi.shape[1]

    @property
    def frequencies_hz(self):
        return self.omega / (2 * np.pi)

    def mode_vectors(self):
        """Modes as (m, n, 2): mode k, node p, xy."""
        return self.Phi.T.reshape(self.n_modes, self.n_nodes, 2)

    def truncated(self, n_modes):
        """Same model with only the first ``n_modes`` modes."""
        from fncf_exu.errors import ModeCountError
        if not 1 <= n_modes <= self.n_modes:
            raise ModeCountError(f"n_modes must lie in [1, {self.n_modes}], got {n_modes}")
        return ModalModel(self.nodes, self.triangles, self.material, self.mass, self.stiffness,
                          self.Phi[:, :n_modes].copy(), self.omega[:n_modes].copy(), self.rigid)


# --------------------------------------------------------------------------- assembly

def _as_trimesh(mesh):
    from fncf_exu.fem.mesh import TriMesh
    return mesh if isinstance(mesh, TriMesh) else TriMesh(mesh.nodes, mesh.triangles)


def _node_major_permutation(basis):
    """perm[k] = skfem DOF of node-major DOF k ([x0, y0, x1, y1, ...])."""
    return np.asarray(basis.nodal_dofs, dtype=np.int64).T.ravel()


def assemble(mesh, material=Material()):
    """Plane-stress P1 consistent mass and stiffness, CSR, node-major xy order."""
    import skfem
    from skfem.helpers import dot
    from skfem.models.elasticity import linear_elasticity
    mesh = _as_trimesh(mesh)
    sk_mesh = skfem.MeshTri(np.ascontiguousarray(mesh.nodes.T, dtype=float),
                            np.ascontiguousarray(mesh.triangles.T, dtype=np.int64),
                            sort_t=False)
    basis = skfem.Basis(sk_mesh, skfem.ElementVector(skfem.ElementTriP1()))
    E, nu, t = material.E, material.nu, material.thickness
    lam_ps = E * nu / (1.0 - nu ** 2)     # plane-stress Lamé lambda
    mu = E / (2.0 * (1.0 + nu))
    K = skfem.asm(linear_elasticity(lam_ps, mu), basis) * t

    @skfem.BilinearForm
    def mass(u, v, _):
        return dot(u, v)

    M = skfem.asm(mass, basis) * (material.rho * t)
    perm = _node_major_permutation(basis)
    K = sp.csr_matrix(K)[perm][:, perm]
    M = sp.csr_matrix(M)[perm][:, perm]
    # exact symmetry: eigsh and the FNCF blocks assume it
    K = ((K + K.T) * 0.5).tocsr()
    M = ((M + M.T) * 0.5).tocsr()
    K.sort_indices()
    M.sort_indices()
    return M, K


def rigid_body_modes(nodes, M):
    """(2n, 3) x-, y-translation and rotation about the origin, M-orthonormal."""
    nodes = np.asarray(nodes, dtype=float)
    n = nodes.shape[0]
    R = np.zeros((2 * n, 3))
    R[0::2, 0] = 1.0
    R[1::2, 1] = 1.0
    R[0::2, 2] = -nodes[:, 1]
    R[1::2, 2] = nodes[:, 0]
    return _m_orthonormalise(R, M)


def _m_orthonormalise(V, M):
    """Columns of V made M-orthonormal (symmetric Löwdin form, order kept)."""
    G = V.T @ (M @ V)
    G = 0.5 * (G + G.T)
    w, U = np.linalg.eigh(G)
    return V @ (U @ np.diag(1.0 / np.sqrt(w)) @ U.T)


# --------------------------------------------------------------------------- modes

_EIG_MARGIN = 6          # extra pairs: 3 rigid + slack for the cut-off
CACHE_FORMAT_VERSION = 1


def max_modes(n_nodes):
    """Largest n_modes free_free_modes accepts for a mesh of n_nodes nodes."""
    return 2 * int(n_nodes) - 3 - _EIG_MARGIN


def _check_mode_count(n_modes, n_nodes):
    limit = max_modes(n_nodes)
    if int(n_modes) != n_modes or not 1 <= n_modes <= limit:
        raise ModeCountError(f"n_modes={n_modes!r} outside [1, {limit}] for a mesh with "
                             f"{n_nodes} nodes ({2 * n_nodes} DOFs, 3 rigid-body modes)")


def _eigenpairs(M, K, k):
    """k lowest generalised eigenpairs of (K, M)."""
    import scipy.linalg as la
    import scipy.sparse.linalg as sla
    N = K.shape[0]
    if N <= 600 or k > N // 3:
        w, V = la.eigh(K.toarray(), M.toarray(), subset_by_index=[0, k - 1])
        return w, V
    # K - sigma M is SPD for sigma < 0; the scale keeps it well conditioned
    scale = float(K.diagonal().sum() / M.diagonal().sum())
    sigma = -1e-6 * scale
    v0 = np.ones(N) / np.sqrt(N)     # fixed start vector: deterministic run to run
    w, V = sla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", v0=v0, tol=0.0)
    return w, V


def _flexible_modes(M, K, R, n_modes):
    """Rayleigh–Ritz on the computed eigenspace with the rigid subspace projected out."""
    w, V = _eigenpairs(M, K, n_modes + _EIG_MARGIN)
    V = V - R @ (R.T @ (M @ V))
    V = V - R @ (R.T @ (M @ V))       # second pass: round-off of the first
    G = V.T @ (M @ V)
    G = 0.5 * (G + G.T)
    g, U = np.linalg.eigh(G)
    keep = g > 1e-8 * g.max()         # the (near-)rigid directions collapse to ~0
    Q = V @ (U[:, keep] / np.sqrt(g[keep]))
    Kr = Q.T @ (K @ Q)
    lam, Y = np.linalg.eigh(0.5 * (Kr + Kr.T))
    if lam.size < n_modes:
        raise ModeCountError(f"only {lam.size} flexible modes found, n_modes={n_modes} "
                             f"requested")
    Phi = Q @ Y[:, :n_modes]
    lam = lam[:n_modes]
    # re-orthonormalise once more in M (cleans round-off to ~1e-15)
    Phi = Phi - R @ (R.T @ (M @ Phi))
    C = np.linalg.cholesky(0.5 * (Phi.T @ (M @ Phi) + (Phi.T @ (M @ Phi)).T))
    Phi = np.linalg.solve(C, Phi.T).T
    Kr = Phi.T @ (K @ Phi)
    lam, Y = np.linalg.eigh(0.5 * (Kr + Kr.T))
    Phi = Phi @ Y
    # deterministic sign: largest-magnitude entry positive
    idx = np.argmax(np.abs(Phi), axis=0)
    Phi = Phi * np.sign(Phi[idx, np.arange(Phi.shape[1])])
    omega = np.sqrt(np.maximum(lam, 0.0))
    return np.ascontiguousarray(Phi), omega


def _default_cache_dir():
    import os
    from pathlib import Path
    env = os.environ.get("FNCF_EXU_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "fncf_exu"


def modes_cache_key(mesh, material, n_modes):
    """sha256 hex digest identifying one modal computation."""
    import hashlib
    h = hashlib.sha256()
    h.update(f"fncf_exu-modes-v{CACHE_FORMAT_VERSION}".encode())
    h.update(np.ascontiguousarray(mesh.nodes, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.triangles, dtype="<i8").tobytes())
    h.update(repr((float(material.E), float(material.nu), float(material.rho),
                   float(material.thickness), int(n_modes))).encode())
    return h.hexdigest()


def modes_cache_path(mesh, material=Material(), n_modes=50, cache_dir=None):
    from pathlib import Path
    directory = Path(cache_dir) if cache_dir is not None else _default_cache_dir()
    return directory / f"modes_{modes_cache_key(mesh, material, n_modes)}.npz"


def _csr_to_arrays(prefix, A):
    return {f"{prefix}_data": A.data, f"{prefix}_indices": A.indices,
            f"{prefix}_indptr": A.indptr, f"{prefix}_shape": np.array(A.shape)}


def _csr_from_arrays(prefix, z):
    return sp.csr_matrix((z[f"{prefix}_data"], z[f"{prefix}_indices"], z[f"{prefix}_indptr"]),
                         shape=tuple(z[f"{prefix}_shape"]))


def _load_cached(path, mesh, material, n_modes):
    """ModalModel from a cache file, or None if it is missing or unusable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != modes_cache_key(mesh, material, n_modes):
                return None
            n = mesh.n_nodes
            M, K = _csr_from_arrays("mass", z), _csr_from_arrays("stiffness", z)
            Phi, omega, rigid = z["Phi"], z["omega"], z["rigid"]
            if (M.shape != (2 * n, 2 * n) or K.shape != M.shape or Phi.shape != (2 * n, n_modes)
                    or omega.shape != (n_modes,) or rigid.shape != (2 * n, 3)
                    or not np.all(np.isfinite(Phi)) or not np.all(np.isfinite(omega))):
                return None
    except Exception:       # corrupt/truncated/foreign file: recompute instead
        return None
    return ModalModel(mesh.nodes, mesh.triangles, material, M, K, Phi, omega, rigid)


def _store_cached(path, model, key):
    import os
    import tempfile
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, key=np.array(key), Phi=model.Phi, omega=model.omega, rigid=model.rigid,
                     **_csr_to_arrays("mass", model.mass),
                     **_csr_to_arrays("stiffness", model.stiffness))
        os.replace(tmp, path)     # atomic: readers never see a half-written file
    except OSError:
        pass                      # a read-only cache only costs time


def free_free_modes(mesh, material=Material(), n_modes=50, cache_dir=None, use_cache=True):
    """Free-free flexible modes, rigid-body modes removed, ascending, mass-normalised.

    Cached on disk at ``cache_dir`` (default $FNCF_EXU_CACHE or ~/.cache/fncf_exu).
    """
    mesh = _as_trimesh(mesh)
    _check_mode_count(n_modes, mesh.n_nodes)
    n_modes = int(n_modes)
    path = modes_cache_path(mesh, material, n_modes, cache_dir) if use_cache else None
    if path is not None and path.exists():
        model = _load_cached(path, mesh, material, n_modes)
        if model is not None:
            return model
    M, K = assemble(mesh, material)
    R = rigid_body_modes(mesh.nodes, M)
    Phi, omega = _flexible_modes(M, K, R, n_modes)
    model = ModalModel(mesh.nodes, mesh.triangles, material, M, K, Phi, omega, R)
    if path is not None:
        _store_cached(path, model, modes_cache_key(mesh, material, n_modes))
    return model




def save_modes_npz(model, path):
    """Portable export: mesh, COO mass/stiffness, Phi (2n x m node-major xy), frequencies."""
    Mc, Kc = model.mass.tocoo(), model.stiffness.tocoo()
    np.savez(path, nodes=model.nodes, triangles=model.triangles,
             mass_rows=Mc.row, mass_cols=Mc.col, mass_vals=Mc.data,
             stiffness_rows=Kc.row, stiffness_cols=Kc.col, stiffness_vals=Kc.data,
             Phi=model.Phi, frequencies_hz=model.frequencies_hz)
