"""The arrays of a run's results.npz (SPEC §8.3), declared once.

Every array is named here with the shape of one recorded tick, its dtype, the feature of the run
that adds it and what it holds. The writers allocate their arrays from this table (`series`), the
reader validates every array of a run directory against it (`expected`, `check_values`), the
memory check before a run sizes the arrays from it (`nbytes`), and the documentation's table of
arrays is rendered from it (`markdown_table`).

Shapes are written in symbols: T the ticks the file holds (every tick, or with `record_dt` the ticks
0, R, 2R, … and the last one, R = record_dt / control_dt: `recorded_ticks`), N robots, E communication links
(graph edges), Q the width of MuJoCo's qpos. Per-tick arrays have T rows; `t` and `names` are
the axes themselves.

Features: a run holds the arrays of exactly the features it has, no more, no fewer:
  always     every run
  physics    the physics backend
  sensing    the physics backend with a measured state other than the truth (odometry, pose noise)
  obstacles  the physics backend in a world with obstacles (MuJoCo's robot–obstacle contacts)
  channel    a `communication:` model (a perfect radio records nothing)
  safety     a `safety:` filter
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FEATURES = ("always", "physics", "sensing", "obstacles", "channel", "safety")
PHYSICS_FEATURES = ("physics", "sensing", "obstacles")  # only the physics backend records these


@dataclass(frozen=True)
class ArraySpec:
    """One array of results.npz: `shape` of one recorded tick (symbols N, E, Q or integers), or of the
    whole array where `per_tick` is False (`t`, `names`); `index` names the size (N robots, M
    obstacles) that its values index, −1 meaning none."""

    name: str
    shape: tuple
    dtype: str
    feature: str
    doc: str
    per_tick: bool = True
    index: str | None = None

    @property
    def text(self) -> bool:
        return self.dtype == "U"


_F8, _I4, _B = "float64", "int32", "bool"

ARRAYS: tuple[ArraySpec, ...] = (
    ArraySpec("t", ("T",), _F8, "always", "times t_k = k · control_dt (s) of the ticks held", per_tick=False),
    ArraySpec("names", ("N",), "U", "always", "robot names, in the order of every per-robot axis", per_tick=False),
    ArraySpec("pose", ("N", 3), _F8, "always", "true pose (x, y, θ) (m, rad; θ unwrapped)"),
    ArraySpec("cmd", ("N", 2), _F8, "always", "the controller's raw command (v, w)"),
    ArraySpec("applied", ("N", 2), _F8, "always", "the command after the safety filter and the limits"),
    ArraySpec("vel", ("N", 2), _F8, "always", "measured body velocity (v, w)"),
    ArraySpec("saturated", ("N",), _B, "always", "a limit changed the command"),
    ArraySpec("wheel_target", ("N", 2), _F8, "physics", "wheel speed targets the motors tracked (rad/s)"),
    ArraySpec("wheel_speed", ("N", 2), _F8, "physics", "wheel joint speeds at t_k (rad/s)"),
    ArraySpec("wheel_torque", ("N", 2), _F8, "physics", "motor torques of the tick's last physics step (N·m)"),
    ArraySpec("wheel_energy", ("N", 2), _F8, "physics", "energy each motor delivered over the tick (J)"),
    ArraySpec("slip_lat", ("N",), _F8, "physics", "lateral slip velocity at the axle midpoint (m/s)"),
    ArraySpec("slip_long", ("N", 2), _F8, "physics", "longitudinal slip r ω − v_contact per wheel (m/s)"),
    ArraySpec("contacts", (), _I4, "physics", "robot–robot pairs in contact"),
    ArraySpec("contact_with", ("N",), _I4, "physics", "lowest index of another robot touched, −1 if none", index="N"),
    ArraySpec("qpos", ("Q",), _F8, "physics", "the full MuJoCo state"),
    ArraySpec("measured_pose", ("N", 3), _F8, "sensing", "the pose the controller saw"),
    ArraySpec("true_vel", ("N", 2), _F8, "sensing", "true body velocity (v, w)"),
    ArraySpec("obstacle_contacts", (), _I4, "obstacles", "robot–obstacle pairs in contact"),
    ArraySpec("obstacle_contact_with", ("N",), _I4, "obstacles", "lowest index of an obstacle touched, −1 if none",
              index="M"),
    ArraySpec("link_arrived", ("E",), _B, "channel", "a message arrived on the link this tick"),
    ArraySpec("link_age", ("E",), _F8, "channel", "age of the message the receiver holds (s)"),
    ArraySpec("link_delivered", ("E",), "int8", "channel", "the message sent this tick: 1 arrives, 0 lost, −1 due after the run"),
    ArraySpec("safe_cmd", ("N", 2), _F8, "safety", "the safety filter's output (v, w)"),
    ArraySpec("safety_active", ("N",), _B, "safety", "the filter changed the robot's command"),
    ArraySpec("safety_correction", ("N",), _F8, "safety", "size of the filter's correction (m/s)"),
    ArraySpec("safety_infeasible", (), _B, "safety", "no command met every constraint"),
    ArraySpec("safety_failed", (), _B, "safety", "the QP solver stopped without an answer (told apart from infeasible)"),
)
BY_NAME = {a.name: a for a in ARRAYS}
# values an array may hold beyond its dtype's range (link_delivered: −1, 0 or 1)
_VALUES = {"link_delivered": (-1, 1)}


def dtype_of(spec: ArraySpec) -> np.dtype:
    return np.dtype(spec.dtype)


def features_of(scenario, backend: str) -> frozenset[str]:
    """The features of a run of `scenario` on `backend`: which arrays its results.npz holds."""
    on = {"always"}
    if backend == "physics":
        on.add("physics")
        phys = scenario.physics
        if phys.sensing != "truth" or phys.pose_noise > 0:
            on.add("sensing")
        if scenario.obstacles:
            on.add("obstacles")
    if scenario.communication is not None:
        on.add("channel")
    if scenario.safety is not None:
        on.add("safety")
    return frozenset(on)


def sizes_of(scenario, qpos: int | None = None) -> dict[str, int]:
    """The sizes of the shape symbols for `scenario` (Q only where known: a compiled world's nq)."""
    out = {"N": len(scenario.robots), "E": len(scenario.links.src), "M": len(scenario.obstacles or ())}
    if qpos is not None:
        out["Q"] = qpos
    return out


def tick_shape(spec: ArraySpec, sizes: dict[str, int]) -> tuple[int, ...]:
    return tuple(sizes[d] if isinstance(d, str) else d for d in spec.shape)


def series(feature: str, sizes: dict[str, int]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The per-tick arrays of one feature as a writer allocates them: name -> (shape of one tick, dtype)."""
    return {a.name: (tick_shape(a, sizes), dtype_of(a)) for a in ARRAYS if a.feature == feature and a.per_tick}


def expected(features, sizes: dict[str, int], rows: int) -> dict[str, tuple[tuple[int, ...], ArraySpec]]:
    """name -> (full shape, spec) of every array a run with `features` holds, `rows` ticks recorded.
    Q may be missing from `sizes`: qpos then takes the width its file declares (`None` here)."""
    out = {}
    for a in ARRAYS:
        if a.feature not in features:
            continue
        if not a.per_tick:
            out[a.name] = (tuple(rows if d == "T" else sizes[d] for d in a.shape), a)
        else:
            out[a.name] = ((rows, *(sizes.get(d) if isinstance(d, str) else d for d in a.shape)), a)
    return out


def nbytes(series_: dict, rows: int) -> int:
    """Bytes of per-tick arrays (name -> (shape of one tick, dtype)) holding `rows` ticks."""
    return sum(rows * math.prod(shape) * np.dtype(dt).itemsize for shape, dt in series_.values())


def recorded_ticks(done: int, every: int) -> np.ndarray:
    """The ticks k a run records when it completed `done` ticks and records every `every`-th one
    (`record_dt` / `control_dt`): 0, every, 2·every, … and the last tick done − 1 (SPEC §8.3)."""
    k = np.arange(0, done, every)
    if done and k[-1] != done - 1:
        k = np.append(k, done - 1)
    return k


def value_fault(name: str, values: np.ndarray, sizes: dict[str, int]) -> str | None:
    """What is wrong with the values of array `name` (indices out of range, codes unknown), or None."""
    spec = BY_NAME.get(name)
    if spec is None or values.size == 0:
        return None
    if spec.index is not None:
        lo, hi = -1, sizes[spec.index] - 1
        what = "robot" if spec.index == "N" else "obstacle"
        bad = np.flatnonzero((values < lo) | (values > hi))
        if bad.size:
            v = int(values.reshape(-1)[bad[0]])
            return (f"{name} holds {v}, not a{'n' if what[0] == 'o' else ''} {what} index "
                    f"(−1 or 0 to {hi}, the run has {sizes[spec.index]} {what}s)")
    if name in _VALUES:
        lo, hi = _VALUES[name]
        bad = np.flatnonzero((values < lo) | (values > hi))
        if bad.size:
            return f"{name} holds {int(values.reshape(-1)[bad[0]])}, not one of {lo} to {hi}"
    return None


def markdown_table() -> str:
    """The table of results.npz's arrays (SPEC §8.3), for the documentation."""
    rows = ["| array | shape | dtype | present | holds |", "|---|---|---|---|---|"]
    for a in ARRAYS:
        shape = ", ".join(str(d) for d in (a.shape if not a.per_tick else ("T", *a.shape)))
        dtype = "text" if a.text else a.dtype
        rows.append(f"| `{a.name}` | ({shape}{',' if len(a.shape) + (a.per_tick) == 1 else ''}) | {dtype} | "
                    f"{a.feature} | {a.doc} |")
    return "\n".join(rows) + "\n"


__all__ = ["ARRAYS", "ArraySpec", "BY_NAME", "FEATURES", "features_of", "sizes_of", "series", "expected",
           "nbytes", "value_fault", "markdown_table", "tick_shape", "recorded_ticks"]
