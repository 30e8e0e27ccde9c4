"""Scenario files (SPEC §3, §8.1): numbers, overrides, validation paths, the resolved form and the
generated key reference."""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np
import pytest
import yaml

from mjformation import api, cli
from mjformation import scenario as scenario_mod
from mjformation.controllers import REGISTRY
from mjformation.schema import ScenarioError, parse_number
from mjformation.simulate import simulate

from helpers import SCENARIOS, small_consensus, write_yaml

SHIPPED = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))


# --- numbers ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, value", [
    ("pi/3", math.pi / 3),
    ("-3*pi/4", -3 * math.pi / 4),
    ("(1+2)*pi/6", math.pi / 2),
    ("2*(pi - 1)", 2 * (math.pi - 1)),
    ("+1.5", 1.5),
    ("1e-3", 1e-3),
    ("  pi  ", math.pi),
    (7, 7.0),
    (0.25, 0.25),
])
def test_number_expressions(text, value):
    assert parse_number(text, "k") == value


@pytest.mark.parametrize("text", [
    "__import__('os')", "__import__('os').system('touch pwned')", "pi()", "abs(-1)", "2**3", "x", "e",
    "nan", "inf", "1e999", "1/0", "1 if 1 else 2", "[1]", "'1'", "", "pi/", float("nan"), float("inf"),
    -float("inf"), True, None, [1.0], {"a": 1},
])
def test_bad_numbers_are_refused_with_the_key(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as exc:
        parse_number(text, "robots.1.pose.2")
    assert exc.value.path == "robots.1.pose.2"
    assert not (tmp_path / "pwned").exists()


def test_expressions_in_a_scenario_resolve_to_floats(consensus_data):
    consensus_data["robots"][1]["pose"] = ["(1+2)/3", "-3*pi/4", "pi/3"]
    consensus_data["controller"]["k_heading"] = "pi/6"
    sc = api.load(consensus_data)
    assert sc.robots[1].pose == (1.0, -3 * math.pi / 4, math.pi / 3)
    assert sc.controller.k_heading == math.pi / 6
    assert sc.leader.reference.heading == math.pi / 4


# --- ticks --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("duration, dt, T", [(0.3, 0.1, 3), (20.0, 0.01, 2000), (1.0, 1 / 3, 3), (0.7, 0.07, 10)])
def test_whole_number_of_ticks_is_accepted(consensus_data, duration, dt, T):
    consensus_data.update(duration=duration, control_dt=dt, physics={"timestep": dt})
    sc = api.load(consensus_data)
    assert sc.ticks == T
    np.testing.assert_array_equal(sc.times, np.arange(T + 1) * dt)  # by multiplication


@pytest.mark.parametrize("duration, dt", [(0.35, 0.1), (1.0, 0.3), (0.0, 0.1), (-1.0, 0.1), (1.0, 0.0), (1.0, -0.1)])
def test_no_whole_number_of_ticks_is_refused(consensus_data, duration, dt):
    consensus_data.update(duration=duration, control_dt=dt)
    with pytest.raises(ScenarioError) as exc:
        api.load(consensus_data)
    assert exc.value.path in ("duration", "control_dt")


# --- --set ----------------------------------------------------------------------------------------------


def test_set_by_index_and_by_name_agree(consensus_data):
    a = api.load(consensus_data, ["robots.1.pose=[3, 4, pi/2]"])
    b = api.load(consensus_data, ["robots.F1.pose=[3, 4, pi/2]"])
    c = api.load(consensus_data, ["robots.-2.pose=[3, 4, pi/2]"])
    assert a == b == c
    assert a.robots[1].pose == (3.0, 4.0, math.pi / 2)
    assert a != api.load(consensus_data)


def test_set_values_are_yaml(consensus_data, lphi_data):
    sc = api.load(consensus_data, ["limits=none", "controller.k_heading=2.5", "leader.reference.heading=-pi/2",
                                   "notes='hello: world'"])
    assert sc.limits == "none" and sc.controller.k_heading == 2.5 and sc.leader.reference.heading == -math.pi / 2
    assert np.isinf(sc.fleet_limits.omega_max).all() and sc.notes == "hello: world"
    with pytest.raises(ScenarioError, match="notes"):  # unquoted, `hello: world` is a YAML mapping
        api.load(consensus_data, ["notes=hello: world"])
    lp = api.load(lphi_data, ["controller.pairs.F2.distance=2.5", "controller.pairs.0.angle=0.2"])
    assert lp.controller.pairs[1].distance == 2.5 and lp.controller.pairs[0].angle == 0.2


@pytest.mark.parametrize("item, words", [
    ("robots.F9.pose=[0, 0, 0]", "F9"),
    ("robots.7.pose=[0, 0, 0]", "out of range"),
    ("robots.F1.pose=[0, 0]", "robots.1.pose"),
    ("duration", "path=value"),
    ("controller.k_hedaing=1", "k_heading"),
])
def test_bad_set_is_refused(consensus_data, item, words):
    with pytest.raises(ScenarioError) as exc:
        api.load(consensus_data, [item])
    assert words in str(exc.value)


# --- validation names the key path ----------------------------------------------------------------------


@pytest.mark.parametrize("mutate, path, words", [
    (lambda d: d.update(durations=1), "durations", "did you mean 'duration'"),
    (lambda d: d["robots"][1].update(pos=[0, 0, 0]), "robots.1.pos", "did you mean 'pose'"),
    (lambda d: d.pop("duration"), "duration", "required"),
    (lambda d: d["robots"][2].update(pose=[0, "x", 0]), "robots.2.pose.1", "number"),
    (lambda d: d.update(seed=1.5), "seed", "whole number"),
    (lambda d: d.update(leader=[1, 2]), "leader", "mapping"),
    (lambda d: d.update(robots={"L0": {}}), "robots", "list"),
    (lambda d: d["robots"][1].update(name="L0"), "robots.1.name", "duplicate"),
    (lambda d: d["robots"][1].update(name="1abc"), "robots.1.name", "valid robot name"),
    (lambda d: d.update(name="a b"), "name", "must match"),
    (lambda d: d["leader"].update(robot="LO"), "leader.robot", "did you mean 'L0'"),
    (lambda d: d.update(robot="p3d"), "robot", "did you mean 'p3dx'"),
    (lambda d: d["controller"].update(type="consensu"), "controller.type", "did you mean 'consensus'"),
    (lambda d: d.update(limits="off"), "limits", "none"),
    (lambda d: d.update(limits={"max_speed": -1, "max_accel": 1}), "limits.max_speed", "positive"),
    (lambda d: d.update(schema=2), "schema", "unsupported"),
    (lambda d: d.update(physics={"sensing": "gps"}), "physics.sensing", "truth"),
    (lambda d: d.update(physics={"overrides": {"F7": {}}}), "physics.overrides.F7", "unknown robot"),
    (lambda d: d["graph"].update(adjacency=[[0, 0, 0], [1, 0, 0], [0, 1, 0]]), "graph", "exactly one"),
    (lambda d: d.update(graph={"edges": [["L0", "F1", -2], ["F1", "F2"]]}), "graph.edges.0.2", "positive"),
    (lambda d: d.update(graph={"edges": [["L0", "F1"], ["F1"]]}), "graph.edges.1", "sender"),
])
def test_validation_errors_name_the_key(consensus_data, mutate, path, words):
    mutate(consensus_data)
    with pytest.raises(ScenarioError) as exc:
        api.load(consensus_data)
    assert exc.value.path == path, str(exc.value)
    assert words in exc.value.message


def test_errors_name_the_file(tmp_path, consensus_data):
    consensus_data["durration"] = 3
    path = write_yaml(tmp_path / "bad.yaml", consensus_data)
    with pytest.raises(ScenarioError) as exc:
        api.load(path)
    assert str(exc.value).startswith(f"{path}: durration: unknown key")


def test_recursive_yaml_alias_is_an_input_error(tmp_path, consensus_data):
    text = yaml.safe_dump(consensus_data, sort_keys=False) + "notes: &a [*a]\n"
    path = tmp_path / "alias.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError):
        api.load(path)


# --- the resolved scenario --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_resolved_scenario_loads_again_equal(name):
    sc = api.load(SCENARIOS / f"{name}.yaml")
    again = api.load(yaml.safe_load(sc.to_yaml()))
    assert again == sc
    assert again.to_yaml() == sc.to_yaml()  # a fixed point
    resolved = yaml.safe_load(sc.to_yaml())
    assert resolved["duration"] == sc.duration and resolved["control_dt"] == sc.control_dt
    assert resolved["notes"] == sc.notes and "physics" in resolved  # defaults are written out


def test_validate_output_reloads_and_reruns_identically(capsys, tmp_path):
    path = SCENARIOS / "paper_example2_lphi.yaml"
    assert cli.main(["validate", str(path), "--set", "duration=30", "--set", "robots.F2.speed=0.1"]) == 0
    out = capsys.readouterr().out
    resolved = write_yaml(tmp_path / "resolved.yaml", yaml.safe_load(out))
    a_sc, b_sc = api.load(path, ["robots.F2.speed=0.1"]), api.load(resolved)
    assert a_sc == b_sc
    a, b = simulate(a_sc, "kinematic").arrays, simulate(b_sc, "kinematic").arrays
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# --- the key reference ---------------------------------------------------------------------------------------


def expected_keys(cls, prefix=""):
    """Every key path of the dataclass schema, in `mjformation schema`'s notation."""
    hints = typing.get_type_hints(cls)
    keys = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        keys.append(key)
        if "parse" in f.metadata:  # a custom YAML form (edges as [sender, receiver, weight] lists...)
            continue  # its parts are not keys; limits and controller are added by the caller
        tp = hints[f.name]
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if typing.get_origin(tp) in (typing.Union, getattr(__import__("types"), "UnionType")) and len(args) == 1:
            tp = args[0]
        if typing.get_origin(tp) is tuple and typing.get_args(tp)[-1] is Ellipsis:
            inner, key = typing.get_args(tp)[0], key + "[]"
        elif typing.get_origin(tp) is dict:
            inner, key = typing.get_args(tp)[1], key + ".<name>"
        else:
            inner = tp
        if dataclasses.is_dataclass(inner):
            keys.extend(expected_keys(inner, key))
    return keys


def test_schema_lists_every_key_and_is_generated(capsys):
    assert cli.main(["schema"]) == 0
    out = capsys.readouterr().out
    listed = {line.split()[0] for line in out.splitlines() if line and not line.startswith(("controller.type:", " "))}
    for must in ("controller.k_v", "controller.k_w", "controller.cos_eps", "controller.d_min", "controller.pairs[].angle",
                 "physics.patches[].friction", "leader.reference.heading", "leader.inputs", "graph.adjacency",
                 "limits.max_speed", "robots[].speed"):
        assert must in listed, must
    want = set(expected_keys(scenario_mod.Scenario))
    want |= set(expected_keys(scenario_mod.Limits, "limits"))
    for kind in REGISTRY.values():
        if dataclasses.is_dataclass(kind.config):  # user controllers may take free keys instead
            want |= set(expected_keys(kind.config, "controller"))
    want.discard("controller.type")  # listed per controller as `controller.type: NAME`
    assert want - listed == set()
    for name in REGISTRY:
        assert f"controller.type: {name}" in out
    # every top-level field of the Scenario dataclass appears: generated from the code
    for f in dataclasses.fields(scenario_mod.Scenario):
        assert f.name in listed


def test_encoder_noise_needs_odometry():
    """Only odometry reads the encoders: noise on them under `sensing: truth` would silently do
    nothing (the run would be bit-identical to the noiseless one)."""
    data = small_consensus()
    data["physics"] = {"encoder_noise": 0.5}
    with pytest.raises(ScenarioError, match=r"physics.encoder_noise: only odometry reads the wheel encoders"):
        scenario_mod.from_dict(data)
    data["physics"]["sensing"] = "odometry"
    assert scenario_mod.from_dict(data).physics.encoder_noise == 0.5
