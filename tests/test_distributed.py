"""`jboom sweep` across processes (`jax.distributed`): the launch's detection, the per-process
locks, and real runs of two local processes (CPU, a coordinator on localhost) that must give
the dataset of one process, also after a process is killed and the sweep resumed."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from jboom._errors import ParameterError
from jboom._io.dataset import load_sweep
from jboom._io.folders import folder_kind
from jboom._io.lock import FolderLock, is_lock_name, lock_holder, lock_name, remove_free_locks
from jboom._studies.processes import Launch, detect_launch
from jboom._studies.sweep import SweepConfig

SLURM = {
    "SLURM_JOB_ID": "4242",
    "SLURM_STEP_NODELIST": "node[001-004]",
    "SLURM_NTASKS": "4",
    "SLURM_PROCID": "2",
    "SLURM_LOCALID": "0",
}


@pytest.mark.parametrize(
    ("runner", "environ", "expected"),
    [
        ({}, {}, Launch(1, 0, None, "single")),
        ({"num_processes": 1}, {}, Launch(1, 0, None, "options")),
        (
            {"num_processes": 3, "process_id": 2, "coordinator": "h0:1234"},
            {},
            Launch(3, 2, "h0:1234", "options"),
        ),
        ({}, SLURM, Launch(4, 2, None, "slurm")),
        ({"coordinator": "node001:9999"}, SLURM, Launch(4, 2, "node001:9999", "slurm")),
        ({"process_id": 1}, SLURM, Launch(4, 1, None, "slurm")),
        (
            {},
            {
                "OMPI_COMM_WORLD_SIZE": "2",
                "OMPI_COMM_WORLD_RANK": "1",
                "OMPI_MCA_orte_hnp_uri": "x",
            },
            Launch(2, 1, None, "mpi"),
        ),
        (
            {"coordinator": "h0:1234"},
            {"PMI_SIZE": "8", "PMI_RANK": "5"},
            Launch(8, 5, "h0:1234", "mpi"),
        ),
        ({}, {"PMI_SIZE": "1", "PMI_RANK": "0"}, Launch(1, 0, None, "mpi")),
    ],
)
def test_the_launch_comes_from_the_options_and_the_launcher(runner, environ, expected):
    assert detect_launch(runner, environ) == expected


@pytest.mark.parametrize(
    ("runner", "environ", "needle"),
    [
        ({"num_processes": 2, "coordinator": "h:1"}, {}, "needs --process-id I"),
        ({"process_id": 1}, {}, "need --num-processes N"),
        ({"num_processes": 2, "process_id": 2, "coordinator": "h:1"}, {}, "give 0 to 1"),
        ({"num_processes": 2, "process_id": 0}, {}, "give --coordinator HOST:PORT"),
        ({}, {"PMI_SIZE": "4", "PMI_RANK": "0"}, "give --coordinator HOST:PORT"),
        ({}, {"OMPI_COMM_WORLD_SIZE": "4", "OMPI_COMM_WORLD_RANK": "0"}, "--coordinator"),
        ({}, {"PMI_SIZE": "four", "PMI_RANK": "0"}, "PMI_SIZE = 'four' is not an integer"),
        ({"num_processes": 0}, {}, "num_processes must be an integer >= 1"),
        ({"coordinator": 5, "num_processes": 1}, {}, "coordinator must be text"),
    ],
)
def test_a_launch_that_cannot_join_is_refused_naming_the_option(runner, environ, needle):
    with pytest.raises(ParameterError) as error:
        detect_launch(runner, environ)
    assert needle in str(error.value)


def test_the_process_options_are_not_part_of_the_configuration():
    values = {"stiffness": "1e5,2e5", "n_control": 8}
    one = SweepConfig.from_mapping(values)
    many = SweepConfig.from_mapping(
        {**values, "num_processes": 4, "process_id": 3, "coordinator": "h0:1234"}
    )
    assert one.hash == many.hash and "num_processes" not in many.to_dict()


def test_a_folder_is_in_use_while_any_process_holds_its_lock(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps({"config_hash": "abc"}))
    assert is_lock_name(".jboom-lock") and is_lock_name(lock_name(3))
    assert not is_lock_name(".jboom-lock-x") and lock_name(0) == ".jboom-lock"
    with FolderLock(tmp_path, "jboom sweep (process 3)", lock_name(3)):
        assert lock_holder(tmp_path)["command"] == "jboom sweep (process 3)"
        assert folder_kind(tmp_path) == ("sweep", ["sweep.json"])
        assert remove_free_locks(tmp_path) == []  # held: kept
    assert lock_holder(tmp_path) is None
    (tmp_path / lock_name(2)).write_text("{}")  # left by a process that died
    assert remove_free_locks(tmp_path) == [lock_name(2)]
    assert not (tmp_path / lock_name(2)).exists()


# -- two real processes ---------------------------------------------------------------------

ARGS = ["--stiffness", "2e5:1e6:5:log", "--n-control", "8", "--duration", "1"]
ARGS += ["--chunk-size", "1", "--no-progress", "--json"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One compilation cache for every run of this module (the same programs each time)."""
    return tmp_path_factory.mktemp("jax-cache")


def _start(out, cache, *extra) -> subprocess.Popen:
    env = {**os.environ, "JBOOM_CACHE_DIR": str(cache)}
    env.pop("JBOOM_NO_CACHE", None)
    command = [sys.executable, "-m", "jboom.cli", "sweep", *ARGS, "--out", str(out), *extra]
    return subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True
    )


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        return probe.getsockname()[1]


def _two_processes(out, cache) -> list[subprocess.Popen]:
    coordinator = f"localhost:{_free_port()}"
    return [
        _start(
            out, cache, "--num-processes", "2", "--process-id", str(i), "--coordinator", coordinator
        )
        for i in range(2)
    ]


def _finish(process: subprocess.Popen) -> dict:
    stdout, stderr = process.communicate(timeout=400)
    assert process.returncode == 0, stderr[-3000:]
    return json.loads(stdout)


def _assert_same_dataset(folder, reference):
    got, expected = load_sweep(folder), load_sweep(reference)
    assert sorted(got.data_vars) == sorted(expected.data_vars)
    for name in (*expected.coords, *expected.data_vars):
        a, b = got[name].values, expected[name].values
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("one") / "sweep"
    summary = _finish(_start(out, cache))
    assert summary["ok"] == 5 and summary["processes"] == 1
    return out


@pytest.mark.slow
def test_two_processes_give_the_dataset_of_one(tmp_path, cache, reference):
    out = tmp_path / "two"
    leader, other = (_finish(p) for p in _two_processes(out, cache))
    assert leader["processes"] == 2 and leader["chunks_computed"] == 5 and leader["ok"] == 5
    # the chunks 0..4 dealt out: process 1 computes chunks 1 and 3
    assert other["process_id"] == 1 and other["chunks_computed"] == 2
    assert other["points_computed"] == 2 and other["config_hash"] == leader["config_hash"]
    _assert_same_dataset(out, reference)
    assert sorted(p.name for p in out.iterdir()) == [
        "chunks",
        "provenance.json",
        "summary.json",
        "sweep.json",
        "sweep.nc",
    ]


@pytest.mark.slow
def test_a_killed_process_is_resumed_by_a_rerun(tmp_path, cache, reference):
    """SIGKILL process 1 once it has joined, then process 0 once its share is on disk; a
    rerun computes only the chunks process 1 did not write."""
    out = tmp_path / "killed"
    leader, other = _two_processes(out, cache)
    deadline = time.monotonic() + 300
    while not (out / lock_name(1)).exists():
        assert other.poll() is None and leader.poll() is None, other.communicate()[1][-3000:]
        assert time.monotonic() < deadline
        time.sleep(0.005)
    other.send_signal(signal.SIGKILL)
    chunks = out / "chunks"
    while len(list(chunks.glob("chunk-*.npz"))) < 3:
        assert leader.poll() is None, leader.communicate()[1][-3000:]
        assert time.monotonic() < deadline
        time.sleep(0.01)
    leader.send_signal(signal.SIGKILL)
    for process in (leader, other):
        process.communicate()
    finished = sorted(p.name for p in chunks.glob("chunk-*.npz"))
    assert finished == ["chunk-00000.npz", "chunk-00002.npz", "chunk-00004.npz"]
    assert not (out / "sweep.nc").exists()

    leader, other = (_finish(p) for p in _two_processes(out, cache))
    assert leader["resumed"] and leader["chunks_computed"] == 2 and leader["ok"] == 5
    assert other["chunks_missing"] == 2 and other["chunks_computed"] == 1
    _assert_same_dataset(out, reference)
    assert not [p.name for p in out.iterdir() if is_lock_name(p.name)]


@pytest.mark.slow
def test_process_0s_refusal_of_the_folder_reaches_the_others(tmp_path, cache):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "notes.txt").write_text("not a sweep")
    errors = []
    for process in _two_processes(out, cache):
        _, stderr = process.communicate(timeout=300)
        assert process.returncode == 1, stderr[-3000:]
        errors.append(stderr)
    assert "holds files that are not a jboom sweep result" in errors[0]
    assert "process 0 stopped before the sweep started" in errors[1]
    assert "holds files that are not a jboom sweep result" in errors[1]
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
