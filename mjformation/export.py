"""Export a run directory (SPEC §8.3) as CSV tables or as one MATLAB .mat file.

CSV (`export_run(run, "csv", out_dir)`), written into a directory, plain RFC 4180 files with a
header row; floats are written with Python's shortest round-trip repr, so reading them back gives
the recorded float64 values exactly (``nan`` where a partial run has no data):

- ``robots.csv`` — long format, one row per (tick, robot), rows ordered by tick then robot index:
  ``t, tick, robot, x, y, theta, v, w, v_cmd, w_cmd, v_applied, w_applied`` (pose, measured
  velocity, raw command, applied command), then ``saturated`` (``True``/``False``: a limit changed
  the command) when recorded; physics runs add ``wheel_target_R, wheel_target_L,
  wheel_speed_R, wheel_speed_L, wheel_torque_R, wheel_torque_L, wheel_energy_R, wheel_energy_L,
  slip_lat, slip_long_R, slip_long_L``. Any other per-robot array of results.npz, shape (T+1, N, ...), adds its columns
  (``<key>`` or ``<key>_0, <key>_1, ...``). Wheels are (R, L) as in `mjformation.robot`.
  In pandas: ``pd.read_csv("robots.csv").pivot(index="t", columns="robot", values="x")``.
- ``ticks.csv`` — one row per tick for per-tick arrays of shape (T+1,) (physics: ``contacts``);
  only written when there is one.
- ``qpos.csv`` — wide: ``t, tick, qpos_0 .. qpos_{nq-1}`` (physics); likewise ``<key>.csv`` for any
  other (T+1, m) array.
- the tables of the run's controller type (`ControllerType.tables`): ``pairs.csv`` for l–φ runs,
  one row per (tick, pair): ``t, tick, follower, leader, D, phi, alpha, beta, D_d, alpha_d, e_D,
  e_alpha`` (SPEC §5.2; paper eqs. 9–12, Figs. 16–19).
- ``metrics.csv`` — metrics.json flattened: ``key, value`` with dotted keys
  (``followers.F1.distance_error``); lists as JSON text, null as an empty field.

MAT (`export_run(run, "mat", out)`), via `scipy.io.savemat` (MAT 5, compressed, 1-D arrays as
columns): every array of results.npz under its own name (string arrays such as ``names`` as cell
arrays of char; arrays keep their shape, e.g. ``pose`` is (T+1)×N×3); ``metrics`` as a struct
(null → ``[]``, lists of strings → cells); ``metrics_json`` and ``scenario_yaml`` as the exact text;
``npz_keys``, ``npz_vars``, ``npz_shapes``, ``npz_dtypes`` (parallel cells) so `read_mat` restores
the npz arrays exactly (names, shapes, dtypes).
"""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import numpy as np
import scipy.io

from .metrics import flatten
from .notes import note as warn
from .results import check_output, check_place, controller_of, load, write_file, write_files

FORMATS = ("csv", "mat")

ROBOT_COLUMNS = {  # known per-robot arrays and their column names; wheels are (R, L)
    "pose": ["x", "y", "theta"],
    "vel": ["v", "w"],
    "cmd": ["v_cmd", "w_cmd"],
    "applied": ["v_applied", "w_applied"],
    "saturated": ["saturated"],
    "wheel_target": ["wheel_target_R", "wheel_target_L"],
    "wheel_speed": ["wheel_speed_R", "wheel_speed_L"],
    "wheel_torque": ["wheel_torque_R", "wheel_torque_L"],
    "wheel_energy": ["wheel_energy_R", "wheel_energy_L"],
    "slip_lat": ["slip_lat"],
    "slip_long": ["slip_long_R", "slip_long_L"],
}
WIDE_KEYS = {"qpos"}  # (T+1, m) arrays whose second axis is not the robot, whatever m is
META_VARS = ("metrics", "metrics_json", "scenario_yaml", "npz_keys", "npz_vars", "npz_shapes", "npz_dtypes")
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def _load(run):
    if isinstance(run, (str, os.PathLike)):
        return load(run)
    return run


def export_run(run, fmt: str, out=None) -> list[Path]:
    """Export one run as CSV tables or a MATLAB file; return the written paths.

    Args:
      run: a `Run` (`mjformation.results.load`) or a run directory.
      fmt: ``"csv"`` or ``"mat"``.
      out: csv: the directory to write the tables into (default ``<run>/export``); mat: the file
        (default ``<run>/results.mat``; a directory, or any path not ending in ``.mat``, gets
        ``results.mat`` inside it). Existing files are overwritten.
    """
    fmt = fmt.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}: choose one of {', '.join(FORMATS)}")
    run = _load(run)
    if out is not None:
        out = check_place(out)  # a name too long, a link to nowhere: refused before the tests below
    if fmt == "csv":
        out_dir = Path(out) if out is not None else Path(run.path) / "export"
        return write_csv(run, out_dir)
    if out is None:
        path = Path(run.path) / "results.mat"
    else:
        path = Path(out)
        if path.is_dir() or path.suffix.lower() != ".mat":
            path = path / "results.mat"
    return [write_mat(run, path)]


# --------------------------------------------------------------------------------------------- CSV


def _columns_of(key: str, a: np.ndarray) -> list[str]:
    """Column names of one per-robot array (T+1, N, ...)."""
    k = int(np.prod(a.shape[2:], dtype=int))
    known = ROBOT_COLUMNS.get(key)
    if known is not None and len(known) == k:
        return known
    return [key] if a.ndim == 2 else [f"{key}_{j}" for j in range(k)]


def _flat(a: np.ndarray) -> list:
    return np.asarray(a).reshape(-1).tolist()


def _table_writer(header: list[str], columns: list[list]):
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(zip(*columns))

    return write


def _classify(arrays: dict):
    """Split the npz arrays into per-robot, per-tick, wide per-tick and other arrays."""
    t = np.asarray(arrays["t"])
    T1 = t.shape[0]
    N = len(arrays["names"])
    robot, tick, wide, other = [], [], [], []
    for key, a in arrays.items():
        a = np.asarray(a)
        if key in ("t", "names"):
            continue
        if a.ndim >= 2 and a.shape[0] == T1 and a.shape[1] == N and key not in WIDE_KEYS:
            robot.append(key)
        elif a.ndim == 1 and a.shape[0] == T1:
            tick.append(key)
        elif a.ndim == 2 and a.shape[0] == T1:
            wide.append(key)
        else:
            other.append(key)
    order = list(ROBOT_COLUMNS)  # the documented order first, then the rest as in the npz
    robot.sort(key=lambda k: order.index(k) if k in order else len(order))
    return robot, tick, wide, other


def write_csv(run, out_dir) -> list[Path]:
    """The CSV tables described in the module docstring, in `out_dir`; returns their paths.

    The output is checked before any work, every table is computed before the first is written,
    and they are written all or none: an export that fails (a run whose scenario does not match
    its arrays, a full disk) writes nothing."""
    run = _load(run)
    out_dir = check_output(out_dir, directory=True)
    arrays = {k: np.asarray(v) for k, v in run.arrays.items()}
    t = arrays["t"].astype(float)
    names = [str(n) for n in arrays["names"]]
    T1, N = t.shape[0], len(names)
    ticks = np.rint(t / run.scenario.control_dt).astype(np.int64)  # the tick k of each row (record_dt: not the row)
    robot_keys, tick_keys, wide_keys, other_keys = _classify(arrays)
    tables: list[tuple[str, list[str], list[list]]] = []  # (file name, header, columns)

    header, cols = ["t", "tick", "robot"], [np.repeat(t, N).tolist(), np.repeat(ticks, N).tolist(), names * T1]
    for key in robot_keys:
        a = arrays[key]
        names_k = _columns_of(key, a)
        flat = a.reshape(T1 * N, len(names_k))
        header += names_k
        cols += [flat[:, j].tolist() for j in range(len(names_k))]
    tables.append(("robots.csv", header, cols))

    if tick_keys:
        tables.append(("ticks.csv", ["t", "tick", *tick_keys],
                       [t.tolist(), ticks.tolist(), *[_flat(arrays[k]) for k in tick_keys]]))
    for key in wide_keys:
        a = arrays[key]
        tables.append((f"{key}.csv", ["t", "tick", *[f"{key}_{j}" for j in range(a.shape[1])]],
                       [t.tolist(), ticks.tolist(), *[a[:, j].tolist() for j in range(a.shape[1])]]))
    for key in other_keys:
        a = np.asarray(arrays[key])
        a2 = a.reshape(1, 1) if a.ndim == 0 else a.reshape(a.shape[0], -1)
        head = [key] if a2.shape[1] == 1 else [f"{key}_{j}" for j in range(a2.shape[1])]
        tables.append((f"{key}.csv", head, [a2[:, j].tolist() for j in range(a2.shape[1])]))

    kind, scenario, note = controller_of(run)  # the controller type's own tables (l–φ: pairs.csv)
    if note:
        warn(note)
    own = kind.tables(scenario, arrays) if scenario is not None else []
    if own and list(scenario.names) != names:  # the run's scenario.yaml does not describe its arrays
        where = f"{Path(run.path) / 'scenario.yaml'}: " if run.path is not None else ""
        raise ValueError(f"{where}robots {list(scenario.names)} do not match results.npz names {names}")
    tables += own

    rows = list(_flatten_metrics(run.metrics or {}))
    tables.append(("metrics.csv", ["key", "value"], [[k for k, _ in rows], [v for _, v in rows]]))
    return write_files([(out_dir / name, _table_writer(header, columns)) for name, header, columns in tables])


def _flatten_metrics(m):
    """(dotted key, cell) of every metric, provenance included: None empty, lists as JSON."""
    for name, value in flatten(m).items():
        yield name, "" if value is None else json.dumps(value) if isinstance(value, (list, tuple)) else value


# --------------------------------------------------------------------------------------------- MAT


def _mat_name(key: str, taken: set[str]) -> str:
    """A MATLAB identifier for `key` (letters, digits, underscores; starts with a letter)."""
    name = key if _IDENT.match(key) else "x" + re.sub(r"[^A-Za-z0-9_]", "_", key)
    name = name[:63]
    base, n = name, 1
    while name in taken:
        n += 1
        name = f"{base[:59]}_{n}"
    taken.add(name)
    return name


def _mat_value(v):
    """A JSON value as savemat wants it: dict → struct, None → [], lists → arrays or cells."""
    if v is None:
        return np.zeros((0, 0))
    if isinstance(v, dict):
        taken: set[str] = set()
        return {_mat_name(str(k), taken): _mat_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        if not v:
            return np.zeros((0, 0))
        if all(isinstance(x, bool) for x in v):
            return np.array(v, dtype=bool)
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            return np.array(v, dtype=float)
        try:  # a rectangular list of lists of numbers is a matrix
            a = np.array(v, dtype=float)
            if a.ndim >= 2:
                return a
        except (TypeError, ValueError):
            pass
        cell = np.empty((len(v),), dtype=object)
        for i, x in enumerate(v):
            cell[i] = _mat_value(x)
        return cell
    return v


def write_mat(run, path) -> Path:
    """The .mat file described in the module docstring at `path`; returns it."""
    run = _load(run)
    path = check_output(path)
    taken = set(META_VARS)
    mdict, keys, vars_, shapes, dtypes = {}, [], [], [], []
    for key, a in run.arrays.items():
        a = np.asarray(a)
        var = _mat_name(key, taken)
        if a.dtype.kind in "US":
            cell = np.empty(a.shape, dtype=object)
            for idx in np.ndindex(a.shape):
                cell[idx] = str(a[idx])
            mdict[var] = cell
        else:
            mdict[var] = a
        keys.append(key)
        vars_.append(var)
        shapes.append(np.array(a.shape, dtype=float).reshape(1, -1))
        dtypes.append(a.dtype.str)

    def as_cell(items: list) -> np.ndarray:
        cell = np.empty((len(items),), dtype=object)
        cell[:] = [None] * len(items)
        for i, x in enumerate(items):
            cell[i] = x
        return cell

    mdict["npz_keys"] = as_cell(keys)
    mdict["npz_vars"] = as_cell(vars_)
    mdict["npz_shapes"] = as_cell(shapes)
    mdict["npz_dtypes"] = as_cell(dtypes)
    metrics = run.metrics or {}
    mdict["metrics"] = _mat_value(metrics)
    mdict["metrics_json"] = json.dumps(metrics, indent=1)
    mdict["scenario_yaml"] = run.scenario_text  # scenario.yaml as written
    return write_file(path, lambda tmp: scipy.io.savemat(tmp, mdict, do_compression=True, oned_as="column",
                                                         long_field_names=True))


def _cell_str(x) -> str:
    a = np.asarray(x)
    return "" if a.size == 0 else str(a.reshape(-1)[0])


def read_mat(path) -> tuple[dict[str, np.ndarray], dict]:
    """Read a file written by `export_run(..., "mat")`: (the results.npz arrays, the metrics dict).

    Arrays come back with their npz names, shapes and dtypes (string arrays as NumPy str arrays).
    """
    m = scipy.io.loadmat(path)
    cells = {k: m[k].reshape(-1) for k in ("npz_keys", "npz_vars", "npz_shapes", "npz_dtypes")}
    arrays = {}
    for key, var, shape, dtype in zip(*(cells[k] for k in ("npz_keys", "npz_vars", "npz_shapes", "npz_dtypes"))):
        key, var, dtype = _cell_str(key), _cell_str(var), np.dtype(_cell_str(dtype))
        shape = tuple(int(s) for s in np.asarray(shape).reshape(-1))
        a = m[var]
        if dtype.kind in "US":
            a = np.array([_cell_str(x) for x in a.reshape(-1, order="F")], dtype=dtype)
            a = a.reshape(shape, order="F")
        else:
            a = np.asarray(a).astype(dtype, copy=False).reshape(shape)
        arrays[key] = a
    metrics = json.loads(_cell_str(m["metrics_json"]))
    return arrays, metrics
