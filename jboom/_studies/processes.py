"""A sweep shared by several processes: who this process is (`detect_launch`), how the
processes join (`join`, `jax.distributed.initialize`) and how they wait for each other
(`Team`).

The processes of one sweep are numbered $0, \\dots, N-1$. They are told so by the runner's
options (`num_processes`, `process_id`, `coordinator`: `--num-processes`, `--process-id`,
`--coordinator HOST:PORT`), or find it in their launcher's environment:

- SLURM (`srun`): `SLURM_NTASKS`, `SLURM_PROCID`, with `SLURM_STEP_NODELIST`, `SLURM_JOB_ID`
  and `SLURM_LOCALID` (the variables `jax.distributed`'s own SLURM detection reads);
- MPI (`mpirun`): `OMPI_COMM_WORLD_SIZE`, `OMPI_COMM_WORLD_RANK` (Open MPI), or `PMI_SIZE`,
  `PMI_RANK` (MPICH, Intel MPI).

An option given overrides the environment's value. The coordinator (process 0's host and a
free port) is `jax.distributed`'s to find under SLURM and under Open MPI's `mpirun` up to
version 4 (`OMPI_MCA_orte_hnp_uri`); any other multi-process launch must give
`--coordinator`. `detect_launch` is pure Python: the command line runs it before JAX starts.

`Team` is the running sweep's view of the processes once joined (`jax.process_index()`,
`jax.process_count()`): process 0 leads (it checks and locks the folder, writes
`sweep.json`, then sends the others the chunks not on disk, or its error; `Team.announce`,
`Team.wait_for_leader`), each process computes its `Team.share` of those chunks, and every
process waits for the others at `Team.barrier` before process 0 assembles the dataset. Both
go through `jax.distributed`'s coordination service (its key-value store and barriers); no
device computation is involved.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
from collections.abc import Mapping

from .._errors import JboomError, ParameterError

__all__ = ["Launch", "ProcessError", "Team", "detect_launch", "join"]

#: The variables of an `srun` step (those `jax.distributed`'s SLURM detection requires).
SLURM_VARIABLES = (
    "SLURM_JOB_ID",
    "SLURM_STEP_NODELIST",
    "SLURM_NTASKS",
    "SLURM_PROCID",
    "SLURM_LOCALID",
)
#: `(size, rank)` variables of MPI launchers: Open MPI, then MPICH and Intel MPI (PMI).
MPI_VARIABLES = (("OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK"), ("PMI_SIZE", "PMI_RANK"))
#: Open MPI's variable from which `jax.distributed` finds the coordinator (Open MPI <= 4).
OMPI_URI = "OMPI_MCA_orte_hnp_uri"

#: How long the other processes wait for process 0 to prepare the folder, in seconds.
LEADER_TIMEOUT = 3600
#: How long a process waits at a barrier for the others to finish their chunks, in seconds.
BARRIER_TIMEOUT = 7 * 24 * 3600


class ProcessError(JboomError, RuntimeError):
    """The processes of a sweep could not join or wait for each other (one stopped, or
    process 0 refused the folder)."""


@dataclasses.dataclass(frozen=True)
class Launch:
    """How this process was started: `num_processes` $N$, its `process_id` in $[0, N)$,
    the `coordinator` address (`None`: found by `jax.distributed`, or a single process) and
    the `source` of those values: `"single"`, `"options"`, `"slurm"` or `"mpi"`."""

    num_processes: int
    process_id: int
    coordinator: str | None
    source: str

    @property
    def several(self) -> bool:
        return self.num_processes > 1


def _integer(environ: Mapping, name: str) -> int:
    try:
        return int(environ[name])
    except ValueError:
        raise ParameterError(
            f"the environment variable {name} = {environ[name]!r} is not an integer."
        ) from None


def _from_environment(environ: Mapping) -> tuple[int, int, str, bool] | None:
    """`(N, I, source, coordinator found by jax)` of a SLURM or MPI launch, or `None`."""
    if all(name in environ for name in SLURM_VARIABLES):
        return (
            _integer(environ, "SLURM_NTASKS"),
            _integer(environ, "SLURM_PROCID"),
            "slurm",
            True,
        )
    for size, rank in MPI_VARIABLES:
        if size in environ and rank in environ:
            found = size.startswith("OMPI") and OMPI_URI in environ
            return _integer(environ, size), _integer(environ, rank), "mpi", found
    return None


def detect_launch(runner: Mapping, environ: Mapping | None = None) -> Launch:
    """The `Launch` of this process from the runner's options `num_processes`,
    `process_id`, `coordinator` (missing or `None`: not given) and the launcher's
    `environ` (default: `os.environ`). Raises `ParameterError` naming the missing option
    where the processes cannot be joined as given."""
    from .._problems.schema import OPTIONS

    environ = os.environ if environ is None else environ
    count, index, coordinator = (
        OPTIONS[name].check(runner.get(name))
        for name in ("num_processes", "process_id", "coordinator")
    )
    found = _from_environment(environ)
    source = "options" if found is None else found[2]
    if count is None:
        if found is None:
            if index not in (None, 0) or coordinator is not None:
                raise ParameterError(
                    "--process-id and --coordinator need --num-processes N (key "
                    "num_processes): the number of processes that share the sweep."
                )
            return Launch(1, 0, None, "single")
        count = found[0]
    if index is None:
        if found is None:
            if count > 1:
                raise ParameterError(
                    f"--num-processes {count} needs --process-id I (key process_id, 0 to "
                    f"{count - 1}) for each process, or a SLURM or MPI launch that numbers "
                    "them."
                )
            index = 0
        else:
            index = found[1]
    if not 0 <= index < count:
        raise ParameterError(
            f"process_id {index} is not a process of {count}: give 0 to {count - 1}."
        )
    if count == 1:
        return Launch(1, 0, None, source)
    if coordinator is None and not (found is not None and found[3]):
        raise ParameterError(
            f"{count} processes need the coordinator's address: give --coordinator HOST:PORT "
            "(key coordinator: process 0's host and a free port there, the same for every "
            "process); it is found without it only under SLURM (srun) and Open MPI's mpirun."
        )
    return Launch(count, index, coordinator, source)


def join(launch: Launch) -> None:
    """Join the processes of `launch` (`jax.distributed.initialize`, before JAX computes
    anything); nothing for a single process or where the processes are joined already.
    Values given as options are used as they are (the launcher's detection is off then);
    under SLURM or MPI, `jax.distributed` fills in the coordinator and this process's local
    devices."""
    import jax

    if not launch.several or jax.distributed.is_initialized():
        return
    try:
        jax.distributed.initialize(
            coordinator_address=launch.coordinator,
            num_processes=launch.num_processes,
            process_id=launch.process_id,
            cluster_detection_method="deactivate" if launch.source == "options" else None,
        )
    except Exception as error:  # noqa: BLE001 - whatever the runtime raises
        raise ProcessError(
            f"process {launch.process_id} of {launch.num_processes} could not join the "
            f"others (coordinator {launch.coordinator or 'from ' + launch.source}): {error}"
        ) from None


_RUNS = [0]


@dataclasses.dataclass(frozen=True)
class Team:
    """The processes running one sweep: this one's `index`, their `count`, and the sweep's
    number `run` among the sweeps this Python process runs (it keeps the names of its key and
    barriers apart from another sweep's). `Team.current()` reads them from JAX."""

    index: int = 0
    count: int = 1
    run: int = 0

    @classmethod
    def current(cls) -> Team:
        import jax

        _RUNS[0] += 1
        return cls(jax.process_index(), jax.process_count(), _RUNS[0])

    @property
    def leader(self) -> bool:
        return self.index == 0

    def _name(self, what: str) -> str:
        return f"jboom-sweep-{self.run}-{what}"

    def _client(self):
        from jax._src import distributed

        return distributed.global_state.client

    def _stopped(self, what: str, error: Exception) -> ProcessError:
        return ProcessError(
            f"process {self.index} of {self.count}: {what} failed ({error}); another process "
            "may have stopped. Rerun the same command (with any number of processes): it "
            "computes only the chunks not on disk."
        )

    def _send(self, message: dict) -> None:
        if self.count > 1 and self.leader:
            self._client().key_value_set(self._name("ready"), json.dumps(message))

    def announce(self, missing: list[int]) -> None:
        """Process 0: tell the others that the folder is ready, and which chunks are not on
        disk (`missing`, in the order they are dealt out)."""
        self._send({"missing": [int(j) for j in missing]})

    @contextlib.contextmanager
    def leading(self):
        """Process 0's run: an exception in the block before `announce` is sent to the
        others before it propagates (one after it, where the others compute, cannot be)."""
        try:
            yield
        except BaseException as error:
            with contextlib.suppress(Exception):
                self._send({"error": f"{type(error).__name__}: {error}"})
            raise

    def wait_for_leader(self) -> list[int]:
        """The other processes: wait until process 0 has prepared the folder, and return the
        chunks it found missing (`announce`); raise `ProcessError` with its message if it
        refused the folder."""
        try:
            text = self._client().blocking_key_value_get(self._name("ready"), LEADER_TIMEOUT * 1000)
        except Exception as error:  # noqa: BLE001 - whatever the runtime raises
            raise self._stopped("waiting for process 0", error) from None
        message = json.loads(text)
        if "error" in message:
            raise ProcessError(f"process 0 stopped before the sweep started: {message['error']}")
        return message["missing"]

    def share(self, missing: list[int]) -> list[int]:
        """This process's share of the chunks `missing`: the $k$-th is process
        $k \\bmod N$'s."""
        return list(missing[self.index :: self.count])

    def barrier(self, what: str) -> None:
        """Wait until every process has reached the barrier `what`."""
        if self.count == 1:
            return
        try:
            self._client().wait_at_barrier(self._name(what), BARRIER_TIMEOUT * 1000)
        except Exception as error:  # noqa: BLE001 - whatever the runtime raises
            raise self._stopped(f"waiting for the other processes ({what})", error) from None
