"""The one declaration of results.npz's arrays (`mjformation.arrays`): the writers allocate from it,
the reader refuses whatever contradicts it (a wrong shape, dtype, text where numbers are due, an
index out of range, the arrays of a feature the run does not have), and `export` — CSV and MAT —
refuses such a run with one `error:` line and exit 2, writing nothing."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjformation import api, arrays, results

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import main_in_process, small_consensus, write_yaml  # noqa: E402


def _everything() -> dict:
    """small_consensus with every feature that adds arrays: a radio, a safety filter, an obstacle."""
    data = small_consensus()
    data["communication"] = {"delay": 0.05, "loss": 0.2}
    data["safety"] = {}
    data["obstacles"] = [{"shape": "cylinder", "center": [4.0, 4.0], "radius": 0.3},
                         {"shape": "box", "center": [-4.0, 4.0], "size": [0.5, 0.5]}]
    return data


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A kinematic and a physics run with every feature (the physics one dead-reckons: `sensing`)."""
    base = tmp_path_factory.mktemp("format")
    out = {}
    for backend in ("kinematic", "physics"):
        data = _everything()
        if backend == "physics":
            data["physics"] = {"sensing": "odometry"}
        sc = api.load(write_yaml(base / f"{backend}.yaml", data))
        out[backend] = api.run(sc, backend=backend, out=base / backend).path
    return out


def _arrays(path: Path) -> dict:
    with np.load(path / "results.npz") as z:
        return {k: z[k] for k in z.files}


def test_every_array_of_a_run_is_declared_with_its_shape_and_dtype(runs):
    for backend, path in runs.items():
        run = results.load(path)
        a = _arrays(path)
        features = arrays.features_of(run.scenario, backend)
        assert {"channel", "safety"} <= features and ("obstacles" in features) == (backend == "physics")
        assert ("physics" in features and "sensing" in features) == (backend == "physics")
        want = arrays.expected(features, arrays.sizes_of(run.scenario), len(a["t"]))
        assert set(a) == set(want)
        for key, (shape, spec) in want.items():
            assert a[key].shape[:len(shape)] == tuple(shape[:-1] if shape[-1] is None else shape) or key == "qpos"
            assert a[key].dtype.kind == "U" if spec.text else a[key].dtype == np.dtype(spec.dtype), key


def test_a_kinematic_run_holds_only_the_arrays_of_its_features(tmp_path):
    sc = api.load(write_yaml(tmp_path / "s.yaml", small_consensus()))
    path = api.run(sc, out=tmp_path / "run").path
    assert set(_arrays(path)) == {a.name for a in arrays.ARRAYS if a.feature == "always"}


def test_the_table_of_arrays_is_generated_from_the_declaration():
    table = arrays.markdown_table().splitlines()
    assert table[0].startswith("| array | shape | dtype | present |")
    assert len(table) == 2 + len(arrays.ARRAYS)
    for row, a in zip(table[2:], arrays.ARRAYS):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[0] == f"`{a.name}`" and cells[3] == a.feature and cells[4] == a.doc
        assert cells[2] == ("text" if a.text else a.dtype)
    assert "| `safe_cmd` | (T, N, 2) | float64 | safety |" in arrays.markdown_table()


def _damaged(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst)
    a = _arrays(src)
    edit(a)
    np.savez(dst / "results.npz", **a)
    return dst


def _set(key, value):
    return lambda a: a.__setitem__(key, value(a) if callable(value) else value)


def _drop_feature(feature):
    return lambda a: [a.pop(s.name) for s in arrays.ARRAYS if s.feature == feature]


DAMAGES = {  # backend, edit, what the one line says
    "safe_cmd-wrong-shape": ("kinematic", _set("safe_cmd", lambda a: a["safe_cmd"][:, :, :1]),
                             "safe_cmd has shape (11, 3, 1)"),
    "safe_cmd-as-text": ("physics", _set("safe_cmd", lambda a: a["safe_cmd"].astype(str)), "safe_cmd holds text, not float64"),
    "safe_cmd-float32": ("kinematic", _set("safe_cmd", lambda a: a["safe_cmd"].astype(np.float32)),
                         "safe_cmd holds type float32, not float64"),
    "safety_infeasible-yes": ("kinematic", _set("safety_infeasible", lambda a: np.full(a["t"].shape, "yes")),
                              "safety_infeasible holds text, not bool"),
    "safety_active-as-ints": ("physics", _set("safety_active", lambda a: a["safety_active"].astype(np.int64)),
                              "safety_active holds type int64, not bool"),
    "safety_correction-a-tick-short": ("kinematic", _set("safety_correction", lambda a: a["safety_correction"][:-1]),
                                       "safety_correction has shape (10, 3)"),
    "obstacle_contact_with-99": ("physics", _set("obstacle_contact_with",
                                                 lambda a: np.where(np.arange(3) == 1, 99, a["obstacle_contact_with"]).astype(np.int32)),
                                 "obstacle_contact_with holds 99, not an obstacle index (−1 or 0 to 1, the run has 2 obstacles)"),
    "obstacle_contacts-text": ("physics", _set("obstacle_contacts", lambda a: a["obstacle_contacts"].astype(str)),
                               "obstacle_contacts holds text, not int32"),
    "contact_with-7": ("physics", _set("contact_with", lambda a: np.full_like(a["contact_with"], 7)),
                       "contact_with holds 7, not a robot index (−1 or 0 to 2, the run has 3 robots)"),
    "contact_with--2": ("physics", _set("contact_with", lambda a: np.full_like(a["contact_with"], -2)),
                        "contact_with holds -2, not a robot index"),
    "obstacle-arrays-on-a-kinematic-run": ("kinematic", _set("obstacle_contacts", lambda a: np.zeros(len(a["t"]), np.int32)),
                                           "holds physics arrays (obstacle_contacts) but metrics.json says a kinematic run"),
    "link_delivered-5": ("kinematic", _set("link_delivered", lambda a: np.full_like(a["link_delivered"], 5)),
                         "link_delivered holds 5, not one of -1 to 1"),
    "link_age-wrong-links": ("physics", _set("link_age", lambda a: a["link_age"][:, :1]), "link_age has shape (11, 1)"),
    "safety-arrays-missing": ("kinematic", _drop_feature("safety"), "missing arrays safe_cmd, safety_active"),
    "measured_pose-missing": ("physics", lambda a: a.pop("measured_pose"), "missing arrays measured_pose (of a physics run)"),
    "an-undeclared-array": ("kinematic", _set("extra", lambda a: np.zeros(3)), "holds arrays that no run writes (extra)"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_a_damaged_array_is_refused_by_load(runs, tmp_path, damage):
    backend, edit, says = DAMAGES[damage]
    bad = _damaged(runs[backend], tmp_path / "bad", edit)
    with pytest.raises(results.RunDirError) as exc:
        results.load(bad)
    text = str(exc.value)
    assert text.startswith(str(bad / "results.npz")) and says in text and "\n" not in text, text


@pytest.mark.parametrize("key,says", [
    ("safety", "holds safety arrays (safe_cmd, safety_active, safety_correction, safety_infeasible, safety_failed) but the run has no safety filter"),
    ("communication", "holds channel arrays (link_arrived, link_age, link_delivered) but the run has no communication model"),
    ("obstacles", "holds obstacles arrays (obstacle_contacts, obstacle_contact_with) but the run has no obstacles"),
])
def test_arrays_of_a_feature_the_run_does_not_have_are_refused(runs, tmp_path, key, says):
    """A copy of the physics run whose scenario.yaml lacks the scenario key that adds those arrays."""
    bad = tmp_path / "bad"
    shutil.copytree(runs["physics"], bad)
    sc = yaml.safe_load((bad / "scenario.yaml").read_text())
    sc.pop(key)
    (bad / "scenario.yaml").write_text(yaml.safe_dump(sc))
    with pytest.raises(results.RunDirError) as exc:
        results.load(bad)
    assert says in str(exc.value), str(exc.value)


def _main(argv, capsys):
    rc, _, err = main_in_process(argv, capsys)
    return rc, err


@pytest.mark.parametrize("damage", ["safe_cmd-as-text", "safety_infeasible-yes", "obstacle_contact_with-99",
                                    "obstacle-arrays-on-a-kinematic-run", "link_delivered-5"])
@pytest.mark.parametrize("fmt", ["csv", "mat"])
def test_export_refuses_a_damaged_run_with_one_line(runs, tmp_path, capsys, damage, fmt):
    backend, edit, says = DAMAGES[damage]
    bad = _damaged(runs[backend], tmp_path / "bad", edit)
    out = tmp_path / ("out.mat" if fmt == "mat" else "csv")
    rc, err = _main(["export", bad, "--format", fmt, "--out", out], capsys)
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def test_the_memory_check_sizes_the_arrays_from_the_declaration(tmp_path, monkeypatch, capsys):
    """The estimate before the run is the declared arrays' bytes: a machine a byte too small refuses."""
    import os

    from mjformation import simulate as sim

    sc = api.load(write_yaml(tmp_path / "s.yaml", small_consensus()))
    need = arrays.nbytes(arrays.series("always", arrays.sizes_of(sc)), sc.ticks + 1)
    real = os.sysconf

    def sysconf(name):
        return {"SC_PHYS_PAGES": 1, "SC_PAGE_SIZE": int(need / 0.8) - 1}.get(name) or real(name)

    monkeypatch.setattr(sim.os, "sysconf", sysconf)
    with pytest.raises(Exception, match="would need"):
        sim.Loop(sc)
    monkeypatch.setattr(sim.os, "sysconf", lambda name: {"SC_PHYS_PAGES": 1, "SC_PAGE_SIZE": int(need / 0.8) + 8}.get(name))
    sim.Loop(sc).close()


def test_metrics_json_unchanged_by_reading_back(runs):
    """The loader keeps metrics.json as written and the scenario's text as written."""
    for path in runs.values():
        run = results.load(path)
        assert run.metrics == json.loads((path / "metrics.json").read_text())
        assert run.scenario_text == (path / "scenario.yaml").read_text()
        assert run.scenario.name == "small-consensus" and run.scenario_data()["name"] == "small-consensus"


def test_scenario_yaml_writer_gives_pyyamls_text_for_plain_and_awkward_data():
    """to_yaml writes the entries it can itself and leaves the rest to PyYAML: the text is PyYAML's,
    byte for byte, for words, quoted strings, flags and nulls, floats of every form, nested and
    empty mappings and lists, lists of lists and long flow lines, and for a scenario of many robots
    whose names need quotes."""
    from mjformation.scenario import from_dict, model

    def dumped(data):
        return yaml.dump(data, Dumper=model._Dumper, sort_keys=False, allow_unicode=True, width=100)

    awkward = {
        "words": ["R0", "p3dx", "a-b", "x.y", "_u", "", "yes", "No", "null", "a b", "1", "θ", "on", "R:1", "#"],
        "floats": [0.0, -0.0, 1e17, 1.5e-300, float("inf"), -float("inf"), float("nan"), 2.0 / 3.0],
        "flags": {"t": True, "f": False, "n": None, "i": -7, "big": 10**30},
        "nested": {"a": {"b": {"c": [1, 2]}, "d": []}, "e": {}, "rows": [[0.0, 0.5, 0.2], [1.0, 0.5, 0.2]]},
        "items": [{"name": "L", "pose": [0.0, 1.0, 2.0], "wheels": {"r": 0.1}, "list": [{"k": 1}]},
                  {"name": "F", "x": [[1, 2], [3, 4]]}, 5, "w"],
        "nested_lists": [[[1]], {}],
        "long": [1.0 / 3.0] * 8,
        "many": list(range(9)),
    }
    written = []
    for key, value in awkward.items():
        try:
            text = "".join(model._block(key, value, ""))
        except model._NotPlain:
            continue
        assert text == dumped({key: value}), key
        written.append(key)
    assert {"floats", "flags", "nested", "items", "many"} <= set(written) and "words" not in written
    data = small_consensus()
    names = ["L0", "F1", "F2"] + [f"R{i}" for i in range(40)] + ["yes", "Off", "null", "nullx"]
    data["robots"] = [{"name": n, "pose": [float(i), 0.1 * i, 0.0]} for i, n in enumerate(names)]
    data["graph"] = {"edges": [[names[i // 2], names[i + 1]] for i in range(len(names) - 1)]}
    sc = from_dict(data)
    assert sc.to_yaml() == dumped(sc.to_dict())
    assert from_dict(yaml.safe_load(sc.to_yaml())).to_dict() == sc.to_dict()


def test_scenario_yaml_reads_back_and_is_pyyamls_text_for_the_bundled_scenarios():
    """scenario.yaml is written by LibYAML's emitter where PyYAML has it: the same text as PyYAML's
    Python emitter for every bundled scenario, and text that reads back to the same data wherever
    the two wrap a quoted string differently (long notes with a line break, unicode)."""
    from mjformation.resources import bundled_scenarios
    from mjformation.scenario import from_dict, model

    class Python(yaml.SafeDumper):
        pass

    Python.add_representer(list, model._represent_list)
    for path in bundled_scenarios().values():
        sc = api.load(path)
        assert sc.to_yaml() == yaml.dump(sc.to_dict(), Dumper=Python, sort_keys=False, allow_unicode=True, width=100)
    data = small_consensus()
    data["notes"] = "θ_ref = π/4 for every robot; " * 12 + "\nand a second line: ‘quoted’ — dashes"
    sc = from_dict(data)
    assert yaml.safe_load(sc.to_yaml()) == sc.to_dict()
