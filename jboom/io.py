"""Writing results: what `jboom optimize`, `jboom sweep` and the scripts in `experiments/` use
to put their outputs on disk.

- `write_experiment`: an experiment's standard folder (`results.json`, `arrays.npz`,
  `config.json`, `provenance.json` and its PNG figures), written atomically;
- `write_benchmark`: a benchmark's folder (`benchmark.json`, `provenance.json`, `table.md`),
  optionally with its table put between two markers of a docs page (`replace_marked_section`);
- `write_directory`: any folder of files (relative path -> bytes) at once, or not at all;
  `write_atomic`: one file, the same way; `json_bytes`, `npz_bytes`: the usual contents;
- `provenance`: a JSON-ready record of how a result was made (command, versions, git revision,
  JAX backend);
- `pyplot`: matplotlib's `pyplot` on the non-interactive Agg backend; `figure_png`: a figure as
  PNG bytes; `sensitivity_figure`: the bar chart of a design's elasticities (from
  `jboom.DesignSensitivities.summary()`).

Importing this module imports neither JAX nor matplotlib (`provenance` and `pyplot` import them
when called).
"""

from ._io.files import (
    json_bytes,
    npz_bytes,
    replace_marked_section,
    write_atomic,
    write_benchmark,
    write_directory,
    write_experiment,
)
from ._io.plotting import figure_png, pyplot, sensitivity_figure
from ._io.provenance import provenance

__all__ = [
    "figure_png",
    "json_bytes",
    "npz_bytes",
    "provenance",
    "pyplot",
    "replace_marked_section",
    "sensitivity_figure",
    "write_atomic",
    "write_benchmark",
    "write_directory",
    "write_experiment",
]
