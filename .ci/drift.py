"""Does a committed sweep regenerate byte-identical with the versions installed here? Prints one line.

    python .ci/drift.py sweeps/tripod_grid configs/tripod_grid.yaml

Regenerates the sweep into a temporary folder and compares its results.csv with the committed one: identical,
or how many rows differ, how many statuses agree, the median relative difference of the objective, and whether
the best gain set is the same. Exit status 0 either way (a new physics release may move results; docs/files.md
says which ones did); 1 only if the sweep itself fails.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import tempfile


def rows(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def main(committed: str, config: str) -> int:
    with tempfile.TemporaryDirectory(prefix="tecvp-drift-") as work:
        out = os.path.join(work, "run")
        done = subprocess.run([sys.executable, "-m", "tecvp_jax.cli", "sweep", config, "--out", out, "--quiet"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            print(f"drift: {config}: the sweep failed: {done.stderr.strip()[-300:]}")
            return 1
        old, new = rows(os.path.join(committed, "results.csv")), rows(os.path.join(out, "results.csv"))
        with open(os.path.join(committed, "results.csv"), "rb") as a, open(os.path.join(out, "results.csv"), "rb") as b:
            if a.read() == b.read():
                print(f"drift: {committed}/results.csv regenerates byte-identical")
                return 0
    if len(old) != len(new):
        print(f"drift: {committed}/results.csv: {len(new)} rows, the committed file has {len(old)}")
        return 0
    differ = sum(a != b for a, b in zip(old, new))
    same_status = sum(a["status"] == b["status"] for a, b in zip(old, new))
    rel = sorted(abs(float(b["objective"]) - float(a["objective"])) / max(abs(float(a["objective"])), 1e-300)
                 for a, b in zip(old, new) if a["objective"] not in ("", "nan", "inf") and b["objective"] not in ("", "nan", "inf"))
    best = (min(old, key=lambda r: float(r["objective"]))["gain_set"], min(new, key=lambda r: float(r["objective"]))["gain_set"])
    print(f"drift: {committed}/results.csv moved: {differ} of {len(old)} rows differ, {same_status} statuses equal, "
          f"relative objective difference median {rel[len(rel) // 2] if rel else float('nan'):.2g}, largest "
          f"{rel[-1] if rel else float('nan'):.2g}, best gain set "
          f"{'the same' if best[0] == best[1] else f'{best[1]} instead of {best[0]}'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
