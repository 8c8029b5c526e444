"""Sweeps on a real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1.

The workers run in a temporary directory of their own, and cannot read the client's files: where the
machine allows it they run in a mount namespace in which an empty tmpfs covers every test's directory;
elsewhere an audit hook in each worker refuses to open anything there. A probe checks that either way.
The experiment and bootstrap runs on the cluster must write the same files as ``--jobs 1``, also when one
worker is killed in the middle of a run. (Tests run in file order: the kill is last.)
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import dask
import pytest
import yaml

from predictors.errors import BadInput
from predictors.io import config_path, read_json
from predictors.sweep import (WORKER_CONFIG, Piece, PieceFailed, Sweep, comparable_outputs, pack_directory,
                              unpacked, write_directory)
from tests._viewer_data import free_port
from tests.conftest import run_cli

DASK = str(Path(sys.executable).parent / "dask")

AUDIT_HOOK = '''
import os, sys
ROOT = {root!r}
def _refuse(event, args):
    if event in ("open", "os.listdir", "os.scandir") and args and isinstance(args[0], (str, bytes, os.PathLike)):
        path = os.path.abspath(os.fsdecode(args[0]))
        if path == ROOT or path.startswith(ROOT + os.sep):
            raise PermissionError(f"this worker may not read the client's files: {{path}}")
sys.addaudithook(_refuse)
'''


@dataclass
class Cluster:
    address: str
    workers: dict[str, subprocess.Popen]
    isolation: str  # "mount namespace" or "audit hook"
    client_root: Path


def _can_unshare() -> bool:
    probe = subprocess.run(["unshare", "--mount", "--propagation", "private", "true"], capture_output=True)
    return probe.returncode == 0


def _kill(process: subprocess.Popen) -> None:
    """End a process we started and everything it started (its own session)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):
    client_root = tmp_path_factory.getbasetemp().resolve()  # every test's files are under it
    workdir = Path(tempfile.mkdtemp(prefix="pushtrack-cluster-"))  # neither the project's nor the client's
    assert not workdir.is_relative_to(client_root)
    address = f"tcp://127.0.0.1:{free_port()}"
    logs = {name: open(workdir / f"{name}.log", "w") for name in ("scheduler", "a", "b")}
    processes: dict[str, subprocess.Popen] = {}
    isolation = "mount namespace" if _can_unshare() else "audit hook"
    try:
        processes["scheduler"] = subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
            cwd=workdir, stdout=logs["scheduler"], stderr=subprocess.STDOUT, start_new_session=True)
        for name in ("a", "b"):
            argv = [DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--name", name,
                    "--no-dashboard", "--local-directory", str(workdir / name),
                    "--preload-nanny", "predictors.sweep_nanny"]
            if isolation == "mount namespace":  # an empty tmpfs over the client's files, in the worker's view
                argv = ["unshare", "--mount", "--propagation", "private", "sh", "-c",
                        'mount -t tmpfs tmpfs "$0" && exec "$@"', str(client_root), *argv]
            else:
                hook = workdir / f"refuse_{name}.py"
                hook.write_text(AUDIT_HOOK.format(root=str(client_root)))
                argv += ["--preload", str(hook)]
            # the pieces' temporary directories in the worker's own, removed below even when a kill skipped
            # the piece's clean-up
            (workdir / name / "tmp").mkdir(parents=True)
            processes[name] = subprocess.Popen(argv, cwd=workdir, stdout=logs[name], stderr=subprocess.STDOUT,
                                               start_new_session=True,
                                               env={**os.environ, "TMPDIR": str(workdir / name / "tmp")})
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield Cluster(address, {k: v for k, v in processes.items() if k != "scheduler"}, isolation, client_root)
    finally:
        for process in processes.values():
            _kill(process)
        for log in logs.values():
            log.close()
        shutil.rmtree(workdir, ignore_errors=True)


# -- the cluster is what it should be ---------------------------------------------------------------------


def test_the_workers_cannot_read_the_clients_files(cluster, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("the client's")
    with Sweep(jobs=1) as here:
        assert here.run([Piece("read here", Path.read_bytes, (secret,))]) == [b"the client's"]
    with Sweep(scheduler=cluster.address) as sweep, pytest.raises(PieceFailed, match="'read on a worker' failed"):
        sweep.run([Piece("read on a worker", Path.read_bytes, (secret,))])


def test_the_pieces_run_on_both_workers_with_pushtracks_worker_settings(cluster):
    with Sweep(scheduler=cluster.address) as sweep:
        # a piece is a function a worker (and the scheduler) can import: not this test module's
        pids = [int(out) for out in sweep.run([Piece(f"pid {i}", subprocess.check_output,
                                                     (["sh", "-c", "sleep 0.3; echo $PPID"],)) for i in range(6)])]
        env = sweep.run([Piece(f"env {i}", os.getenv, ("MALLOC_TRIM_THRESHOLD_",)) for i in range(4)])
        profiling = sweep.run([Piece(f"profile {i}", dask.config.get, ("distributed.worker.profile.enabled",))
                               for i in range(4)])
    assert os.getpid() not in pids and len(set(pids)) == 2
    # predictors.sweep_nanny took the variable out (it made pieces 3x slower) and handed the workers its
    # settings through the nanny (the stack sampling cost the pieces CPU)
    assert env == [None] * 4
    assert profiling == [False] * 4


def test_the_embedded_cluster_has_pushtracks_worker_settings():
    with Sweep(jobs=2) as sweep:
        got = sweep.run([Piece(f"setting {key}", dask.config.get, (key,)) for key in WORKER_CONFIG])
        env = sweep.run([Piece(f"env {i}", os.getenv, ("MALLOC_TRIM_THRESHOLD_",)) for i in range(2)])
    assert got == list(WORKER_CONFIG.values())
    assert env == [None, None]


def test_errors_cross_the_cluster(cluster):
    with Sweep(scheduler=cluster.address) as sweep:
        with pytest.raises(BadInput, match="nonexistent.json: no such file"):
            sweep.run([Piece("read a report", read_json, ("/nonexistent.json",))])
        finished = []
        failure = r"piece 'square root of -1' failed: ValueError: math domain error"
        with pytest.raises(PieceFailed, match=failure) as info:
            sweep.run([Piece("square root of 4", math.sqrt, (4.0,)), Piece("square root of -1", math.sqrt, (-1.0,))],
                      on_done=lambda i, piece, result: finished.append(result))
    assert "ValueError" in info.value.remote_traceback
    assert finished in ([], [2.0])  # whatever finished before the failure was handed over, nothing after


# -- the sweep on its own -------------------------------------------------------------------------------


def test_a_local_sweep_keeps_what_finished_before_a_piece_failed():
    finished = []
    with pytest.raises(PieceFailed, match="'second' failed: ValueError"):
        Sweep(jobs=1).run([Piece("first", math.sqrt, (9.0,)), Piece("second", math.sqrt, (-1.0,)),
                           Piece("third", math.sqrt, (16.0,))], on_done=lambda i, p, r: finished.append((p.name, r)))
    assert finished == [("first", 3.0)]


def test_a_directory_travels_as_data(tmp_path):
    (tmp_path / "trial_0007").mkdir()
    (tmp_path / "trial_0007" / "meta.json").write_text("{}")
    (tmp_path / "trial_0007" / "video.mp4").write_bytes(b"\x00\x01")
    data = pack_directory(tmp_path / "trial_0007", hollow=("video.mp4",))
    assert data.name == "trial_0007" and data.files == {"meta.json": b"{}", "video.mp4": b""}
    with unpacked(data) as path:
        assert path.name == "trial_0007" and (path / "meta.json").read_text() == "{}"
    assert not path.exists()
    write_directory(data, tmp_path / "copy")
    assert sorted(p.name for p in (tmp_path / "copy").iterdir()) == ["meta.json", "video.mp4"]


def test_sweep_options_are_checked(monkeypatch, tmp_path):
    with pytest.raises(BadInput, match="jobs: must be at least 1"):
        Sweep(jobs=0)
    with pytest.raises(BadInput, match="scheduler: give either jobs"):
        Sweep(jobs=2, scheduler="tcp://127.0.0.1:1")
    result = run_cli("record", str(tmp_path / "set"), "--object", "box", "--trials", "2", "--jobs", "0")
    assert result.returncode == 2 and result.stderr == "pushtrack record: error: --jobs: must be at least 1, got 0\n"
    monkeypatch.setenv("PUSHTRACK_SCHEDULER", "tcp://127.0.0.1:8786")
    assert Sweep().scheduler == "tcp://127.0.0.1:8786" and Sweep(jobs=3).scheduler is None


def test_no_scheduler_there_is_bad_input(tmp_path):
    result = run_cli("record", str(tmp_path / "set"), "--object", "box", "--trials", "2", "--no-video",
                     "--scheduler", f"tcp://127.0.0.1:{free_port()}")
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "pushtrack record: error: --scheduler: no Dask scheduler answers at tcp://127.0.0.1:" in result.stderr


# -- the same files, however the sweep runs ---------------------------------------------------------------


def _small_fig9(folder: Path) -> Path:
    """configs/fig9.yaml cut down to 3 box trials of 30 steps, 2 folds and small particle counts."""
    scene = yaml.safe_load(config_path("scene.yaml").read_text())
    scene["trial"]["steps"], scene["push"]["length"] = 30, 0.1
    (folder / "scene30.yaml").write_text(yaml.safe_dump(scene))
    (folder / "small.yaml").write_text(yaml.safe_dump({
        "objects": ["box"], "trials": 3, "folds": 2, "physics_particles": 16, "scene": "scene30.yaml",
        "poe": {"n_particles": 16, "population": 8, "generations": 4, "fit_samples": 50}}))
    return folder / "small.yaml"


def test_fig9_on_the_cluster_writes_what_one_process_writes(cluster, tmp_path):
    config = _small_fig9(tmp_path)
    runs = {"here": ["--jobs", "1"], "cluster": ["--scheduler", cluster.address]}
    for name, where in runs.items():
        result = run_cli("experiment", "fig9", "--config", str(config), "--out", name, *where, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    here, there = comparable_outputs(tmp_path / "here"), comparable_outputs(tmp_path / "cluster")
    assert len([k for k in here if k.endswith("meta.json")]) == 6  # 3 real and 3 virtual trials
    assert here.keys() == there.keys() and here == there
    assert "experiment fig9 [" in result.stderr and " 47/47 " in result.stderr  # 2 x 3 recorded, 2 x 3 features,
    # 2 x 2 trainings, 2 x 2 fits, 9 x 3 predictions: counted as they finished on the cluster


def test_transfer_on_the_cluster_writes_what_one_process_writes(cluster, tmp_path):
    _small_fig9(tmp_path)
    (tmp_path / "transfer.yaml").write_text(yaml.safe_dump({
        "transfer_train": ["box"], "transfer_test": ["tallbox"], "transfer_train_trials": 3,
        "transfer_test_trials": 2, "physics_particles": 16, "scene": "scene30.yaml",
        "poe": {"n_particles": 16, "population": 8, "generations": 4, "fit_samples": 50}}))
    for name, where in {"here": ["--jobs", "1"], "cluster": ["--scheduler", cluster.address]}.items():
        result = run_cli("experiment", "transfer", "--config", "transfer.yaml", "--out", name, *where, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    here, there = comparable_outputs(tmp_path / "here"), comparable_outputs(tmp_path / "cluster")
    assert {"transfer.json", "transfer.md", "transfer.png"} <= here.keys()
    assert here == there
    report = json.loads((tmp_path / "here" / "transfer.json").read_text())
    assert report["n_train_trials"] == 3 and report["objects"]["tallbox"]["n_trials"] == 2


def test_evaluate_on_the_cluster_reports_what_one_process_reports(cluster, tmp_path):
    """The committed sample set (copied where the workers cannot see it) has video, which evaluate's pieces
    leave behind: no predictor reads it."""
    sample = shutil.copytree(Path(__file__).resolve().parents[1] / "recordings" / "sample", tmp_path / "sample")
    reports = {}
    for name, where in {"here": ["--jobs", "1"], "cluster": ["--scheduler", cluster.address]}.items():
        result = run_cli("evaluate", str(sample), "--predictor", "engine", "--json", str(tmp_path / f"{name}.json"),
                         *where)
        assert result.returncode == 0, result.stderr
        reports[name] = comparable_outputs(tmp_path)[f"{name}.json"]
    assert {"trial_0000", "trial_0001", "trial_0002"} <= {Path(r["trial"]).name for r in reports["here"]["per_trial"]}
    assert reports["here"]["n_trials"] == 3 and reports["here"] == reports["cluster"]


BOOTSTRAP = ["--rounds", "1", "--holdout", "1", "--particles", "20", "--seed", "5"]


@pytest.fixture(scope="module")
def bootstrap_here(short_video_set: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bootstrap") / "here"
    result = run_cli("bootstrap", str(short_video_set), *BOOTSTRAP, "--jobs", "1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def test_bootstrap_on_the_cluster_writes_what_one_process_writes(cluster, short_video_set, bootstrap_here, tmp_path):
    out = tmp_path / "cluster"
    result = run_cli("bootstrap", str(short_video_set), *BOOTSTRAP, "--scheduler", cluster.address, "--out", str(out))
    assert result.returncode == 0, result.stderr
    here, there = comparable_outputs(bootstrap_here), comparable_outputs(out)
    assert "round_1/model.npz" in here and "round_0/tracks/trial_0000/object.txt" in here
    assert here.keys() == there.keys() and here == there


def test_a_worker_killed_in_the_middle_of_a_run(cluster, short_video_set, bootstrap_here, tmp_path):
    """Worker b dies while both workers are tracking: its pieces run again on a, the files are the same."""
    out = tmp_path / "killed"
    run = subprocess.Popen([sys.executable, "-m", "pushtrack.cli", "bootstrap", str(short_video_set), *BOOTSTRAP,
                            "--scheduler", cluster.address, "--out", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(50):  # the first piece has finished: the others are under way on both workers
        first = run.stderr.readline()
        if first.startswith("bootstrap [") or not first:
            break
    assert first.startswith("bootstrap [") and " 1/" in first, first
    _kill(cluster.workers["b"])
    stdout, stderr = run.communicate(timeout=600)
    assert run.returncode == 0, stderr
    assert cluster.workers["b"].poll() is not None
    from distributed import Client

    with Client(cluster.address, timeout="30s") as client:  # the scheduler saw it go: one worker did the rest
        assert [w["name"] for w in client.scheduler_info()["workers"].values()] == ["a"]
    assert comparable_outputs(out) == comparable_outputs(bootstrap_here)
