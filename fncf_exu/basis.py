"""Modal basis selection. The fixed basis keeps every mode active."""
import numpy as np


class FixedBasis:
    """All modes active at every step."""
    name = "fixed"
    measure = "modal"

    def __init__(self, n_modes):
        self.n_modes = n_modes
        self.active = np.arange(n_modes)
        self.reactivations = 0
        self.discarded_energy = 0.0

    def initial_active(self):
        return self.active

    def select(self, state, problem, result, step):
        """Active modes for the next step (the same array object when nothing changes)."""
        return problem.active_modes
