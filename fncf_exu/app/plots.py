"""Figures of the FE model (matplotlib, Agg backend)."""
import numpy as np


def plot_modes(model, path, n_show=6, scale=0.08):
    """First ``n_show`` mode shapes on the deformed mesh, frequency in each title.

    Each mode is scaled so its largest nodal displacement is ``scale`` times the
    body's size. Writes a PNG to ``path`` and returns the path.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    n_show = int(min(n_show, model.n_modes))
    if n_show < 1:
        raise ValueError(f"n_show must be >= 1, got {n_show}")
    nodes, tri = model.nodes, model.triangles
    size = float(np.linalg.norm(np.ptp(nodes, axis=0)))
    modes = model.mode_vectors()
    n_cols = min(3, n_show)
    n_rows = int(np.ceil(n_show / n_cols))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.2 * n_cols, 4.2 * n_rows),
                             squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= n_show:
            ax.set_axis_off()
            continue
        u = modes[k]
        mag = np.linalg.norm(u, axis=1)
        deformed = nodes + (scale * size / max(mag.max(), 1e-300)) * u
        ax.triplot(Triangulation(nodes[:, 0], nodes[:, 1], tri), color="0.85", lw=0.3)
        shaded = Triangulation(deformed[:, 0], deformed[:, 1], tri)
        image = ax.tripcolor(shaded, mag / max(mag.max(), 1e-300), shading="gouraud", cmap="viridis",
                             vmin=0.0, vmax=1.0)
        ax.triplot(shaded, color="k", lw=0.2)
        ax.set_title(f"mode {k + 1}: {model.frequencies_hz[k]:.1f} Hz")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    bar = fig.colorbar(image, cax=fig.add_axes((0.92, 0.15, 0.015, 0.7)))
    bar.set_label("|u| / max |u| of the mode (displacement magnitude)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_deflection(t, deflection, path, title="", labels=("x", "y"), window=None, window_label="one load period",
                    quantity="probe deflection"):
    """Body-frame probe deflection over time, in mm, as a PNG.

    A run longer than 8 ``window`` s is drawn as its envelope (min and max per bin) beside a zoom on its
    last ``window`` seconds; the legend sits below the axes, never on the data.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=float)
    mm = 1e3 * np.column_stack([np.asarray(deflection)[:, :2], np.linalg.norm(deflection, axis=1)])
    names = [f"δ_{label} (body frame)" for label in labels] + ["|δ|"]
    colors = ["C0", "C1", "k"]
    long_run = window is not None and t.size > 1 and t[-1] - t[0] > 8 * window
    if long_run:
        fig, (ax, zoom) = plt.subplots(1, 2, figsize=(10, 4.2), gridspec_kw={"width_ratios": [3, 1]})
    else:
        fig, ax = plt.subplots(figsize=(8, 4.2))
    if long_run:
        bins = np.array_split(np.arange(t.size), min(t.size, 500))
        tb = np.array([t[b].mean() for b in bins])
        for k in range(3):
            lo = np.array([mm[b, k].min() for b in bins])
            hi = np.array([mm[b, k].max() for b in bins])
            ax.fill_between(tb, lo, hi, color=colors[k], alpha=0.35 if k < 2 else 0.2, lw=0,
                            label=f"{names[k]}, envelope")
        last = t >= t[-1] - window
        for k in range(3):
            zoom.plot(t[last], mm[last, k], lw=0.9, color=colors[k], alpha=1 if k < 2 else 0.6)
        zoom.set_title(f"zoom: {window_label} ({window:g} s)", fontsize=8)
        zoom.set_xlabel("t [s]")
        zoom.grid(alpha=0.3)
        ax.axvspan(t[last][0], t[-1], color="0.5", alpha=0.15, lw=0)
    else:
        for k in range(3):
            ax.plot(t, mm[:, k], lw=0.8, color=colors[k], alpha=1 if k < 2 else 0.5, label=names[k])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{quantity} [mm]")
    ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=8, wrap=True)
    handles, texts = ax.get_legend_handles_labels()
    fig.legend(handles, texts, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_figure2(fixed, variable, path, probe_node=430, title=""):
    """Seed Figure 2: probe deflection, fixed vs variable basis, and the active mode count below."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 5.6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for k, (label, color) in enumerate((("x", "C0"), ("y", "C1"))):
        top.plot(fixed["t"], 1e3 * fixed["probe_deflection"][:, k], color=color, lw=1.4, alpha=0.45,
                 label=f"δ_{label}, fixed basis ({fixed['active_modes'].shape[1]} modes)")
        top.plot(variable["t"], 1e3 * variable["probe_deflection"][:, k], color=color, lw=0.7, ls="--",
                 label=f"δ_{label}, variable basis")
    top.set_ylabel(f"deflection of node {probe_node} [mm]")
    top.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    top.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9, wrap=True)
    bottom.step(variable["t"], variable["n_active"], where="post", color="k", lw=0.8, label="variable basis")
    bottom.axhline(fixed["active_modes"].shape[1], color="0.5", lw=1, ls=":", label="fixed basis")
    bottom.set_ylabel("active modes")
    bottom.set_xlabel("t [s]")
    bottom.set_ylim(0, fixed["active_modes"].shape[1] + 3)
    bottom.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_scene(model, frames, delta, drum_radius, sphere_radius, path, exaggeration=200.0, arrow_scale=2e-3,
               title="", note=None):
    """Frames of the drum (first and last by default): spheres, deformed rotor, contact force arrows.

    ``note`` (e.g. that a requested exaggeration was capped) is printed under the title.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    from fncf_exu.app.recording import boundary_loops

    loops = boundary_loops(model.triangles)
    modes = model.mode_vectors()
    fig, axes = plt.subplots(1, len(frames), figsize=(5.2 * len(frames), 5.2), squeeze=False)
    for ax, frame in zip(axes[0], frames):
        u = np.tensordot(delta[frame["step"]], modes, axes=1)
        c, s = np.cos(frame["angle"]), np.sin(frame["angle"])
        world = (model.nodes + exaggeration * u) @ np.array([[c, s], [-s, c]])
        ax.add_patch(Circle((0, 0), drum_radius, fill=False, lw=1.5, color="0.4"))
        ax.add_collection(PatchCollection([Circle(p, sphere_radius) for p in frame["spheres"]],
                                          facecolor="#4a6fb5", edgecolor="k", lw=0.3))
        for loop in loops:
            ax.plot(*world[loop].T, color="k", lw=0.8)
        if len(frame["points"]):
            ax.quiver(*frame["points"].T, *(arrow_scale * frame["forces"]).T, angles="xy", scale_units="xy", scale=1,
                      color="#d23c28", width=0.004)
        ax.set_aspect("equal")
        ax.set_xlim(-1.05 * drum_radius, 1.05 * drum_radius)
        ax.set_ylim(-1.05 * drum_radius, 1.05 * drum_radius)
        ax.set_title(f"t = {frame['t']:.3f} s, {len(frame['points'])} rotor contacts", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    head = (title + "\n" if title else "") + f"deformation ×{exaggeration:.3g}, contact force arrows " \
        f"{arrow_scale * 1e3:g} mm/N" + (f"\n{note}" if note else "")
    fig.suptitle(head, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.98 - 0.04 * head.count("\n")))
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_energy(books, path, title=""):
    """The energy books over time (mJ): supplied, stored and dissipated terms and the residual."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = books["t"]
    fig, (ax, ax_r) = plt.subplots(2, 1, figsize=(8.5, 6.2), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    labels = {"drive_work_j": "drive work", "gravity_integration_j": "pymunk gravity-integration gain",
              "sphere_kinetic_j": "Δ sphere kinetic", "sphere_potential_j": "Δ sphere potential",
              "structure_kinetic_j": "Δ structure kinetic", "structure_strain_j": "Δ structure strain",
              "dem_dissipation_j": "DEM contact dissipation", "damping_dissipation_j": "structural damping"}
    for k, label in labels.items():
        v = books[k] - (books[k][0] if "kinetic" in k or "potential" in k or "strain" in k else 0.0)
        ax.plot(t, 1e3 * v, lw=1.0, label=label)
    ax.set_ylabel("energy [mJ]")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax.grid(alpha=0.3)
    ax_r.plot(t, 1e3 * books["residual_j"], color="k", lw=1.0)
    ax_r.set_ylabel("residual [mJ]\n(< 0: created)")
    ax_r.set_xlabel("t [s]")
    ax_r.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_impact(series, runs, path):
    """sphere-impact: sphere height and tip deflection, rigid vs one-way vs two-way."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for c, s in series.items():
        r = runs[c]
        e = r["effective_restitution"]
        a.plot(s["t"], 1e3 * s["sphere_position"][:, 1], lw=1.0,
               label=f"{c}: e = {e:.3f}, residual {100 * r['energy_audit']['residual_rel']:+.2f} %")
        b.plot(s["t"], 1e3 * s["tip_deflection"][:, 1], lw=1.0, label=c)
    a.set_xlabel("t [s]"); a.set_ylabel("sphere centre height [mm]"); a.legend(fontsize=8); a.grid(alpha=0.3)
    b.set_xlabel("t [s]"); b.set_ylabel("tip deflection y [mm]"); b.legend(fontsize=8); b.grid(alpha=0.3)
    b.set_xlim(0.095, 0.125)
    fig.suptitle("sphere-impact: one sphere dropped 50 mm onto the resting paddle tip", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
