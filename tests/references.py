"""Independent references for the multibody acceptance tests (SPEC §11). Not shipped code.

Everything here is written from textbook mechanics, using numpy/scipy only, and never imports
fncf_exu, so a test comparing fncf_exu or Exudyn with it compares two separate derivations.
"""
import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq


# --------------------------------------------------------------------------- rigid double pendulum

class DoublePendulum:
    """Planar double pendulum of two uniform bars in minimal coordinates.

    Chosen over point masses on massless rods because it exercises a rigid body's rotary inertia.
    Bar 1 hinged to ground at the origin, bar 2 hinged to the end of bar 1. θ1, θ2 are absolute
    angles from +x (θ = 0: horizontal, pointing +x), gravity g along −y. Bar i: mass mᵢ, length lᵢ,
    centre of mass at cᵢ = lᵢ/2 and inertia Jᵢ = mᵢ lᵢ²/12 about it, unless given (cᵢ = lᵢ, Jᵢ = 0
    gives point masses on massless rods).
    """

    def __init__(self, m1, l1, m2, l2, g=9.81, c1=None, c2=None, J1=None, J2=None):
        self.m1, self.l1, self.m2, self.l2, self.g = m1, l1, m2, l2, g
        self.c1 = 0.5 * l1 if c1 is None else c1
        self.c2 = 0.5 * l2 if c2 is None else c2
        self.J1 = m1 * l1 ** 2 / 12.0 if J1 is None else J1
        self.J2 = m2 * l2 ** 2 / 12.0 if J2 is None else J2

    def rhs(self, t, y):
        th1, th2, w1, w2 = y
        m1, m2, l1, c1, c2, g = self.m1, self.m2, self.l1, self.c1, self.c2, self.g
        d = th1 - th2
        a = m2 * l1 * c2
        M = np.array([[m1 * c1 ** 2 + self.J1 + m2 * l1 ** 2, a * np.cos(d)],
                      [a * np.cos(d), m2 * c2 ** 2 + self.J2]])
        f = -np.array([a * np.sin(d) * w2 ** 2 + g * (m1 * c1 + m2 * l1) * np.cos(th1),
                       -a * np.sin(d) * w1 ** 2 + g * m2 * c2 * np.cos(th2)])
        return np.concatenate([[w1, w2], np.linalg.solve(M, f)])

    def solve(self, t_eval, theta0=(0.0, 0.0), omega0=(0.0, 0.0), rtol=1e-12, atol=1e-14):
        """States (N, 4) [θ1, θ2, θ̇1, θ̇2] at ``t_eval`` (DOP853, dense output)."""
        t_eval = np.asarray(t_eval, dtype=float)
        sol = solve_ivp(self.rhs, (0.0, float(t_eval[-1])), [*theta0, *omega0], method="DOP853",
                        rtol=rtol, atol=atol, t_eval=t_eval, dense_output=False)
        if not sol.success:
            raise RuntimeError(sol.message)
        return sol.y.T

    def points(self, states):
        """Global positions (N, 2) of the middle joint, the free end, and both centres of mass."""
        th1, th2 = states[:, 0], states[:, 1]
        e1 = np.column_stack([np.cos(th1), np.sin(th1)])
        e2 = np.column_stack([np.cos(th2), np.sin(th2)])
        joint = self.l1 * e1
        return {"joint": joint, "tip": joint + self.l2 * e2, "com1": self.c1 * e1,
                "com2": joint + self.c2 * e2}

    def energy(self, states):
        th1, th2, w1, w2 = states.T
        m1, m2, l1, c1, c2, g = self.m1, self.m2, self.l1, self.c1, self.c2, self.g
        T = (0.5 * (m1 * c1 ** 2 + self.J1 + m2 * l1 ** 2) * w1 ** 2
             + 0.5 * (m2 * c2 ** 2 + self.J2) * w2 ** 2 + m2 * l1 * c2 * np.cos(th1 - th2) * w1 * w2)
        V = g * ((m1 * c1 + m2 * l1) * np.sin(th1) + m2 * c2 * np.sin(th2))
        return T + V


def compound_pendulum_period(m, c, J_com, amplitude, g=9.81):
    """Exact period of a rigid compound pendulum (pivot-to-COM c, inertia J_com about the COM)
    swinging with ``amplitude`` (rad, from the hanging position): 4 sqrt(I/(m g c)) K(sin(a/2)²)."""
    from scipy.special import ellipk
    I = J_com + m * c ** 2
    return 4.0 * np.sqrt(I / (m * g * c)) * ellipk(np.sin(0.5 * amplitude) ** 2)


# --------------------------------------------------------------------------- slider-crank

def slider_crank_position(theta, r, l):
    """Rigid slider-crank, slider on the x axis through the crank pivot: x = r cos θ + sqrt(l² − r² sin² θ)."""
    theta = np.asarray(theta, dtype=float)
    return r * np.cos(theta) + np.sqrt(l ** 2 - (r * np.sin(theta)) ** 2)


def slider_crank_rod_angle(theta, r, l):
    """Angle of the rod (from +x) of the rigid slider-crank: sin φ = −r sin θ / l."""
    return np.arcsin(-r * np.sin(np.asarray(theta, dtype=float)) / l)


# --------------------------------------------------------------------------- beams

def _roots(f, n, step, start):
    """First n sign changes of f on a grid of ``step`` from ``start``, refined by brentq."""
    out, x = [], start
    fx = f(x)
    while len(out) < n:
        y = x + step
        fy = f(y)
        if np.sign(fx) != np.sign(fy):
            out.append(brentq(f, x, y, xtol=1e-14, rtol=1e-15))
        x, fx = y, fy
    return np.array(out)


def euler_bernoulli_beta_l(n, bc):
    """βₙL of a uniform Euler–Bernoulli beam: "free-free" cos·cosh = 1 (flexible roots only) or
    "clamped-free" cos·cosh = −1. Published values: 4.7300, 7.8532, 10.9956 / 1.8751, 4.6941, 7.8548."""
    if bc == "free-free":
        # cos x − 1/cosh x: same roots, well scaled
        return _roots(lambda x: np.cos(x) - 1.0 / np.cosh(x), n, 0.05, 1.0)
    if bc == "clamped-free":
        return _roots(lambda x: np.cos(x) + 1.0 / np.cosh(x), n, 0.05, 0.5)
    raise ValueError(f"bc must be 'free-free' or 'clamped-free', got {bc!r}")


def euler_bernoulli_frequencies_hz(E, I, rho, A, L, n, bc):
    """fₙ = (βₙL)² / (2π L²) · sqrt(EI / (ρA))."""
    bl = euler_bernoulli_beta_l(n, bc)
    return bl ** 2 / (2.0 * np.pi * L ** 2) * np.sqrt(E * I / (rho * A))


def cowper_shear_coefficient(nu):
    """Cowper's κ for a rectangular section: 10(1 + ν) / (12 + 11ν)."""
    return 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)


def timoshenko_frequencies_hz(E, nu, rho, b, h, L, n, bc, kappa=None):
    """Bending frequencies of a uniform Timoshenko beam (shear and rotary inertia), b × h section.

    Transfer matrix of y' = A(ω) y, y = [w, ψ, M, Q] (M = EI ψ', Q = κGA (w' − ψ)):
    w' = ψ + Q/(κGA), ψ' = M/(EI), M' = −Q − ρIω²ψ, Q' = −ρAω² w. Roots of the 2×2 determinant of
    the end conditions. For thick plates (L/h ≲ 30) this, not Euler–Bernoulli, is the limit a fine
    plane-stress mesh converges to; the shear correction grows like (βₙ h)².
    """
    G = E / (2.0 * (1.0 + nu))
    kappa = cowper_shear_coefficient(nu) if kappa is None else kappa
    A, I = b * h, b * h ** 3 / 12.0
    EI, kGA = E * I, kappa * G * A

    def T(omega):
        Amat = np.array([[0.0, 1.0, 0.0, 1.0 / kGA],
                         [0.0, 0.0, 1.0 / EI, 0.0],
                         [0.0, -rho * I * omega ** 2, 0.0, -1.0],
                         [-rho * A * omega ** 2, 0.0, 0.0, 0.0]])
        return expm(Amat * L)

    if bc == "free-free":        # M = Q = 0 at both ends; start from w, ψ free
        def f(omega):
            t = T(omega)
            return np.linalg.det(t[2:4][:, 0:2])
    elif bc == "clamped-free":   # w = ψ = 0 at x = 0; M = Q = 0 at x = L
        def f(omega):
            t = T(omega)
            return np.linalg.det(t[2:4][:, 2:4])
    else:
        raise ValueError(f"bc must be 'free-free' or 'clamped-free', got {bc!r}")
    # a step of 10 % of the first EB frequency separates the roots (f2 / f1 > 2.7 for both ends)
    w_eb = 2.0 * np.pi * euler_bernoulli_frequencies_hz(E, I, rho, A, L, 1, bc)[0]
    scale = np.abs(f(0.5 * w_eb)) or 1.0
    return _roots(lambda w: f(w) / scale, n, 0.1 * w_eb, 0.3 * w_eb) / (2.0 * np.pi)


def cantilever_tip_deflection(F, E, I, L, nu=None, A=None, kappa=None):
    """Static tip deflection of a cantilever under a tip force F: F L³/(3EI) (Euler–Bernoulli).

    With ``nu`` and ``A`` the Timoshenko shear term F L/(κ G A) is added: for thick plates it is
    (3E/(κG)) (h/L)²/12 of the bending term, e.g. 1.3 % at L/h = 25, ν = 0.39.
    """
    w = F * L ** 3 / (3.0 * E * I)
    if nu is not None and A is not None:
        G = E / (2.0 * (1.0 + nu))
        kappa = cowper_shear_coefficient(nu) if kappa is None else kappa
        w += F * L / (kappa * G * A)
    return w


def pinned_free_beam_quasi_static(E, I, q, L, n=2001):
    """Transverse deflection w(x) of a free-free beam under a self-equilibrated transverse load
    (line load q(x) balanced by a point force at x = 0, no net moment about x = 0), with the rigid
    part removed in the mass-orthogonal sense of a uniform beam (mean-axis frame: ∫ w dx = 0 and
    ∫ x w dx = 0, the frame free-free modes define). Returns (x, w)."""
    x = np.linspace(0.0, L, n)
    qx = q(x)
    # bending moment M(x) = ∫_x^L (s − x) q(s) ds, from the free end (no point load there)
    from scipy.integrate import cumulative_trapezoid
    Q = cumulative_trapezoid(qx[::-1], -x[::-1], initial=0.0)[::-1]     # ∫_x^L q
    Mx = cumulative_trapezoid(Q[::-1], -x[::-1], initial=0.0)[::-1]     # ∫_x^L Q
    curvature = Mx / (E * I)
    slope = cumulative_trapezoid(curvature, x, initial=0.0)
    w = cumulative_trapezoid(slope, x, initial=0.0)
    basis = np.column_stack([np.ones_like(x), x])
    coef = np.linalg.lstsq(basis, w, rcond=None)[0]   # uniform grid: L2 projection on {1, x}
    return x, w - basis @ coef
