"""What a user installs: every third-party module the package imports (at the top of a module or lazily,
inside a function) is installed by ``pip install .`` without extras, unless it belongs to an optional extra
whose absence the command checks up front, in one line, before any work (issue 14 item 1)."""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import sys
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(ROOT, "tecvp_jax")
# modules of optional extras, each checked before any work by the code named here
OPTIONAL_MODULES = {"imageio_ffmpeg": ("video", "tecvp_jax/report/video.py::check_path"),
                    "ray": ("ray", "tecvp_jax/tuning/executor.py::check_available"),
                    "hypothesis": ("testing", "tecvp_jax/testing.py::_st"),
                    "rosbags": ("ros", "tecvp_jax/identify/bag.py::check_available"),
                    "absl": ("sysid", "tecvp_jax/identify/fit.py::check_available")}


def pyproject() -> dict:
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as handle:
        return tomllib.load(handle)


def requirement_name(spec: str) -> str:
    return re.split(r"[<>=!~;\[ ]", spec, maxsplit=1)[0].strip().lower().replace("_", "-")


def imported_third_party_modules() -> set[str]:
    """Top-level names of every module this package imports, anywhere in its source, that is neither its own
    nor part of Python's standard library."""
    found = set()
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            for node in ast.walk(ast.parse(open(path, encoding="utf-8").read(), path)):
                if isinstance(node, ast.Import):
                    found.update(alias.name.split(".")[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    found.add(node.module.split(".")[0])
    return {m for m in found if m != "tecvp_jax" and m not in sys.stdlib_module_names}


def test_every_imported_module_is_a_main_dependency_or_a_checked_extra():
    project = pyproject()["project"]
    main = {requirement_name(spec) for spec in project["dependencies"]}
    extras = {name: {requirement_name(spec) for spec in specs}
              for name, specs in project["optional-dependencies"].items()}
    distributions = importlib.metadata.packages_distributions()
    missing = []
    for module in sorted(imported_third_party_modules()):
        if module in OPTIONAL_MODULES:
            extra, _ = OPTIONAL_MODULES[module]
            assert extra in extras, (module, extra)
            continue
        owners = {d.lower().replace("_", "-") for d in distributions.get(module, [])}
        assert owners, f"{module} is imported but no installed distribution provides it"
        if not owners & main:
            missing.append(f"{module} (from {sorted(owners)})")
    assert not missing, "imported by the package but not in [project] dependencies: " + ", ".join(missing)


def test_the_optional_extras_are_checked_up_front():
    """``--video x.mp4`` without imageio-ffmpeg: one line naming the extra, before anything is simulated."""
    import importlib.util

    from tecvp_jax.report import video

    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        return  # installed here: nothing to refuse
    try:
        video.check_path(os.path.join(ROOT, "clip.mp4"))
    except video.VideoError as error:
        assert "imageio-ffmpeg" in str(error) and "[video]" in str(error) and "\n" not in str(error)
    else:
        raise AssertionError("check_path accepted .mp4 without imageio-ffmpeg")


def constraints() -> dict[str, str]:
    """name -> exact version of constraints.txt (the working set CI installs)."""
    pins = {}
    for line in open(os.path.join(ROOT, "constraints.txt"), encoding="utf-8"):
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[requirement_name(name)] = version.strip()
    return pins


def test_dependencies_are_ranges_whose_lower_bounds_are_the_tested_versions():
    """Issue 14 item 8: no exact pins in pyproject (they clash with users' environments), a lower bound on
    every dependency equal to the version constraints.txt pins (so the lower bounds are the tested ones),
    Python 3.12 allowed, and CI installing the constraints."""
    from packaging.requirements import Requirement
    from packaging.specifiers import SpecifierSet

    project = pyproject()["project"]
    python = SpecifierSet(project["requires-python"])
    assert "3.11" in python and "3.12" in python and "3.13" in python, python
    pins = constraints()
    specs = project["dependencies"] + [s for extra in project["optional-dependencies"].values() for s in extra]
    for text in specs:
        req = Requirement(text)
        operators = {s.operator for s in req.specifier}
        assert "==" not in operators and "===" not in operators, text
        lower = [s.version for s in req.specifier if s.operator == ">="]
        name = requirement_name(req.name)
        assert lower == [pins[name]], (text, pins.get(name))
        assert pins[name] in req.specifier, text
    ci = open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8").read()
    assert '-c constraints.txt -e ".[dev,ray,sysid,ros]"' in ci  # the cluster and identification tests need them
    assert "-c constraints.txt" in open(os.path.join(ROOT, "README.md"), encoding="utf-8").read().splitlines()[3]
