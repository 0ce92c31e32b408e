"""A node executable as a child process: its output in a log file, stopped as Ctrl-C stops it.

One definition for the stack runner (:class:`m3imic_bringup.stack.NodeProcess`, which finds the
executable through the ament index) and the tests' launcher (``tests/rosutil.py``, which finds it
in the install folder). Standard library only, like ``ros_args`` and ``ros_domain``: the tests
load it by file path, so every package's tests can start nodes without m3imic_bringup on the path.
"""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path


class NodeProcess:
    """``cmd`` run in its own session (a signal sent to pytest or the demo does not reach it)."""

    def __init__(
        self, cmd: list[str], *, name: str, log_dir: Path, env: dict, cwd: Path | None = None
    ) -> None:
        self.cmd = list(cmd)
        self.name = name
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f"{name}.log"
        self._log = open(self.log_path, "wb")
        self._log.write(("$ " + " ".join(self.cmd) + "\n").encode())
        self._log.flush()
        self.proc = subprocess.Popen(
            self.cmd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=None if cwd is None else str(cwd),
            start_new_session=True,
        )
        self.returncode: int | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        """Everything the node printed so far (also after :meth:`stop`)."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (what Ctrl-C and ``ros2 launch`` send), then SIGTERM, then SIGKILL; the exit code."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                self.proc.send_signal(sig)
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                break
        self.returncode = self.proc.wait()
        if not self._log.closed:
            self._log.close()
        return self.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
