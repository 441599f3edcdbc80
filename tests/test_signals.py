"""Signals and output paths (issue 11).

* ``sigp simulate`` stopped by Ctrl-C (SIGINT) or SIGTERM, serial and with
  worker processes: it stops within seconds, kills its workers, writes the
  finished episodes marked partial and exits 130 / 143.
* Training stopped by SIGTERM: exit 143, ``<default_root_dir>/last.ckpt``
  written and resumable with ``--ckpt_path last``, the export target left
  as it was.
* Unwritable output paths: exit 2 with a one-line message before any work.

The signal tests run the real command lines in subprocesses; ``stderr`` is a
pseudo-terminal so the progress bar redraws after every episode and the test
can wait for the first finished episodes before it sends the signal.
"""
from __future__ import annotations

import json
import os
import pty
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

pytestmark = [pytest.mark.filterwarnings("ignore:LightningCLI.s args parameter"),
              pytest.mark.filterwarnings("ignore:(?s).*skip_none")]

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "train" / "tiny.yaml"
STOP_WITHIN_S = 10.0


# ----------------------------------------------------------------- helpers
class _PtyReader:
    """A pseudo-terminal for a child's stderr, drained by a thread."""

    def __init__(self) -> None:
        self.master, self.slave = pty.openpty()
        self._buf = bytearray()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._drain, daemon=True)

    def started(self) -> None:  # after Popen: the child holds the slave end
        os.close(self.slave)
        self._thread.start()

    def _drain(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 65536)
            except OSError:  # EIO: every holder of the slave end is gone
                break
            if not chunk:
                break
            with self._lock:
                self._buf += chunk

    def text(self) -> str:
        with self._lock:
            return self._buf.decode("utf-8", "replace")

    def close(self) -> None:
        self._thread.join(timeout=5)
        os.close(self.master)


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    env["MKL_NUM_THREADS"] = "1"
    return env


def _stat(pid: int):
    """(state, session, start time) of a live process, or None."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = raw[raw.rindex(")") + 2:].split()
    return fields[0], int(fields[3]), int(fields[19])


def _session_members(sid: int) -> dict:
    """pid -> start time of the running (not zombie) processes of session ``sid``."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None and st[1] == sid and st[0] != "Z":
                out[int(entry)] = st[2]
    return out


def _left_over(seen: dict, sid: int) -> list:
    """Processes of ``seen`` still running, plus any other member of the session."""
    alive = []
    for pid, start in seen.items():
        st = _stat(pid)
        if st is not None and st[2] == start and st[0] != "Z":
            alive.append(pid)
    return sorted(set(alive) | set(_session_members(sid)))


def _progress(text: str) -> int:
    done = [int(m.group(1)) for m in re.finditer(r"(\d+)/\d+ episodes", text)]
    return max(done, default=0)


def _kill_all(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


# ----------------------------------------------------------------- simulate
def _interrupt_simulate(tmp_path: Path, sig: int, workers: int, planners: str, *, group: bool):
    """Start a long simulate run, signal it after the first episodes, and
    return (exit code, seconds to stop, stdout, stderr, results, progress at the signal)."""
    json_path = tmp_path / "run" / "results.json"
    cmd = [sys.executable, "-m", "sigp_torch.cli", "simulate", "--scenario", "circle_crossing",
           "--planner", planners, "--episodes", "20000", "--workers", str(workers), "--json", str(json_path)]
    term = _PtyReader()
    out_file = open(tmp_path / "stdout.txt", "w+b")
    proc = subprocess.Popen(cmd, cwd=str(ROOT), env=_env(), stdout=out_file, stderr=term.slave,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    term.started()
    seen: dict = {}
    try:
        deadline = time.monotonic() + 120
        # wait for the first finished episodes
        while _progress(term.text()) < 2 * workers:
            assert proc.poll() is None, term.text()[-3000:]
            assert time.monotonic() < deadline, term.text()[-3000:]
            seen.update(_session_members(proc.pid))
            time.sleep(0.05)
        seen.update(_session_members(proc.pid))
        if workers > 1:
            assert len(seen) >= 1 + workers, seen  # the command and its workers
        at_signal = _progress(term.text())
        t0 = time.monotonic()
        if group:  # Ctrl-C in a terminal: the whole foreground process group
            os.killpg(proc.pid, sig)
        else:  # kill PID / timeout / a supervisor
            os.kill(proc.pid, sig)
        try:
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            rc = None
        stopped = time.monotonic() - t0
        # children get a moment to go after the command itself (the resource tracker exits on EOF)
        left = _left_over(seen, proc.pid)
        end = time.monotonic() + 3
        while left and time.monotonic() < end:
            time.sleep(0.1)
            left = _left_over(seen, proc.pid)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _kill_all(_left_over(seen, proc.pid))
        term.close()
    out_file.seek(0)
    stdout = out_file.read().decode()
    out_file.close()
    err = term.text()
    assert rc is not None, f"still running {60} s after the signal:\n{err[-3000:]}"
    assert not left, f"processes left after the command exited: {left}"
    results = json.loads(json_path.read_text()) if json_path.is_file() else None
    return rc, stopped, stdout, err, results, at_signal


def _check_partial(results, planners, at_signal, signame):
    assert results is not None, "no results.json written"
    assert results["partial"] is True and results["stopped_by"] == signame
    assert results["episodes_requested"] == 20000
    done = results["episodes_done"]
    blocks = results["planners"]
    assert list(blocks) == planners
    indices = {p: {e["index"] for e in blocks[p]["episodes"]} for p in planners}
    for p in planners:
        assert done[p] == len(blocks[p]["episodes"]) == len(indices[p])
    assert sum(done.values()) >= at_signal  # every episode finished before the signal is kept
    assert 0 < sum(done.values()) < 20000 * len(planners)
    # the summary compares the planners on the same episodes: those every planner finished
    paired = set.intersection(*indices.values())
    assert results["episodes_summarised"] == len(paired) > 0
    for p in planners:
        assert blocks[p]["summary"]["episodes"] == len(paired)
        assert sorted(blocks[p].get("unpaired", [])) == sorted(indices[p] - paired)


@pytest.mark.slow
@pytest.mark.parametrize("sig,group", [(signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=["sigint-group", "sigterm"])
def test_simulate_with_workers_stops_on_a_signal_and_keeps_the_finished_episodes(tmp_path, sig, group):
    planners = ["orca", "straight"]
    rc, stopped, stdout, err, results, at_signal = _interrupt_simulate(
        tmp_path, sig, 2, ",".join(planners), group=group)
    assert rc == 128 + sig, (rc, err[-3000:])
    assert stopped < STOP_WITHIN_S, stopped
    assert "Traceback" not in err, err[-3000:]
    _check_partial(results, planners, at_signal, signal.Signals(sig).name)
    # the printed table is the partial one too
    assert "PARTIAL" in stdout and "| orca |" in stdout and "| straight |" in stdout


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_serial_simulate_stops_on_a_signal_and_keeps_the_finished_episodes(tmp_path, sig):
    rc, stopped, stdout, err, results, at_signal = _interrupt_simulate(tmp_path, sig, 1, "orca", group=False)
    assert rc == 128 + sig, (rc, err[-3000:])
    assert stopped < STOP_WITHIN_S, stopped
    assert "Traceback" not in err, err[-3000:]
    _check_partial(results, ["orca"], at_signal, signal.Signals(sig).name)
    assert "PARTIAL" in stdout and "| orca |" in stdout


# ----------------------------------------------------------------- training
def _train_overrides(root: Path, export: Path) -> list:
    return [f"--trainer.default_root_dir={root}", f"--trainer.logger.init_args.save_dir={root}",
            f"--model.export_path={export}", "--trainer.enable_progress_bar=false"]


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_training_sigterm_saves_last_ckpt_exports_nothing_and_resumes(tmp_path):
    pytest.importorskip("lightning")
    root = tmp_path / "train"
    export = tmp_path / "exports" / "tiny.pt"
    export.parent.mkdir()
    export.write_bytes(b"a previous run's export")
    old_mtime = export.stat().st_mtime_ns
    cmd = [sys.executable, "-m", "training.cli", "fit", "--config", str(TINY), *_train_overrides(root, export),
           "--trainer.max_epochs=1000"]
    log = tmp_path / "train.log"
    with open(log, "wb") as sink:
        proc = subprocess.Popen(cmd, cwd=str(ROOT), env=_env(), stdout=sink, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list(root.rglob("best-*.ckpt")):  # the first epoch is done: mid-fit
            assert proc.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = log.read_text()
    assert proc.returncode == 128 + signal.SIGTERM, (proc.returncode, out[-3000:])
    last = root / "last.ckpt"
    assert last.is_file(), out[-3000:]
    assert str(last) in out
    # nothing exported: the previous run's file is untouched
    assert export.read_bytes() == b"a previous run's export" and export.stat().st_mtime_ns == old_mtime
    assert not list(export.parent.glob("*.tmp"))
    state = torch.load(last, map_location="cpu", weights_only=False)
    epoch, step = int(state["epoch"]), int(state["global_step"])
    assert step > 0 and epoch < 1000

    from training.cli import main

    cli = main(args=["fit", "--config", str(TINY), *_train_overrides(root, export),
                     f"--trainer.max_epochs={epoch + 1}", "--ckpt_path", "last"])
    assert Path(cli.trainer.ckpt_path).resolve() == last.resolve()  # resumed from it
    assert cli.trainer.global_step > step
    data = torch.load(export, map_location="cpu", weights_only=True)  # exported on completion
    assert data["meta"]["global_step"] == cli.trainer.global_step


# ----------------------------------------------------------------- output paths
def _blocker(tmp_path: Path) -> Path:
    f = tmp_path / "a_file"
    f.write_text("not a directory\n")
    return f


def _one_line_error(err: str, what: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert what in lines[0] and "Traceback" not in err


@pytest.mark.parametrize("kind", ["json-parent", "json-is-dir", "plot", "demo"])
def test_unwritable_simulate_outputs_exit_2_before_any_episode(tmp_path, monkeypatch, capsys, kind):
    from sigp_torch import cli as sigp_cli
    from sigp_torch.sim import harness

    def no_work(*a, **k):
        raise AssertionError("episodes ran before the output path was checked")

    monkeypatch.setattr(harness, "run_benchmark", no_work)
    blocker = _blocker(tmp_path)
    base = ["simulate", "--planner", "orca", "--episodes", "2", "--no-progress"]
    argv, what = {
        "json-parent": (base + ["--json", str(blocker / "sub" / "results.json")], str(blocker / "sub")),
        "json-is-dir": (base + ["--json", str(tmp_path)], str(tmp_path)),
        "plot": (base + ["--plot", str(blocker / "pics")], str(blocker / "pics")),
        "demo": (["demo", "--episodes", "2", "--no-progress", "--out", str(blocker / "demo")], str(blocker)),
    }[kind]
    assert sigp_cli.main(argv) == 2
    _one_line_error(capsys.readouterr().err, what)


@pytest.mark.parametrize("kind", ["parent", "is-dir"])
def test_unwritable_export_out_exits_2_before_loading(tmp_path, monkeypatch, capsys, kind):
    from sigp_torch import cli as sigp_cli
    from sigp_torch import export as export_mod

    def no_work(*a, **k):
        raise AssertionError("the planner was loaded before the output path was checked")

    monkeypatch.setattr(export_mod, "load_planner_for_export", no_work)
    out = _blocker(tmp_path) / "x" / "planner.pt" if kind == "parent" else tmp_path
    assert sigp_cli.main(["export", "--out", str(out)]) == 2
    _one_line_error(capsys.readouterr().err, str(out if kind == "is-dir" else out.parent))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_unwritable_training_export_path_exits_2_before_training(tmp_path, capfd):
    pytest.importorskip("lightning")
    from training.cli import main

    export = _blocker(tmp_path) / "sub" / "tiny.pt"
    with pytest.raises(SystemExit) as info:
        main(args=["fit", "--config", str(TINY), *_train_overrides(tmp_path / "train", export)])
    assert info.value.code == 2
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if "export_path" in ln]
    assert len(lines) == 1 and str(export.parent) in lines[0] and "Traceback" not in err, err
    assert not list(tmp_path.rglob("*.ckpt")) and not list(tmp_path.rglob("metrics.csv"))  # no training
