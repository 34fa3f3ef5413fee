"""Typed errors. Each names the offending value so a user can act on it."""


class FncfError(Exception):
    """Base class of every error this package raises on purpose."""


class MeshError(FncfError, ValueError):
    """A mesh is unusable (inverted, degenerate, duplicate/unused nodes, disconnected)."""


class MaterialError(FncfError, ValueError):
    """A material parameter is outside its physical range."""


class FEModelError(FncfError, ValueError):
    """FE matrices or modes are unusable: wrong size for the mesh, not finite, not symmetric, modes not
    mass-normalised or not eigenmodes, a mode basis that contains rigid-body motion."""


class ModeCountError(FncfError, ValueError):
    """More (or fewer) modes were requested than the mesh supports."""


class SettingsError(FncfError, ValueError):
    """A simulation setting (time step, end time, tolerance, threshold, form, ...) is invalid."""


class LoadError(FncfError, ValueError):
    """A load is not finite or refers to nodes that do not exist."""


class SolverDivergenceError(FncfError, RuntimeError):
    """The Newton iteration failed. Carries where and how, and the results so far."""

    def __init__(self, message, *, step=None, time=None, residual_norms=None, active_modes=None):
        super().__init__(message)
        self.step = step
        self.time = time
        self.residual_norms = residual_norms
        self.active_modes = active_modes
