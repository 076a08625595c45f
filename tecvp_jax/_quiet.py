"""Keep dependencies' noise off the user's terminal and out of the working directory: the two lines that
``mujoco.mjx`` prints on every import where NVIDIA Warp is not installed (``install``), and MuJoCo's warnings,
which it would append to ``MUJOCO_LOG.TXT`` in the working directory (``mujoco_warnings``).

``mujoco/mjx/warp/__init__.py`` tries ``import warp`` and the bundled ``mujoco_warp`` and, when they fail,
``print``s (to stdout, not through ``logging`` or ``warnings``)::

    Failed to import warp: No module named 'warp'
    Failed to import mujoco_warp: No module named 'warp'

This project never uses the Warp back end, so on a machine without Warp those two lines are noise that a
user reads as an error. ``install()`` (run by ``tecvp_jax.configure()``) adds an import hook that runs that one
module with stdout captured and then prints everything it printed except exactly those two lines: a
different message (Warp installed but broken, say) still shows, and so does every warning and error of
every other module. Nothing is imported until ``mujoco.mjx`` itself is.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import io
import sys

NOISY_MODULE = "mujoco.mjx.warp"
WARP_ABSENT_LINES = frozenset({
    "Failed to import warp: No module named 'warp'",
    "Failed to import mujoco_warp: No module named 'warp'",
})


def without_warp_absent_lines(text: str) -> str:
    """``text`` without the lines that only say Warp is not installed.

    Args:
      text: what ``mujoco.mjx.warp`` printed (any number of lines).

    Returns:
      ``text`` without the lines equal to one of ``WARP_ABSENT_LINES``; every other line kept, in order, with
      its line ending.
    """
    return "".join(line for line in text.splitlines(keepends=True) if line.rstrip("\n") not in WARP_ABSENT_LINES)


class _QuietLoader(importlib.abc.Loader):
    """Runs the wrapped loader's module with stdout captured, then forwards all but the Warp-absent lines."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        captured = io.StringIO()
        try:
            with contextlib.redirect_stdout(captured):
                self.loader.exec_module(module)
        finally:
            sys.stdout.write(without_warp_absent_lines(captured.getvalue()))


class _QuietFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != NOISY_MODULE:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


def install() -> None:
    """Put the hook first on ``sys.meta_path`` (once); a no-op if the module is already imported."""
    if NOISY_MODULE in sys.modules or any(isinstance(f, _QuietFinder) for f in sys.meta_path):
        return
    sys.meta_path.insert(0, _QuietFinder())


@contextlib.contextmanager
def mujoco_warnings(limit: int = 100):
    """Route MuJoCo's warnings here while the block runs, instead of ``MUJOCO_LOG.TXT`` in the working directory.

    The handler is installed with ``mujoco.set_mju_user_warning`` and the previous one restored when the block
    ends, however it ends. When the block ends normally after at least one warning, one ``tecvp: warning:``
    line (the count and the first warning) is printed on stderr.

    Args:
      limit: the most warnings kept as text (all of them are counted).

    Yields:
      A list of the first ``limit`` warnings, each on one line and cut to 200 characters; its ``count``
      attribute is the number of warnings seen so far.
    """
    import mujoco  # lazy: MuJoCo only once MUJOCO_GL is set (cli.main sets it after configure()); base stays MuJoCo-free

    class Seen(list):
        count = 0

    seen = Seen()

    def keep(text):
        seen.count += 1
        if len(seen) < limit:
            seen.append(" ".join(str(text).split())[:200])

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(keep)
    try:
        yield seen
    finally:
        mujoco.set_mju_user_warning(previous)
    if seen.count:
        print(f"tecvp: warning: MuJoCo warned {seen.count} time{'s' if seen.count > 1 else ''} (first: {seen[0]})",
              file=sys.stderr)
