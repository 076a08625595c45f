"""docs/testing.md's example runs as written (its python block is written to a file and collected by pytest)."""

from __future__ import annotations

import os
import re
import sys

from _progress import run_with_hang_guard

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_documented_example_passes(tmp_path):
    text = open(os.path.join(ROOT, "docs", "testing.md"), encoding="utf-8").read()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1
    path = tmp_path / "test_eq8.py"
    path.write_text(blocks[0], encoding="utf-8")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}  # each test's dot as it comes: progress for the hang guard
    done = run_with_hang_guard([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(path)],
                               env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "3 passed" in done.stdout, done.stdout[-2000:]
