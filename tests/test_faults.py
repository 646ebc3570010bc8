"""Faults injected into `jboom optimize` and `jboom sweep`: folders that are not theirs, leftovers
of killed runs, damaged and foreign chunk files, two sweeps into one folder, a read-only folder,
a full disk, and SIGKILL at chosen moments. Each test checks that nothing finished is lost,
that nothing invalid is reported as valid, and that the message says what happened."""

import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from jboom import OutputFolderError, SweepConfig, run_sweep
from jboom._io.chunks import chunk_bytes
from jboom._io.dataset import load_sweep
from jboom._io.files import write_directory
from jboom._io.folders import check_output_folder, manifest_bytes
from jboom._io.leftovers import host_name
from jboom._io.lock import LOCK_NAME, FolderInUseError, FolderLock, lock_holder
from jboom.cli import main

#: the tiny sweep of this module: 3 points, one per chunk
VALUES = {"stiffness": "2e5,4e5,8e5", "n_control": 8, "duration": 0.5, "chunk_size": 1}
ARGS = ["--stiffness", "2e5,4e5,8e5", "--n-control", "8", "--duration", "0.5"]
ARGS += ["--chunk-size", "1", "--no-progress"]
CHUNKS = [f"chunk-{j:05d}.npz" for j in range(3)]


def _config():
    return SweepConfig.from_mapping(VALUES)


def _dead_pid() -> int:
    """The id of a process that has ended."""
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def _tag(pid: int, host: str | None = None) -> str:
    return f"{pid}@{host or host_name()}-0123abcd"


def _user_folder(path: Path) -> Path:
    path.mkdir()
    (path / "notes.txt").write_text("mine")
    (path / "data").mkdir()
    (path / "data" / "x.csv").write_text("1,2")
    return path


def _tree(path: Path) -> dict:
    return {str(p.relative_to(path)): p.read_bytes() for p in path.rglob("*") if p.is_file()}


def _assert_same_results(out: Path, reference: Path) -> None:
    """The two sweeps' datasets hold bitwise the same values."""
    ds, ref = load_sweep(out), load_sweep(reference)
    assert set(ds.data_vars) == set(ref.data_vars)
    for name in ref.data_vars:
        np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny sweep, run uninterrupted."""
    out = tmp_path_factory.mktemp("faults") / "reference"
    summary = run_sweep(_config(), out, progress=False)
    assert summary["chunks_computed"] == 3 and summary["ok"] == 3
    return out


@pytest.fixture
def copy(reference, tmp_path):
    """A copy of the finished sweep, its dataset removed (a run to resume)."""
    out = tmp_path / "sweep"
    shutil.copytree(reference, out)
    for name in ("sweep.nc", "summary.json", "provenance.json"):
        (out / name).unlink()
    return out


# -- output folders: refused before anything is computed (JAX not even imported) ---------------

_NO_JAX = """
import json, sys
from jboom.cli.main import main
try:
    main(sys.argv[1:])
except SystemExit as exit:
    print(json.dumps({"code": exit.code, "jax": "jax" in sys.modules}))
"""


def _cli_without_jax(args, cwd=None):
    """Run `jboom ARGS` in a subprocess; returns (exit code, whether JAX was imported, stderr)."""
    done = subprocess.run(
        [sys.executable, "-c", _NO_JAX, *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    return report["code"], report["jax"], done.stderr


def _sweep_folder(path: Path) -> Path:
    path.mkdir()
    (path / "sweep.json").write_text(json.dumps({"config": {}, "config_hash": "0" * 16}))
    (path / "chunks").mkdir()
    (path / "chunks" / CHUNKS[0]).write_bytes(b"finished work")
    return path


def _optimize_folder(path: Path, extra: bool = False) -> Path:
    path.mkdir()
    names = ["summary.json", "config.json", "arrays.npz"]
    for name in names:
        (path / name).write_text("{}")
    (path / "manifest.json").write_bytes(manifest_bytes("optimize", names))
    if extra:
        (path / "notes.txt").write_text("mine")
    return path


@pytest.mark.parametrize(
    "command,make,needles",
    [
        ("optimize", _user_folder, ["2 entries", "data/", "notes.txt", "--overwrite"]),
        ("sweep", _user_folder, ["2 entries", "data/", "notes.txt", "--overwrite"]),
        ("optimize", _sweep_folder, ["holds a jboom sweep result", "sweep.json"]),
        ("sweep", _optimize_folder, ["holds a jboom optimize result", "arrays.npz"]),
        (
            "optimize",
            lambda p: _optimize_folder(p, extra=True),
            ["jboom optimize result and 1 entry", "notes.txt"],
        ),
    ],
    ids=["optimize-user", "sweep-user", "optimize-into-sweep", "sweep-into-optimize", "extra"],
)
def test_a_folder_that_is_not_the_commands_is_refused_untouched(tmp_path, command, make, needles):
    out = make(tmp_path / "precious")
    before = _tree(out)
    args = ARGS if command == "sweep" else ["--no-plots"]
    code, jax_imported, stderr = _cli_without_jax([command, *args, "--out", str(out)])
    assert code == 1 and not jax_imported, stderr
    assert f"output folder {out} " in stderr and "Nothing was computed or written" in stderr
    for needle in needles:
        assert needle in stderr, stderr
    assert "Traceback" not in stderr
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious"]


def test_out_dot_is_refused_by_optimize_with_a_clear_message(tmp_path):
    code, jax_imported, stderr = _cli_without_jax(["optimize", "--out", "."], cwd=tmp_path)
    assert code == 1 and not jax_imported
    assert "is the current folder" in stderr and "Errno" not in stderr
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_runs_in_the_current_folder(copy, reference, monkeypatch):
    monkeypatch.chdir(copy)
    summary = run_sweep(_config(), Path("."), progress=False)
    assert summary["resumed"] and summary["chunks_computed"] == 0
    _assert_same_results(copy, reference)
    with pytest.raises(OutputFolderError, match="is the current folder"):
        write_directory(Path("."), {"a.txt": b"x"})


def test_accepted_folders_and_overwrite(tmp_path):
    assert check_output_folder(tmp_path / "new", "optimize") == "missing"
    (tmp_path / "empty").mkdir()
    assert check_output_folder(tmp_path / "empty", "sweep") == "empty"
    assert check_output_folder(_optimize_folder(tmp_path / "o"), "optimize") == "optimize"
    assert check_output_folder(_sweep_folder(tmp_path / "s"), "sweep") == "sweep"
    user = _user_folder(tmp_path / "user")
    with pytest.raises(OutputFolderError, match="notes.txt"):
        check_output_folder(user, "optimize")
    assert check_output_folder(user, "optimize", overwrite=True) == "other"
    assert check_output_folder(tmp_path / "s", "optimize", overwrite=True) == "sweep"
    assert (user / "notes.txt").exists()  # a check changes nothing
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(OutputFolderError, match="is a file"):
        check_output_folder(file, "optimize", overwrite=True)


def test_sweep_overwrite_replaces_a_users_folder(reference, tmp_path, capsys):
    out = _user_folder(tmp_path / "user")
    summary = run_sweep(_config(), out, progress=False, overwrite=True)
    assert summary["chunks_computed"] == 3 and not summary["resumed"]
    assert not (out / "notes.txt").exists() and not (out / "data").exists()
    assert "--overwrite: removing what" in capsys.readouterr().err
    _assert_same_results(out, reference)


# -- leftovers of jboom's own writes, and only those -------------------------------------------


def test_stale_staging_and_retired_folders_are_removed_and_live_ones_kept(tmp_path):
    out = tmp_path / "run"
    dead = _dead_pid()
    stale = [f".run.partial-{_tag(dead)}", f".run.old-{_tag(dead)}", ".run.partial-abc_1234"]
    kept = [
        f".run.partial-{_tag(os.getpid())}",  # a running process's (this one)
        f".run.partial-{_tag(dead, 'elsewhere')}",  # another host's: cannot be checked
        ".run.partial-mine",  # a user's, named alike
        f".other.partial-{_tag(dead)}",  # another output folder's
    ]
    for name in stale + kept:
        (tmp_path / name).mkdir()
    (tmp_path / ".run.old-notes.txt").write_text("a user's file")
    write_directory(out, {"a.txt": b"new"})
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"run", ".run.old-notes.txt", *kept}
    assert (out / "a.txt").read_bytes() == b"new"


def test_a_previous_folder_left_aside_by_a_killed_replace_is_restored(tmp_path):
    out = tmp_path / "run"
    retired = tmp_path / f".run.old-{_tag(_dead_pid())}"
    (retired / "run").mkdir(parents=True)
    (retired / "run" / "summary.json").write_text("{}")
    (retired / "run" / "config.json").write_text("{}")
    assert check_output_folder(out, "optimize") == "optimize"
    assert (out / "summary.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_temporary_files_of_a_killed_sweep_are_removed_and_only_those(copy, reference):
    dead, alive = _tag(_dead_pid()), _tag(os.getpid())
    stale = [
        f".sweep.nc.{dead}.tmp",
        ".summary.json.k3_x9z0q.tmp",
        f"chunks/.{CHUNKS[1]}.{dead}.tmp",
    ]
    kept = [".sweep.nc.keep.tmp", f".summary.json.{alive}.tmp", "notes.partial-1", "chunks/.x.tmp"]
    kept += [f".notes.txt.{dead}.tmp"]  # not a name a sweep writes
    for name in stale + kept:
        (copy / name).write_bytes(b"partial")
    summary = run_sweep(_config(), copy, progress=False)
    assert summary["chunks_computed"] == 0 and summary["resumed"]
    for name in stale:
        assert not (copy / name).exists(), name
    for name in kept:
        assert (copy / name).read_bytes() == b"partial", name
    assert not (copy / LOCK_NAME).exists()
    _assert_same_results(copy, reference)


# -- verified chunks ------------------------------------------------------------------------


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip(path):  # the lowest bit of the stored criterion: one ulp
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        member = archive.read("criterion.npy")
    where = data.find(member) + len(member) - 8
    data[where] ^= 0x01
    path.write_bytes(bytes(data))


def _altered(path):  # the criterion one ulp off, in an archive of valid CRCs
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["criterion"] = np.nextafter(arrays["criterion"], np.inf)
    np.savez(path, **arrays)


def _empty(path):
    path.write_bytes(b"")


def _fields(path):
    with np.load(path) as data:
        return {k: data[k] for k in data.files if not k.startswith("__") and k != "index"}


def _foreign(path):  # another configuration's chunk, complete and consistent
    path.write_bytes(chunk_bytes(np.array([1]), _fields(path), "f" * 16))


def _old_format(path):  # written before chunks held a checksum
    buffer = _fields(path)
    np.savez(path, index=np.array([1]), **buffer)


def _field_missing(path):
    fields = _fields(path)
    fields.pop("criterion")
    path.write_bytes(chunk_bytes(np.array([1]), fields, _config().hash))


def _other_dtype(path):  # complete and this sweep's, but of another layout
    fields = _fields(path)
    fields["criterion"] = fields["criterion"].astype(np.float32)
    path.write_bytes(chunk_bytes(np.array([1]), fields, _config().hash))


@pytest.mark.parametrize(
    "damage,reason",
    [
        (_truncate, "not a readable .npz archive"),
        (_flip, "Bad CRC-32 for file 'criterion.npy'"),
        (_altered, "checksum does not match"),
        (_empty, "empty, 0 bytes"),
        (_foreign, "written for another sweep"),
        (_old_format, "no checksum"),
        (_field_missing, "missing ['criterion']"),
        (_other_dtype, "shapes or dtypes differ"),
    ],
    ids=[
        "truncated",
        "flipped-byte",
        "altered",
        "zero-length",
        "foreign",
        "old-format",
        "field-missing",
        "dtype",
    ],
)
def test_a_damaged_chunk_is_named_set_aside_and_computed_again(
    copy, reference, capsys, damage, reason
):
    chunk = copy / "chunks" / CHUNKS[1]
    damage(chunk)
    damaged = chunk.read_bytes()
    summary = run_sweep(_config(), copy, progress=False)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if CHUNKS[1] in line]
    assert len(lines) == 1, err
    assert f"chunks/{CHUNKS[1]} is unusable: " in lines[0] and reason in lines[0]
    assert f"Moved to chunks/damaged/{CHUNKS[1]}; computing it again." in lines[0]
    assert "Traceback" not in err
    assert (copy / "chunks" / "damaged" / CHUNKS[1]).read_bytes() == damaged
    assert summary["chunks_computed"] == 1 and summary["chunks_set_aside"] == [CHUNKS[1]]
    assert summary["ok"] == 3
    _assert_same_results(copy, reference)


# -- the lock ------------------------------------------------------------------------------


def test_a_sweep_into_a_locked_folder_is_refused(copy):
    before = _tree(copy)
    with FolderLock(copy, "jboom sweep"):
        with pytest.raises(FolderInUseError, match=f"pid {os.getpid()} on {host_name()}"):
            run_sweep(_config(), copy, progress=False)
        assert lock_holder(copy)["pid"] == os.getpid()
    assert lock_holder(copy) is None and not (copy / LOCK_NAME).exists()
    assert _tree(copy) == before


_HOLDER = """
import sys, time
from jboom._io.lock import FolderLock
with FolderLock(sys.argv[1], "jboom sweep"):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_second_command_is_refused_while_a_sweep_holds_the_folder(copy):
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(copy)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        code, jax_imported, stderr = _cli_without_jax(["sweep", *ARGS, "--out", str(copy)])
        assert code == 1 and not jax_imported
        assert f"in use by a running jboom sweep (pid {holder.pid} on {host_name()})" in stderr
        args = ["optimize", "--overwrite", "--out", str(copy)]
        code, jax_imported, stderr = _cli_without_jax(args)
        assert code == 1 and not jax_imported and f"pid {holder.pid}" in stderr
        assert (copy / "chunks" / CHUNKS[0]).exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        holder.stdout.close()
    assert lock_holder(copy) is None  # the kernel released the dead holder's lock


def test_a_lock_left_by_a_dead_process_is_taken_over(copy, reference, capsys):
    dead = _dead_pid()
    record = {"pid": dead, "host": host_name(), "command": "jboom sweep", "started": "then"}
    (copy / LOCK_NAME).write_text(json.dumps(record))
    summary = run_sweep(_config(), copy, progress=False)
    assert summary["chunks_computed"] == 0
    assert f"took over the lock left by jboom sweep (pid {dead} on" in capsys.readouterr().err
    assert not (copy / LOCK_NAME).exists()
    _assert_same_results(copy, reference)


# -- a read-only folder and a full disk ------------------------------------------------------


def _refuse_writes_under(monkeypatch, folder: Path, error: int):
    """Make every creation of a file or folder under `folder` fail with `error` (a read-only
    folder even for root, or a full disk)."""
    real_open, real_mkdir = os.open, os.mkdir

    def inside(path) -> bool:
        return Path(os.path.abspath(path)).is_relative_to(folder)

    def fake_open(path, flags, *args, **kwargs):
        if flags & os.O_CREAT and inside(path):
            raise OSError(error, os.strerror(error), str(path))
        return real_open(path, flags, *args, **kwargs)

    def fake_mkdir(path, *args, **kwargs):
        if inside(path):
            raise OSError(error, os.strerror(error), str(path))
        return real_mkdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)


@pytest.mark.parametrize("command", ["optimize", "sweep"])
def test_a_read_only_folder_is_refused_before_computing(tmp_path, monkeypatch, command):
    out = tmp_path / "readonly"
    out.mkdir()
    _refuse_writes_under(monkeypatch, out, errno.EROFS)
    args = ARGS if command == "sweep" else ["--no-plots"]
    started = time.perf_counter()
    result = CliRunner().invoke(main, [command, *args, "--out", str(out)])
    assert result.exit_code == 1
    assert f"output folder {out} is not writable (Read-only file system)" in result.output
    assert time.perf_counter() - started < 3  # nothing was computed
    assert list(out.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a mode-555 folder")
def test_a_mode_555_folder_is_refused_before_computing(tmp_path):
    out = tmp_path / "readonly"
    out.mkdir()
    out.chmod(0o555)
    try:
        result = CliRunner().invoke(main, ["sweep", *ARGS, "--out", str(out)])
    finally:
        out.chmod(0o755)
    assert result.exit_code == 1 and "is not writable (Permission denied)" in result.output


def test_a_full_disk_during_a_sweep_loses_nothing_finished(copy, reference, monkeypatch):
    (copy / "chunks" / CHUNKS[1]).unlink()
    (copy / "chunks" / CHUNKS[2]).unlink()
    real_fsync, calls = os.fsync, []

    def fsync(fd):  # the second chunk of this run finds the disk full
        if ".chunk-" in os.readlink(f"/proc/self/fd/{fd}"):
            calls.append(fd)
            if len(calls) == 2:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    result = CliRunner().invoke(main, ["sweep", *ARGS, "--out", str(copy)])
    assert result.exit_code == 1
    assert "No space left on device; not written: " in result.output
    assert f"chunks/{CHUNKS[2]}" in result.output and "Traceback" not in result.output
    on_disk = sorted(p.name for p in (copy / "chunks").iterdir())
    assert on_disk == CHUNKS[:2]  # the finished ones, no temporary file
    assert not (copy / "sweep.nc").exists() and not (copy / LOCK_NAME).exists()
    monkeypatch.setattr(os, "fsync", real_fsync)
    summary = run_sweep(_config(), copy, progress=False)
    assert summary["chunks_computed"] == 1 and summary["chunks_set_aside"] == []
    _assert_same_results(copy, reference)


def test_a_full_disk_while_replacing_a_folder_keeps_the_previous_one(tmp_path, monkeypatch):
    out = tmp_path / "run"
    write_directory(out, {"a.txt": b"previous"})

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match=f"No space left on device; not written: '{out}'"):
        write_directory(out, {"a.txt": b"new", "b.txt": b"more"})
    assert _tree(out) == {"a.txt": b"previous"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


# -- SIGKILL of real commands at chosen moments ---------------------------------------------

#: runs `jboom ARGS` after arming a fault: SIGKILL at a chosen moment
_KILLER = """
import os, signal, sys, threading
from pathlib import Path
import jboom._io.chunks, jboom._io.files as files
MOMENT, NAME = sys.argv[1], sys.argv[2]
def die():
    os.kill(os.getpid(), signal.SIGKILL)
real_write, real_replace = files.write_atomic, os.replace
def write_atomic(path, content):  # half the temporary file written, then killed
    if MOMENT == "write" and Path(path).name == NAME:
        temporary = Path(path).parent / f".{Path(path).name}.{files.owner_tag()}.tmp"
        temporary.write_bytes(content[: len(content) // 2])
        die()
    return real_write(path, content)
def replace(source, target):  # killed once the previous folder is moved aside
    real_replace(source, target)
    if MOMENT == "replace" and ".old-" in str(target):
        die()
real_fsync, synced = os.fsync, []
def fsync(fd):  # killed once the staging folder holds one complete file
    if MOMENT == "staging" and ".partial-" in os.readlink(f"/proc/self/fd/{fd}"):
        synced.append(fd)
        if len(synced) == 2:
            die()
    real_fsync(fd)
files.write_atomic = jboom._io.chunks.write_atomic = write_atomic
os.replace, os.fsync = replace, fsync
if MOMENT == "compute":  # killed while the optimizer compiles
    import jboom._studies.optimize_run as run
    real_optimize = run.optimize
    def optimize(config):
        threading.Timer(float(NAME), die).start()
        return real_optimize(config)
    run.optimize = optimize
from jboom.cli.main import main
main(sys.argv[3:])
"""


def _killed(moment: str, name: str, args) -> None:
    done = subprocess.run(
        [sys.executable, "-c", _KILLER, moment, name, *args],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == -signal.SIGKILL, done.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.parametrize("name", [CHUNKS[1], "sweep.nc", "summary.json"])
def test_a_sweep_killed_while_writing_resumes_to_the_same_results(reference, tmp_path, name):
    out = tmp_path / "killed"
    _killed("write", name, ["sweep", *ARGS, "--out", str(out)])
    assert (out / LOCK_NAME).exists()  # left by the dead process
    leftovers = [p for p in out.rglob(f".{name}.*.tmp")]
    assert len(leftovers) == 1
    if name != "summary.json":
        assert not (out / "sweep.nc").exists()
    with (
        pytest.raises(Exception, match="no sweep dataset")
        if name != "summary.json"
        else (contextlib.nullcontext())
    ):
        load_sweep(out)
    result = CliRunner().invoke(main, ["sweep", *ARGS, "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["resumed"] and summary["chunks_computed"] == (2 if name == CHUNKS[1] else 0)
    assert "took over the lock left by jboom sweep" in result.stderr
    assert not leftovers[0].exists() and not (out / LOCK_NAME).exists()
    _assert_same_results(out, reference)


@pytest.mark.slow
def test_optimize_killed_while_computing_or_writing_loses_no_result(tmp_path):
    out = tmp_path / "run"
    args = ["optimize", "--n-control", "8", "--duration", "0.5", "--no-plots", "--out", str(out)]
    assert CliRunner().invoke(main, args).exit_code == 0
    previous = _tree(out)
    _killed("compute", "2", args)
    assert _tree(out) == previous and sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    _killed("staging", "", args)
    assert _tree(out) == previous
    (staging,) = tmp_path.glob(".run.partial-*")  # left by the dead process
    _killed("replace", "", [a if a != "0.5" else "0.6" for a in args])
    assert not staging.exists()  # cleaned by the next run
    assert not out.exists()  # killed between the two renames: the previous folder is aside
    result = CliRunner().invoke(main, [*(a if a != "0.5" else "0.6" for a in args), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["duration"] == 0.6
    assert json.loads((out / "config.json").read_text())["duration"] == 0.6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no leftovers


@pytest.mark.slow
def test_two_concurrent_sweeps_into_one_folder(reference, tmp_path):
    out = tmp_path / "shared"
    first = subprocess.Popen(
        [sys.executable, "-m", "jboom.cli", "sweep", *ARGS, "--out", str(out), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while lock_holder(out) is None:
        assert first.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    code, jax_imported, stderr = _cli_without_jax(["sweep", *ARGS, "--out", str(out)])
    assert code == 1 and not jax_imported
    assert f"in use by a running jboom sweep (pid {first.pid}" in stderr
    stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["chunks_computed"] == 3 and summary["ok"] == 3
    _assert_same_results(out, reference)
