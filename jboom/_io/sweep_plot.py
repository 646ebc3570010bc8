"""Figures of a sweep's dataset: curves against one swept parameter, heatmaps over two; a
categorical parameter (`ends`, `n_control`, ...) as separate curves or panels."""

from __future__ import annotations

import itertools

import numpy as np

from .._errors import ParameterError
from .plotting import pyplot

__all__ = ["categorical_dims", "swept_dims", "sweep_figure"]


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

#: At most this many panels in one figure (variables times combinations of categories).
MAX_PANELS = 24


def categorical_dims(dataset) -> list[str]:
    """The swept parameters drawn as separate curves or panels rather than along an axis:
    those with text values (`ends`, `frame_start`, `monotone`) and those whose coordinate is
    marked `categorical` (every option that splits a sweep into groups, e.g. `n_control`)."""
    return [
        d
        for d in swept_dims(dataset)
        if dataset[d].dtype.kind in "OUS" or dataset[d].attrs.get("categorical") == "true"
    ]


def _combinations(dataset, dims) -> list[dict]:
    """Every combination of the values of `dims`, as `{dim: value}` (one empty one if none)."""
    values = [dataset[d].values.tolist() for d in dims]
    return [dict(zip(dims, combo, strict=True)) for combo in itertools.product(*values)]


def _combination_text(combo: dict) -> str:
    return ", ".join(f"{k.replace('_', ' ')} = {v}" for k, v in combo.items())


def _curves(ax, dataset, name, x_dim, combos, failed_all, failures_all):
    """One curve of `name` against `x_dim` per combination of categories in `combos`."""
    x = dataset[x_dim]
    positions = x.values if x.dtype.kind not in "OUS" else np.arange(x.size)
    labelled = set()
    for k, combo in enumerate(combos):
        values = np.asarray(dataset[name].sel(combo).values, dtype=float)
        failed = failed_all.sel(combo).values
        values = np.where(failed, np.nan, values)
        label = _combination_text(combo) or "ok"
        ax.plot(positions, values, marker="o", ms=3, lw=1.5, label=label)
        bottom = ax.get_xaxis_transform()  # x in data, y in axes fraction
        for marker, (status, where_all) in zip(_FAILED_MARKERS, failures_all.items(), strict=False):
            where = where_all.sel(combo).values
            if not where.any():
                continue
            count = int(where_all.values.sum())
            ax.plot(
                positions[where],
                np.full(int(where.sum()), 0.03 + 0.03 * k),
                marker,
                color="tab:red",
                transform=bottom,
                clip_on=False,
                label=None
                if status in labelled
                else f"failed, not drawn: {status.replace('_', ' ')} ({count})",
            )
            labelled.add(status)
    if x.dtype.kind in "OUS":
        ax.set_xticks(positions, [str(v) for v in x.values])
    ax.set_ylabel(_label(dataset, name))
    shown = np.asarray(dataset[name].values, dtype=float)[~failed_all.values]
    if _log_scale(shown):
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    if failures_all or len(combos) > 1:
        ax.legend(fontsize="small")
    ax.set_xlabel(_label(dataset, x_dim))
    if x.attrs.get("spacing") == "log":
        ax.set_xscale("log")


def _heatmap(fig, ax, dataset, name, dims, combo, failed_all, failures_all):
    """A heatmap of `name` over the two numeric `dims` at the categories `combo`."""
    from matplotlib.colors import LogNorm

    x, y = dataset[dims[0]], dataset[dims[1]]
    failed = failed_all.sel(combo).transpose(*dims).values
    values = dataset[name].sel(combo).transpose(*dims).values
    values = np.where(failed, np.nan, np.asarray(values, dtype=float))
    norm = LogNorm() if _log_scale(values) else None
    mesh = ax.pcolormesh(y.values, x.values, values, shading="nearest", norm=norm)
    fig.colorbar(mesh, ax=ax, label=_label(dataset, name))
    ys, xs = np.meshgrid(y.values, x.values)
    present = False
    for marker, (status, where_all) in zip(_FAILED_MARKERS, failures_all.items(), strict=False):
        where = where_all.sel(combo).transpose(*dims).values
        if not where.any():
            continue
        present = True
        ax.plot(
            ys[where],
            xs[where],
            marker,
            color="tab:red",
            linestyle="none",
            label=f"failed, not drawn: {status.replace('_', ' ')} ({int(where.sum())})",
        )
    if present:
        ax.legend(fontsize="small")
    if combo:
        ax.set_title(_combination_text(combo), fontsize="medium")
    ax.set_ylabel(_label(dataset, dims[0]))
    ax.set_xlabel(_label(dataset, dims[1]))
    if y.attrs.get("spacing") == "log":
        ax.set_xscale("log")
    if x.attrs.get("spacing") == "log":
        ax.set_yscale("log")


def sweep_figure(dataset, variables):
    """Panels of the variables of `variables` over a sweep's parameters.

    The numeric swept parameters give the axes: a curve against one, a heatmap (log colour
    scale where the values span decades) over two (the two with the most values, if there
    are more). The categorical ones (`categorical_dims`: `ends`, `n_control`, ...) and any
    further numeric ones give one curve per combination of their values (legend by value)
    beside a numeric parameter, or one heatmap panel per combination beside two; a sweep over
    categorical parameters only draws its first one along the axis. A figure of more than
    `MAX_PANELS` panels is refused, naming `--variable`.

    Failed points (a `status` other than `ok`) are left out of the curves and heatmaps and
    marked instead, one marker per status, named with its count in the legend: on a curve at
    the bottom of the panel, on a heatmap over the blank cell."""
    import xarray as xr

    dims = swept_dims(dataset)
    missing = [v for v in variables if v not in dataset.data_vars]
    if missing:
        raise ParameterError(
            f"no variable(s) {missing} in the sweep; available: {sorted(dataset.data_vars)}."
        )
    categories = categorical_dims(dataset)
    numeric = [d for d in dims if d not in categories]
    if not numeric:
        numeric, categories = categories[:1], categories[1:]
    if len(numeric) > 2:  # the two longest numeric axes are drawn along axes, the others by value
        longest = sorted(numeric, key=lambda d: -dataset[d].size)[:2]
        categories += [d for d in numeric if d not in longest]
        numeric = [d for d in numeric if d in longest]
    combos = _combinations(dataset, categories)
    per_variable = 1 if len(numeric) == 1 else len(combos)
    n = len(variables) * per_variable
    if n > MAX_PANELS:
        raise ParameterError(
            f"the figure would have {n} panels ({len(variables)} variables x {per_variable} "
            f"combinations of {categories}), more than {MAX_PANELS}: choose variables with "
            "--variable, or plot a selection of the dataset."
        )
    plt = pyplot()
    columns = min(n, 2 if per_variable == 1 else min(per_variable, 4))
    rows = -(-n // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.5 * columns, 4.0 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    failed, failures = _failed(dataset)
    coords = {d: dataset[d] for d in dims}
    failed_all = xr.DataArray(failed, dims=dims, coords=coords)
    failures_all = {k: xr.DataArray(v, dims=dims, coords=coords) for k, v in failures.items()}
    panels = iter(axes.flat)
    for name in variables:
        if len(numeric) == 1:
            _curves(next(panels), dataset, name, numeric[0], combos, failed_all, failures_all)
            continue
        for combo in combos:
            _heatmap(fig, next(panels), dataset, name, numeric, combo, failed_all, failures_all)
    fig.suptitle(f"jboom sweep {dataset.attrs.get('config_hash', '')}")
    fig.tight_layout()
    return fig
