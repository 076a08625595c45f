#!/usr/bin/env bash
# The tiny runs whose report.html the browser tests open (tests/test_html_report.py): a perturbed sweep with
# a compare --out beside it, a CMA-ES tune with validation, test and its population, and a robustness
# comparison of the tune's gains with Table 3. About 3 minutes on 2 cores. Run from the repository root:
#   bash tests/data/report_runs/make.sh
set -euo pipefail
HERE=tests/data/report_runs
tecvp sweep tests/data/tiny_perturbed_sweep.yaml --out "$HERE/sweep" --overwrite --quiet
tecvp tune tests/data/tiny_tune_cmaes.yaml --out "$HERE/tune" --overwrite --quiet
tecvp compare "$HERE/sweep/best_gains.json" --backend mujoco --perturbations tests/data/tiny_perturbed_sweep.yaml \
  --out "$HERE/sweep"
tecvp robustness "$HERE/tune/best_gains.json" table3 --config "$HERE/robustness.yaml" --axis-samples 0 \
  --out "$HERE/comparison" --overwrite
