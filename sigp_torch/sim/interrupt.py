"""Ctrl-C (SIGINT) and SIGTERM during ``sigp simulate`` / ``sigp demo``.

:class:`StopSignals` turns both signals into a :class:`Stopped` exception (a
``KeyboardInterrupt``) while the episodes run; :func:`~.harness.run_benchmark`
then cancels the queued episodes, ends its worker processes and raises
:class:`~.harness.BenchmarkInterrupted` with the finished ones, which the CLI
writes marked partial (:func:`partial_fields`) before it exits with
``128 + signal`` (130 for SIGINT, 143 for SIGTERM). Once the results are
being written (:meth:`StopSignals.defer`) a signal is only recorded, so the
output is never cut short; a repeated signal is ignored (SIGKILL still works).

The partial summary compares the planners on the same episodes: it is
computed over the episode indices every planner finished
(:func:`paired_results`); the per-episode lists keep every finished episode.
"""
from __future__ import annotations

import signal
import threading
from typing import Any, Optional

__all__ = ["Stopped", "StopSignals", "run_stoppable", "exit_code", "signal_name", "paired_results",
           "unpaired_indices", "partial_fields", "partial_note"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def exit_code(signum: int) -> int:
    """The shell's convention for a process stopped by ``signum``: 128 + its number."""
    return 128 + int(signum)


def signal_name(signum: Optional[int]) -> Optional[str]:
    if signum is None:
        return None
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


class Stopped(KeyboardInterrupt):
    """Raised by :class:`StopSignals` for SIGINT or SIGTERM (``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = int(signum)


class StopSignals:
    """Context manager: SIGINT and SIGTERM raise :class:`Stopped` in the main
    thread until :meth:`defer`, after which they are only recorded.
    ``received`` is the first signal (``None`` if none came). A signal the
    process was started with ignored (``nohup``, a background job) stays
    ignored; outside the main thread nothing is installed."""

    def __init__(self) -> None:
        self.received: Optional[int] = None
        self.deferred = False
        self._old: dict = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNALS:
                old = signal.getsignal(sig)
                if old is signal.SIG_IGN:
                    continue
                self._old[sig] = old
                signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: Any) -> bool:
        for sig, old in self._old.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        self._old = {}
        return False

    def _handle(self, signum: int, frame: Any) -> None:
        if self.received is not None:  # already stopping: let the cleanup finish
            return
        self.received = int(signum)
        if not self.deferred:
            raise Stopped(signum)

    def defer(self) -> None:
        """From now on a signal is recorded, not raised (the results are being written)."""
        self.deferred = True

    def exit_code(self, rc: int) -> int:
        return exit_code(self.received) if self.received is not None else rc


def paired_results(results: dict) -> dict:
    """The episodes every planner finished (by index), per planner."""
    if not results:
        return {}
    common = set.intersection(*({r.index for r in rs} for rs in results.values()))
    return {p: [r for r in rs if r.index in common] for p, rs in results.items()}


def partial_fields(results: dict, paired: dict, episodes: int, signum: Optional[int]) -> dict:
    """The top-level keys of ``--json`` that say how complete the run is
    (``signum`` None: it finished)."""
    return {
        "partial": signum is not None,
        "stopped_by": signal_name(signum),
        "episodes_requested": int(episodes),
        "episodes_done": {p: len(rs) for p, rs in results.items()},
        "episodes_summarised": len(next(iter(paired.values()), [])),
    }


def unpaired_indices(results: dict, paired: dict) -> dict:
    """Per planner, the finished episode indices left out of the paired summary."""
    out = {}
    for p, rs in results.items():
        kept = {r.index for r in paired.get(p, [])}
        out[p] = sorted(r.index for r in rs if r.index not in kept)
    return out


def partial_note(results: dict, paired: dict, episodes: int, signum: int) -> str:
    done = ", ".join(f"{p} {len(rs)}" for p, rs in results.items())
    n = len(next(iter(paired.values()), []))
    what = "every planner finished" if len(results) > 1 else "finished"
    return (f"PARTIAL: stopped by {signal_name(signum)}; episodes finished of {episodes} requested: {done}; "
            f"the summary is over the {n} episode(s) {what}")


def run_stoppable(run: Any, **kwargs: Any) -> int:
    """``run(stop=..., **kwargs)`` (the CLI's ``_run``) under :class:`StopSignals`:
    SIGINT / SIGTERM stop the episodes, the finished ones are written marked
    partial and the exit code is 130 / 143 (128 + signal)."""
    import sys

    with StopSignals() as stop:
        try:
            rc = run(stop=stop, **kwargs)
        except Stopped as exc:  # before the episodes (or between their end and the output)
            print(f"sigp: stopped by {signal_name(exc.signum)}", file=sys.stderr)
            return exit_code(exc.signum)
    return stop.exit_code(rc)
