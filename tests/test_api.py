"""The README's Python-API example, run as written (from a folder that has the repository's configs)."""

from __future__ import annotations

import contextlib
import io
import os
import re

import numpy as np
import pytest

import tecvp_jax

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def readme_python_block() -> str:
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README.md has no python block"
    return blocks[0]


def test_public_names_resolve_and_stay_lazy():
    assert set(tecvp_jax.__all__) >= {"simulate", "run_sweep", "load_gains", "tuned_gains", "table3_gains"}
    for name in tecvp_jax.__all__:
        assert getattr(tecvp_jax, name) is not None
    assert callable(tecvp_jax.simulate) and tecvp_jax.simulate.__module__ == "tecvp_jax.sim.simulate"


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path, monkeypatch):
    os.symlink(os.path.join(ROOT, "configs"), tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(readme_python_block(), "README.md", "exec"), {})
    lines = printed.getvalue().splitlines()
    status, rms = re.fullmatch(r"(\w+) x RMS ([0-9.]+) mm", lines[0]).groups()
    assert status == "ok" and float(rms) < 10.0  # the tuned gains track one tripod period within 1 cm
    assert float(lines[1].split(" ", 1)[0]) < 0.01  # tripod_grid's best (README table: 0.00133)
    saved = tecvp_jax.load_gains(str(tmp_path / "out/api_sweep/best_gains.json"), "tecvp")
    assert np.all(saved.stance.K > tecvp_jax.table3_gains().stance.K)  # the grid's best K (5000) beats Table 3's
    assert (tmp_path / "out/api_sweep/results.csv").exists()
