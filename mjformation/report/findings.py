"""The report's summary: plain-language sentences derived from the numbers by rules (how the
physics run ended, contacts, the largest deviation, slip, saturation, final errors and
convergence, energy, and the likely cause); nothing is canned beyond the sentence templates."""

from __future__ import annotations

import numpy as np

from .deviation import deviation_series
from .numbers import _len, _len_or, _pct, _rad_or, _speed, _speed_or, fmt_num


def summarize(scenario, km: dict, pm: dict, dev: dict, contacts: list[dict], phys: dict,
              kin: dict | None = None) -> list[str]:
    """Plain-language sentences from the numbers (the Scenario, metrics of both runs, `deviation_summary`,
    `contact_record`, the physics arrays and, for the deviation-onset rule, the kinematic arrays)."""
    out: list[str] = []
    names, dt = list(scenario.names), float(scenario.control_dt)
    # 1. how the physics run ended
    if pm.get("status") != "complete":
        t_end = pm.get("ticks_completed", 0) * dt
        why = f" ({pm['error']})" if pm.get("error") else ""
        out.append(f"The physics run {pm.get('status')} at t={t_end:.2f} s{why}; everything below covers the "
                   f"{t_end:.2f} s it completed.")
    # 2. contacts
    rc = pm.get("robot_contacts") or {}
    if rc.get("ticks"):
        parts = [f"{c['pair'][0]} and {c['pair'][1]} touched from t={c['first_t']:.2f} s "
                 f"({c['ticks']} ticks, until t={c['last_t']:.2f} s)" for c in contacts]
        if not parts:
            parts = [f"robots touched from t={rc.get('first_t') or 0:.2f} s ({rc['ticks']} ticks)"]
        out.append(_cap("; ".join(parts)) + ".")
    else:
        ms_k, ms_p = km.get("min_separation") or {}, pm.get("min_separation") or {}
        if ms_p:
            out.append(f"No robots touched; the closest approach is {_len(ms_p['distance'])} between "
                       f"{ms_p['pair'][0]} and {ms_p['pair'][1]} at t={ms_p['t']:.2f} s "
                       f"(kinematic: {_len(ms_k.get('distance', float('nan')))}).")
    first_contact = min((c["first_t"] for c in contacts), default=rc.get("first_t"))
    # 3. the largest deviation
    robots = [n for n in names if isinstance(dev.get(n), dict) and dev[n]["position_deviation_max"] is not None]
    worst = max(robots, key=lambda n: dev[n]["position_deviation_max"]) if robots else None
    if worst is not None:
        w = dev[worst]
        t_dev, d, _ = deviation_series(kin, phys) if kin is not None else (None, None, None)
        onset = None
        if d is not None:
            i = names.index(worst)
            thresh = max(0.5 * w["position_deviation_max"], 0.01)
            above = np.flatnonzero(d[:, i] > thresh)
            onset = float(t_dev[above[0]]) if len(above) else None
        if w["position_deviation_max"] < 0.02:
            out.append(f"The robots stay on their kinematic paths: the deviation stays under 2 cm "
                       f"(largest: {worst}'s {_len(w['position_deviation_max'])} at t={w['position_deviation_t_max']:.1f} s).")
        else:
            s = (f"The largest deviation from the kinematic run is {worst}'s {_len(w['position_deviation_max'])} "
                 f"(at t={w['position_deviation_t_max']:.1f} s; {_len(w['position_deviation_final'])} at the end, "
                 f"heading off by {w['heading_deviation_final']:.3f} rad)")
            if first_contact is not None and onset is not None:
                s += (f", after the contact (it passes half its peak at t={onset:.1f} s)" if onset >= first_contact - 0.25
                      else f", already before the first contact (half its peak at t={onset:.1f} s)")
            out.append(s + ".")
    # 4. slip
    if "slip_lateral_rms" in pm:
        lat_rms, lat_max = pm["slip_lateral_rms"], pm["slip_lateral_max"]
        lon_rms, lon_max = pm["slip_longitudinal_rms"], pm["slip_longitudinal_max"]
        where = _peak(phys, "slip_lat")
        if lat_max < 0.01:
            out.append(f"Lateral slip RMS {_speed(lat_rms)} (max {_speed(lat_max)}): the wheels hold sideways.")
        else:
            out.append(f"The wheels slide sideways: lateral slip up to {_speed(lat_max)} (RMS {_speed(lat_rms)}){where}.")
        where = _peak(phys, "slip_long")
        if lon_max < 0.02:
            out.append(f"Longitudinal slip stays under {_speed(max(lon_max, 1e-4))} (RMS {_speed(lon_rms)}): the wheels roll.")
        else:
            out.append(f"The wheels spin or skid: longitudinal slip up to {_speed(lon_max)} (RMS {_speed(lon_rms)}){where}.")
    # 5. saturation
    sk = (km.get("saturation_fraction") or {}).get("total")
    sp = (pm.get("saturation_fraction") or {}).get("total")
    if sk is not None and sp is not None:
        if abs(sp - sk) < 0.005:
            out.append(f"The limits act about as often on both backends ({_pct(sk)} vs {_pct(sp)} of robot-ticks saturated).")
        else:
            per = (pm.get("saturation_fraction") or {}).get("per_robot") or {}
            perk = (km.get("saturation_fraction") or {}).get("per_robot") or {}
            most = max(per, key=lambda n: per[n] - perk.get(n, 0.0)) if per else None
            verb = "rises" if sp > sk else "falls"
            s = f"Saturation {verb} from {_pct(sk)} to {_pct(sp)} of robot-ticks"
            if most is not None and sp > sk:
                s += f", most for {most} ({_pct(perk.get(most, 0.0))} → {_pct(per[most])})"
            out.append(s + ": the controller reacts to the physics errors with commands at the limits.")
    # 6. final errors and convergence
    if "followers" in pm or "followers" in km:
        fk, fp = km.get("followers") or {}, pm.get("followers") or {}
        for f in fp:
            a, b = fk.get(f, {}), fp[f]
            s = (f"{f}: final distance error {_len_or(a.get('distance_error'))} → {_len_or(b.get('distance_error'))}, "
                 f"angle error {_rad_or(a.get('angle_error'))} → {_rad_or(b.get('angle_error'))}")
            s += _conv(a, b, ("convergence_time_distance", "distance"), ("convergence_time_angle", "angle"))
            out.append(s + " (kinematic → physics).")
    if "heading_disagreement" in pm:
        s = (f"Final heading disagreement {_rad_or(km.get('heading_disagreement'))} → "
             f"{_rad_or(pm.get('heading_disagreement'))}, speed disagreement "
             f"{_speed_or(km.get('speed_disagreement'))} → {_speed_or(pm.get('speed_disagreement'))}")
        s += _conv(km, pm, ("convergence_time_heading", "heading"), ("convergence_time_speed", "speed"))
        out.append(s + " (kinematic → physics).")
    # 7. energy
    if pm.get("wheel_energy") is not None:
        out.append(f"The motors spent {pm['wheel_energy']:.1f} J at the wheels; control effort "
                   f"{fmt_num(km.get('control_effort'))} → {fmt_num(pm.get('control_effort'))}.")
    # 8. the cause, by rule
    big = worst is not None and dev[worst]["position_deviation_max"] >= 0.05
    if rc.get("ticks") and big:
        out.append("Cause: the collision — the robots' bodies met and pushed each other off the paths the "
                   "unicycle model predicts, which the kinematic model cannot represent.")
    elif big and "slip_lateral_max" in pm and (pm["slip_lateral_max"] >= 0.05 or pm["slip_longitudinal_max"] >= 0.1):
        out.append("Cause: slip — the demanded accelerations exceed what friction can transmit, so the wheels "
                   "slide and the robots drift from the unicycle paths.")
    elif big and sp is not None and sk is not None and sp - sk > 0.01:
        out.append("Cause: saturation — the limits cut the corrective commands more often than in the ideal model.")
    elif big:
        out.append("Cause: the robots' dynamics (mass, motor servo lag) make them lag the ideal unicycle; "
                   "no contact and little slip.")
    else:
        out.append("Verdict: on this scenario the physics reproduces the kinematic result; the differences are "
                   "the wheel servo's small tracking error.")
    return out



def _cap(s):
    return s[:1].upper() + s[1:]


def _conv(a: dict, b: dict, *keys) -> str:
    notes = []
    for key, what in keys:
        ta, tb = a.get(key), b.get(key)
        if ta is not None and tb is None:
            notes.append(f"the {what} error no longer settles (kinematic: {ta:.2f} s)")
        elif ta is None and tb is not None:
            notes.append(f"the {what} error settles only on physics ({tb:.2f} s)")
        elif ta is not None and tb is not None and abs(tb - ta) >= 0.5:
            notes.append(f"the {what} error settles at {tb:.2f} s instead of {ta:.2f} s")
    return ("; " + "; ".join(notes)) if notes else ""


def _peak(arrays: dict, key: str) -> str:
    if key not in arrays or len(arrays[key]) == 0:
        return ""
    a = np.abs(arrays[key])
    idx = np.unravel_index(int(np.argmax(a)), a.shape)
    names = [str(x) for x in arrays["names"]]
    return f", largest for {names[idx[1]]} at t={float(arrays['t'][idx[0]]):.2f} s"
