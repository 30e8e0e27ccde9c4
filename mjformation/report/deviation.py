"""How far the physics run strays from the kinematic run of the same scenario: per-robot position
and heading deviation over the ticks both completed (SPEC §7, comparison), the robot–robot contacts
by pair, and the deviation figure. Deviation uses the physics run's true pose (`true_pose` when the
controller saw odometry or noisy measurements)."""

from __future__ import annotations

import numpy as np

from ..geometry import wrap


def deviation_series(kin: dict, phys: dict):
    """(t, position deviation (T, N) m, heading deviation (T, N) rad) over the common ticks."""
    pk = kin["pose"]
    pp = phys.get("true_pose", phys["pose"])
    n = min(len(pk), len(pp))
    t = np.asarray(phys["t"][:n] if len(phys["t"]) >= n else kin["t"][:n], dtype=float)
    d = np.hypot(pp[:n, :, 0] - pk[:n, :, 0], pp[:n, :, 1] - pk[:n, :, 1])
    h = np.abs(wrap(pp[:n, :, 2] - pk[:n, :, 2]))
    return t, d, h


def deviation_summary(kin: dict, phys: dict) -> dict:
    """Per robot position_deviation_rms / _final / _max (+ t_max) and heading_deviation_final
    (SPEC §7), plus position_deviation_rms_max over robots. Arrays are results.npz dicts."""
    t, d, h = deviation_series(kin, phys)
    names = [str(x) for x in kin["names"]]
    out: dict = {}
    if len(t) == 0:
        return {name: {"position_deviation_rms": None, "position_deviation_final": None,
                       "position_deviation_max": None, "position_deviation_t_max": None,
                       "heading_deviation_final": None} for name in names} | {"position_deviation_rms_max": None}
    for i, name in enumerate(names):
        k = int(np.argmax(d[:, i]))
        out[name] = {
            "position_deviation_rms": float(np.sqrt(np.mean(d[:, i] ** 2))),
            "position_deviation_final": float(d[-1, i]),
            "position_deviation_max": float(d[k, i]),
            "position_deviation_t_max": float(t[k]),
            "heading_deviation_final": float(h[-1, i]),
        }
    out["position_deviation_rms_max"] = max(out[n]["position_deviation_rms"] for n in names)
    return out


def contact_record(arrays: dict) -> list[dict]:
    """Robot–robot contacts by pair from the physics record: [{pair, first_t, last_t, ticks}]."""
    names = [str(x) for x in arrays["names"]]
    key = "contact_with" if "contact_with" in arrays else "touching" if "touching" in arrays else None
    if key is None:
        return []
    cw, t = arrays[key], arrays["t"]
    seen: dict[tuple, list] = {}
    ks, i = np.nonzero(cw >= 0)
    for k, r in zip(ks.tolist(), i.tolist()):
        pair = tuple(sorted((r, int(cw[k, r]))))
        seen.setdefault(pair, set()).add(k)
    out = []
    for (a, b), ticks in sorted(seen.items()):
        ticks = sorted(ticks)
        out.append({"pair": [names[a], names[b]], "first_t": float(t[ticks[0]]), "last_t": float(t[ticks[-1]]),
                    "ticks": len(ticks)})
    return out


def deviation_figure(kin: dict, phys: dict, contacts: list[dict]):
    from matplotlib.figure import Figure

    t, d, h = deviation_series(kin, phys)
    names = [str(x) for x in kin["names"]]
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, n in enumerate(names):
        ax1.plot(t, d[:, i], label=n)
        ax2.plot(t, h[:, i], label=n)
    for c in contacts:
        for ax in (ax1, ax2):
            ax.axvspan(c["first_t"], c["last_t"], color="red", alpha=0.12)
        ax1.axvline(c["first_t"], color="red", lw=0.8, ls="--")
    ax1.set_ylabel("position deviation (m)")
    ax2.set_ylabel("heading deviation (rad)")
    ax2.set_xlabel("t (s)")
    ax1.legend(fontsize=8, ncol=min(len(names), 5))
    ax1.set_title("physics vs kinematic, per robot" + (" (red: robot–robot contact)" if contacts else ""), fontsize=9)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    return fig


def obstacle_contact_record(arrays: dict, obstacle_names) -> list[dict]:
    """Robot–obstacle contacts by pair from the physics record (`obstacle_contact_with`, the
    obstacle each robot's chassis touches per tick, −1 for none): [{robot, obstacle, first_t,
    last_t, ticks}], in (robot, obstacle) index order; [] for a run that recorded none."""
    if "obstacle_contact_with" not in arrays:
        return []
    names = [str(x) for x in arrays["names"]]
    cw, t = np.asarray(arrays["obstacle_contact_with"]), arrays["t"]
    ks, i = np.nonzero((cw >= 0) & (cw < len(obstacle_names)))
    out = []
    if len(ks) == 0:
        return out
    pair = i.astype(np.int64) * (len(obstacle_names) + 1) + cw[ks, i]
    order = np.lexsort((ks, pair))  # by pair, then tick
    pair, ks = pair[order], ks[order]
    starts = np.flatnonzero(np.r_[True, pair[1:] != pair[:-1]])
    ends = np.r_[starts[1:], len(pair)]
    for a, b in zip(starts.tolist(), ends.tolist()):
        r, o = divmod(int(pair[a]), len(obstacle_names) + 1)
        out.append({"robot": names[r], "obstacle": str(obstacle_names[o]), "first_t": float(t[ks[a]]),
                    "last_t": float(t[ks[b - 1]]), "ticks": int(b - a)})
    return out
