"""Run an engine program as a subprocess: timeout, live progress, log kept, errors verbatim."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable, Optional, Sequence

from .base import RunFailed, check_timeout

__all__ = ["ProcessOutcome", "run_program"]


class ProcessOutcome:
    """What :func:`run_program` saw: exit code, wall time, the output kept in memory (tail)."""

    def __init__(self, returncode, wall_time, tail, timed_out, log_path, command):
        self.returncode = returncode
        self.wall_time = wall_time
        self.tail = tail
        self.timed_out = timed_out
        self.log_path = log_path
        self.command = command


def run_program(command: Sequence[str], cwd: str | os.PathLike, log_path: str | os.PathLike,
                timeout: Optional[float] = None, on_line: Optional[Callable[[str], None]] = None,
                env: Optional[dict] = None, tail_lines: int = 200) -> ProcessOutcome:
    """Run ``command`` in ``cwd``, writing its merged standard output and error to
    ``log_path`` line by line and calling ``on_line`` for each line (progress parsing).

    On a timeout the whole process group is killed and :class:`RunFailed` is raised with the
    last lines of output.  A non-zero exit code is returned, not raised: the caller knows how
    to extract the program's own error text from its log.
    """
    timeout = check_timeout(timeout)
    cwd = Path(cwd)
    log_path = Path(log_path)
    tail: deque[str] = deque(maxlen=tail_lines)
    t0 = time.perf_counter()
    try:
        proc = subprocess.Popen(list(command), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, text=True, errors="replace", bufsize=1,
                                start_new_session=True, env=env)
    except FileNotFoundError as exc:
        raise RunFailed(f"cannot start {command[0]!r}: {exc}") from exc
    timed_out = threading.Event()

    def killer():
        timed_out.set()
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    timer = threading.Timer(timeout, killer) if timeout is not None else None
    if timer:
        timer.daemon = True
        timer.start()
    callback_error: list[BaseException] = []
    try:
        with open(log_path, "w") as log:
            assert proc.stdout is not None
            for line in proc.stdout:
                log.write(line)
                log.flush()
                tail.append(line.rstrip("\n"))
                if on_line is not None and not callback_error:
                    try:
                        on_line(line.rstrip("\n"))
                    except BaseException as exc:  # a progress callback must not hang the run
                        callback_error.append(exc)
                        try:
                            os.killpg(proc.pid, signal.SIGKILL)
                        except ProcessLookupError:
                            pass
        rc = proc.wait()
    finally:
        if timer:
            timer.cancel()
        if proc.poll() is None:  # pragma: no cover - interrupted
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
    wall = time.perf_counter() - t0
    if callback_error:
        raise callback_error[0]
    if timed_out.is_set():
        raise RunFailed(f"{Path(command[0]).name} timed out after {timeout:g} s (wall time) and was killed",
                        returncode=None, log_path=log_path, engine_error="\n".join(list(tail)[-20:]))
    return ProcessOutcome(rc, wall, list(tail), False, log_path, list(command))
