"""Figures in the style of the paper's (Figs. 7–9, 12–20), from one or more loaded runs.

Every public `plot_*` function takes one run or several runs *of one scenario* (a `Run` from
`mjformation.results.load`, or a run directory) and returns a `matplotlib.figure.Figure`. The
figures are built without pyplot, so nothing is registered globally and nothing needs closing.

Conventions, the same in every figure:
- colour = robot (matplotlib's cycle ``C0, C1, ...`` by the robot's index in the run);
- line style = run: kinematic solid, physics dashed (a second run of the same backend dotted, a
  third dash-dot);
- every line carries a label ``"<robot> [<backend>]"`` (l–φ figures: the pair's follower; physics
  figures add the wheel, e.g. ``"F1 ω_R target [physics]"``); when two runs share a backend, the
  run directory's name is appended (``"[physics:20250101-120000]"``); reference lines are labelled
  by their symbol (``θ_ref``, ``V_ref``, ``D_d F1``, ``α_d F1``);
- the figure's suptitle names the scenario and the paper figure it corresponds to.

Data is plotted as recorded (SPEC §8.3): headings are the unwrapped θ of ``pose``; speeds are the
*measured* ``vel``; l–φ quantities are computed from ``pose`` with `mjformation.geometry`
(D without the controller's ``d_min`` guard).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .channel import delivered_fraction
from .notes import note as warn
from .render.overlays import LARGE_FLEET
from .results import check_output, controller_of, write_files

FORMATS = ("png", "svg", "pdf")
BACKEND_STYLES = {"kinematic": "-", "physics": "--"}
EXTRA_STYLES = (":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))
MAX_LEGEND_ENTRIES = 24
TIME_FIGSIZE = (8.0, 4.5)


@dataclass
class _Trace:
    """One run as it appears in a figure."""

    run: Any
    label: str  # backend, disambiguated when several runs share it
    style: Any  # matplotlib linestyle
    names: list[str]
    t: np.ndarray

    def robot_label(self, robot: str, what: str = "") -> str:
        return f"{robot}{' ' + what if what else ''} [{self.label}]"


# --------------------------------------------------------------------------------------------- runs


def _load(run):
    if isinstance(run, (str, os.PathLike)):
        from .results import load

        return load(run)
    return run


def _traces(runs) -> list[_Trace]:
    """Normalise the argument to traces; several runs must have the same robots in the same order."""
    if isinstance(runs, (str, os.PathLike)) or hasattr(runs, "arrays"):
        runs = [runs]
    runs = [_load(r) for r in runs]
    if not runs:
        raise ValueError("no runs to plot")
    names0 = [str(n) for n in runs[0].arrays["names"]]
    for r in runs[1:]:
        names = [str(n) for n in r.arrays["names"]]
        if names != names0:
            raise ValueError(
                f"runs of different scenarios cannot share axes: robots {names0} in {runs[0].path}, "
                f"{names} in {r.path}"
            )
    backends = [str(r.backend) for r in runs]
    traces, seen = [], {}
    for r, b in zip(runs, backends):
        n = seen.get(b, 0)
        seen[b] = n + 1
        base = BACKEND_STYLES.get(b, EXTRA_STYLES[0])
        style = base if n == 0 else EXTRA_STYLES[(n - 1) % len(EXTRA_STYLES)]
        label = b
        if backends.count(b) > 1:
            label = f"{b}:{Path(r.path).name}" if r.path is not None else f"{b}#{n + 1}"
        traces.append(_Trace(r, label, style, names0, np.asarray(r.arrays["t"], dtype=float)))
    labels = [tr.label for tr in traces]
    for k, tr in enumerate(traces):  # two runs in directories of one name: number them
        if labels.count(tr.label) > 1:
            tr.label = f"{tr.label}#{k + 1}"
    return traces


def _scenario(traces: list[_Trace]):
    """The Scenario of the first run (typed, as `Result.scenario` and `Run.scenario` are)."""
    return traces[0].run.scenario


def _leader(traces: list[_Trace]):
    """The leader's index in the first run (None if it is not one of its robots) and its LeaderSpec."""
    leader = _scenario(traces).leader
    idx = traces[0].names.index(leader.robot) if leader.robot in traces[0].names else None
    return idx, leader


def _colour(i: int) -> str:
    return f"C{i % 10}"


def _last_finite(a: np.ndarray) -> int | None:
    ok = np.nonzero(np.isfinite(a).all(axis=-1))[0]
    return int(ok[-1]) if ok.size else None


# ----------------------------------------------------------------------------------- figure pieces


def _title(fig: Figure, traces: list[_Trace], what: str, paper: str) -> None:
    name = _scenario(traces).name
    backends = ", ".join(tr.label for tr in traces)
    fig.suptitle(f"{name}: {what} ({paper})\n{backends}", fontsize="medium")


def _legend(ax, traces: list[_Trace], title: str | None = None) -> None:
    handles = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    if not handles:
        return
    if len(handles) <= MAX_LEGEND_ENTRIES:
        ncol = 1 if len(handles) <= 8 else 2
        ax.legend(handles=handles, fontsize="x-small", ncol=ncol, title=title, title_fontsize="x-small")
        return
    # Many robots: a compact legend of the runs' line styles (colour = robot, by index).
    proxies = [Line2D([], [], color="k", linestyle=tr.style, label=tr.label) for tr in traces]
    ax.legend(handles=proxies, fontsize="x-small", title="colour = robot", title_fontsize="x-small")


def _time_figure(
    traces: list[_Trace],
    series: Callable[[_Trace], tuple[list[str], list[int], np.ndarray]],
    refs: Iterable[tuple[float, str, str]],
    what: str,
    paper: str,
    ylabel: str,
    key: str,
    legend_title: str | None = None,
) -> Figure:
    """One axes of series over time: `series(trace)` gives (labels, colour indices, Y (T+1, S))."""
    fig = Figure(figsize=TIME_FIGSIZE, layout="constrained")
    fig.set_label(key)
    ax = fig.add_subplot()
    leader_idx, _ = _leader(traces)
    for tr in traces:
        names, colours, Y = series(tr)
        for s, (name, c) in enumerate(zip(names, colours)):
            lw = 2.0 if c == leader_idx else 1.3
            ax.plot(tr.t, Y[:, s], color=_colour(c), linestyle=tr.style, linewidth=lw,
                    label=tr.robot_label(name))
    for value, label, colour in refs:
        ax.axhline(value, color=colour, linestyle=(0, (1, 2)), linewidth=1.2, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _legend(ax, traces, legend_title)
    _title(fig, traces, what, paper)
    return fig


def _robot_series(component: Callable[[dict], np.ndarray]):
    def series(tr: _Trace):
        Y = np.asarray(component(tr.run.arrays), dtype=float)
        return tr.names, list(range(len(tr.names))), Y

    return series


def _leader_title(traces: list[_Trace]) -> str | None:
    idx, _ = _leader(traces)
    return None if idx is None else f"robot [backend]; leader {traces[0].names[idx]} (thick)"


# --------------------------------------------------------------------------- consensus-style plots


def plot_headings(runs) -> Figure:
    """Headings θ_i(t) of all robots and the consensus value (paper Figs. 7 and 14; eqs. 5, 7).

    The consensus value is the leader's reference heading θ_ref when the leader follows a
    reference (drawn on the 2π branch where the leader's unwrapped heading ends); with a schedule
    it is the leader's own heading, drawn thick. Headings are plotted unwrapped, as recorded.
    """
    traces = _traces(runs)
    refs = []
    idx, leader = _leader(traces)
    if leader.reference is not None:
        th_ref = float(leader.reference.heading)
        if idx is not None:
            th = np.asarray(traces[0].run.arrays["pose"], dtype=float)[:, idx, 2]
            k = _last_finite(th[:, None])
            if k is not None:
                th_ref += 2 * np.pi * round((th[k] - th_ref) / (2 * np.pi))
        refs.append((th_ref, "θ_ref", "k"))
    return _time_figure(traces, _robot_series(lambda a: a["pose"][:, :, 2]), refs,
                        "headings θ_i and the consensus value", "cf. paper Figs. 7, 14",
                        "heading θ (rad)", "headings", _leader_title(traces))


def plot_speeds(runs) -> Figure:
    """Measured forward speeds v_i(t) and the reference V_ref (paper Figs. 8 and 12; eqs. 4, 8)."""
    traces = _traces(runs)
    _, leader = _leader(traces)
    refs = [(float(leader.reference.speed), "V_ref", "k")] if leader.reference is not None else []
    return _time_figure(traces, _robot_series(lambda a: a["vel"][:, :, 0]), refs,
                        "linear velocities v_i (measured)", "cf. paper Figs. 8, 12",
                        "v (m/s)", "speeds", _leader_title(traces))


def plot_angular_velocities(runs) -> Figure:
    """Measured angular velocities w_i(t) (paper Fig. 13; eq. 1, θ̇ = w)."""
    traces = _traces(runs)
    return _time_figure(traces, _robot_series(lambda a: a["vel"][:, :, 1]), [],
                        "angular velocities w_i (measured)", "cf. paper Fig. 13",
                        "w (rad/s)", "angular_velocities", _leader_title(traces))


def plot_trajectories(runs) -> Figure:
    """X–Y paths with start (○ and arrow) and end (■ and arrow) poses (paper Figs. 9, 15, 20).

    Equal aspect. The arrows show the heading θ at the first tick and at the last finite tick (a
    diverged or interrupted run ends early). Only the paths are `Line2D`s (one per robot and run);
    the markers are scatter collections and the arrows quivers, labelled per run.
    """
    traces = _traces(runs)
    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    fig.set_label("trajectories")
    ax = fig.add_subplot()
    pose0 = np.asarray(traces[0].run.arrays["pose"], dtype=float)
    finite = pose0[..., :2][np.isfinite(pose0[..., :2]).all(axis=-1)]
    extent = float(np.ptp(finite, axis=0).max()) if finite.size else 1.0
    arrow = 0.06 * max(extent, 1e-6)
    leader_idx, _ = _leader(traces)
    draw_obstacles(ax, _scenario(traces).obstacles)
    if len(traces[0].names) > LARGE_FLEET:
        _draw_fleet(fig, ax, traces)
        _title(fig, traces, "trajectories in the X–Y plane", "cf. paper Figs. 9, 15, 20")
        return fig
    for tr in traces:
        pose = np.asarray(tr.run.arrays["pose"], dtype=float)
        starts, ends, cs, ce = [], [], [], []
        for i, name in enumerate(tr.names):
            ax.plot(pose[:, i, 0], pose[:, i, 1], color=_colour(i), linestyle=tr.style,
                    linewidth=2.0 if i == leader_idx else 1.3, label=tr.robot_label(name))
            k = _last_finite(pose[:, i, :])
            if k is None:
                continue
            starts.append(pose[0, i])
            cs.append(_colour(i))
            ends.append(pose[k, i])
            ce.append(_colour(i))
        for poses, colours, marker, what in ((starts, cs, "o", "start"), (ends, ce, "s", "end")):
            if not poses:
                continue
            P = np.array(poses)
            face = "none" if what == "start" else colours
            ax.scatter(P[:, 0], P[:, 1], marker=marker, s=30, facecolors=face, edgecolors=colours,
                       zorder=3, label=f"{what} [{tr.label}]")
            ax.quiver(P[:, 0], P[:, 1], arrow * np.cos(P[:, 2]), arrow * np.sin(P[:, 2]),
                      color=colours, angles="xy", scale_units="xy", scale=1.0, width=0.004,
                      zorder=4, label=f"{what} heading [{tr.label}]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    _legend(ax, traces, "○ start, ■ end; " + (_leader_title(traces) or "robot [backend]"))
    _title(fig, traces, "trajectories in the X–Y plane", "cf. paper Figs. 9, 15, 20")
    return fig


def _draw_fleet(fig: Figure, ax, traces: list[_Trace]) -> None:
    """The X–Y figure of a fleet of more than LARGE_FLEET robots, where a colour and a legend entry
    per robot cannot be told apart: the paths thin and grey (one collection per run, in the run's
    line style), each start a dot, each end an arrow along the final heading coloured by the final
    speed (a colour bar), the arrows as long as the robots' typical spacing at the end."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    ends = []
    for tr in traces:
        pose = np.asarray(tr.run.arrays["pose"], dtype=float)
        vel = tr.run.arrays.get("vel")
        last = [_last_finite(pose[:, i, :]) for i in range(len(tr.names))]
        keep = [i for i, k in enumerate(last) if k is not None]
        ax.add_collection(LineCollection([pose[: last[i] + 1, i, :2] for i in keep], colors="0.45",
                                         linewidths=0.5, alpha=0.45, linestyles=tr.style))
        ax.scatter(pose[0, keep, 0], pose[0, keep, 1], s=3, color="0.35", zorder=3, linewidths=0)
        P = np.array([pose[last[i], i] for i in keep]).reshape(-1, 3)
        v = np.array([abs(float(vel[last[i], i, 0])) if vel is not None else 0.0 for i in keep])
        ends.append((tr, P, np.nan_to_num(v)))
    finite = np.concatenate([P[:, :2] for _, P, _ in ends]) if ends else np.zeros((0, 2))
    area = float(np.prod(np.maximum(np.ptp(finite, axis=0), 1e-6))) if len(finite) else 1.0
    arrow = 0.8 * math.sqrt(area / max(len(traces[0].names), 1))
    vmax = max((float(v.max()) for _, _, v in ends if len(v)), default=0.0) or 1.0
    norm, q = Normalize(0.0, vmax), None
    for tr, P, v in ends:
        q = ax.quiver(P[:, 0], P[:, 1], arrow * np.cos(P[:, 2]), arrow * np.sin(P[:, 2]), v, cmap="viridis",
                      norm=norm, angles="xy", scale_units="xy", scale=1.0, width=0.003, zorder=4,
                      label=f"end heading [{tr.label}]")
    if q is not None:
        fig.colorbar(q, ax=ax, shrink=0.7, label="speed at the end (m/s)")
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.05)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    proxies = [Line2D([], [], color="0.45", linestyle=tr.style, label=f"paths [{tr.label}]") for tr in traces]
    ax.legend(handles=proxies, fontsize="x-small", title=f"{len(traces[0].names)} robots; • start, → end",
              title_fontsize="x-small")


# ------------------------------------------------------------------- the controller type's plots


def plot_controller_figure(runs, key: str) -> Figure:
    """Figure `key` of the runs' controller type (`ControllerType.figures`, e.g. the l–φ distances
    and angles of paper Figs. 16–19): one line per series and run, its reference lines dotted."""
    from .controllers import REGISTRY

    traces = _traces(runs)
    kind, scenario, note = controller_of(traces[0].run)
    if key not in kind.figures:
        owners = [name for name, k in REGISTRY.items() if key in k.figures]
        needs = " or ".join(f"`controller.type: {n}`" for n in owners) or "a controller type that draws it"
        raise ValueError(f"the {key!r} figure needs a run with {needs}, this one is {kind.name!r}"
                         + (f" ({note})" if note else ""))
    fig = kind.figures[key](scenario)
    labels = [traces[0].names[i] for i in fig.robots]

    def series(tr: _Trace):
        return labels, list(fig.robots), np.asarray(fig.values(tr.run.arrays), dtype=float)

    refs = [(value, label, _colour(i)) for value, label, i in fig.refs]
    return _time_figure(traces, series, refs, fig.what, fig.paper, fig.ylabel, key, fig.legend_title)


# ------------------------------------------------------------------------------- physics plots


def _traces_with(runs, key: str, needs: str) -> list[_Trace]:
    """The traces whose run recorded `key`; a ValueError saying what the figure `needs` if none."""
    traces = [tr for tr in _traces(runs) if key in tr.run.arrays]
    if not traces:
        raise ValueError(f"{needs} (results with `{key}`)")
    return traces


def plot_wheel_speeds(runs) -> Figure:
    """Wheel speeds ω_R, ω_L against their targets, one axes per robot (physics runs only).

    No counterpart in the paper (its model has no wheels); the targets are the recorded
    `wheel_target` (SPEC §2 wheel mapping ω_R = (v + w b/2)/r, ω_L = (v − w b/2)/r, after limits).
    Measured: robot colour, ω_R solid and ω_L dashed; targets: black, ω_R dotted and ω_L dash-dot.
    """
    traces = _traces_with(runs, "wheel_speed", "wheel and slip figures need a physics run")
    names = traces[0].names
    n = len(names)
    ncols = 1 if n <= 3 else 2
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(8.0 if ncols == 1 else 12.0, 2.2 * nrows + 1.0), layout="constrained")
    fig.set_label("wheel_speeds")
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel()
    for i, name in enumerate(names):
        ax = axes[i]
        for tr in traces:
            a = tr.run.arrays
            for w, wheel in enumerate(("ω_R", "ω_L")):
                ax.plot(tr.t, a["wheel_speed"][:, i, w], color=_colour(i), linestyle=("-", "--")[w],
                        linewidth=1.3, label=tr.robot_label(name, wheel))
                ax.plot(tr.t, a["wheel_target"][:, i, w], color="k", linestyle=(":", "-.")[w],
                        linewidth=1.0, alpha=0.8, label=tr.robot_label(name, f"{wheel} target"))
        ax.set_title(name, fontsize="small")
        ax.set_ylabel("ω (rad/s)")
        ax.grid(True, alpha=0.3)
        _legend(ax, traces)
    for ax in axes[n:]:
        ax.set_visible(False)
    for i in range(max(0, n - ncols), n):  # the lowest axes of each column carry the time axis
        axes[i].set_xlabel("t (s)")
        axes[i].xaxis.set_tick_params(labelbottom=True)
    _title(fig, traces, "wheel speeds and targets", "physics only; no counterpart in the paper")
    return fig


def plot_slip(runs) -> Figure:
    """Lateral slip velocity and longitudinal wheel slip over time (physics runs only; SPEC §2, §6).

    Top: v_lat = −ẋ sin θ + ẏ cos θ, the violation of the nonholonomic constraint (paper eq. 2).
    Bottom: longitudinal slip r ω − v_contact per wheel (right solid, left dashed).
    """
    traces = _traces_with(runs, "wheel_speed", "wheel and slip figures need a physics run")
    names = traces[0].names
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    fig.set_label("slip")
    ax_lat, ax_long = fig.subplots(2, 1, sharex=True)
    for tr in traces:
        a = tr.run.arrays
        for i, name in enumerate(names):
            ax_lat.plot(tr.t, a["slip_lat"][:, i], color=_colour(i), linewidth=1.2,
                        label=tr.robot_label(name))
            for w, wheel in enumerate(("R wheel", "L wheel")):
                ax_long.plot(tr.t, a["slip_long"][:, i, w], color=_colour(i), linestyle=("-", "--")[w],
                             linewidth=1.2, label=tr.robot_label(name, wheel))
    ax_lat.set_ylabel("lateral slip v_lat (m/s)")
    ax_long.set_ylabel("longitudinal slip rω − v (m/s)")
    ax_long.set_xlabel("t (s)")
    for ax in (ax_lat, ax_long):
        ax.grid(True, alpha=0.3)
        _legend(ax, traces)
    _title(fig, traces, "wheel slip (eq. 2 violated)", "physics only; no counterpart in the paper")
    return fig


# ------------------------------------------------------------------------------ communication


def _link_names(run) -> list[str]:
    """'sender->receiver' of each of the run's E links, in link order (`Scenario.links`)."""
    links, names = run.scenario.links, run.names
    return [f"{names[a]}->{names[b]}" for a, b in zip(links.src, links.dst)]




def plot_link_ages(runs) -> Figure:
    """Age of each receiver's newest message per link over time (runs with `communication:`).

    One line per link and run, labelled ``"<sender>-><receiver> [<backend>]"`` with the recorded
    `link_age` (s) as its data; the legend adds each link's delivered fraction (share of the
    messages due within the run that arrived, `link_delivered`). Colour = the receiving robot (by
    link when a robot receives on several links); a dotted line marks the configured constant delay,
    the age of a link that delivers every message. No counterpart in the paper (its network is
    perfect).
    """
    traces = _traces_with(runs, "link_age", "the link-age figure needs a run with a communication channel")
    fig = Figure(figsize=TIME_FIGSIZE, layout="constrained")
    fig.set_label("link_ages")
    ax = fig.add_subplot()
    handles, texts = [], []
    delays = set()
    for tr in traces:
        a = tr.run.arrays
        age = np.asarray(a["link_age"], dtype=float)
        E = age.shape[1] if age.ndim == 2 else 0
        names = _link_names(tr.run)
        receivers = [n.split("->")[-1] for n in names]
        by_receiver = len(set(receivers)) == len(receivers)
        delivered = a.get("link_delivered")
        for e, name in enumerate(names):
            c = tr.names.index(receivers[e]) if by_receiver and receivers[e] in tr.names else e
            (ln,) = ax.plot(tr.t[: len(age)], age[:, e], color=_colour(c), linestyle=tr.style, linewidth=1.3,
                            label=f"{name} [{tr.label}]")
            frac = delivered_fraction(delivered[:, e]) if delivered is not None else None
            handles.append(ln)
            texts.append(f"{ln.get_label()}: {'—' if frac is None else f'{100 * frac:.1f} %'} delivered")
        comm = tr.run.scenario.communication
        if comm is not None and comm.delay:
            delays.add(float(comm.delay))
    for d in sorted(delays):
        ref = ax.axhline(d, color="k", linestyle=(0, (1, 2)), linewidth=1.0, label=f"delay {d:g} s")
        handles.append(ref)
        texts.append(ref.get_label())
    ax.set_xlabel("t (s)")
    ax.set_ylabel("age of the newest message received (s)")
    ax.grid(True, alpha=0.3)
    if handles and len(handles) <= MAX_LEGEND_ENTRIES:
        ax.legend(handles, texts, fontsize="x-small", ncol=1 if len(handles) <= 8 else 2,
                  title="link [backend]: delivered fraction", title_fontsize="x-small")
    else:
        _legend(ax, traces)
    _title(fig, traces, "age of each link's data (communication channel)", "no counterpart in the paper")
    return fig


# ----------------------------------------------------------------------------------- all at once

GENERIC_PLOTS: dict[str, Callable[[Any], Figure]] = {
    "headings": plot_headings,
    "speeds": plot_speeds,
    "angular_velocities": plot_angular_velocities,
    "trajectories": plot_trajectories,
    "wheel_speeds": plot_wheel_speeds,
    "slip": plot_slip,
    "link_ages": plot_link_ages,
}
"""The figures of every run, by the file stem `write_plots` gives them."""


class _Plots(Mapping):
    """Every figure by its key: the generic ones, then those of every registered controller type
    (read from the registry each time, so a user type registered later is in it too)."""

    def _all(self) -> dict[str, Callable[[Any], Figure]]:
        from .controllers import REGISTRY

        out = dict(GENERIC_PLOTS)
        for kind in REGISTRY.values():
            for key in kind.figures:
                out.setdefault(key, functools.partial(plot_controller_figure, key=key))
        return out

    def __getitem__(self, key: str):
        return self._all()[key]

    def __iter__(self):
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


PLOTS: Mapping[str, Callable[[Any], Figure]] = _Plots()
"""Every figure by the file stem `write_plots` gives it; `PLOTS[key](runs)` draws it."""


def __getattr__(name: str):
    """`plot_<key>` for a controller type's figure (`plots.plot_distances(run)`, l–φ)."""
    key = name.removeprefix("plot_")
    if name.startswith("plot_") and key in PLOTS:
        return PLOTS[key]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def applicable(runs) -> list[str]:
    """The `PLOTS` keys that apply to these runs: always the four of every controller, then the
    figures of the runs' controller type (l–φ: distances and angles), wheel and slip figures when
    one of the runs is a physics run, the link-age figure when one of the runs has a communication
    channel (`link_age`)."""
    traces = _traces(runs)
    keys = ["headings", "speeds", "angular_velocities", "trajectories"]
    kind, _, note = controller_of(traces[0].run)
    if note:
        warn(note)
    keys += list(kind.figures)
    if any("wheel_speed" in tr.run.arrays for tr in traces):
        keys += ["wheel_speeds", "slip"]
    if any("link_age" in tr.run.arrays for tr in traces):
        keys += ["link_ages"]
    return keys


def figures(runs) -> dict[str, Figure]:
    """All applicable figures of one or more runs of one scenario, by `PLOTS` key."""
    traces = _traces(runs)
    runs = [tr.run for tr in traces]
    return {key: PLOTS[key](runs) for key in applicable(runs)}


def write_plots(runs, out_dir, fmt: str = "png", dpi: int = 150, only: Iterable[str] | None = None) -> list[Path]:
    """Write every applicable figure as `<out_dir>/<key>.<fmt>` (png, svg or pdf); return the paths.

    `runs` is one run or several runs of one scenario (`Run` objects or run directories); several
    runs share axes (e.g. kinematic solid and physics dashed). `only` restricts the figures to
    these `PLOTS` keys (a key that does not apply to the runs is an error). The figures are written
    all or none: a failure (a full disk, a figure that cannot be drawn) leaves nothing behind.
    """
    fmt = fmt.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"unknown plot format {fmt!r}: choose one of {', '.join(FORMATS)}")
    traces = _traces(runs)
    runs = [tr.run for tr in traces]
    keys = applicable(runs)
    if only is not None:
        only = list(only)
        unknown = [k for k in only if k not in PLOTS]
        if unknown:
            raise ValueError(f"unknown plot {unknown[0]!r}: choose from {', '.join(PLOTS)}")
        missing = [k for k in only if k not in keys]
        if missing:
            raise ValueError(f"plot {missing[0]!r} does not apply to these runs (applicable: {', '.join(keys)})")
        keys = [k for k in keys if k in only]
    out = check_output(out_dir, directory=True)  # before the first figure is drawn

    def draw(key):
        return lambda tmp: PLOTS[key](runs).savefig(tmp, format=fmt, dpi=dpi)

    return write_files([(out / f"{key}.{fmt}", draw(key)) for key in keys])  # all figures or none


def draw_obstacles(ax, obstacles, **style) -> None:
    """Draw a scenario's obstacles (its Obstacle objects) on matplotlib axes."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.transforms import Affine2D

    kw = {"facecolor": "0.6", "edgecolor": "0.3", "alpha": 0.6, "zorder": 1} | style
    for i, ob in enumerate(obstacles or ()):
        (cx, cy) = (float(c) for c in ob.center)
        if ob.shape == "box":
            L, W = (float(c) for c in ob.size)
            patch = Rectangle((cx - L / 2, cy - W / 2), L, W, **kw)
            patch.set_transform(Affine2D().rotate_around(cx, cy, float(ob.yaw or 0.0)) + ax.transData)
        else:
            patch = Circle((cx, cy), float(ob.radius), **kw)
        patch.set_label("obstacles" if i == 0 else None)
        ax.add_patch(patch)
