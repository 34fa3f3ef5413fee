"""Modal basis selection (SPEC §4): which modes are active at the next step.

A basis looks at the converged state of a step and returns the active set for the next one.
:class:`FixedBasis` keeps every mode. :class:`VariableBasis` drops modes whose energy falls below
``max(threshold_abs, threshold_rel · E_flex)`` (a mode with no energy and no load is never kept, so a system at
rest, E_flex = 0, keeps no mode beyond the first step) and brings them back by one of two rules:

``seed``
    the seed's rule, exactly: when the total flexible energy rises, every mode is active for one
    step, then selection starts again; a restarted mode starts from zero.
``predictive``
    a mode is (re)activated as soon as the quasi-static energy ½ f_k²/ω_k² of its modal load
    f_k = φ_kᵀ f̄ − (inertia of the frame's acceleration) exceeds the threshold, starting at its
    quasi-static value δ_k = f_k/ω_k²; it is not dropped while that load keeps it above the
    threshold, nor before it has been active for ``dwell_periods`` of its own period.
"""
import numpy as np

from fncf_exu.errors import SettingsError

ENERGY_MEASURES = ("modal", "seed")
DEFAULT_THRESHOLD_REL = 1e-3       # chosen by tools/bench_variable_basis.py (README)
DEFAULT_HYSTERESIS = 10.0
DEFAULT_DWELL_PERIODS = 1.0
REACTIVATION_RULES = ("seed", "predictive")


class FixedBasis:
    """All modes active at every step."""
    name = "fixed"
    measure = None

    def __init__(self, n_modes):
        self.n_modes = n_modes
        self.reactivations = 0
        self.events = []

    @property
    def discarded_energy(self):
        return 0.0

    def initial_active(self):
        return np.arange(self.n_modes)

    def select(self, state, problem, result, step):
        """Active modes for the next step: the same array object when nothing changes."""
        return problem.active_modes

    def restart_values(self, modes):
        return np.zeros(len(modes)), np.zeros(len(modes))

    def summary(self):
        return {"reactivations": 0, "deactivations": 0, "discarded_energy": 0.0, "discard_bound": 0.0}


def _check_threshold(name, value, relative):
    if value is None:
        return 0.0
    value = float(value)
    if not np.isfinite(value) or value < 0 or (relative and value >= 1):
        limits = "in [0, 1)" if relative else "finite and >= 0"
        raise SettingsError(f"{name} must be {limits}, got {value!r}")
    return value


class VariableBasis:
    """Energy-based variable basis.

    >>> VariableBasis(50, threshold_rel=1e-4).name
    'variable'
    >>> VariableBasis(50, threshold_rel=1.5)
    Traceback (most recent call last):
    ...
    fncf_exu.errors.SettingsError: threshold_rel must be in [0, 1), got 1.5
    """
    name = "variable"

    def __init__(self, n_modes, threshold_abs=None, threshold_rel=None, energy="modal",
                 reactivation="predictive", dwell_periods=DEFAULT_DWELL_PERIODS, hysteresis=DEFAULT_HYSTERESIS,
                 dwell_time=0.0):
        self.n_modes = n_modes
        self.threshold_abs = _check_threshold("threshold_abs", threshold_abs, relative=False)
        self.threshold_rel = _check_threshold("threshold_rel", threshold_rel, relative=True)
        if self.threshold_abs == 0 and self.threshold_rel == 0:
            raise SettingsError("a variable basis needs threshold_abs > 0 or threshold_rel > 0")
        if energy not in ENERGY_MEASURES:
            raise SettingsError(f"unknown energy measure {energy!r}; choose one of {', '.join(ENERGY_MEASURES)}")
        if reactivation not in REACTIVATION_RULES:
            raise SettingsError(f"unknown reactivation rule {reactivation!r}; "
                                f"choose one of {', '.join(REACTIVATION_RULES)}")
        if not (np.isfinite(dwell_periods) and dwell_periods >= 0):
            raise SettingsError(f"dwell_periods must be finite and >= 0, got {dwell_periods!r}")
        if not (np.isfinite(hysteresis) and hysteresis >= 1):
            raise SettingsError(f"hysteresis must be finite and >= 1, got {hysteresis!r}")
        self.measure, self.reactivation, self.dwell_periods = energy, reactivation, float(dwell_periods)
        self.hysteresis = float(hysteresis)
        if not (np.isfinite(dwell_time) and dwell_time >= 0):
            raise SettingsError(f"dwell_time must be finite and >= 0, got {dwell_time!r}")
        self.dwell_time = float(dwell_time)
        self.reactivations = 0
        self.events = []                     # (t, mode, discarded modal energy, measured energy, threshold)
        self._dwell_until = np.zeros(n_modes)
        self.step_size = None                  # set by SolveDynamic
        self._restart = {}

    @property
    def discarded_energy(self):
        return float(sum(e[2] for e in self.events))

    def initial_active(self):
        return np.arange(self.n_modes)

    def summary(self):
        return {"reactivations": self.reactivations, "deactivations": len(self.events),
                "discarded_energy": self.discarded_energy,
                "discard_bound": float(sum(e[4] for e in self.events))}

    def select(self, state, problem, result, step):
        lay, body = problem.lay, problem.body
        active = problem.active_modes
        delta, delta_dot = state.q[lay.delta], state.v[lay.delta]
        modal = 0.5 * delta_dot ** 2 + 0.5 * (body.omega[active] * delta) ** 2
        energy = modal if self.measure == "modal" else problem.coordinate_energy(state.q, state.v)
        if result.selection_energy is None:
            result.selection_energy = np.zeros_like(result.delta)
        result.selection_energy[step, active] = energy
        total = float(modal.sum())
        threshold = max(self.threshold_abs, self.threshold_rel * total)
        t = state.t

        if self.reactivation == "seed":
            previous = result.modal_energy_total(step - 1) if step > 0 else np.inf
            if total > previous:
                if active.size < self.n_modes:
                    self.reactivations += 1
                    return np.arange(self.n_modes)
                return active
            # blind to loads: a mode without energy stays while nothing moves (dropping it there would leave an
            # empty set whose total energy never rises again: the one-way drum before its first contact)
            keep = energy >= threshold
            self._drop(t, active[~keep], modal[~keep], energy[~keep], threshold)
            return active if keep.all() else active[keep]

        # predictive: the coming step's load counts too, so an impulse wakes its modes before it acts;
        # the restart value is the quasi-static response to the load felt so far
        f = problem.modal_load(t, state)          # (m,) all modes
        f_next = problem.modal_load(t + self.step_size, state) if step + 1 < result.t.size else f
        predicted = 0.5 * np.maximum(f ** 2, f_next ** 2) / body.omega2
        drop = threshold / self.hysteresis
        p = predicted[active]
        keep = ((energy >= drop) & (energy > 0)) | ((p >= drop) & (p > 0)) | (t < self._dwell_until[active])
        is_active = np.zeros(self.n_modes, dtype=bool)
        is_active[active] = True
        wake = np.flatnonzero((predicted > threshold) & ~is_active)
        if wake.size == 0 and keep.all():
            return active
        self._drop(t, active[~keep], modal[~keep], energy[~keep], drop)
        if wake.size:
            self.reactivations += 1
            self._dwell_until[wake] = t + np.maximum(self.dwell_periods * 2 * np.pi / body.omega[wake], self.dwell_time)
            omega2 = body.omega2[wake]
            f_dot = problem.modal_load_rate(t, result.t[step - 1] if step > 0 else None)
            self._restart = dict(zip(wake.tolist(), zip(f[wake] / omega2, f_dot[wake] / omega2)))
            is_active[wake] = True
        is_active[active[~keep]] = False
        return np.flatnonzero(is_active)

    def select_initial(self, state, problem):
        """The active set for the first step, judged on the initial state like any converged step (a static start
        has a deflection and a load to judge; the modes it does not need never enter the first iteration
        matrix). A start at rest (with threshold_rel only) keeps, under the seed rule, every mode for the first step,
        as before (it is blind to loads), and under the predictive rule the modes its loads reach (p > 0): the rule
        drops the others after the first step anyway (nothing moves them), so they only cost the first matrices."""
        lay, body = problem.lay, problem.body
        active = problem.active_modes
        delta, delta_dot = state.q[lay.delta], state.v[lay.delta]
        modal = 0.5 * delta_dot ** 2 + 0.5 * (body.omega[active] * delta) ** 2
        total = float(modal.sum())
        at_rest = not total > 0.0 and self.threshold_abs == 0.0
        if at_rest and self.reactivation == "seed":
            return active            # at rest: every mode for the first step, as before
        energy = modal if self.measure == "modal" else problem.coordinate_energy(state.q, state.v)
        threshold = max(self.threshold_abs, self.threshold_rel * total)
        if self.reactivation == "seed":
            keep = energy >= threshold
        else:
            f = problem.modal_load(state.t, state)
            f_next = problem.modal_load(state.t + self.step_size, state)
            predicted = 0.5 * np.maximum(f ** 2, f_next ** 2) / body.omega2
            threshold = threshold / self.hysteresis
            p = predicted[active]
            keep = ((energy >= threshold) & (energy > 0)) | ((p >= threshold) & (p > 0))
            if at_rest:
                keep = p > 0.0
        self._drop(state.t, active[~keep], modal[~keep], energy[~keep], threshold)
        return active if keep.all() else active[keep]

    def _drop(self, t, modes, modal, energy, threshold):
        for k, e_modal, e in zip(modes, modal, energy):
            self.events.append((t, int(k), float(e_modal), float(e), float(threshold)))

    @property
    def dwell_until(self):
        return self._dwell_until

    def state(self):
        """The basis' memory, for checkpoints (JSON-able)."""
        return {"reactivations": self.reactivations, "events": self.events, "dwell_until": self._dwell_until.tolist()}

    def restore(self, state):
        self.reactivations = int(state["reactivations"])
        self.events = [tuple(e) for e in state["events"]]
        self._dwell_until[:] = state["dwell_until"]

    def restart_values(self, modes):
        """(δ, δ̇) for newly activated modes: quasi-static for the predictive rule, zero for the seed's."""
        values = [self._restart.get(int(k), (0.0, 0.0)) for k in modes]
        self._restart = {}
        return np.array([v[0] for v in values]), np.array([v[1] for v in values])
