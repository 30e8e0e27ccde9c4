"""The report's summary: plain-language sentences derived from the numbers by rules.

`Evidence` holds what the rules read (both runs' metrics, the deviation summary, the physics run's
robot and obstacle contacts by pair, the arrays and the controller type); each rule is a function
of it returning its sentences, and `RULES` is their order: how the physics run ended, robot
contacts, obstacles, the largest deviation, slip, saturation, the safety filter, the controller
type's own sentences (its `findings` hook), energy, and the likely cause. Nothing is canned beyond
the sentence templates.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..wording import length, number, percent, speed
from .deviation import deviation_series

BIG_DEVIATION = 0.05  # m: a deviation this large has a cause worth naming
SMALL_DEVIATION = 0.02  # m: below it the robots "stay on their kinematic paths"


@dataclass(frozen=True)
class Evidence:
    """What the summary's rules read.

    names: robots in scenario order; dt: control period (s); km, pm: metrics.json of the kinematic
    and physics runs; dev: `deviation_summary`; contacts: robot–robot contacts by pair
    (`contact_record`); obstacle_contacts: robot–obstacle contacts by pair on physics
    (`obstacle_contact_record`); kin, phys: the runs' arrays; controller: the scenario's
    `ControllerType` (its `findings` hook).
    """

    names: list[str]
    dt: float
    km: Mapping
    pm: Mapping
    dev: Mapping
    contacts: list[dict]
    obstacle_contacts: list[dict]
    kin: Mapping | None
    phys: Mapping
    controller: Any

    @property
    def worst(self) -> str | None:
        """The robot whose position deviates most, or None without deviations."""
        robots = [n for n in self.names if isinstance(self.dev.get(n), dict)
                  and self.dev[n]["position_deviation_max"] is not None]
        return max(robots, key=lambda n: self.dev[n]["position_deviation_max"]) if robots else None

    @property
    def big(self) -> bool:
        w = self.worst
        return w is not None and self.dev[w]["position_deviation_max"] >= BIG_DEVIATION

    @property
    def robot_contact_ticks(self) -> int:
        return int((self.pm.get("robot_contacts") or {}).get("ticks") or 0)

    @property
    def obstacle_contact_ticks(self) -> int:
        return int((self.pm.get("obstacle_contacts") or {}).get("ticks") or 0)

    def saturation(self) -> tuple[float | None, float | None]:
        """Saturated share of robot-ticks (kinematic, physics)."""
        return ((self.km.get("saturation_fraction") or {}).get("total"),
                (self.pm.get("saturation_fraction") or {}).get("total"))

    def safety_active(self) -> tuple[float | None, float | None]:
        """Share of robot-ticks the safety filter changed (kinematic, physics); None without it."""
        return tuple((((m.get("safety") or {}).get("active_fraction") or {}).get("total"))
                     for m in (self.km, self.pm))

    def safety_differs(self) -> bool:
        """The filter acted differently on the two backends: by 1 % of robot-ticks or more, or
        infeasible ticks on one backend only."""
        sk, sp = self.safety_active()
        if sk is None or sp is None:
            return False
        inf = [int((m.get("safety") or {}).get("infeasible_ticks") or 0) for m in (self.km, self.pm)]
        return abs(sp - sk) >= 0.01 or (inf[0] == 0) != (inf[1] == 0)


def ending(ev: Evidence) -> list[str]:
    """How the physics run ended, when it did not complete."""
    pm = ev.pm
    if pm.get("status") == "complete":
        return []
    t_end = pm.get("ticks_completed", 0) * ev.dt
    why = f" ({pm['error']})" if pm.get("error") else ""
    return [f"The physics run {pm.get('status')} at t={t_end:.2f} s{why}; everything below covers the "
            f"{t_end:.2f} s it completed."]


def robot_contacts(ev: Evidence) -> list[str]:
    """Which robots touched, when and for how long; or the closest approach."""
    rc = ev.pm.get("robot_contacts") or {}
    if rc.get("ticks"):
        parts = [f"{c['pair'][0]} and {c['pair'][1]} touched from t={c['first_t']:.2f} s "
                 f"({c['ticks']} ticks, until t={c['last_t']:.2f} s)" for c in ev.contacts]
        if not parts:
            parts = [f"Robots touched from t={rc.get('first_t') or 0:.2f} s ({rc['ticks']} ticks)"]
        return ["; ".join(parts) + "."]
    ms_k, ms_p = ev.km.get("min_separation") or {}, ev.pm.get("min_separation") or {}
    if not ms_p:
        return []
    nobody = "No two robots touched" if ev.obstacle_contact_ticks else "No robots touched"
    return [f"{nobody}; the closest approach is {length(ms_p['distance'])} between "
            f"{ms_p['pair'][0]} and {ms_p['pair'][1]} at t={ms_p['t']:.2f} s "
            f"(kinematic: {length(ms_k.get('distance', float('nan')))})."]


def obstacles(ev: Evidence) -> list[str]:
    """Which robots met which obstacles on physics (and how often the kinematic footprints overlap
    them), or the smallest clearance."""
    oc_k, oc_p = ev.km.get("obstacle_contacts"), ev.pm.get("obstacle_contacts")
    if oc_p is None and oc_k is None:
        return []
    kin_ticks = int((oc_k or {}).get("ticks") or 0)
    kin_note = (f"on the kinematic backend the footprints overlap obstacles in {kin_ticks} ticks: the unicycle "
                "drives through them" if kin_ticks else "on the kinematic backend no footprint overlaps an obstacle")
    if ev.obstacle_contact_ticks:
        parts = [f"{c['robot']} pressed against {c['obstacle']} from t={c['first_t']:.2f} s "
                 f"({c['ticks']} ticks, until t={c['last_t']:.2f} s)" for c in ev.obstacle_contacts]
        if not parts:
            parts = [f"Robots touched obstacles in {ev.obstacle_contact_ticks} ticks"]
        return ["On physics " + "; ".join(parts) + f"; {kin_note}."]
    mc_k, mc_p = ev.km.get("min_clearance") or {}, ev.pm.get("min_clearance") or {}
    if not mc_p:
        return []
    s = (f"No robot touched an obstacle on physics; the smallest clearance is {length(mc_p['distance'])} between "
         f"{mc_p['robot']} and {mc_p['obstacle']} at t={mc_p['t']:.2f} s")
    if mc_k:
        s += f" (kinematic: {length(mc_k['distance'])})"
    return [s + "."]


def deviation(ev: Evidence) -> list[str]:
    """The largest deviation from the kinematic run, when it peaks, and whether it grew before or
    after the first contact (robot or obstacle)."""
    worst = ev.worst
    if worst is None:
        return []
    w = ev.dev[worst]
    if w["position_deviation_max"] < SMALL_DEVIATION:
        return [f"The robots stay on their kinematic paths: the deviation stays under 2 cm "
                f"(largest: {worst}'s {length(w['position_deviation_max'])} at t={w['position_deviation_t_max']:.1f} s)."]
    onset = None
    if ev.kin is not None:
        t_dev, d, _ = deviation_series(ev.kin, ev.phys)
        thresh = max(0.5 * w["position_deviation_max"], 0.01)
        above = np.flatnonzero(d[:, ev.names.index(worst)] > thresh)
        onset = float(t_dev[above[0]]) if len(above) else None
    firsts = [c["first_t"] for c in ev.contacts] + [c["first_t"] for c in ev.obstacle_contacts]
    first_contact = min(firsts, default=(ev.pm.get("robot_contacts") or {}).get("first_t"))
    s = (f"The largest deviation from the kinematic run is {worst}'s {length(w['position_deviation_max'])} "
         f"(at t={w['position_deviation_t_max']:.1f} s; {length(w['position_deviation_final'])} at the end, "
         f"heading off by {w['heading_deviation_final']:.3f} rad)")
    if first_contact is not None and onset is not None:
        s += (f", after the contact (it passes half its peak at t={onset:.1f} s)" if onset >= first_contact - 0.25
              else f", already before the first contact (half its peak at t={onset:.1f} s)")
    return [s + "."]


def slip(ev: Evidence) -> list[str]:
    """Lateral and longitudinal wheel slip on physics, where the peak is."""
    pm = ev.pm
    if "slip_lateral_rms" not in pm:
        return []
    lat_rms, lat_max = pm["slip_lateral_rms"], pm["slip_lateral_max"]
    lon_rms, lon_max = pm["slip_longitudinal_rms"], pm["slip_longitudinal_max"]
    out = []
    if lat_max < 0.01:
        out.append(f"Lateral slip RMS {speed(lat_rms)} (max {speed(lat_max)}): the wheels hold sideways.")
    else:
        out.append(f"The wheels slide sideways: lateral slip up to {speed(lat_max)} (RMS {speed(lat_rms)})"
                   f"{_peak(ev.phys, 'slip_lat')}.")
    if lon_max < 0.02:
        out.append(f"Longitudinal slip stays under {speed(max(lon_max, 1e-4))} (RMS {speed(lon_rms)}): the wheels roll.")
    else:
        out.append(f"The wheels spin or skid: longitudinal slip up to {speed(lon_max)} (RMS {speed(lon_rms)})"
                   f"{_peak(ev.phys, 'slip_long')}.")
    return out


def saturation(ev: Evidence) -> list[str]:
    """How often the limits act on each backend, and for whom the most more."""
    sk, sp = ev.saturation()
    if sk is None or sp is None:
        return []
    if abs(sp - sk) < 0.005:
        return [f"The limits act about as often on both backends ({percent(sk)} vs {percent(sp)} of robot-ticks saturated)."]
    per = (ev.pm.get("saturation_fraction") or {}).get("per_robot") or {}
    perk = (ev.km.get("saturation_fraction") or {}).get("per_robot") or {}
    most = max(per, key=lambda n: per[n] - perk.get(n, 0.0)) if per else None
    s = f"Saturation {'rises' if sp > sk else 'falls'} from {percent(sk)} to {percent(sp)} of robot-ticks"
    if most is not None and sp > sk:
        s += f", most for {most} ({percent(perk.get(most, 0.0))} → {percent(per[most])})"
    return [s + ": the controller reacts to the physics errors with commands at the limits."]


def safety(ev: Evidence) -> list[str]:
    """How much the safety filter changed the commands on each backend, its largest correction
    and its infeasible ticks."""
    gk, gp = ev.km.get("safety"), ev.pm.get("safety")
    if not gp:
        return []
    sk, sp = ev.safety_active()
    big = gp.get("largest_correction") or {}
    s = f"The safety filter changed the commands in {percent(sp)} of robot-ticks on physics"
    if sk is not None:
        s += f" ({percent(sk)} on kinematic)"
    if big.get("value"):
        s += f"; its largest correction is {speed(big['value'])} for {big['robot']} at t={big['t']:.2f} s"
    inf_k, inf_p = int((gk or {}).get("infeasible_ticks") or 0), int(gp.get("infeasible_ticks") or 0)
    if inf_p or inf_k:
        s += f"; no safe command existed in {inf_p} ticks on physics ({inf_k} on kinematic)"
        if gp.get("first_infeasible_t") is not None:
            s += f", first at t={gp['first_infeasible_t']:.2f} s"
    return [s + "."]


def controller(ev: Evidence) -> list[str]:
    """The controller type's own sentences on its metrics (`ControllerType.findings`)."""
    return list(ev.controller.findings(ev.km, ev.pm))


def energy(ev: Evidence) -> list[str]:
    """Wheel energy on physics and the control effort of both runs."""
    if ev.pm.get("wheel_energy") is None:
        return []
    return [f"The motors spent {ev.pm['wheel_energy']:.1f} J at the wheels; control effort "
            f"{number(ev.km.get('control_effort'))} → {number(ev.pm.get('control_effort'))}."]


def cause(ev: Evidence) -> list[str]:
    """The likely cause of a large deviation, the first rule that holds: a collision between
    robots, an obstacle, slip, the safety filter, saturation, else the robots' dynamics; or the
    verdict that physics reproduces the kinematic result."""
    pm = ev.pm
    if not ev.big:
        return ["Verdict: on this scenario the physics reproduces the kinematic result; the differences are "
                "the wheel servo's small tracking error."]
    sk, sp = ev.saturation()
    if ev.robot_contact_ticks:
        return ["Cause: the collision — the robots' bodies met and pushed each other off the paths the "
                "unicycle model predicts, which the kinematic model cannot represent."]
    if ev.obstacle_contact_ticks:
        return ["Cause: the obstacles — on physics a robot that meets an obstacle is stopped and deflected "
                "by it, while the kinematic model lets it drive through."]
    if "slip_lateral_max" in pm and (pm["slip_lateral_max"] >= 0.05 or pm["slip_longitudinal_max"] >= 0.1):
        return ["Cause: slip — the demanded accelerations exceed what friction can transmit, so the wheels "
                "slide and the robots drift from the unicycle paths."]
    if ev.safety_differs():
        gk, gp = ev.safety_active()
        return [f"Cause: the safety filter — it changes the commands in {percent(gp)} of robot-ticks on physics "
                f"against {percent(gk)} on kinematic, so the robots take other paths around each other and "
                "the obstacles."]
    if sp is not None and sk is not None and sp - sk > 0.01:
        return ["Cause: saturation — the limits cut the corrective commands more often than in the ideal model."]
    return ["Cause: the robots' dynamics (mass, motor servo lag) make them lag the ideal unicycle; "
            "no contact and little slip."]


RULES: tuple[Callable[[Evidence], list[str]], ...] = (
    ending, robot_contacts, obstacles, deviation, slip, saturation, safety, controller, energy, cause)


def summarize(ev: Evidence) -> list[str]:
    """The summary: every rule's sentences, in `RULES` order."""
    return [s for rule in RULES for s in rule(ev)]


def _peak(arrays: Mapping, key: str) -> str:
    if key not in arrays or len(arrays[key]) == 0:
        return ""
    a = np.abs(arrays[key])
    idx = np.unravel_index(int(np.argmax(a)), a.shape)
    names = [str(x) for x in arrays["names"]]
    return f", largest for {names[idx[1]]} at t={float(arrays['t'][idx[0]]):.2f} s"
