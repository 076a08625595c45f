"""The tests hold on a busy machine: a child process is waited on for as long as it prints, and is taken for
hung only after ``_progress.IDLE_S`` without a byte of output; no test waits under a total deadline."""

from __future__ import annotations

import ast
import os
import sys
import time

import pytest
from _progress import Child, Hung, run_with_hang_guard

HERE = os.path.dirname(os.path.abspath(__file__))
# A total wall-clock limit on a wait: a subprocess wait given timeout=..., or a deadline made of a clock reading plus
# a number. Each one left in the tests must say on its line why it guards only a hang ("# hang guard: why").
WAITS = {"run", "Popen", "communicate", "wait", "check_output", "check_call", "call"}
CLOCKS = {"time", "monotonic", "perf_counter"}
JUSTIFIED = "# hang guard:"


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_a_child_that_keeps_printing_runs_on_past_the_idle_interval():
    """4 s of work with a line every 0.2 s under a 3 s idle interval: it runs to its end, all output kept."""
    start = time.monotonic()
    done = run_with_hang_guard(_python("import time\nfor i in range(20):\n    print(i, flush=True)\n    time.sleep(0.2)\n"
                                       "import sys; sys.stderr.write('end')\nraise SystemExit(3)"), idle_s=3.0)
    assert time.monotonic() - start > 3.0  # longer than the interval: no total limit
    rc, stdout, stderr = done
    assert rc == 3 and stdout.split() == [str(i) for i in range(20)] and stderr == "end"


def test_a_silent_child_is_killed_with_what_it_started_and_its_last_words_reported():
    code = ("import subprocess, sys, time\n"
            "grandchild = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])\n"
            "print('started', grandchild.pid, flush=True)\n"
            "time.sleep(600)\n")
    start = time.monotonic()
    with pytest.raises(Hung) as caught:
        run_with_hang_guard(_python(code), idle_s=2.0)
    assert time.monotonic() - start < 300  # taken for hung after 2 s of silence, not left to run its 600 s
    message = str(caught.value)
    assert "no output for" in message and "taken for hung and killed" in message and "started" in message
    grandchild = int(message.split("--- the end of its stdout:\n")[1].split()[1])
    limit = time.monotonic() + 60  # hang guard: a SIGKILLed process ends within milliseconds, busy host or not
    while not _gone(grandchild) and time.monotonic() < limit:
        time.sleep(0.05)
    assert _gone(grandchild)


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] == "Z"  # a zombie has ended
    except FileNotFoundError:
        return True


def test_until_returns_when_the_condition_holds_or_says_the_child_ended_first(tmp_path):
    flag = tmp_path / "flag"
    with Child(_python(f"import time\ntime.sleep(0.5)\nopen({str(flag)!r}, 'w').close()\ntime.sleep(600)")) as child:
        assert child.until(flag.exists, "waiting for the flag")
        assert child.poll() is None  # it still runs; leaving the block kills it
    assert child.returncode is not None
    with Child(_python("print('bye')")) as child:
        assert child.until(lambda: False, "waiting for what never comes") is False
        assert child.wait() == (0, "bye\n", "")


def _total_deadlines(path: str) -> list[str]:
    """``path``'s lines that put a total wall-clock limit on a wait without saying why it guards only a hang."""
    source = open(path, encoding="utf-8").read()
    lines = source.splitlines()
    found = []
    for node in ast.walk(ast.parse(source)):
        what = None
        if isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in WAITS and any(k.arg == "timeout" for k in node.keywords):
                what = f"{name}(timeout=...)"
            if name == "settings" and any(k.arg == "deadline" and not (isinstance(k.value, ast.Constant)
                                                                          and k.value.value is None)
                                          for k in node.keywords):
                what = "hypothesis deadline"
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
            for side in (node.left, node.right):
                if (isinstance(side, ast.Call) and isinstance(side.func, ast.Attribute)
                        and side.func.attr in CLOCKS):
                    what = f"{side.func.attr}() + ..."
        if what is not None:
            span = lines[node.lineno - 1:node.end_lineno]
            if not any(JUSTIFIED in line for line in span):
                found.append(f"{os.path.basename(path)}:{node.lineno}: {what}")
    return found


def test_no_test_waits_under_a_total_deadline():
    """Every wait on a child in tests/ goes through ``_progress`` (no progress for ``IDLE_S``: hung), or says
    on its line why its limit guards only a hang; hypothesis runs without its per-example deadline."""
    paths = sorted(os.path.join(HERE, name) for name in os.listdir(HERE)
                   if name.endswith(".py") and name != "_progress.py")
    found = [line for path in paths for line in _total_deadlines(path)]
    assert found == [], "\n".join(found)


def test_the_audit_finds_each_kind_of_total_deadline(tmp_path):
    path = tmp_path / "example.py"
    path.write_text("import subprocess, time\n"
                    "subprocess.run(['true'], timeout=900)\n"
                    "deadline = time.monotonic() + 240\n"
                    "proc.communicate(\n    timeout=60)\n"
                    "settings(deadline=200)\n"
                    "settings(deadline=None)\n"
                    "proc.wait(timeout=5)  # hang guard: a SIGKILLed process\n")
    assert _total_deadlines(str(path)) == ["example.py:2: run(timeout=...)", "example.py:3: monotonic() + ...",
                                           "example.py:4: communicate(timeout=...)",
                                           "example.py:6: hypothesis deadline"]


def test_hypothesis_runs_without_a_per_example_deadline():
    """conftest.py's profile: a ``@given`` test without settings of its own is not failed for a slow example."""
    from hypothesis import settings

    assert settings.default.deadline is None
