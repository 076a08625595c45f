"""Bad input is refused cleanly: one line naming the field, exit status 2, no traceback, and no output
folder created or touched. A table of malformed configs and gains files through the CLI, and a
property-based test (hypothesis) over configs mutated at random."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tecvp_jax import cli
from tecvp_jax.control import gains
from tecvp_jax.store import gains_io
from tecvp_jax.tuning import config, experiment

GOOD_GAINS = {**gains_io.gains_to_dict(gains.tuned_gains()), "schema": "tecvp-gains/1"}
ONE_PARAMETER = "gain_space: {parameters: [{gain: K, low: 1, high: 10}]}\n"


def _gains_with(section, key, values):
    doc = copy.deepcopy(GOOD_GAINS)
    doc[section][key] = values
    return json.dumps(doc)


GAINS_FILES = {
    "wrong_schema.json": json.dumps({**GOOD_GAINS, "schema": "other/2"}),
    "negative.json": _gains_with("stance", "Kd", [-1.0, 5.0]),
    "zero.json": _gains_with("stance", "Kk", [0.0, 5.0]),
    "nan.json": json.dumps(GOOD_GAINS).replace('"K": [25.0', '"K": [NaN'),
    "short.json": _gains_with("stance", "K", [1.0, 2.0]),
    "no_swing.json": json.dumps({k: v for k, v in GOOD_GAINS.items() if k != "swing"}),
    "not_json.json": "{stance: oops",
}

# (command, config text, the start of the one-line message after "CONFIG.yaml: ")
CASES = [
    ("sweep", "scenarios: [{periods: 1}]", "scenarios[0].name: is missing"),
    ("sweep", "batch_size: big", "batch_size: must be an integer, got 'big'"),
    ("sweep", "scenarios: [{name: hop}]", "scenarios[0].name: unknown value 'hop'; allowed: tripod"),
    ("sweep", "scenarios: [{name: wheeled_slope, variant: left}]", "scenarios[0].variant: unknown value 'left'"),
    ("sweep", "gain_space: {parameters: [{gain: Kq, low: 1, high: 2}]}", "gain_space.parameters[0].gain: unknown"),
    ("sweep", "gain_space: {parameters: [{gain: K, low: -1, high: 2}]}", "gain_space.parameters[0].low: must be > 0"),
    ("sweep", "gain_space: {parameters: [{gain: K, low: 0, high: 2}]}", "gain_space.parameters[0].low: must be > 0"),
    ("sweep", "gain_space: {parameters: [{gain: K, low: 5, high: 2}]}", "gain_space.parameters[0]: low 5 must be below"),
    ("sweep", "gain_space: {parameters: [{gain: K, low: 1, high: .inf}]}", "gain_space.parameters[0].high: must be finite"),
    ("sweep", "slopes_deg: []", "slopes_deg: is empty"),
    ("sweep", "slopes_deg: [.nan]", "slopes_deg[0]: must be finite"),
    ("sweep", "scenarios: [{name: wheeled_slope}]\nslopes_deg: [45]", "slopes_deg[0]: must be >= 0 and <= 30"),
    ("sweep", "slopes_deg: {start: 0, stop: 10}", "slopes_deg.count: is missing"),
    ("sweep", "batch_size: 0", "batch_size: must be >= 1 and <= 4096"),
    ("sweep", "batch_size: 1000000000", "batch_size: must be >= 1 and <= 4096"),
    ("sweep", "batch_size: 2.5", "batch_size: must be an integer"),
    ("sweep", "scenarios: [unclosed", "not valid YAML at line 1"),
    ("sweep", "- just\n- a list", "the config: must be a mapping"),
    ("sweep", "colour: red", "colour: unknown key"),
    ("sweep", "", "the config: is empty; give at least scenarios and gain_space.parameters"),
    ("sweep", "# nothing but a comment\n", "the config: is empty"),
    ("sweep", "{}", "the config: is empty"),
    ("sweep", "gain_space: {base: wrong_schema.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: negative.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: zero.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: nan.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: short.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: no_swing.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: not_json.json}", "gain_space.base: "),
    ("sweep", "gain_space: {base: missing.json}", "gain_space.base: "),
    ("sweep", "sampler: {type: sobol, count: 0}", "sampler.count: must be >= 1"),
    ("sweep", "sampler: {type: latin}", "sampler.type: unknown value 'latin'"),
    ("sweep", "sampler: {type: sobol, count: .inf}", "sampler.count: must be finite, got inf"),  # found by hypothesis
    ("sweep", "objective: {weights: {x_rmse_m: -1}}", "objective.weights.x_rmse_m: must be >= 0"),
    ("sweep", "objective: {fall_penalty: .nan}", "objective.fall_penalty: must be finite"),
    ("sweep", "scenarios: [{name: wheeled_slope}]\nslopes_deg: [5]\nheld_out_slopes_deg: [5]",
     "held_out_slopes_deg: must not repeat"),
    ("sweep", "scenarios: [{name: tripod, duration_s: -1}]", "scenarios[0].duration_s: must be > 0"),
    ("sweep", "scenarios: [{name: tripod, periods: 0}]", "scenarios[0].periods: must be >= 1"),
    ("sweep", "backend: bullet", "backend: unknown value 'bullet'; allowed: mjx, mujoco"),
    ("sweep", "controller: pid", "controller: unknown value 'pid'"),
    ("sweep", "reference: table9", "reference: unknown gain set 'table9'"),
    ("sweep", "top_k: 0", "top_k: must be >= 1"),
    ("tune", ONE_PARAMETER + "tune: {iterations: 0}", "tune.iterations: must be >= 1"),
    ("tune", ONE_PARAMETER + "tune: {optimizer: {name: lbfgs}}", "tune.optimizer.name: unknown value 'lbfgs'"),
    ("tune", ONE_PARAMETER + "tune: {method: autodiff}\nbackend: mujoco", "backend: tune.method autodiff needs"),
    ("tune", ONE_PARAMETER + "tune: {es: {population: 5}}", "tune.es.population: must be even"),
    ("tune", "tune: {method: es}", "gain_space.parameters: is empty"),
    ("sweep", "executor: cluster", "executor: unknown value 'cluster'; allowed: local, ray"),
    ("sweep", "ray: {address: 'not an address'}", "ray.address: must be HOST:PORT (or auto)"),
    ("sweep", "ray: {cpus_per_worker: 0}", "ray.cpus_per_worker: must be >= 1"),
    ("sweep", "slopes_deg: {start: 0, stop: 40, count: 3}", "slopes_deg.stop: must be >= 0 and <= 30, got 40.0"),
    ("sweep", "slopes_deg: 5", "slopes_deg: must be a list of slopes in degrees or {start, stop, count}, got 5"),
    ("sweep", "perturbations: {samples: 2, friction: true}",
     "perturbations.friction: must be a number, {low, high} or [low, high], got True"),
    ("sweep", "perturbations: {samples: 2, friction: {low: 0.5, hi: 1}}", "perturbations.friction.hi: unknown key; "
     "allowed: low, high"),
    ("sweep", "perturbations: {samples: 2, friction: [0.5]}", "perturbations.friction: must be a list of 2 numbers"),
    ("sweep", "batch_size: true", "batch_size: must be an integer, got True"),
    ("sweep", "gain_space: {parameters: [{gain: K, low: 1, high: 2, tied: 'yes'}]}",
     "gain_space.parameters[0].tied: must be true or false, got 'yes'"),
]


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    for name, text in GAINS_FILES.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _run(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)
    return code, err.getvalue()


def _assert_refused(code, err, expected):
    lines = err.strip().splitlines()
    assert code == cli.EXIT_BAD_INPUT, err
    assert len(lines) == 1 and lines[0].startswith("tecvp: error: "), err
    assert expected in lines[0], (expected, lines[0])
    assert "Traceback" not in err


def _snapshot(folder):
    return {name: os.stat(os.path.join(folder, name)).st_mtime_ns for name in sorted(os.listdir(folder))}


def test_every_malformed_input_is_refused_cleanly(workdir):
    """At least 25 malformed configs and gains files: each one line, exit 2, and the output folders (one
    that exists with a result in it, one that does not) neither created nor touched."""
    existing = workdir / "existing"
    existing.mkdir()
    (existing / "results.csv").write_text("earlier results\n")
    refused = 0
    for i, (command, text, expected) in enumerate(CASES):
        path = workdir / f"case{i:02d}.yaml"
        path.write_text(text)
        before = _snapshot(workdir)
        kept = _snapshot(existing)
        for out in (existing, workdir / f"never{i:02d}"):
            code, err = _run([command, str(path), "--out", str(out)])
            _assert_refused(code, err, expected)
        assert _snapshot(existing) == kept and (existing / "results.csv").read_text() == "earlier results\n"
        assert _snapshot(workdir) == before, text  # nothing created beside the config either
        refused += 1
    (workdir / "bytes.yaml").write_bytes(b"name: \xff\xfe\n")
    (workdir / "empty.yaml").write_text("")
    extra = [(["sweep", "bytes.yaml", "--out", "never"], "bytes.yaml: not valid YAML"),
             (["sweep", "empty.yaml", "--backend", "mujoco", "--out", "never"], "empty.yaml: the config: is empty"),
             (["sweep", "absent.yaml", "--out", "never"], "absent.yaml: cannot read config"),
             (["compare", "wrong_schema.json"], "schema must be 'tecvp-gains/1', got 'other/2'"),
             (["compare", "nan.json", "--out", "never"], "nan.json: NaN is not a number JSON allows"),
             (["simulate", "tripod", "--gains", "negative.json", "--out", "never"], "--gains negative.json"),
             (["simulate", "tripod", "--gains", "not_json.json", "--out", "never"], "--gains not_json.json"),
             (["simulate", "wheeled_slope", "--slope-deg", "nan", "--out", "never"], "--slope-deg"),
             (["compare", "short.json", "--batch-size", "0"], "--batch-size: must be 1-4096"),
             (["sweep", "--ray-address", "127.0.0.1:6379", "--out", "never"], "--ray-address: applies to --executor ray"),
             (["sweep", "--executor", "ray", "--ray-address", "nowhere", "--out", "never"],
              "--ray-address: must be HOST:PORT")]
    for argv, expected in extra:
        before = _snapshot(workdir)
        code, err = _run(argv)
        _assert_refused(code, err, expected)
        assert _snapshot(workdir) == before, argv
        refused += 1
    assert refused == len(CASES) + len(extra) >= 25


def _valid_base():
    return {"name": "prop", "scenarios": [{"name": "wheeled_slope", "variant": "all"}], "slopes_deg": [0, 5],
            "gain_space": {"base": "tuned", "parameters": [{"gain": "Kds", "low": 1.0, "high": 100.0}]},
            "sampler": {"type": "random", "count": 4, "seed": 1}, "batch_size": 4,
            "tune": {"method": "es", "iterations": 2, "es": {"population": 4}}}


PATHS = [("name",), ("controller",), ("backend",), ("scenarios",), ("scenarios", 0), ("scenarios", 0, "name"),
         ("scenarios", 0, "variant"), ("scenarios", 0, "duration_s"), ("slopes_deg",), ("slopes_deg", 0),
         ("held_out_slopes_deg",), ("gain_space",), ("gain_space", "base"), ("gain_space", "parameters"),
         ("gain_space", "parameters", 0, "gain"), ("gain_space", "parameters", 0, "low"),
         ("gain_space", "parameters", 0, "high"), ("gain_space", "parameters", 0, "elements"),
         ("gain_space", "parameters", 0, "scale"), ("sampler", "type"), ("sampler", "count"), ("sampler", "seed"),
         ("objective",), ("objective", "fall_penalty"), ("batch_size",), ("top_k",), ("reference",), ("output",),
         ("tune", "method"), ("tune", "iterations"), ("tune", "es", "population"), ("tune", "es", "sigma"),
         ("tune", "optimizer"), ("unknown_key",)]
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                   st.lists(st.one_of(st.integers(-5, 50), st.floats(allow_nan=True), st.text(max_size=3)), max_size=3),
                   st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


def _set(doc, path, value, delete):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if delete and isinstance(node, dict):
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(PATHS), VALUES, st.booleans()), min_size=1, max_size=3))
def test_mutated_configs_are_accepted_or_refused_in_one_line(mutations):
    """Any config: accepted, or one ConfigError line naming a field of the config. Never another error."""
    doc = _valid_base()
    fields = set()
    for path, value, delete in mutations:
        try:
            _set(doc, path, value, delete)
        except (KeyError, IndexError, TypeError):  # an earlier mutation replaced a parent: skip this one
            continue
        fields.add(str(path[0]))
    text = yaml.safe_dump(doc)
    try:
        experiment.validate(yaml.safe_load(text), "prop", need_tune=True)
    except config.ConfigError as error:
        message = str(error)
        assert "\n" not in message and message.strip()
        named = message.split(":", 1)[0]
        assert named == "the config" or named.split(".")[0].split("[")[0] in set(config.FIELDS) | fields, message


def test_a_key_with_a_newline_is_named_quoted_in_one_line():
    """Found by the mutation test above in CI: a key "\\n" printed raw split the message over two lines."""
    for key in ("\n", "a\tb", " "):
        try:
            experiment.validate({"scenarios": [{"name": "tripod", key: 0}]}, "prop")
        except config.ConfigError as error:
            assert "\n" not in str(error) and str(error).startswith("scenarios[0]." + repr(key)), str(error)
        else:
            raise AssertionError(f"accepted the key {key!r}")


def test_files_are_read_after_the_config_validates(tmp_path):
    """A config's gain files are read once pydantic has accepted it: a bad field is named before a missing file
    is looked for, and a missing file is then one line naming its key."""
    missing = {"gain_space": {"base": "missing.json", "parameters": [{"gain": "K", "low": 1, "high": 2}]}}
    with pytest.raises(config.ConfigError, match=r"^batch_size: must be >= 1 and <= 4096, got 0$"):
        experiment.validate({**missing, "batch_size": 0}, "x", str(tmp_path))
    with pytest.raises(config.ConfigError, match=r"^gain_space\.base: .*missing\.json: cannot read gains file"):
        experiment.validate(missing, "x", str(tmp_path))
    with pytest.raises(config.ConfigError, match=r"^tune\.start\.file: .*nowhere\.json: cannot read gains file"):
        experiment.validate({**missing, "gain_space": {"parameters": missing["gain_space"]["parameters"]},
                         "tune": {"start": {"file": "nowhere.json"}}}, "x", str(tmp_path), need_tune=True)


def test_spreads_and_slope_ranges_read_as_their_values():
    """The three forms of a spread give the same (low, high); a slope range gives its evenly spread list."""
    forms = [{"low": 0.5, "high": 1.0}, [0.5, 1.0]]
    specs = [experiment.validate({"perturbations": {"samples": 2, "friction": f}}, "x").config.perturbations.friction
             for f in forms]
    assert specs == [(0.5, 1.0), (0.5, 1.0)]
    one = experiment.validate({"perturbations": {"samples": 2, "latency_steps": 3, "payload_kg": "1.0e1"}}, "x").config
    assert one.perturbations.latency_steps == (3, 3) and one.perturbations.payload_kg == (10.0, 10.0)
    assert isinstance(one.perturbations.latency_steps[0], int)
    cfg = experiment.validate({"slopes_deg": {"start": 0, "stop": 15, "count": 4}, "batch_size": 8.0}, "x").config
    assert cfg.slopes_deg == [0.0, 5.0, 10.0, 15.0] and cfg.batch_size == 8 and isinstance(cfg.batch_size, int)
