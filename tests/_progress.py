"""Waiting on a child process without a total deadline, so that the tests hold on a busy machine.

A test that runs a job in a child process waits for it as long as the child makes progress: every byte it
writes to stdout or stderr counts. Only a child that writes nothing for ``IDLE_S`` seconds is taken for hung:
it is killed with everything in its process group, and the test fails with its last lines. A busy host makes
a job slower, not silent, so a job that prints a line per phase or chunk never reaches the guard in normal
work, however long it takes in all; a job that prints nothing until it ends has ``IDLE_S`` in all.

``run_with_hang_guard`` runs a command to its end; ``Child`` (a context manager) is for a test that acts on
the child while it runs (waits for a file, sends a signal). ``tests/test_progress.py`` checks both, and that
no test waits under a total deadline.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import threading
import time
from typing import Callable, NamedTuple

# The no-progress interval [s] after which a child is taken for hung: no phase of any test's job (the longest:
# one MJX compile or one Ray cluster step, about 60 s on a quiet 2-core machine) comes near it, even a few times
# slower on a loaded one.
IDLE_S = 600.0
POLL_S = 0.05  # how often a wait looks at the child and its condition [s]
TAIL_CHARS = 3000  # how much of each stream a hung child's report shows


class Hung(AssertionError):
    """A child wrote nothing for its idle interval: it was killed (with its process group)."""


class Finished(NamedTuple):
    """What a child left: its exit status (negative: the signal that ended it) and its whole output."""

    returncode: int
    stdout: str
    stderr: str


def echo_lines(stream, prefix: str = "") -> Callable[[str], None]:
    """An ``echo`` for ``Child``: each line of the child's output written to ``stream`` with ``prefix``, flushed
    (a child of a child passes its progress up this way, and pytest shows it with a failure)."""
    def echo(line: str) -> None:
        stream.write(prefix + line + "\n")
        stream.flush()
    return echo


class Child:
    """A child process whose stdout and stderr are read as they come, with a guard against a hang.

    Args:
      cmd: the command (argv list).
      idle_s: seconds without a byte of output after which a wait takes the child for hung (``Hung``).
      echo: called with each line of output (stdout and stderr alike, without its newline), as it comes.
      env: the child's environment (default: this process's).
      cwd: the child's working folder.

    The child gets no stdin and a process group of its own, which a hang (and leaving the ``with`` block while
    it still runs) kills whole. ``pid``, ``poll``, ``send_signal`` and ``returncode`` are ``subprocess.Popen``'s.
    """

    def __init__(self, cmd, idle_s: float = IDLE_S, echo: Callable[[str], None] | None = None, env=None,
                 cwd=None):
        self.cmd = [str(part) for part in cmd]
        self.idle_s = float(idle_s)
        self._echo = echo
        self._data = {"stdout": bytearray(), "stderr": bytearray()}
        self._lock = threading.Lock()
        self._last_output = time.monotonic()
        self._proc = subprocess.Popen(self.cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, env=env, cwd=cwd, start_new_session=True)
        self.pid = self._proc.pid
        self._readers = [threading.Thread(target=self._read, args=(name, pipe), daemon=True)
                         for name, pipe in (("stdout", self._proc.stdout), ("stderr", self._proc.stderr))]
        for reader in self._readers:
            reader.start()

    def _read(self, name: str, pipe) -> None:
        partial = b""
        while True:
            data = os.read(pipe.fileno(), 65536)
            if not data:
                break
            with self._lock:
                self._data[name] += data
                self._last_output = time.monotonic()
            if self._echo is not None:
                *lines, partial = (partial + data).split(b"\n")
                for line in lines:
                    self._echo(line.decode("utf-8", "replace").rstrip("\r"))
        if self._echo is not None and partial:
            self._echo(partial.decode("utf-8", "replace"))
        pipe.close()

    # -------------------------------------------------------------- Popen's

    @property
    def returncode(self):
        return self._proc.returncode

    def poll(self):
        return self._proc.poll()

    def send_signal(self, signum: int) -> None:
        self._proc.send_signal(signum)

    # -------------------------------------------------------------- waits

    def output(self) -> tuple[str, str]:
        """(stdout, stderr) as read so far, decoded as UTF-8 (bad bytes replaced)."""
        with self._lock:
            return tuple(self._data[name].decode("utf-8", "replace") for name in ("stdout", "stderr"))

    def _guard(self, what: str) -> None:
        """Raise ``Hung`` (the child's process group killed) if the child has been silent for ``idle_s``."""
        with self._lock:
            silent = time.monotonic() - self._last_output
        if silent <= self.idle_s:
            return
        self.kill_group()
        stdout, stderr = self.output()
        raise Hung(f"{shlex.join(self.cmd)[:300]}: no output for {silent:.0f} s while {what}: taken for hung and "
                   f"killed\n--- the end of its stderr:\n{stderr[-TAIL_CHARS:]}\n--- the end of its stdout:\n"
                   f"{stdout[-TAIL_CHARS:]}")

    def until(self, condition: Callable[[], bool], what: str = "waiting for a condition") -> bool:
        """Wait until ``condition()`` holds (looked at every ``POLL_S``) while the child runs.

        Returns:
          ``True`` once it holds; ``False`` if the child ended first and it does not hold then.

        Raises:
          Hung: the child wrote nothing for ``idle_s`` meanwhile (it is killed).
        """
        while True:
            if condition():
                return True
            if self._proc.poll() is not None:
                return bool(condition())
            self._guard(what)
            time.sleep(POLL_S)

    def wait(self, what: str = "waiting for it to end") -> Finished:
        """Wait until the child has ended and its output is read to the end; returns ``Finished``.

        Raises:
          Hung: the child (or a process holding its output open) wrote nothing for ``idle_s`` (all killed).
        """
        while self._proc.poll() is None or any(reader.is_alive() for reader in self._readers):
            self._guard(what)
            time.sleep(POLL_S)
        return Finished(self._proc.returncode, *self.output())

    def kill_group(self) -> None:
        """SIGKILL the child's process group (the child and all it started that did not leave the group)."""
        try:
            os.killpg(self._proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._proc.wait()

    def __enter__(self) -> Child:
        return self

    def __exit__(self, *exc) -> None:
        if self._proc.poll() is None:  # the test failed or was interrupted while the child ran
            self.kill_group()


def run_with_hang_guard(cmd, idle_s: float = IDLE_S, echo: Callable[[str], None] | None = None, env=None,
                        cwd=None) -> Finished:
    """Run ``cmd`` to its end, reading its output as it comes, with no total time limit.

    Args:
      cmd: the command (argv list).
      idle_s: seconds without a byte of output after which the child is taken for hung.
      echo: called with each line of output as it comes (e.g. ``echo_lines(sys.stderr, "  ")``).
      env: the child's environment (default: this process's).
      cwd: the child's working folder.

    Returns:
      ``Finished(returncode, stdout, stderr)`` (also unpacks as a tuple).

    Raises:
      Hung: the child wrote nothing for ``idle_s``; it and its process group are killed.
    """
    with Child(cmd, idle_s=idle_s, echo=echo, env=env, cwd=cwd) as child:
        return child.wait()
