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


def _failed(dataset) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Where the points failed (status other than `ok`), and `{status name: where}` of each
    failure present (from the `status` flag variable; none in a dataset without one)."""
    shape = dataset["criterion"].shape
    if "status" not in dataset or "flag_meanings" not in dataset["status"].attrs:
        return np.zeros(shape, dtype=bool), {}
    codes = np.asarray(dataset["status"].values)
    names = dict(
        zip(
            np.asarray(dataset["status"].attrs["flag_values"]).tolist(),
            dataset["status"].attrs["flag_meanings"].split(),
            strict=True,
        )
    )
    present = {names.get(int(c), str(int(c))): codes == c for c in np.unique(codes)}
    present.pop("ok", None)
    return codes != 0, present


_FAILED_MARKERS = ("x", "^", "s", "D", "v", "P", "*")


def sweep_figure(dataset, variables):
    """One panel per variable of `variables`: a curve against the swept parameter of a 1-D
    sweep, a heatmap (log colour scale where the values span decades) over a 2-D sweep.

    Failed points (a `status` other than `ok`) are left out of the curves and heatmaps and
    marked instead, one marker per status, named with its count in the legend: on a curve at
    the bottom of the panel, on a heatmap over the blank cell."""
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
    failed, failures = _failed(dataset)
    for ax, name in zip(axes.flat, variables, strict=False):
        values = np.where(failed, np.nan, np.asarray(dataset[name].values, dtype=float))
        x = dataset[dims[0]]
        if len(dims) == 1:
            ax.plot(x.values, values, marker="o", ms=3, lw=1.5, label="ok")
            ax.set_ylabel(_label(dataset, name))
            if _log_scale(values):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
            bottom = ax.get_xaxis_transform()  # x in data, y in axes fraction
            for marker, (status, where) in zip(_FAILED_MARKERS, failures.items(), strict=False):
                ax.plot(
                    x.values[where],
                    np.full(int(where.sum()), 0.03),
                    marker,
                    color="tab:red",
                    transform=bottom,
                    clip_on=False,
                    label=f"failed, not drawn: {status.replace('_', ' ')} ({int(where.sum())})",
                )
            if failures:
                ax.legend(fontsize="small")
        else:
            from matplotlib.colors import LogNorm

            y = dataset[dims[1]]
            norm = LogNorm() if _log_scale(values) else None
            mesh = ax.pcolormesh(y.values, x.values, values, shading="nearest", norm=norm)
            fig.colorbar(mesh, ax=ax, label=_label(dataset, name))
            ys, xs = np.meshgrid(y.values, x.values)
            for marker, (status, where) in zip(_FAILED_MARKERS, failures.items(), strict=False):
                ax.plot(
                    ys[where],
                    xs[where],
                    marker,
                    color="tab:red",
                    linestyle="none",
                    label=f"failed, not drawn: {status.replace('_', ' ')} ({int(where.sum())})",
                )
            if failures:
                ax.legend(fontsize="small")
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
