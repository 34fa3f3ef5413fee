"""The rotor disc (Exudyn's FFRF test, SPEC §14): free spin ω_z(t_end) and test_result, FNCF against Exudyn's
FFRF, for ρ∞ ∈ {0.5, 0.9, 1.0}, against the h → 0 limit; and the wall time of both at h = 1e-4.

    python tools/rotor_disc_table.py [--dt 1e-4] [--repeats 5] [--out DIR | --update-committed]

The h → 0 limit of each quantity is the Richardson extrapolation (second order) of Exudyn's FFRF at ρ∞ = 1
from h = 5e-5 and 2.5e-5; its own error estimate (|limit − value at 2.5e-5|) is printed beside it, and
the FNCF's own extrapolation at ρ∞ = 1 is given as a check. Writes ``rotor_disc.md`` (out/rotor_disc_table/
by default; ``--update-committed``: benchmarks/).
"""
import argparse
import statistics
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fncf_exu.app.tooling import add_output_options, output_dir, run_tool  # noqa: E402

NAME = "rotor_disc_table"
RHOS = (0.5, 0.9, 1.0)
FINE = (5e-5, 2.5e-5)


def richardson(coarse, fine):
    """Second-order extrapolation from steps h (coarse) and h/2 (fine)."""
    return (4.0 * fine - coarse) / 3.0


def measure(dt=1e-4, repeats=5, rhos=RHOS):
    from fncf_exu.app.rotor_disc_run import run_rotor_disc
    from fncf_exu.bridges import exudyn_rotor_disc as rd
    fem = rd.rotor_disc_fem()[0]

    def run(solver, h, rho):
        return run_rotor_disc(solver, h, rho, None, rerun=False, fem=fem)[1]

    rows = {(s, rho): run(s, dt, rho) for rho in rhos for s in ("fncf", "exudyn-ffrf")}
    fine = {(s, h): run(s, h, 1.0) for s in ("fncf", "exudyn-ffrf") for h in FINE}
    limit = {}
    for key in ("omega_z_end", "test_result"):
        for s in ("fncf", "exudyn-ffrf"):
            coarse, finer = fine[s, FINE[0]][key], fine[s, FINE[1]][key]
            limit[s, key] = (richardson(coarse, finer), abs(richardson(coarse, finer) - finer))
    walls = {"fncf": [], "exudyn-ffrf": []}
    for _ in range(repeats):              # alternating, one process: ratios within one run
        for s in walls:
            walls[s].append(run(s, dt, rd.SPECTRAL_RADIUS)["wall_time_s"])
    return {"dt": dt, "rows": rows, "limit": limit, "walls": walls, "rhos": rhos}


def table(m):
    ref_w, err_w = m["limit"]["exudyn-ffrf", "omega_z_end"]
    ref_t, err_t = m["limit"]["exudyn-ffrf", "test_result"]
    own_w = m["limit"]["fncf", "omega_z_end"][0]
    own_t = m["limit"]["fncf", "test_result"][0]
    lines = [
        f"Rotor disc (Exudyn's objectFFRFreducedOrderTest, SPEC §14), h = {m['dt']:g} s, t_end = 0.01 s, "
        f"initial spin 314.159265 rad/s.",
        "",
        f"h → 0 limit (Richardson of exudyn-ffrf at ρ∞ = 1 from h = {FINE[0]:g}, {FINE[1]:g}): "
        f"ω_z = {ref_w:.7f} rad/s (own error estimate {err_w:.1e}), test_result = {ref_t:.12g} "
        f"(estimate {err_t:.1e}); the FNCF's own limit: ω_z = {own_w:.7f}, test_result = {own_t:.12g} "
        f"({abs(own_w - ref_w) / ref_w:.1e} and {abs(own_t - ref_t) / ref_t:.1e} relative from Exudyn's).",
        "",
        "| ρ∞ | ω_z(t_end) fncf [rad/s] | ω_z(t_end) exudyn-ffrf [rad/s] | fncf − limit (rel) | "
        "exudyn-ffrf − limit (rel) | test_result fncf | test_result exudyn-ffrf | fncf vs ffrf (rel) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for rho in m["rhos"]:
        f, x = m["rows"]["fncf", rho], m["rows"]["exudyn-ffrf", rho]
        lines.append(f"| {rho:g} | {f['omega_z_end']:.6f} | {x['omega_z_end']:.6f} | "
                     f"{(f['omega_z_end'] - ref_w) / ref_w:+.2e} | {(x['omega_z_end'] - ref_w) / ref_w:+.2e} | "
                     f"{f['test_result']:.12g} | {x['test_result']:.12g} | "
                     f"{abs(f['test_result'] - x['test_result']) / x['test_result']:.2e} |")
    wf, wx = m["walls"]["fncf"], m["walls"]["exudyn-ffrf"]
    ratios = [a / b for a, b in zip(wf, wx)]
    lines += [
        "",
        f"Wall time of the time stepping at h = {m['dt']:g} s, ρ∞ = 0.5 ({len(wf)} alternating repeats in one "
        f"process): fncf median {statistics.median(wf) * 1e3:.1f} ms, exudyn-ffrf median "
        f"{statistics.median(wx) * 1e3:.1f} ms, ratio fncf/ffrf median {statistics.median(ratios):.2f} "
        f"(all: {', '.join(f'{r:.2f}' for r in ratios)}).",
        "",
        "The FNCF frame's natural coordinates (vec A) take generalized-α's numerical damping, Exudyn's Euler "
        "parameters do not (SPEC §14): at ρ∞ < 1 the FNCF spin decays more; at ρ∞ = 1 both are at the limit.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=1e-4, help="time step of the table [s]")
    p.add_argument("--repeats", type=int, default=5, help="alternating repeats of the wall-time figure")
    add_output_options(p, NAME)
    args = p.parse_args(argv)
    out = output_dir(args, NAME, quick=args.dt != 1e-4)
    text = table(measure(args.dt, args.repeats))
    (out / "rotor_disc.md").write_text(text)
    print(text)
    print(f"written {out / 'rotor_disc.md'}")


if __name__ == "__main__":
    sys.exit(run_tool(main, "rotor_disc_table.py"))
