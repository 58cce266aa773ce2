"""Sweeps with real parts: a LocalCluster of two worker processes, a killed worker, Ctrl-C to
the whole process group, a `dask scheduler` and `dask worker` started here. No mocks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from errors import one_line_error
from reformation.studies.engine import cluster
from reformation.studies.study import parse_study
from reformation.studies.sweep import done_cells, read_results, sweep

BIN = Path(sys.executable).parent
STUDY = """\
[study]
scenario = "paper-linear"
laws = ["paper", "corrected"]
episodes = 3
seed = 4
[study.randomization]
position_std = 0.2
obstacle_velocity_std = 0.02
[study.grid]
"avoidance.gain" = [0.4, 0.8]
"simulation.duration" = [{duration}]
"sensing.noise_std" = [0.0, 0.01]
"""


def study_file(folder: Path, duration: float = 20.0, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(STUDY.format(duration=duration))
    return path


def without_time(table):
    return table.drop_columns(["wall_time"])


@pytest.fixture(scope="module")
def client():
    with cluster(2) as c:
        yield c


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The reference: every cell in this process, no Dask (8 cells x 3 episodes)."""
    folder = tmp_path_factory.mktemp("serial")
    report = sweep(study_file(folder), folder / "out", workers=0)
    assert (report.cells, report.ran, report.rows) == (8, 8, 24)
    return read_results(folder / "out")


def test_the_dataset_has_one_row_per_episode_and_the_named_columns(serial):
    assert serial.num_rows == 8 * 3
    names = serial.column_names
    assert names[:6] == ["cell", "law", "episode", "avoidance.gain", "simulation.duration", "sensing.noise_std"]
    for metric in ("min_clearance", "collisions", "links_broken", "recovery_time", "formation_restored",
                   "path_length", "intervention_effort", "wall_time"):
        assert metric in names
    assert serial.column("cell").to_pylist() == [c for c in range(8) for _ in range(3)]
    assert serial.column("episode").to_pylist() == [0, 1, 2] * 8
    assert serial.column("law").to_pylist()[:6] == ["paper"] * 3 + ["corrected"] * 3
    # a 20 s run ends before the obstacle arrives (it crosses near t = 40 s): no link breaks, no
    # recovery: recovery_time has no value, stored as null, not as NaN or 0
    assert serial.column("recovery_time").null_count == serial.num_rows


def test_the_rows_equal_separate_batches_of_each_cell(serial):
    from reformation.config.scenario import load_scenario
    from reformation.studies.episodes import Randomization, simulate_episodes

    rnd = Randomization(position_std=0.2, obstacle_velocity_std=0.02)
    for cell, (law, gain, noise) in {0: ("paper", 0.4, 0.0), 3: ("corrected", 0.4, 0.01),
                                     6: ("paper", 0.8, 0.01)}.items():
        s = load_scenario("paper-linear", {"avoidance.gain": gain, "simulation.duration": 20.0,
                                           "sensing.noise_std": noise}, law=law)
        ref = simulate_episodes(s, 3, seed=4, randomization=rnd).table.rows
        rows = serial.filter(serial.column("cell").to_numpy() == cell)
        assert rows.column("law").to_pylist() == [law] * 3
        for name in ("min_clearance", "min_agent_separation", "peak_formation_error", "collisions"):
            np.testing.assert_array_equal(rows.column(name).to_numpy(), ref[name], err_msg=f"cell {cell} {name}")


def test_distributed_rows_equal_serial_ones_bit_for_bit(client, serial, tmp_path):
    report = sweep(study_file(tmp_path), tmp_path / "out", client=client)
    assert report.ran == 8
    assert without_time(read_results(tmp_path / "out")).equals(without_time(serial))


def test_pandas_polars_and_pyarrow_read_the_dataset_directly(serial, tmp_path):
    pd = pytest.importorskip("pandas")
    pl = pytest.importorskip("polars")
    sweep(study_file(tmp_path), tmp_path / "out", workers=0)
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(df) == 24 and df.groupby("law")["min_clearance"].count().to_dict() == {"corrected": 12, "paper": 12}
    lf = pl.read_parquet(f"{tmp_path}/out/results.parquet/*.parquet")
    assert lf.height == 24 and lf["avoidance.gain"].unique().sort().to_list() == [0.4, 0.8]


def test_a_rerun_skips_the_cells_there_and_a_changed_study_is_refused(tmp_path):
    study = study_file(tmp_path)
    out = tmp_path / "out"
    first = sweep(study, out, workers=0)
    again = sweep(study, out, workers=0)
    assert (again.skipped, again.ran, again.rows) == (8, 0, 0)
    assert len(list((out / "results.parquet").glob("part-*.parquet"))) >= 1 and first.rows == 24
    other = study_file(tmp_path, duration=21.0, name="other.toml")
    msg = one_line_error(lambda: sweep(other, out, workers=0))
    assert "different study" in msg and "--force" in msg
    forced = sweep(other, out, workers=0, force=True)
    assert forced.ran == 8 and read_results(out).column("simulation.duration").to_pylist() == [21.0] * 24


def test_the_resolved_study_in_the_folder_resumes_the_same_study(tmp_path):
    out = tmp_path / "out"
    sweep(study_file(tmp_path), out, workers=0)
    assert sweep(out / "study.toml", out, workers=0).skipped == 8         # same fingerprint


def test_folders_a_sweep_did_not_write_are_refused(tmp_path):
    study = study_file(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("x")
    assert "notes.txt" in one_line_error(lambda: sweep(study, tmp_path / "mine", workers=0))
    assert "a file" in one_line_error(lambda: sweep(study, tmp_path / "mine" / "notes.txt", workers=0))
    assert "workers" in one_line_error(lambda: sweep(study, tmp_path / "o", workers=-1))


def test_a_worker_killed_mid_study_loses_and_duplicates_nothing(client, serial, tmp_path):
    """A longer study (60 s runs, about 0.5 s a cell), a worker SIGKILLed when the first cell is in:
    the other worker is then running a cell and the killed one holds one too."""
    before = client.run(os.getpid)
    killed = []

    def kill_one(cell):
        if not killed:
            pid = next(iter(before.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    long = study_file(tmp_path, duration=60.0)
    report = sweep(long, tmp_path / "out", client=client, on_cell=kill_one, flush_seconds=0.0)
    assert killed and report.ran == 8
    counts = done_cells(tmp_path / "out")
    assert counts == {c: 3 for c in range(8)}                              # every cell once, whole
    deadline = time.time() + 30
    while len(client.scheduler_info()["workers"]) < 2 and time.time() < deadline:
        time.sleep(0.2)
    after = client.run(os.getpid)
    assert killed[0] not in after.values()                                 # the nanny started a new one
    serial_long = sweep(long, tmp_path / "ref", workers=0)
    assert serial_long.ran == 8
    assert without_time(read_results(tmp_path / "out")).equals(without_time(read_results(tmp_path / "ref")))


def _parts(folder: Path) -> list[str]:
    res = folder / "results.parquet"
    return sorted(p.name for p in res.glob("part-*.parquet")) if res.is_dir() else []


def test_ctrl_c_leaves_complete_cells_and_a_rerun_completes_the_same_dataset(tmp_path):
    """16 full-length cells on the NumPy engine (about 0.5 s each on two workers, 4 s in all; the
    compiled engine would finish them all before the first flush); SIGINT as soon as the first
    part file is there (rows are flushed every 2 s)."""
    study = tmp_path / "study.toml"
    study.write_text(STUDY.format(duration=150.0).replace("[0.4, 0.8]", "[0.3, 0.4, 0.6, 0.8]")
                     + '"simulation.backend" = ["numpy"]\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "reformation"), "sweep", str(study), "--out", str(out), "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 60
    while not _parts(out) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)                                     # as a terminal's Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.decode().strip() == "reformation: interrupted"              # one line, no worker tracebacks
    partial = done_cells(out)
    assert 0 < len(partial) < 16 and set(partial.values()) == {3}
    assert not [p for p in (out / "results.parquet").iterdir() if p.name.startswith(".")]
    rerun = subprocess.run([str(BIN / "reformation"), "sweep", str(study), "--out", str(out), "--workers", "2"],
                           capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(partial)} cells already there" in rerun.stdout or "1 cell already there" in rerun.stdout
    whole = tmp_path / "whole"
    sweep(study, whole, workers=0)
    assert without_time(read_results(out)).equals(without_time(read_results(whole)))


def test_scheduler_joins_a_dask_scheduler_and_worker_started_here(serial, tmp_path):
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    sched = subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                              "--no-dashboard", "--scheduler-file", str(sched_file)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = None
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                                   "--no-dashboard", "--host", "127.0.0.1"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        run = subprocess.run([str(BIN / "reformation"), "sweep", str(study_file(tmp_path)), "--out",
                              str(tmp_path / "out"), "--scheduler", address], capture_output=True, text=True,
                             timeout=180)
        assert run.returncode == 0, run.stderr
        assert f"on the cluster at {address}" in run.stdout
        assert without_time(read_results(tmp_path / "out")).equals(without_time(serial))
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    run = subprocess.run([str(BIN / "reformation"), "sweep", str(study_file(tmp_path)), "--out", str(tmp_path / "o"),
                          "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach a Dask scheduler" in lines[0], run.stderr


def test_a_part_file_is_never_half_written(tmp_path):
    sweep(study_file(tmp_path), tmp_path / "out", workers=0, flush_seconds=0.0)
    parts = list((tmp_path / "out" / "results.parquet").glob("part-*.parquet"))
    assert len(parts) == 8                                                  # one per cell at flush 0
    assert sum(pq.read_metadata(p).num_rows for p in parts) == 24


def test_repeated_ctrl_c_until_exit_ends_with_130(tmp_path):
    """SIGINT every 50 ms from the first part file until the process is gone: the interrupts
    that land while the local cluster shuts down and while the interpreter exits must not
    replace the command's 130 by Python's default SIGINT status (-2), nor add tracebacks."""
    study = tmp_path / "study.toml"
    study.write_text(STUDY.format(duration=150.0) + '"simulation.backend" = ["numpy"]\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "reformation"), "sweep", str(study), "--out", str(out), "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 60
    while not _parts(out) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    sent = 0
    while proc.poll() is None and sent < 1200:
        os.killpg(proc.pid, signal.SIGINT)
        sent += 1
        time.sleep(0.05)
    _, err = proc.communicate(timeout=60)
    assert sent > 1 and proc.returncode == 130, (sent, proc.returncode, err.decode()[-2000:])
    assert err.decode().strip() == "reformation: interrupted"


def test_an_interrupt_writes_the_cells_that_finished(tmp_path):
    """KeyboardInterrupt after the third cell, with nothing flushed yet: those three are written, whole."""
    def stop(cell):
        if cell == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(study_file(tmp_path), tmp_path / "out", workers=0, on_cell=stop, flush_seconds=1e9)
    assert done_cells(tmp_path / "out") == {0: 3, 1: 3, 2: 3}
    assert sweep(study_file(tmp_path), tmp_path / "out", workers=0).skipped == 3


def test_plugin_modules_are_imported_on_every_worker(tmp_path):
    """A metric registered by --plugin: without the worker plugin the workers would not have it,
    and the dataset would lack its column."""
    (tmp_path / "my_metrics.py").write_text(
        "import reformation as rf\nfrom user_plugins.peak_speed import PeakSpeed\nrf.register_metric(PeakSpeed)\n")
    tests = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(tests), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "-m", "reformation.cli", "--plugin", "my_metrics", "sweep",
                          str(study_file(tmp_path)), "--out", str(tmp_path / "out"), "--workers", "2"],
                         capture_output=True, text=True, env=env, timeout=180)
    assert run.returncode == 0, run.stderr
    table = read_results(tmp_path / "out")
    assert "peak_speed" in table.column_names and table.column("peak_speed").null_count == 0


def test_the_progress_bar_counts_cells(tmp_path, capsys):
    sweep(study_file(tmp_path), tmp_path / "out", workers=0, progress=True)
    err = capsys.readouterr().err
    assert "sweep" in err and "8/8" in err and "cell/s" in err
