"""Gains to the robot (`tecvp export`): a ROS 2 parameter file whose every gain carries its unit, the robot
and the run's provenance, and the plain JSON / YAML gains files; each reads back into the same gains."""

from __future__ import annotations

import json
import os

import jax
import numpy as np
import pytest
import yaml

from tecvp_jax import cli, load_gains
from tecvp_jax.control import gains as gains_lib
from tecvp_jax.store import gains_export, gains_io

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TUNED = os.path.join(ROOT, "sweeps", "mission_paper", "best_gains.json")  # a tune's file: verdict, versions


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_every_gain_has_one_unit_that_agrees_with_how_it_scales_with_the_robot():
    scaling_units = {"1": {"per_s"}, "w": {"n_per_m", "n_s_per_m"}, "wll": {"n_m_per_rad", "n_m_s_per_rad"}}
    for controller, table in gains_lib.GAIN_UNITS.items():
        fields = gains_lib.gain_fields(controller)
        assert set(table) == {f.name for f in fields}
        for f in fields:
            units, kinds = table[f.name], gains_lib.GAIN_SCALING[controller][f.name]
            units = (units,) * f.length if isinstance(units, str) else units
            kinds = (kinds,) * f.length if isinstance(kinds, str) else kinds
            assert len(units) == f.length
            assert all(u in scaling_units[k] and u in gains_lib.UNIT_TEXT for u, k in zip(units, kinds)), f.name


def test_the_ros2_file_names_each_gain_with_its_unit_and_records_the_robot_and_the_run(tmp_path):
    out = str(tmp_path / "params.yaml")
    assert cli.main(["export", TUNED, "--format", "ros2", "--node", "hexapod_controller", "--out", out]) == 0
    text = open(out).read()
    doc = yaml.safe_load(text)
    assert list(doc) == ["hexapod_controller"]
    params = doc["hexapod_controller"]["ros__parameters"]
    source = json.load(open(TUNED))
    assert params["robot_name"] == source["robot"]["name"] and params["robot_sha256"] == source["robot"]["sha256"]
    assert params["stance"]["K_per_s"] == source["stance"]["K"]  # the file's own numbers, every digit
    assert params["wheeled"]["Kks_n_per_m"] == source["wheeled"]["Kks"]
    assert set(params["swing"]) == {"Kdf_n_s_per_m", "Kkf_n_per_m"}
    prov = params["provenance"]
    assert prov["config_sha256"] == source["config_sha256"] and prov["versions"]["mujoco"] == source["versions"]["mujoco"]
    assert prov["constraints_met_on_test_draws"] is source["test"]["constraints_met"]
    assert prov["verdict"] == source["test"]["verdict"] and f"# {source['test']['verdict']}" in text
    import hashlib
    assert prov["source_sha256"] == hashlib.sha256(open(TUNED, "rb").read()).hexdigest()
    for section in ("stance", "swing", "wheeled"):  # ROS 2 reads a list with a point in every item as double[]
        for name, values in params[section].items():
            assert all(type(v) is float for v in values), name
            line = next(ln for ln in text.splitlines() if ln.strip().startswith(f"{name}:"))
            assert all("." in item for item in line.split("[", 1)[1].rstrip("]").split(",")), line


@pytest.mark.parametrize("fmt", ["ros2", "json", "yaml"])
def test_each_format_reads_back_into_the_same_gains_and_exports_again(tmp_path, fmt):
    first, again = str(tmp_path / f"gains.{fmt}"), str(tmp_path / f"again.{fmt}")
    assert cli.main(["export", TUNED, "--format", fmt, "--out", first]) == 0
    robot = None  # the paper robot's gains
    assert _same(load_gains(first, "tecvp", robot), gains_io.load_gains(TUNED, "tecvp"))
    assert cli.main(["export", first, "--format", fmt, "--out", again]) == 0
    assert _same(load_gains(again, "tecvp"), load_gains(first, "tecvp"))
    back = gains_io.gains_document(again)
    assert back["provenance"]["config_sha256"] == json.load(open(TUNED))["config_sha256"]  # the run's record travels


def test_vmc_gains_split_a_vector_of_two_units_into_one_parameter_each(tmp_path):
    path = str(tmp_path / "vmc.json")
    table4 = gains_lib.table4_gains()
    gains_io.save_gains(path, table4._replace(Kvmck=gains_lib.gain_vector([1e-5, 2.5e4, 3e20, 4.0])))
    out = str(tmp_path / "vmc.yaml")
    assert cli.main(["export", path, "--out", out]) == 0
    params = yaml.safe_load(open(out))["tecvp_controller"]["ros__parameters"]
    assert params["controller"] == "vmc"
    assert params["vmc"]["Kvmck_n_per_m"] == pytest.approx([1e-5, 2.5e4]) and len(params["vmc"]["Kvmck_n_m_per_rad"]) == 2
    assert _same(load_gains(out, "vmc", any_robot=True), load_gains(path, "vmc"))


def test_floats_are_doubles_to_ros2_and_yaml_and_keep_every_digit():
    for x in (1e-05, 3e20, 25.0, 0.1, 123456.789, 2.0 ** -30):
        text = gains_export.float_text(x)
        assert "." in text.split("e")[0] and yaml.safe_load(f"v: {text}")["v"] == x, text
    assert gains_export.float_text(1e-05) == "1.0e-05" and gains_export.float_text(3e20) == "3.0e+20"


@pytest.mark.parametrize("argv,message", [
    (["--node", "1node"], "--node: must be a ROS 2 node name"),
    (["--node", "a b"], "--node: must be a ROS 2 node name"),
    (["--format", "xml"], None),
])
def test_a_bad_node_or_format_is_one_line_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "p.yaml"
    if message is None:
        with pytest.raises(SystemExit) as stop:
            cli.main(["export", TUNED, *argv, "--out", str(out)])
        assert stop.value.code == 2
    else:
        assert cli.main(["export", TUNED, *argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err
    assert not out.exists()


def test_an_existing_file_is_kept_unless_overwrite_and_the_input_never_replaced(tmp_path, capsys):
    out = tmp_path / "p.yaml"
    out.write_text("mine\n")
    assert cli.main(["export", TUNED, "--out", str(out)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err and out.read_text() == "mine\n"
    assert cli.main(["export", TUNED, "--out", str(out), "--overwrite"]) == 2  # not ours: kept even so
    assert "was not written by tecvp, or was changed since" in capsys.readouterr().err and out.read_text() == "mine\n"
    out.unlink()
    assert cli.main(["export", TUNED, "--out", str(out)]) == 0
    assert cli.main(["export", TUNED, "--out", str(out), "--overwrite", "--node", "other"]) == 0  # ours: replaced
    assert "other:" in out.read_text()
    best = tmp_path / "best_gains.json"  # a gains file, but a run's: export never replaces it
    best.write_bytes(open(TUNED, "rb").read())
    assert cli.main(["export", str(out), "--format", "json", "--out", str(best), "--overwrite"]) == 2
    assert best.read_bytes() == open(TUNED, "rb").read()
    assert cli.main(["export", str(out), "--out", str(out), "--overwrite"]) == 2
    assert "is one of the inputs" in capsys.readouterr().err


def test_a_hand_edited_parameter_file_is_refused_in_one_line_naming_the_parameter(tmp_path):
    out = tmp_path / "p.yaml"
    assert cli.main(["export", TUNED, "--out", str(out)]) == 0
    text = out.read_text()
    missing = tmp_path / "missing.yaml"
    missing.write_text("\n".join(ln for ln in text.splitlines() if "Kd_n_s_per_m" not in ln) + "\n")
    with pytest.raises(gains_io.GainsFileError, match=r"ros__parameters.stance.Kd_n_s_per_m must be a list of 2"):
        load_gains(str(missing), "tecvp")
    negative = tmp_path / "negative.yaml"
    negative.write_text(text.replace("Kks_n_per_m: [", "Kks_n_per_m: [-"))
    with pytest.raises(gains_io.GainsFileError, match=r"wheeled.Kks must hold finite positive numbers"):
        load_gains(str(negative), "tecvp")
    other = tmp_path / "other.yaml"
    other.write_text(text.replace('schema: "tecvp-gains-ros2/1"', 'schema: "other/1"'))
    with pytest.raises(gains_io.GainsFileError, match=r"ros__parameters.schema must be 'tecvp-gains-ros2/1'"):
        load_gains(str(other), "tecvp")
