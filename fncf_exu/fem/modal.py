"""FE model of a 2D (plane stress) or 3D solid body and its modal basis.

DOF order everywhere in this package: node-major, i.e. [x0, y0, (z0,) x1, y1, (z1,) ...].
Sources: scikit-fem (P1 triangles in plane stress, P1 tetrahedra in 3D) or Exudyn's ``FEMinterface``
(Abaqus, ANSYS, NGsolve imports; :meth:`ModalModel.FromFEMinterface`).
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fncf_exu.errors import FEModelError, MaterialError, ModeCountError


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material. SI units. ``thickness`` is used by plane stress (2D) only."""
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


# tolerances of the model checks (relative to the matrices' largest entry / to 1)
_SYMMETRY_RTOL = 1e-10
_MASS_NORMAL_TOL = 1e-6      # ΦᵀMΦ = I: a frequency error below ~1e-6
_MODAL_K_RTOL = 1e-6        # off-diagonals of ΦᵀKΦ against its largest diagonal
_OMEGA_RTOL = 1e-4        # loose: ω from an iterative eigen-solver before a final projection
_INDEPENDENCE_TOL = 1e-8


@dataclass(frozen=True, eq=False)
class ModalModel:
    """A meshed body (2D or 3D) with its FE matrices and mass-normalised modes Φ.

    ``Phi`` is (dim·n, m) node-major with ΦᵀMΦ = I and ΦᵀKΦ = diag(ω²). ``rigid`` holds the 3 (2D)
    or 6 (3D) M-orthonormal rigid-body modes about the origin. ``triangles``: for a 2D mesh its
    triangles (the elements); for a 3D mesh the triangulated boundary surface (drawing).
    ``elements`` maps Exudyn's element names ('Tri3', 'Tet4', 'Hex8', ...) to connectivities.
    ``basis`` says where Φ comes from: 'free-free' or 'craig-bampton' (Ritz re-diagonalised).
    Every constructor path is checked (:class:`~fncf_exu.errors.FEModelError` names the value).
    """
    nodes: np.ndarray          # (n, dim) undeformed body-frame positions
    triangles: np.ndarray      # (t, 3) int
    material: Material         # None when the matrices come from another FE code
    mass: sp.csr_matrix        # (dim n, dim n), lumped or consistent, added point masses included
    stiffness: sp.csr_matrix   # (dim n, dim n)
    Phi: np.ndarray            # (dim n, m), Phi.T @ mass @ Phi = I
    omega: np.ndarray          # (m,) rad/s, ascending
    rigid: np.ndarray = field(default=None)   # (dim n, 3 | 6) mass-normalised rigid-body modes
    elements: dict = field(default=None)
    basis: str = "free-free"

    def __post_init__(self):
        if self.rigid is None and self.mass is not None:
            object.__setattr__(self, "rigid", rigid_body_modes(self.nodes, self.mass))
        if self.elements is None and self.triangles is not None and np.ndim(self.nodes) == 2 \
                and np.shape(self.nodes)[1] == 2:
            object.__setattr__(self, "elements", {"Tri3": self.triangles})
        check_modal_model(self)

    @property
    def dim(self):
        return self.nodes.shape[1]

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
        """Modes as (m, n, dim): mode k, node p, components."""
        return self.Phi.T.reshape(self.n_modes, self.n_nodes, self.dim)

    def truncated(self, n_modes):
        """Same model with only the first ``n_modes`` modes."""
        if int(n_modes) != n_modes or not 1 <= n_modes <= self.n_modes:
            raise ModeCountError(f"n_modes must lie in [1, {self.n_modes}], got {n_modes}")
        n_modes = int(n_modes)
        return ModalModel(self.nodes, self.triangles, self.material, self.mass, self.stiffness,
                          self.Phi[:, :n_modes].copy(), self.omega[:n_modes].copy(), self.rigid,
                          elements=self.elements, basis=self.basis)

    @classmethod
    def FromFEMinterface(cls, fem, n_modes=None):
        """Modal model of an Exudyn ``FEMinterface`` after its import, matrices and modes.

        - ``ComputeEigenmodes`` (free-free, ``modeBasis['type'] == 'NormalModes'``): Φ is taken as
          it is; it must be mass-normalised with diagonal modal stiffness (checked).
        - ``ComputeHurtyCraigBamptonModes`` ('HCBmodes'): the Craig–Bampton basis Ψ (static and
          fixed-interface modes, not M-orthogonal) is re-diagonalised by a Ritz step,
          (ΨᵀKΨ) y = ω² (ΨᵀMΨ) y, Φ = ΨY: the same subspace, so the same reduced dynamics, but
          ΦᵀMΦ = I and ΦᵀKΦ = diag(ω²) (the FNCF body keeps its diagonal K). The ω are then Ritz
          values of the body held at the first interface, not free-free frequencies.
        ``n_modes`` keeps the lowest modes (after the Ritz step for Craig–Bampton); default all.
        """
        return from_fem_interface(fem, n_modes)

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
    """Rigid-body modes about the origin, M-orthonormal: 2D (2n, 3) x, y, rotation; 3D (3n, 6)
    x, y, z, rotations about x, y, z."""
    nodes = np.asarray(nodes, dtype=float)
    n = nodes.shape[0]
    if nodes.shape[1] == 3:
        R = np.zeros((3 * n, 6))
        for axis in range(3):
            R[axis::3, axis] = 1.0
        x, y, z = nodes.T
        R[1::3, 3], R[2::3, 3] = -z, y          # ω × X for ω = e_x, e_y, e_z
        R[0::3, 4], R[2::3, 4] = z, -x
        R[0::3, 5], R[1::3, 5] = -y, x
        return _m_orthonormalise(R, M)
    R = np.zeros((2 * n, 3))
    R[0::2, 0] = 1.0
    R[1::2, 1] = 1.0
    R[0::2, 2] = -nodes[:, 1]
    R[1::2, 2] = nodes[:, 0]
    return _m_orthonormalise(R, M)


def assemble_3d(mesh, material=Material()):
    """P1 tetrahedra, 3D linear elasticity: consistent mass and stiffness, CSR, node-major xyz."""
    import skfem
    from skfem.helpers import dot
    from skfem.models.elasticity import linear_elasticity
    sk_mesh = skfem.MeshTet(np.ascontiguousarray(mesh.nodes.T, dtype=float),
                            np.ascontiguousarray(mesh.tets.T, dtype=np.int64), sort_t=False)
    basis = skfem.Basis(sk_mesh, skfem.ElementVector(skfem.ElementTetP1()))
    E, nu = material.E, material.nu
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    K = skfem.asm(linear_elasticity(lam, mu), basis)

    @skfem.BilinearForm
    def mass(u, v, _):
        return dot(u, v)

    M = skfem.asm(mass, basis) * material.rho
    perm = _node_major_permutation(basis)
    K = sp.csr_matrix(K)[perm][:, perm]
    M = sp.csr_matrix(M)[perm][:, perm]
    K = ((K + K.T) * 0.5).tocsr()
    M = ((M + M.T) * 0.5).tocsr()
    K.sort_indices()
    M.sort_indices()
    return M, K


def _m_orthonormalise(V, M):
    """Columns of V made M-orthonormal (symmetric Löwdin form, order kept)."""
    G = V.T @ (M @ V)
    G = 0.5 * (G + G.T)
    w, U = np.linalg.eigh(G)
    return V @ (U @ np.diag(1.0 / np.sqrt(w)) @ U.T)


# --------------------------------------------------------------------------- modes

_EIG_MARGIN = 6          # extra pairs: 3 rigid + slack for the cut-off
CACHE_FORMAT_VERSION = 1


def max_modes(n_nodes, dim=2):
    """Largest n_modes free_free_modes accepts for a mesh of n_nodes nodes in ``dim`` dimensions."""
    n_rigid = 3 if dim == 2 else 6
    return dim * int(n_nodes) - n_rigid - _EIG_MARGIN


def _check_mode_count(n_modes, n_nodes, dim=2):
    limit = max_modes(n_nodes, dim)
    if int(n_modes) != n_modes or not 1 <= n_modes <= limit:
        raise ModeCountError(f"n_modes={n_modes!r} outside [1, {limit}] for a mesh with "
                             f"{n_nodes} nodes ({dim * n_nodes} DOFs, {3 if dim == 2 else 6} "
                             f"rigid-body modes)")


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
    w, V = _eigenpairs(M, K, n_modes + _EIG_MARGIN + (R.shape[1] - 3))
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

    ``mesh``: a 2D triangle mesh (plane stress, thickness from ``material``) or a 3D
    :class:`~fncf_exu.fem.mesh3d.TetMesh` (3D elasticity; not cached). 2D results are cached on disk at ``cache_dir`` (default $FNCF_EXU_CACHE or ~/.cache/fncf_exu).
    """
    if hasattr(mesh, "tets"):
        return _free_free_modes_3d(mesh, material, n_modes)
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


# --------------------------------------------------------------------------- 3D, constrained modes

def _free_free_modes_3d(mesh, material, n_modes):
    _check_mode_count(n_modes, mesh.n_nodes, 3)
    M, K = assemble_3d(mesh, material)
    R = rigid_body_modes(mesh.nodes, M)
    Phi, omega = _flexible_modes(M, K, R, int(n_modes))
    return ModalModel(mesh.nodes, mesh.surface_triangles(), material, M, K, Phi, omega, R,
                      elements={"Tet4": np.asarray(mesh.tets)})


def fixed_interface_modes(M, K, fixed_dofs, n_modes):
    """Lowest ``n_modes`` eigenpairs with ``fixed_dofs`` held at zero (e.g. a clamped face).

    Returns (omega (m,) rad/s, Phi (N, m) with zero rows at the fixed DOFs, mass-normalised).
    """
    N = M.shape[0]
    fixed = np.unique(np.asarray(fixed_dofs, dtype=np.int64))
    if fixed.size and (fixed[0] < 0 or fixed[-1] >= N):
        raise FEModelError(f"fixed DOFs outside [0, {N}): {fixed[(fixed < 0) | (fixed >= N)][:5].tolist()}")
    free = np.setdiff1d(np.arange(N), fixed)
    if int(n_modes) != n_modes or not 1 <= n_modes <= free.size - _EIG_MARGIN:
        raise ModeCountError(f"n_modes={n_modes!r} outside [1, {free.size - _EIG_MARGIN}] for "
                             f"{free.size} free DOFs")
    Mf, Kf = sp.csr_matrix(M)[free][:, free], sp.csr_matrix(K)[free][:, free]
    lam, V = _eigenpairs(Mf, Kf, int(n_modes))
    order = np.argsort(lam)
    Phi = np.zeros((N, int(n_modes)))
    Phi[free] = V[:, order]
    return np.sqrt(np.maximum(lam[order], 0.0)), Phi


def clamped_modes(mesh, material, clamped_nodes, n_modes):
    """Fixed-interface modes of a 2D mesh with the nodes ``clamped_nodes`` held in x and y (a clamped edge).

    Φ vanishes at the clamp, so a body frame held at the clamp plus these modes is the clamped structure
    (in the span of the modes). Not cached; ``basis`` is 'fixed-interface'.
    """
    mesh = _as_trimesh(mesh)
    nodes = np.unique(np.asarray(clamped_nodes, dtype=np.int64).ravel())
    if not nodes.size:
        raise FEModelError("clamped node set is empty")
    bad = nodes[(nodes < 0) | (nodes >= mesh.n_nodes)]
    if bad.size:
        raise FEModelError(f"clamped node {int(bad[0])} is not in the mesh (nodes 0..{mesh.n_nodes - 1})")
    M, K = assemble(mesh, material)
    omega, Phi = fixed_interface_modes(M, K, (2 * nodes[:, None] + np.arange(2)).ravel(), n_modes)
    idx = np.argmax(np.abs(Phi), axis=0)          # deterministic sign, as the free-free modes
    Phi = np.ascontiguousarray(Phi * np.sign(Phi[idx, np.arange(Phi.shape[1])]))
    return ModalModel(mesh.nodes, mesh.triangles, material, M, K, Phi, omega, basis="fixed-interface")


# --------------------------------------------------------------------------- checks

def _check_matrix(name, A, size):
    if A is None:
        raise FEModelError(f"{name} matrix is missing")
    if A.shape != (size, size):
        raise FEModelError(f"{name} matrix has shape {A.shape}, but the mesh needs ({size}, {size})")
    data = A.data if sp.issparse(A) else np.asarray(A)
    bad = ~np.isfinite(data)
    if np.any(bad):
        raise FEModelError(f"{name} matrix has {int(bad.sum())} non-finite entries (e.g. {data[bad][0]!r})")
    scale = float(np.abs(data).max()) if data.size else 0.0
    if scale == 0.0:
        raise FEModelError(f"{name} matrix is zero")
    D = sp.csr_matrix(A - A.T) if sp.issparse(A) else sp.csr_matrix(np.asarray(A) - np.asarray(A).T)
    asym = float(np.abs(D.data).max()) if D.nnz else 0.0
    if asym > _SYMMETRY_RTOL * scale:
        coo = D.tocoo()
        k = int(np.argmax(np.abs(coo.data)))
        i, j = int(coo.row[k]), int(coo.col[k])
        raise FEModelError(f"{name} matrix is not symmetric: entry ({i}, {j}) = {float(A[i, j])!r} but "
                           f"({j}, {i}) = {float(A[j, i])!r} (|A − Aᵀ| = {asym:.3g}, max |A| = {scale:.3g})")


def check_modal_model(model):
    """Raise FEModelError / ModeCountError unless ``model`` is consistent (see :class:`ModalModel`)."""
    nodes = np.asarray(model.nodes)
    if nodes.ndim != 2 or nodes.shape[1] not in (2, 3) or nodes.shape[0] < 3:
        raise FEModelError(f"nodes must have shape (n, 2|3), got {nodes.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(nodes), axis=1))
    if bad.size:
        raise FEModelError(f"node {bad[0]} has non-finite coordinates {nodes[bad[0]].tolist()}")
    dim, n = nodes.shape[1], nodes.shape[0]
    N = dim * n
    for name, A in (("mass", model.mass), ("stiffness", model.stiffness)):
        _check_matrix(name, A, N)
    Phi, omega = np.asarray(model.Phi), np.asarray(model.omega)
    if Phi.ndim != 2 or Phi.shape[0] != N or Phi.shape[1] < 1:
        raise FEModelError(f"Phi has shape {Phi.shape}, but the mesh needs ({N}, m >= 1)")
    if omega.shape != (Phi.shape[1],):
        raise FEModelError(f"omega has shape {omega.shape}, Phi has {Phi.shape[1]} modes")
    if not np.all(np.isfinite(Phi)):
        raise FEModelError(f"Phi has {int((~np.isfinite(Phi)).sum())} non-finite entries")
    if not np.all(np.isfinite(omega)) or np.any(omega < 0):
        raise FEModelError(f"omega must be finite and >= 0, got {omega.tolist()}")
    Gm = Phi.T @ (model.mass @ Phi)
    dev = np.abs(Gm - np.eye(Gm.shape[0]))
    if dev.max() > _MASS_NORMAL_TOL:
        i, j = np.unravel_index(np.argmax(dev), dev.shape)
        raise FEModelError(f"modes are not mass-normalised: (ΦᵀMΦ)[{i}, {j}] = {float(Gm[i, j]):.10g} "
                           f"(expected {float(i == j)})")
    Gk = Phi.T @ (model.stiffness @ Phi)
    scale = max(float(np.max(omega ** 2)), float(np.abs(Gk).max()), 1e-300)
    off = np.abs(Gk - np.diag(np.diag(Gk))) / scale
    if off.max() > _MODAL_K_RTOL:     # the FNCF body's modal K is diagonal
        i, j = np.unravel_index(np.argmax(off), off.shape)
        raise FEModelError(f"modal stiffness ΦᵀKΦ is not diagonal: entry [{i}, {j}] = {float(Gk[i, j])!r} "
                           f"(max diagonal {scale:.6g}); re-diagonalise the basis (Ritz step)")
    dev = np.abs(np.diag(Gk) - omega ** 2) / scale
    if dev.max() > _OMEGA_RTOL:
        k = int(np.argmax(dev))
        raise FEModelError(f"omega[{k}] = {float(omega[k])!r} rad/s does not match the mode: "
                           f"sqrt((ΦᵀKΦ)[{k}, {k}]) = {float(np.sqrt(max(Gk[k, k], 0.0)))!r}")
    R = np.asarray(model.rigid)
    n_rigid = 3 if dim == 2 else 6
    if R.shape != (N, n_rigid):
        raise FEModelError(f"rigid has shape {R.shape}, expected ({N}, {n_rigid})")
    # a mode basis that contains rigid motion would duplicate the frame coordinates
    V = np.hstack([R, Phi])
    g = np.linalg.eigvalsh(0.5 * (V.T @ (model.mass @ V) + (V.T @ (model.mass @ V)).T))
    if g.min() < _INDEPENDENCE_TOL * g.max():
        raise FEModelError(f"the mode basis contains rigid-body motion (smallest eigenvalue of the "
                           f"mass Gram matrix of [rigid, Φ] is {g.min():.3g}); remove the "
                           f"{n_rigid} rigid-body modes")


# --------------------------------------------------------------------------- Exudyn FEMinterface

_EXUDYN_ELEMENT_NAMES = ("Tri3", "Tet4", "Tet10", "Hex8", "Hex20")


def from_fem_interface(fem, n_modes=None):
    """See :meth:`ModalModel.FromFEMinterface`."""
    nodes_dict = getattr(fem, "nodes", None)
    if not isinstance(nodes_dict, dict) or len(nodes_dict) != 1 or \
            next(iter(nodes_dict)) not in ("Position", "Position2D"):
        kinds = sorted(nodes_dict) if isinstance(nodes_dict, dict) else type(nodes_dict).__name__
        raise FEModelError(f"FEMinterface must hold exactly one 'Position' (or 'Position2D') node "
                           f"list, got {kinds}; import a mesh first")
    nodes = np.array(next(iter(nodes_dict.values())), dtype=float)
    if nodes.ndim != 2 or nodes.shape[1] not in (2, 3):
        raise FEModelError(f"FEMinterface nodes have shape {nodes.shape}, expected (n, 2|3)")
    dim, n = nodes.shape[1], nodes.shape[0]
    N = dim * n
    M, K = fem.massMatrix, fem.stiffnessMatrix
    for name, A, how in (("mass", M, "ReadMassMatrixFromAbaqus"),
                         ("stiffness", K, "ReadStiffnessMatrixFromAbaqus")):
        if A is None:
            raise FEModelError(f"FEMinterface has no {name} matrix; call {how} (or the ANSYS / "
                               f"NGsolve equivalent) first")
        if not sp.issparse(A):
            raise FEModelError(f"FEMinterface {name} matrix must be a scipy sparse matrix, got "
                               f"{type(A).__name__} (exudyn.FEM.useOldCSRformat must stay False)")
    M = sp.csr_matrix(M, dtype=float)
    K = sp.csr_matrix(K, dtype=float)
    _check_matrix("mass", M, N)
    _check_matrix("stiffness", K, N)
    M.sort_indices()
    K.sort_indices()

    basis = getattr(fem, "modeBasis", None) or {}
    if "matrix" not in basis:
        raise FEModelError("FEMinterface has no mode basis; call ComputeEigenmodes or "
                           "ComputeHurtyCraigBamptonModes first")
    Psi = np.asarray(basis["matrix"], dtype=float)
    if Psi.ndim != 2 or Psi.shape[0] != N or Psi.shape[1] < 1:
        raise FEModelError(f"FEMinterface mode basis has shape {Psi.shape}, but the mesh needs "
                           f"({N}, m >= 1)")
    if not np.all(np.isfinite(Psi)):
        raise FEModelError(f"FEMinterface mode basis has {int((~np.isfinite(Psi)).sum())} "
                           f"non-finite entries")
    available = Psi.shape[1]
    if n_modes is None:
        n_modes = available
    if int(n_modes) != n_modes or not 1 <= n_modes <= available:
        raise ModeCountError(f"n_modes={n_modes!r} outside [1, {available}]: the FEMinterface mode "
                             f"basis has {available} modes")
    n_modes = int(n_modes)
    kind = basis.get("type", "NormalModes")
    if kind == "HCBmodes":
        Mr = Psi.T @ (M @ Psi)
        Kr = Psi.T @ (K @ Psi)
        Mr, Kr = 0.5 * (Mr + Mr.T), 0.5 * (Kr + Kr.T)
        g = np.linalg.eigvalsh(Mr)
        if g.min() <= _INDEPENDENCE_TOL * g.max():
            raise FEModelError(f"Craig–Bampton basis is linearly dependent (smallest eigenvalue of "
                               f"ΨᵀMΨ is {g.min():.3g} of {g.max():.3g})")
        import scipy.linalg as la
        lam, Y = la.eigh(Kr, Mr)
        Phi = Psi @ Y[:, :n_modes]
        lam = lam[:n_modes]
        source = "craig-bampton"
    elif kind in ("NormalModes", "NormalNodes"):    # 'NormalNodes': Exudyn's dense-solver spelling
        Phi = Psi[:, :n_modes].copy()
        lam = np.einsum("ik,ik->k", Phi, K @ Phi)
        source = "free-free"
    else:
        raise FEModelError(f"unknown FEMinterface modeBasis type {kind!r}; expected 'NormalModes' "
                           f"or 'HCBmodes'")
    if np.any(lam < -1e-8 * max(abs(lam).max(), 1e-300)):
        raise FEModelError(f"modal stiffness has negative entries {lam[lam < 0].tolist()}")
    order = np.argsort(lam, kind="stable")
    Phi, omega = np.ascontiguousarray(Phi[:, order]), np.sqrt(np.maximum(lam[order], 0.0))

    elements = {}
    for block in getattr(fem, "elements", []) or []:
        for key, value in block.items():
            if key in _EXUDYN_ELEMENT_NAMES and len(value):
                arr = np.asarray(value, dtype=np.int64)
                elements[key] = np.vstack([elements[key], arr]) if key in elements else arr
    try:
        trigs = np.asarray(fem.GetSurfaceTriangles(), dtype=np.int64).reshape(-1, 3)
    except Exception:           # no surface: drawing only
        trigs = np.zeros((0, 3), dtype=np.int64)
    if dim == 2 and "Tri3" in elements:
        trigs = elements["Tri3"]
    return ModalModel(nodes, trigs, None, M, K, Phi, omega, None, elements=elements or None,
                      basis=source)
