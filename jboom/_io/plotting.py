"""Figures of a run (matplotlib with the Agg backend, rendered to PNG bytes)."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["figure_png", "mounting_figure", "overview_figure", "pyplot", "warm_up"]


def pyplot():
    """`matplotlib.pyplot` on the non-interactive Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def warm_up() -> None:
    """Import matplotlib and render a tiny throwaway figure (loads the fonts and the Agg
    renderer), so that a later figure costs only its own drawing. The CLI runs this in a
    thread while XLA compiles; it uses no pyplot state (an object-oriented `Figure`)."""
    pyplot()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.0, 2.5))
    ax = fig.subplots()
    ax.semilogy([1.0, 2.0], [1.0, 10.0], marker="o")
    ax.set_xlabel("time t (s) α φ ψ")
    fig.suptitle("jboom")
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def figure_png(fig, dpi: int = 110) -> bytes:
    """Render `fig` to PNG bytes and close it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    return buffer.getvalue()


#: (array name, scale to display units, axis label) of the overview's time panels.
OVERVIEW_PANELS = (
    ("alpha", np.rad2deg(1.0), "boom angle α (deg)"),
    ("alpha_dot", 1.0, "α' (rad/s)"),
    ("alpha_ddot", 1.0, "α'' (rad/s²)"),
    ("torque", 1e-3, "drive torque M (kN m)"),
    ("phi", np.rad2deg(1.0), "frame angle φ (deg)"),
    ("psi", np.rad2deg(1.0), "relative angle ψ (deg)"),
    ("rod_force", 1e-3, "rod force F1 (kN)"),
)


def overview_figure(arrays: dict[str, np.ndarray], title: str = ""):
    """Eight panels: α, α', α'', M, φ, ψ, F1 against time (the paper's Figs. 2-8) and the
    optimizer's convergence (the Newton decrement after each iteration)."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 2, figsize=(10, 11))
    for ax, (name, scale, label) in zip(axes.flat, OVERVIEW_PANELS, strict=False):
        ax.plot(arrays["t"], scale * arrays[name], lw=1.5)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax = axes.flat[-1]
    decrement = np.asarray(arrays["history_decrement"])
    ax.semilogy(np.arange(decrement.size), decrement, marker="o", ms=4)
    ax.set_xlabel("iteration")
    ax.set_ylabel("Newton decrement (convergence measure)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


#: (array name, scale to display units, axis label) of the mounting figure's panels.
MOUNTING_PANELS = (
    ("rod_force", 1e-3, "rod force F1 (kN)"),
    ("stroke_speed", 1.0, "stroke speed L' (m/s)"),
    ("cylinder_length", 1.0, "cylinder length L (m)"),
)


def mounting_figure(arrays: dict[str, np.ndarray], title: str = ""):
    """The cylinder over the motion at the designed mounting beside the given one: rod force
    (eq. 3), stroke speed, length, and the power $M\\dot\\psi$ (the same for both)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    (a1, a2), (g1, g2) = arrays["mounts"]
    labels = (f"design a1 = {a1:.3f} m, a2 = {a2:.3f} m", f"given a1 = {g1:.3g} m, a2 = {g2:.3g} m")
    for ax, (name, scale, label) in zip(axes.flat, MOUNTING_PANELS, strict=False):
        ax.plot(arrays["t"], scale * arrays[name], lw=1.5, label=labels[0])
        ax.plot(arrays["t"], scale * arrays[name + "_given"], lw=1.2, ls="--", label=labels[1])
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    ax = axes.flat[-1]
    ax.plot(arrays["t"], 1e-3 * arrays["power"], lw=1.5, color="k")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("power M ψ' = F1 L' (kW)")
    ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def sensitivity_figure(summary: dict, title: str = ""):
    """The elasticities $\\frac{\\theta}{y}\\frac{dy}{d\\theta}$ of the optimal objective and of
    the optimal mounts $a_1^*$, $a_2^*$ (grouped bars, one group per parameter), from
    `DesignSensitivities.summary()`: the relative change of each per relative change of the
    parameter."""
    plt = pyplot()
    parameters = summary["parameters"]
    names = list(parameters)
    elasticity = summary["elasticity"]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    x = np.arange(len(names))
    width = 0.26
    for k, (key, label) in enumerate(
        (("objective", "optimal objective f*"), ("a1", "a1*"), ("a2", "a2*"))
    ):
        values = [elasticity[key][n] for n in names]
        ax.bar(x + (k - 1) * width, values, width, label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [f"{parameters[n]['symbol']}\n({n})" for n in names])
    ax.set_ylabel("elasticity (θ/y) dy/dθ")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig
