"""Figures of a sweep's dataset: curves against one swept parameter, heatmaps over two."""

from __future__ import annotations

import numpy as np

from .._errors import ParameterError
from .plotting import pyplot

__all__ = ["swept_dims", "sweep_figure"]


def swept_dims(dataset) -> list[str]:
    """The swept parameters of a sweep dataset, in grid order."""
    return [d for d in dataset["criterion"].dims]


def _label(dataset, name: str) -> str:
    unit = dataset[name].attrs.get("units", "")
    return f"{name.replace('_', ' ')} ({unit})" if unit else name.replace("_", " ")


def _log_scale(values) -> bool:
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    return finite.size > 0 and np.all(finite > 0) and finite.max() / finite.min() > 100


def sweep_figure(dataset, variables):
    """One panel per variable of `variables`: a curve against the swept parameter of a 1-D
    sweep, a heatmap (log colour scale where the values span decades) over a 2-D sweep."""
    dims = swept_dims(dataset)
    missing = [v for v in variables if v not in dataset.data_vars]
    if missing:
        raise ParameterError(
            f"no variable(s) {missing} in the sweep; available: {sorted(dataset.data_vars)}."
        )
    if len(dims) not in (1, 2):
        raise ParameterError(
            f"jboom plot draws sweeps over one or two parameters; this one sweeps {dims}."
        )
    plt = pyplot()
    n = len(variables)
    columns = min(n, 2)
    rows = -(-n // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.5 * columns, 4.0 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, variables, strict=False):
        values = np.asarray(dataset[name].values, dtype=float)
        x = dataset[dims[0]]
        if len(dims) == 1:
            ax.plot(x.values, values, marker="o", ms=3, lw=1.5)
            ax.set_ylabel(_label(dataset, name))
            if _log_scale(values):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
        else:
            from matplotlib.colors import LogNorm

            y = dataset[dims[1]]
            norm = LogNorm() if _log_scale(values) else None
            mesh = ax.pcolormesh(y.values, x.values, values, shading="nearest", norm=norm)
            fig.colorbar(mesh, ax=ax, label=_label(dataset, name))
            ax.set_ylabel(_label(dataset, dims[0]))
            ax.set_xlabel(_label(dataset, dims[1]))
            if y.attrs.get("spacing") == "log":
                ax.set_xscale("log")
            if x.attrs.get("spacing") == "log":
                ax.set_yscale("log")
            continue
        ax.set_xlabel(_label(dataset, dims[0]))
        if x.attrs.get("spacing") == "log":
            ax.set_xscale("log")
    fig.suptitle(f"jboom sweep {dataset.attrs.get('config_hash', '')}")
    fig.tight_layout()
    return fig
