"""The config's JSON Schema (issue 14 item 9): `tecvp schema` prints it, the committed copy
(configs/tecvp-config.schema.json) is current, and every shipped config points editors at it and loads."""

from __future__ import annotations

import contextlib
import glob
import io
import json
import os

import pydantic
import pytest

from tecvp_jax import cli
from tecvp_jax.tuning import config, experiment

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCHEMA_FILE = os.path.join(ROOT, "configs", config.SCHEMA_ID)
SHIPPED = sorted(glob.glob(os.path.join(ROOT, "configs", "*.yaml")) + glob.glob(os.path.join(ROOT, "tests", "data",
                                                                                              "*.yaml")))
MARK = "# yaml-language-server: $schema="


def test_tecvp_schema_prints_the_committed_schema():
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["schema"]) == 0
    current = open(SCHEMA_FILE, encoding="utf-8").read()
    assert printed.getvalue() == current, "regenerate it: tecvp schema > configs/tecvp-config.schema.json"
    schema = json.loads(current)
    assert schema["additionalProperties"] is False and "tune" in schema["properties"]
    assert schema["$defs"]["Config"] if "Config" in schema.get("$defs", {}) else schema["title"]
    batch = schema["properties"]["batch_size"]
    assert (batch["minimum"], batch["maximum"], batch["default"]) == (1, config.MAX_BATCH, 32)
    assert set(schema["properties"]["backend"]["enum"]) == set(config.BACKENDS)


@pytest.mark.parametrize("path", SHIPPED, ids=os.path.basename)
def test_every_shipped_config_points_at_the_schema_and_loads(path):
    first = open(path, encoding="utf-8").readline().rstrip("\n")
    assert first.startswith(MARK), path
    target = os.path.normpath(os.path.join(os.path.dirname(path), first[len(MARK):]))
    assert target == os.path.normpath(SCHEMA_FILE), target
    exp, sha = experiment.load_config(path, need_tune="tune" in os.path.basename(path))
    assert len(sha) == 64 and exp.space is not None and exp.config.sample_count >= 1


def test_config_reads_as_attributes_with_its_derived_values():
    """The resolved config of the default sweep: typed sections, the gain space, the reference gains and
    the sampler's total, as the rest of the code reads them."""
    exp, _ = experiment.load_config(None)
    cfg = exp.config
    assert isinstance(cfg, config.Config) and cfg.name == "default_tripod_grid" and cfg.backend == "mujoco"
    assert cfg.sample_count == 25 and cfg.sampler.points == 5 and cfg.sampler.model_dump()["count"] is None
    assert exp.perturbation_spec.samples == 4 and cfg.objective.aggregate.method == "cvar"
    assert exp.space.labels == ["K", "Kk"] and cfg.scenarios[0].periods == 1 and cfg.scenarios[0].variant is None
    assert cfg.objective.as_spec()["weights"]["x_rmse_m"] == 100.0 and cfg.reference == "table3"
    assert float(exp.reference_gains.stance.K[0]) == 1000.0 and cfg.tune is None
    tune_exp, _ = experiment.load_config(os.path.join(ROOT, "configs", "tune_tripod_es.yaml"))
    assert tune_exp.config.tune.es.population == 24 and tune_exp.config.tune.start.factor == 0.1
    assert tune_exp.start_gains is not None and tune_exp.compare_sweep["config"] == "tripod_grid"
    with pytest.raises(pydantic.ValidationError, match="frozen"):  # plain data: a changed copy, never a mutation
        tune_exp.config.tune.es.population = 8


def test_the_schema_describes_spreads_and_slope_ranges():
    """Editors see both forms of slopes_deg and of every perturbation key, with their bounds (generated from the
    models, not written by hand)."""
    schema = json.loads(config.schema_text())

    def ref(node):
        return schema["$defs"][node["$ref"].rsplit("/", 1)[1]]

    listed, ranged = schema["properties"]["slopes_deg"]["oneOf"]
    assert listed["type"] == "array" and listed["minItems"] == 1 and listed["items"]["maximum"] == 30.0
    slope_range = ref(ranged)
    assert slope_range["required"] == ["start", "stop", "count"] and slope_range["additionalProperties"] is False
    assert slope_range["properties"]["count"]["minimum"] == 1 and slope_range["properties"]["stop"]["maximum"] == 30.0
    number, low_high, pair = schema["$defs"]["Perturbations"]["properties"]["friction"]["anyOf"][0]["oneOf"]
    assert (number["type"], number["minimum"], number["maximum"]) == ("number", 0.01, 5.0)
    spread = ref(low_high)
    assert spread["required"] == ["low", "high"] and spread["additionalProperties"] is False
    assert spread["properties"]["low"]["minimum"] == 0.01 and (pair["minItems"], pair["maxItems"]) == (2, 2)
    latency = schema["$defs"]["Perturbations"]["properties"]["latency_steps"]["anyOf"][0]["oneOf"]
    assert latency[0]["type"] == "integer" and ref(latency[1])["properties"]["high"]["type"] == "integer"


def test_a_sampler_takes_its_own_size_and_a_start_one_source(tmp_path):
    """A grid takes points, random and sobol take count: the other size is an unknown key (and None in the
    outputs' form); a scenario's outputs' form has periods and variant only where they apply; a tune start
    names a gain set or a gains file, the other key absent or null (how a file that extends a recipe switches)."""
    base = {"gain_space": {"parameters": [{"gain": "K", "low": 1.0, "high": 2.0}]}}
    for sampler, key, allowed in (({"type": "grid", "count": 64}, "count", "type, seed, points"),
                                  ({"type": "sobol", "points": 4}, "points", "type, seed, count")):
        with pytest.raises(config.ConfigError, match=rf"^sampler\.{key}: unknown key; allowed: {allowed}$"):
            experiment.validate({**base, "sampler": sampler}, "x")
    cfg = experiment.validate({**base, "sampler": {"type": "sobol", "count": 8},
                               "scenarios": [{"name": "tripod"}, {"name": "wheeled_slope"}]}, "x").config
    assert cfg.sampler.model_dump() == {"type": "sobol", "seed": 0, "points": None, "count": 8}
    assert list(cfg.sampler.model_dump()) == ["type", "seed", "points", "count"]
    assert [s.model_dump() for s in cfg.scenarios] == [
        {"name": "tripod", "periods": 1, "duration_s": None, "weight": 1.0},
        {"name": "wheeled_slope", "variant": "all", "duration_s": None, "weight": 1.0}]
    with pytest.raises(config.ConfigError, match=r"^tune\.start\.file: .*x\.json: cannot read gains file"):
        experiment.validate({**base, "tune": {"start": {"gain_set": None, "file": "x.json"}}}, "x", str(tmp_path),
                            need_tune=True)
    for start in ({"gain_set": "table3", "file": "x.json"}, {"factor": 2.0}):
        with pytest.raises(config.ConfigError, match=r"^tune\.start: give exactly one of gain_set or file$"):
            experiment.validate({**base, "tune": {"start": start}}, "x", str(tmp_path), need_tune=True)
