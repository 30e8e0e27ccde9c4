"""Controller types by name: one object per `controller.type` owning everything specific to it.

A `ControllerType` holds the law's factory and configuration dataclass and the hooks through which
the rest of mjformation asks about it: scenario checks, the links it communicates over, its
metrics, figures, video overlay, export tables, sweep columns and its view for an agent
(`mjformation.env`). Every hook has a generic default, so a user controller needs none of them.
The built-in laws and user controllers register here the same way, and a name is registered once.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import wording
from ..geometry import wrap
from ..metrics import agreement

# --- what hooks return ----------------------------------------------------------------------------


@dataclass(frozen=True)
class TimeSeries:
    """A figure of one quantity over time that a controller type adds to its runs' figures.

    One line per series and run; series s belongs to robot `robots[s]` (its colour and label).
    `values(arrays)` gives (T+1, S) from a run's arrays; `refs` are horizontal reference lines
    (value, label, robot whose colour they take).
    """

    what: str
    ylabel: str
    robots: tuple[int, ...]
    values: Callable[[Mapping[str, np.ndarray]], np.ndarray]
    refs: tuple[tuple[float, str, int], ...] = ()
    paper: str = "no counterpart in the paper"
    legend_title: str | None = None


@dataclass(frozen=True)
class Overlay:
    """What a video draws for a controller besides its links: where some robots should be.

    `slots(pose)` maps the poses (N, 3) of one frame to the desired positions (P, 2) of the robots
    `robots` (P,); each is drawn as a disc in the robot's colour with a line from the robot to it.
    """

    robots: np.ndarray
    slots: Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Tracking:
    """What each follower tracks, for an agent that drives the followers (`mjformation.env`).

    reference: (F,) the robot each follower is measured against (followers in scenario order).
    error(state): (F, 2) the formation error the law drives to zero (the observation and reward).
    gains: (k_heading, k_speed) of the leader's reference law (SPEC §5.0) and of the agreement
      policy, as the controller gives them to its leader.
    policy: `policy(task)` returns the law as a function of a time step's observations, or None
      (the agreement policy of `mjformation.env`).
    """

    reference: np.ndarray
    error: Callable[[Any], np.ndarray]
    gains: tuple[float, float] = (1.0, 1.0)
    policy: Callable[[Any], Callable] | None = None


# --- the generic hooks ----------------------------------------------------------------------------


def no_check(scenario) -> None:
    """No checks beyond the configuration dataclass's own."""


def graph_links(scenario):
    """The scenario's `graph:` (no links when it has none)."""
    return scenario.graph_links


def agreement_columns(columns: Iterable[str]) -> list[str]:
    """The agreement metrics a sweep plots by default."""
    return [c for c in ("heading_disagreement", "speed_disagreement", "convergence_time_heading") if c in set(columns)]


def agreement_summary(metrics: Mapping) -> list[tuple[str, str]]:
    """The agreement metrics of a run, as the lines of its summary after `mjformation run`."""
    rows = [("heading disagreement", "heading_disagreement", "rad"), ("speed disagreement", "speed_disagreement", "m/s"),
            ("heading converged at", "convergence_time_heading", "s")]
    return [(label, f"{metrics[key]:.3g} {unit}") for label, key, unit in rows
            if isinstance(metrics.get(key), (int, float))]


def agreement_findings(km: Mapping, pm: Mapping) -> list[str]:
    """The comparison report's sentence on the agreement metrics (kinematic → physics), or none
    when neither run has them (a leader alone)."""
    if km.get("heading_disagreement") is None and pm.get("heading_disagreement") is None:
        return []
    s = (f"Final heading disagreement {wording.angle_or(km.get('heading_disagreement'))} → "
         f"{wording.angle_or(pm.get('heading_disagreement'))}, speed disagreement "
         f"{wording.speed_or(km.get('speed_disagreement'))} → {wording.speed_or(pm.get('speed_disagreement'))}")
    s += wording.convergence(km, pm, ("convergence_time_heading", "heading"), ("convergence_time_speed", "speed"))
    return [s + " (kinematic → physics)."]


def no_findings(km: Mapping, pm: Mapping) -> list[str]:
    """No sentences of the controller's own in the comparison report."""
    return []


def no_overlay(scenario) -> None:
    """Nothing drawn besides the links."""


def no_tables(scenario, arrays) -> list:
    """No export tables besides the generic ones."""
    return []


def leader_tracking(scenario, followers: np.ndarray) -> Tracking:
    """Every follower against the fleet leader: (e_θ, e_v) = (wrap(θ_L − θ_f), v_L − v_f), the
    signed heading and speed disagreement that the agreement metrics measure."""
    ref = np.full(len(followers), scenario.index(scenario.leader.robot), dtype=np.intp)

    def error(state) -> np.ndarray:
        return np.column_stack([wrap(state.pose[ref, 2] - state.pose[followers, 2]),
                                state.vel[ref, 0] - state.vel[followers, 0]])

    return Tracking(ref, error)


# --- the type and the registry --------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerType:
    """A controller law and everything the rest of mjformation asks about it.

    name: its `controller.type`; config: a frozen dataclass of its keys under `controller:`
    (`user.FreeConfig` for free keys); factory(scenario, channel) -> controller; uses_graph: the
    scenario's `graph:` is required (True) or must be absent (False); doc: one line for `schema`.
    Hooks (each has a generic default):
      check(scenario): scenario-level checks, raising ScenarioError (the l–φ pair tree);
      links(scenario) -> Graph: who receives whose state (default: the `graph:`);
      metrics(scenario, arrays) -> dict: its entries of metrics.json (default: `metrics.agreement`);
      figures: {key: build(scenario) -> TimeSeries}, figures besides the generic ones;
      overlay(scenario) -> Overlay | None: desired slots drawn in videos;
      tables(scenario, arrays) -> [(file name, header, columns)]: CSV tables of `export`;
      sweep_metrics(columns) -> [column]: the metric columns a sweep plots by default;
      findings(kinematic metrics, physics metrics) -> [sentence]: what the comparison report says
        about its metrics (default: the agreement sentence);
      tracking(scenario, followers) -> Tracking: the followers' task for `mjformation.env`;
      summary(metrics) -> [(label, value)]: its key metrics (metrics.json's entries, formatted) in
      the summary `mjformation run` prints.
    registered: False only for the stand-in `type_of` gives for a name nobody registered.
    """

    name: str
    config: type
    factory: Callable
    uses_graph: bool
    doc: str = ""
    check: Callable[[Any], None] = no_check
    links: Callable[[Any], Any] = graph_links
    metrics: Callable[[Any, Mapping[str, np.ndarray]], dict] = agreement
    figures: Mapping[str, Callable[[Any], TimeSeries]] = field(default_factory=dict)
    overlay: Callable[[Any], Overlay | None] = no_overlay
    tables: Callable[[Any, Mapping[str, np.ndarray]], list] = no_tables
    sweep_metrics: Callable[[Iterable[str]], list[str]] = agreement_columns
    findings: Callable[[Mapping, Mapping], list[str]] = agreement_findings
    tracking: Callable[[Any, np.ndarray], Tracking] = leader_tracking
    summary: Callable[[Mapping], list[tuple[str, str]]] = agreement_summary
    registered: bool = True

    def __post_init__(self):
        if not self.doc:
            object.__setattr__(self, "doc", (getattr(self.factory, "__doc__", None) or "").strip())


REGISTRY: dict[str, ControllerType] = {}


def register(kind: ControllerType) -> ControllerType:
    """Add a controller type under its name; a name already registered is a ValueError."""
    if kind.name in REGISTRY:
        raise ValueError(f"a controller named {kind.name!r} is already registered "
                         f"({_origin(REGISTRY[kind.name])}); choose another name")
    REGISTRY[kind.name] = kind
    return kind


def type_of(name: str) -> ControllerType:
    """The registered type `name`, or a stand-in with the generic hooks (`registered` False) for a
    name that nobody registered in this process (a run of a user controller whose plugin is not
    loaded): readers of run directories fall back to the generic figures, overlays and tables."""
    kind = REGISTRY.get(name)
    if kind is not None:
        return kind
    return ControllerType(str(name), type(None), _unregistered, uses_graph=True, doc="", registered=False)


def types_with_key(key: str, but: str) -> list[str]:
    """The registered types other than `but` whose configuration has the key `key` (for the hint
    of an unknown key: `pairs` is l–φ's, not consensus's)."""
    import dataclasses

    return [name for name, kind in REGISTRY.items() if name != but and dataclasses.is_dataclass(kind.config)
            and key in {f.name for f in dataclasses.fields(kind.config)}]


def _unregistered(scenario, channel):
    raise ValueError(f"controller {scenario.controller.type!r} is not registered")


def _origin(kind: ControllerType) -> str:
    module = getattr(kind.factory, "__module__", None) or "?"
    return "built in" if module.startswith("mjformation.controllers.") else f"by {module}"


__all__ = ["ControllerType", "TimeSeries", "Overlay", "Tracking", "REGISTRY", "register", "type_of",
           "leader_tracking", "agreement_summary", "agreement_findings", "no_findings", "types_with_key"]
