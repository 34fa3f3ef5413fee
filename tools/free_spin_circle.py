"""Why a free FNCF spin loses more ω than Exudyn's Euler-parameter FFRF body at ρ∞ < 1 (SPEC §10, free spin).

The frame of a spinning body in natural coordinates is a point on the unit circle, ρ = (cos θ, sin θ), turning at
Ω; Euler parameters of a spin about z are also a point on a unit circle, (cos θ/2, sin θ/2), turning at Ω/2. This
script integrates that point (unit mass, c = |ρ|² − 1) with the solver's scheme (index-3 generalized-α, Newton to
round-off, the SPEC §10 velocity/acceleration projection) at Ω and at Ω/2 and prints the relative loss of the rate
over ``--t-end``: the first column reproduces FNCF's free-spin loss, the second Exudyn's, so their ratio is the
loss ratio of the table. ``--corotational``: the same with the Newmark/α relations applied in a frame turning at
the step's initial rate (tools/corotational_spin.py), which keeps the rate to round-off.

    python tools/free_spin_circle.py [--dt 1e-4] [--t-end 1.0] [--corotational]
"""
import argparse

import numpy as np

J2 = np.array([[0.0, -1.0], [1.0, 0.0]])
RPM = 2 * np.pi / 60


def coefficients(rho):
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    g = 0.5 + af - am
    return am, af, g, 0.25 * (g + 0.5) ** 2


def circle_spin(w0, rho, h, t_end, corotational=False):
    """Relative loss 1 − w(t_end)/w0 of the point on the unit circle started at rate w0."""
    am, af, g, b = coefficients(rho)
    ca = (1 - af) / (1 - am)
    x = np.array([1.0, 0.0])
    v, a = w0 * J2 @ x, -w0 ** 2 * x
    acc = a.copy()
    for _ in range(int(round(t_end / h))):
        W = (x[0] * v[1] - x[1] * v[0]) / (x @ x) if corotational else 0.0
        yd = v - W * J2 @ x                          # the frame turning at W, anchored at t_n
        ydd, accy = a - 2 * W * J2 @ yd + W * W * x, acc - 2 * W * J2 @ yd + W * W * x
        accb = (af * ydd - am * accy) / (1 - am)
        qb, vb = x + h * yd + h * h * (0.5 - b) * accy, yd + h * (1 - g) * accy
        c, s = np.cos(W * h), np.sin(W * h)
        R = np.array([[c, -s], [s, c]])

        def unpack(u):
            acc1 = accb + ca * u
            y1, yd1 = qb + h * h * b * acc1, vb + h * g * acc1
            return R @ y1, R @ (yd1 + W * J2 @ y1), R @ (u + 2 * W * J2 @ yd1 - W * W * y1), y1, yd1, acc1

        z0, e0, e1 = unpack(np.zeros(2)), unpack(np.array([1.0, 0.0])), unpack(np.array([0.0, 1.0]))
        Ax = np.column_stack([e0[0] - z0[0], e1[0] - z0[0]])
        Aa = np.column_stack([e0[2] - z0[2], e1[2] - z0[2]])
        u, lam = ydd.copy(), 0.0
        for _ in range(50):                          # a + 2λx = 0, (|x|² − 1)/h² = 0
            xn = unpack(u)[0]
            an = unpack(u)[2]
            r = np.concatenate([an + 2 * lam * xn, [(xn @ xn - 1) / h ** 2]])
            Jm = np.zeros((3, 3))
            Jm[:2, :2], Jm[:2, 2], Jm[2, :2] = Aa + 2 * lam * Ax, 2 * xn, 2 * xn @ Ax / h ** 2
            d = np.linalg.solve(Jm, -r)
            u, lam = u + d[:2], lam + d[2]
            if np.max(np.abs(d)) < 1e-15 * max(1.0, np.max(np.abs(u))):
                break
        xn, vn, an, y1, yd1, acc1 = unpack(u)
        n = xn / np.sqrt(xn @ xn)                    # the projection (unit mass metric)
        vn = vn - (n @ vn) * n
        da = -((xn @ an + vn @ vn) / (xn @ xn)) * xn
        an = an + da
        if corotational:
            acc1 = acc1 + ca * (R.T @ da)
            y1 = R.T @ xn
            yd1 = R.T @ vn - W * J2 @ y1
            acc = R @ (acc1 + 2 * W * J2 @ yd1 - W * W * y1)
        else:
            acc = acc1 + ca * da
        x, v, a = xn, vn, an
    return 1 - (x[0] * v[1] - x[1] * v[0]) / (x @ x) / w0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--corotational", action="store_true")
    args = p.parse_args(argv)
    print("| rpm | ρ∞ | loss at Ω (natural coordinates) | loss at Ω/2 (Euler parameters) | ratio |\n|---|---|---|---|---|")
    for rpm in (100, 1000, 3000):
        for rho in (0.5, 0.9, 1.0):
            w0 = rpm * RPM
            full = circle_spin(w0, rho, args.dt, args.t_end, args.corotational)
            half = circle_spin(w0 / 2, rho, args.dt, args.t_end, args.corotational)
            print(f"| {rpm} | {rho} | {full:.3e} | {half:.3e} | {full / half if half else float('nan'):.2f} |", flush=True)


if __name__ == "__main__":
    main()
