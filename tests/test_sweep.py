"""Sweeps over eta x seeds: local processes and Ray; a second invocation skips finished runs."""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import as_from_a_terminal, err_lines, in_its_own_group, run_main, tiny_args

from chac.cli import main
from chac.config import ConfigError
from chac.tools.sweep import parse_etas, parse_seeds

TINY = tiny_args()


def sweep(sweep_dir: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "chac.cli",
            "sweep",
            "--sweep-dir",
            str(sweep_dir),
            "--workers",
            "2",
            *TINY,
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )


def progress_rows(run: Path) -> list[dict[str, str]]:
    with open(run / "progress.csv") as f:
        return list(csv.DictReader(f))


def epochs_of(run: Path) -> list[str]:
    return [row["epoch"] for row in progress_rows(run)]


@pytest.mark.slow
def test_a_sweep_does_not_wipe_a_run_whose_latest_checkpoint_was_deleted(tmp_path):
    """Finished epochs without latest.pt (deleted to save disk): one line, and the run stays."""
    assert sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "1").returncode == 0
    (run,) = [d for d in tmp_path.iterdir() if d.is_dir()]
    (run / "checkpoints" / "latest.pt").unlink()
    (run / "NOTES.txt").write_text("my notes")
    again = sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "2")
    assert again.returncode == 2 and len(again.stderr.strip().splitlines()) == 1, again.stderr
    assert "holds finished epochs but no checkpoints/latest.pt" in again.stderr
    assert (run / "NOTES.txt").read_text() == "my notes" and epochs_of(run) == ["1"]
    assert (run / "checkpoints" / "best.pt").is_file()


def _rows_without_time(run: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in progress_rows(run)]


@pytest.mark.slow
def test_a_ray_sweep_trains_as_a_local_one_in_a_reused_worker_and_skips_what_finished(tmp_path, capsys):
    """Ray reuses a finished trial's worker for the next one (``reuse_actors``): with one worker the
    second run trains in the first's process, and both give the rows a local sweep gives. Run again,
    the Ray sweep skips both finished runs, and ``chac report`` reads what it wrote."""
    pytest.importorskip("ray")
    grid = ("--eta", "1,0.5", "--seeds", "0", "--epochs", "2", "--workers", "1")
    ray_out = sweep(tmp_path / "ray", *grid, "--backend", "ray")
    assert ray_out.returncode == 0, ray_out.stderr[-2000:]
    names = ["chac-PointFourRooms-v0__chac-eta0.5__0", "chac-PointFourRooms-v0__hac__0"]
    assert sorted(p.name for p in (tmp_path / "ray").iterdir() if p.name != "ray_results") == names
    local_out = sweep(tmp_path / "local", *grid)
    assert local_out.returncode == 0, local_out.stderr[-2000:]
    for name in names:
        rows = _rows_without_time(tmp_path / "ray" / name)
        assert len(rows) == 2 and rows == _rows_without_time(tmp_path / "local" / name), name
    # The run lock holds the PID of the process that trained: one worker process for both.
    assert len({(tmp_path / "ray" / name / ".lock").read_text() for name in names}) == 1
    again = sweep(tmp_path / "ray", *grid, "--backend", "ray")
    assert again.returncode == 0 and again.stdout.count("skipped") == 2, again.stderr[-2000:]
    capsys.readouterr()
    assert main(["report", str(tmp_path / "ray")]) == 0
    out = capsys.readouterr().out
    assert "CHAC (eta 0.5)" in out and "HAC (eta 1)" in out


def test_ray_that_cannot_start_is_one_line(monkeypatch):
    """Ray raises a bare Exception when its local node times out during start-up (seen under load)."""
    ray = pytest.importorskip("ray")
    from chac.tools import sweep as sweep_module

    def timed_out(**_):
        raise Exception("The current node timed out during startup.\nsecond line")  # noqa: TRY002

    monkeypatch.setattr(ray, "init", timed_out)
    with pytest.raises(ConfigError, match=r"^cannot start or reach Ray at local: The current node") as e:
        sweep_module.run_ray([], 1, None)
    assert "second line" not in str(e.value)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens on it once the socket is closed


@pytest.mark.slow
@pytest.mark.parametrize("address", ["127.0.0.1:{port}", "ray://127.0.0.1:{port}"])
def test_an_unreachable_ray_address_is_one_line_within_seconds(tmp_path, address):
    """An outside audit: ray.init retried an address where nothing listens for minutes."""
    pytest.importorskip("ray")
    address = address.format(port=_closed_port())
    started = time.monotonic()
    grid = ("--eta", "1", "--seeds", "0", "--epochs", "1")
    out = sweep(tmp_path, *grid, "--backend", "ray", "--ray-address", address)
    assert time.monotonic() - started < 45
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr[-2000:]
    assert f"cannot reach Ray at {address}: Connection refused" in lines[0]


def test_a_ray_address_without_the_ray_backend_is_refused_before_anything_is_made(tmp_path, capsys):
    """A red-team finding: a local sweep ignored --ray-address and ran on this machine."""
    sweep_dir = tmp_path / "sweep"
    code, err = run_main(
        ["sweep", "--sweep-dir", str(sweep_dir), *TINY, "--eta", "1", "--seeds", "0", "--ray-address", "h:1"],
        capsys,
    )
    assert code == 2 and err.strip().splitlines() == [
        "chac sweep: error: --ray-address needs --backend ray (a local sweep does not use Ray)"
    ]
    assert not sweep_dir.exists()


def test_an_unreachable_ray_address_leaves_no_sweep_directory(tmp_path, capsys):
    """A red-team finding: the sweep directory was made before Ray was reached."""
    pytest.importorskip("ray")
    sweep_dir = tmp_path / "sweep"
    address = f"127.0.0.1:{_closed_port()}"
    grid = ["--eta", "1", "--seeds", "0", "--backend", "ray", "--ray-address", address]
    code, err = run_main(["sweep", "--sweep-dir", str(sweep_dir), *TINY, *grid], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "cannot reach Ray at" in err and not sweep_dir.exists()


@pytest.mark.slow
def test_a_rerun_with_fewer_epochs_says_why_it_skips(tmp_path):
    """A red-team finding: a rerun with a smaller --epochs was skipped in silence, as if it had run."""
    grid = ("--eta", "1", "--seeds", "0", "--quiet")
    assert sweep(tmp_path, *grid, "--epochs", "2").returncode == 0
    out = sweep(tmp_path, *grid, "--epochs", "1")
    assert out.returncode == 0, out.stderr
    assert "(finished: it has 2 epochs, more than --epochs 1 asks)" in out.stdout
    assert "(finished)" in sweep(tmp_path, *grid, "--epochs", "2").stdout


def test_parse_grid():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1,1") == [1, 5]
    assert parse_etas("1,0.75,0.5") == [1.0, 0.75, 0.5]
    for bad in ("a", "3-1", "", "-2"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)
    with pytest.raises(ConfigError):
        parse_etas("1,2")


@pytest.mark.slow
def test_local_sweep_runs_the_grid_skips_finished_and_resumes_interrupted(tmp_path):
    out = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "1")
    assert out.returncode == 0, out.stderr
    runs = sorted(p.name for p in tmp_path.iterdir())
    assert runs == [
        "chac-PointFourRooms-v0__chac-eta0.5__0",
        "chac-PointFourRooms-v0__chac-eta0.5__1",
        "chac-PointFourRooms-v0__hac__0",
        "chac-PointFourRooms-v0__hac__1",
    ]
    assert out.stdout.count("     ran  ") == 4
    again = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "1")
    assert again.returncode == 0 and again.stdout.count("skipped") == 4
    # More epochs: every run is resumed from its checkpoint rather than started again.
    longer = sweep(tmp_path, "--eta", "1,0.5", "--seeds", "0-1", "--epochs", "2")
    assert longer.returncode == 0 and longer.stdout.count("resumed") == 4, longer.stdout
    for run in tmp_path.iterdir():
        assert epochs_of(run) == ["1", "2"]


@pytest.mark.slow
def test_a_run_that_never_finished_an_epoch_starts_again(tmp_path):
    stale = tmp_path / "chac-PointFourRooms-v0__hac__0"
    stale.mkdir()
    (stale / "progress.csv").write_text("epoch\n")
    out = sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "1")
    assert out.returncode == 0, out.stderr
    assert epochs_of(stale) == ["1"]


def test_bad_sweep_input_is_one_line(tmp_path, capsys):
    for args in (["--seeds", "x"], ["--eta", "2"], ["--workers", "0"]):
        code, err = run_main(
            ["sweep", "--sweep-dir", str(tmp_path / "s"), "--workers", "2", *TINY, *args], capsys
        )
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_a_sweep_over_an_unknown_env_is_one_line(tmp_path):
    """Found where the env is made, in the workers: a sweep process of its own."""
    out = sweep(tmp_path / "s", "--env", "Nope-v0", "--eta", "1", "--seeds", "0-1")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr[-2000:]


LONG = tiny_args(train_episodes=40, hidden="16,16", forward_model_hidden=16)


def _group_alive(pgid: int) -> list[int]:
    """PIDs of the processes still in process group ``pgid``."""
    alive = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                alive.append(int(entry.name))
    return alive


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_test_that_fails_mid_sweep_leaves_no_process_group_behind(tmp_path):
    """conftest's ``in_its_own_group``: a failing test's group (a stand-in for a sweep and its Ray
    cluster) is killed when the test ends, so it cannot slow the tests after it."""
    (tmp_path / "conftest.py").write_text((Path(__file__).parent / "conftest.py").read_text())
    (tmp_path / "test_inner.py").write_text(
        "from pathlib import Path\n"
        "from conftest import in_its_own_group\n"
        "def test_fails_with_its_group_running():\n"
        "    proc = in_its_own_group(['sh', '-c', 'sleep 300 & sleep 300'])\n"
        "    Path('pgid').write_text(str(proc.pid))\n"
        "    assert False\n"
    )
    inner = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", "test_inner.py"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert inner.returncode == 1 and "1 failed" in inner.stdout, inner.stdout[-2000:]
    pgid = int((tmp_path / "pgid").read_text())
    deadline = time.time() + 10
    while _group_alive(pgid) and time.time() < deadline:
        time.sleep(0.1)
    assert _group_alive(pgid) == []


def _start_sweep(sweep_dir: Path, *extra: str) -> subprocess.Popen:
    return in_its_own_group(
        [
            sys.executable,
            "-m",
            "chac.cli",
            "sweep",
            "--sweep-dir",
            str(sweep_dir),
            "--workers",
            "2",
            "--eta",
            "1,0.5",
            "--seeds",
            "0-3",
            "--epochs",
            "30",
            *LONG,
            *extra,
        ],
        preexec_fn=as_from_a_terminal,
    )


def _sweep_with_two_runs_going(tmp_path: Path, *extra: str) -> tuple[Path, subprocess.Popen]:
    """A sweep of 8 long runs, returned once both workers' first runs have checkpointed an epoch."""
    sweep_dir = tmp_path / "s"
    proc = _start_sweep(sweep_dir, *extra)
    _wait_for_runs(sweep_dir, proc, 2)
    return sweep_dir, proc


def _wait_for_runs(sweep_dir: Path, proc: subprocess.Popen, n: int) -> None:
    # Generous: on a loaded 2-core machine Ray's dozen processes took over two minutes to start.
    deadline = time.time() + 300
    while len(list(sweep_dir.glob("*/checkpoints/latest.pt"))) < n:
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.1)


def _communicate_or_dump_stacks(proc: subprocess.Popen, sweep_dir: Path, timeout: float) -> str:
    """The sweep's stderr once it exits; if it has not within ``timeout``, the sweep and each of its
    workers print their threads' stacks (chac's SIGUSR1 to the sweep, which passes it on to the
    workers) and the test fails with them, to show where it hung (seen once in about ten runs,
    cause unknown)."""
    try:
        return proc.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGUSR1)
        time.sleep(3)  # the sweep signals its workers 0.3 s apart, on a loaded machine
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        err = proc.communicate()[1]
        logs = "\n".join(f"--- {p}\n{p.read_text()[-800:]}" for p in sorted(sweep_dir.glob("*/train.log")))
        pytest.fail(f"the sweep had not exited {timeout:g} s after the signal; its stderr:\n{err}\n{logs}")


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["ctrl-c to the group", "sigterm to the parent", "hangup to the group"])
def test_one_signal_stops_the_sweep_and_leaves_no_process_behind(tmp_path, how):
    sweep_dir, proc = _sweep_with_two_runs_going(tmp_path)
    started = time.time()
    if how.startswith("ctrl-c"):
        os.killpg(proc.pid, signal.SIGINT)
    elif how.startswith("hangup"):  # a closed terminal signals its whole foreground group
        os.killpg(proc.pid, signal.SIGHUP)
    else:
        os.kill(proc.pid, signal.SIGTERM)
    err = _communicate_or_dump_stacks(proc, sweep_dir, timeout=60)
    assert time.time() - started < 60
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith("chac sweep: interrupted:")
    assert "2 stopped with a checkpoint, 6 never started" in lines[-1]
    assert len(lines) <= 2
    # No queued run started after the signal, and every worker is gone.
    assert len([d for d in sweep_dir.iterdir() if d.is_dir()]) == 2
    deadline = time.time() + 10
    while _group_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert _group_alive(proc.pid) == []
    # The same command continues: the stopped runs resume, the others start.
    logs = [p.read_text() for p in sweep_dir.glob("*/train.log")]
    assert all("epoch 1/" in log for log in logs)  # the workers' per-epoch lines


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigusr1_to_the_sweep_prints_its_stack_then_each_workers_and_the_sweep_goes_on(tmp_path):
    """kill -USR1 SWEEP_PID: the sweep's stacks, then each worker's, one after the other (not to the
    group: SIGUSR1 would end multiprocessing's resource tracker, which has no handler for it)."""
    sweep_dir, proc = _sweep_with_two_runs_going(tmp_path)
    os.kill(proc.pid, signal.SIGUSR1)
    time.sleep(3)
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    err = _communicate_or_dump_stacks(proc, sweep_dir, timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert err.count("in run_one") == 2 and "chac/training/trainer.py" in err, err[-3000:]  # both workers'
    assert "in run_local" in err  # and the sweep's own


def _spawned_workers(parent: int) -> list[int]:
    """PIDs of the multiprocessing workers (``spawn_main``) whose parent is ``parent``."""
    workers = []
    for entry in Path("/proc").iterdir():
        with contextlib.suppress(OSError, IndexError):
            if (
                entry.name.isdigit()
                and b"spawn_main" in (entry / "cmdline").read_bytes()
                and (entry / "stat").read_text().rsplit(")", 1)[1].split()[1] == str(parent)
            ):
                workers.append(int(entry.name))
    return workers


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_a_signal_while_the_workers_start_stops_the_sweep(tmp_path, sig):
    """The workers exist but have not set their handlers yet (they are importing torch): a signal
    to the group must not kill them, which broke the pool and, with the queued runs cancelled,
    hung Python 3.11's pool for good (gh-107219)."""
    sweep_dir = tmp_path / "s"
    proc = _start_sweep(sweep_dir)
    deadline = time.time() + 60
    while len(_spawned_workers(proc.pid)) < 2:
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.02)
    os.killpg(proc.pid, sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("the sweep still ran 60 s after the signal")
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "8 never started" in err, err
    deadline = time.time() + 10
    while _group_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert _group_alive(proc.pid) == []


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_sweep_under_nohup_outlives_its_terminal(tmp_path, backend):
    """``nohup chac sweep``: a SIGHUP to the whole group (Ray's processes included) stops nothing,
    and the sweep finishes."""
    if backend == "ray":
        pytest.importorskip("ray")
    sweep_dir = tmp_path / "s"
    proc = in_its_own_group(
        [
            sys.executable,
            "-m",
            "chac.cli",
            "sweep",
            "--sweep-dir",
            str(sweep_dir),
            "--workers",
            "2",
            "--backend",
            backend,
            "--eta",
            "1,0.5",
            "--seeds",
            "0",
            "--epochs",
            "2",
            *tiny_args(train_episodes=8),
        ],
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),
    )
    _wait_for_runs(sweep_dir, proc, 2)
    os.killpg(proc.pid, signal.SIGHUP)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert len(list(sweep_dir.glob("*/finished.json"))) == 2


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_do_not_outlive_a_killed_sweep(tmp_path):
    sweep_dir, proc = _sweep_with_two_runs_going(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    deadline = time.time() + 60
    while _group_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert _group_alive(proc.pid) == []
    dirs = [d for d in sweep_dir.iterdir() if d.is_dir()]
    logs = {d.name: (d / "train.log").read_text()[-300:] if (d / "train.log").exists() else "" for d in dirs}
    assert len(dirs) == 2, (proc.stderr.read() if proc.stderr else "", logs)


def _names(pids: list[int]) -> list[str]:
    names = []
    for pid in pids:
        with contextlib.suppress(OSError):
            names.append(Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:80])
    return names


RAY_AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")
"""Ray's own per-node agents: after a SIGKILL of the process that started local Ray they outlive
it by about three minutes (measured), then end by themselves; they run no chac code."""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["ctrl-c to the group", "hangup to the group", "sigkill to the parent"])
def test_a_ray_sweep_stops_on_one_signal_and_its_trials_end_with_it(tmp_path, how):
    pytest.importorskip("ray")
    sweep_dir, proc = _sweep_with_two_runs_going(tmp_path, "--backend", "ray")
    started = time.time()
    if how.startswith("sigkill"):
        os.kill(proc.pid, signal.SIGKILL)
    else:
        os.killpg(proc.pid, signal.SIGINT if how.startswith("ctrl-c") else signal.SIGHUP)
    _, err = proc.communicate(timeout=90)
    assert time.time() - started < 60  # the issue: a sweep stops within a minute
    deadline = time.time() + 60
    if not how.startswith("sigkill"):
        assert proc.returncode == 130, err
        lines = err.strip().splitlines()
        assert "Traceback" not in err and len(lines) <= 2, err
        assert "2 stopped with a checkpoint, 6 never started" in lines[-1]
        # Each running trial saved its checkpoint mid-epoch; no queued one made a run directory.
        logs = [p.read_text() for p in sweep_dir.glob("*/train.log")]
        assert len(logs) == 2 and all("interrupted: checkpoint saved after episode" in log for log in logs)
        while _group_alive(proc.pid) and time.time() < deadline:
            time.sleep(0.2)
        assert _group_alive(proc.pid) == [], _names(_group_alive(proc.pid))
    else:

        def trials() -> list[str]:
            return [n for n in _names(_group_alive(proc.pid)) if not n.startswith(RAY_AGENTS)]

        while trials() and time.time() < deadline:
            time.sleep(0.2)
        assert trials() == []
    assert len([d for d in sweep_dir.iterdir() if d.is_dir() and d.name != "ray_results"]) == 2


@pytest.mark.slow
def test_a_rerun_with_changed_options_is_refused_and_more_epochs_extend(tmp_path):
    first = sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "1")
    assert first.returncode == 0, first.stderr
    changed = sweep(
        tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "2", "--batch-size", "32", "--train-episodes", "4"
    )
    assert changed.returncode == 2
    err = changed.stderr.strip().splitlines()
    assert len(err) == 1 and "--train-episodes" in err[0] and "--batch-size" in err[0]
    run = tmp_path / "chac-PointFourRooms-v0__hac__0"
    assert epochs_of(run) == ["1"]  # nothing ran
    longer = sweep(tmp_path, "--eta", "1", "--seeds", "0", "--epochs", "2")
    assert longer.returncode == 0 and "resumed" in longer.stdout
    assert epochs_of(run) == ["1", "2"]
    assert "epochs = 2" in (run / "config.toml").read_text()  # config.toml stays true


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_a_sweep_dir_that_cannot_be_used_is_one_line(tmp_path, capsys, where):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    target = blocker if where == "a file" else blocker / "sub"
    grid = ["--eta", "1", "--seeds", "0", "--epochs", "1"]
    code, err = run_main(["sweep", "--sweep-dir", str(target), "--workers", "2", *TINY, *grid], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "cannot use --sweep-dir" in lines[0], err


@pytest.mark.slow
def test_a_sweep_file_holds_its_grid_and_the_command_line_overrides_it(tmp_path):
    from chac.tools.sweep import load_sweep_file

    path = tmp_path / "grid.toml"
    path.write_text(
        'env = "chac/PointFourRooms-v0"\nepochs = 1\n'
        f'[sweep]\neta = [1, 0.5]\nseeds = "3"\nsweep_dir = "{tmp_path / "s"}"\n'
    )
    options, grid = load_sweep_file(path)
    assert options == {"env": "chac/PointFourRooms-v0", "epochs": 1}
    assert grid == {"eta": [1.0, 0.5], "seeds": [3], "sweep_dir": str(tmp_path / "s")}
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "chac.cli",
            "sweep",
            "--config",
            str(path),
            "--workers",
            "2",
            "--eta",
            "1",
            *TINY,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    # The file's seeds and sweep directory, the command line's eta.
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["chac-PointFourRooms-v0__hac__3"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("eta = 0.25\n", "a sweep's eta values go in its [sweep] table"),
        ("seed = 4\n", "a sweep's seed values go in its [sweep] table"),
        ("[sweep]\nworkers = 2\n", "unknown key 'workers' in [sweep]"),
        ("[sweep]\neta = [2]\n", "--eta values must lie in [0, 1]"),
        ("[sweep]\nseeds = [true]\n", "[sweep] seeds must be a list or a string"),
        ("[sweep]\nsweep_dir = 3\n", "[sweep] sweep_dir must be a path"),
        ("[grid]\neta = [1]\n", "unknown table [grid]"),
    ],
)
def test_a_bad_sweep_file_is_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "grid.toml"
    path.write_text(text)
    assert main(["sweep", "--config", str(path), "--sweep-dir", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "s").exists()


def test_a_saved_run_config_can_seed_a_sweep(tmp_path):
    from chac.tools.sweep import load_sweep_file

    path = tmp_path / "config.toml"
    path.write_text(
        'chac_version = "x"\n[train]\nenv = "chac/PointFourRooms-v0"\neta = 0.5\nseed = 2\nepochs = 3\n'
    )
    options, grid = load_sweep_file(path)
    assert options == {"env": "chac/PointFourRooms-v0", "epochs": 3} and grid == {}


def test_a_sweep_refuses_a_network_too_large_before_any_worker(tmp_path, capsys, monkeypatch):
    from chac.tools import sweep

    def no_workers(*args, **kwargs):
        raise AssertionError("a worker was started")

    monkeypatch.setattr(sweep, "run_local", no_workers)
    sweep_dir = tmp_path / "s"
    args = ["sweep", "--sweep-dir", str(sweep_dir), "--eta", "1,0.5", "--seeds", "0", "--workers", "1"]
    assert main([*args, *tiny_args(), "--hidden", "200000,200000", "--epochs", "1"]) == 2
    err = err_lines(capsys)
    assert len(err) == 1 and err[0].startswith("chac sweep: error: ") and "of memory" in err[0], err
    assert "--hidden" in err[0] and not sweep_dir.exists()
