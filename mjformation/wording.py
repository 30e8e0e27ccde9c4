"""Numbers in sentences: lengths, speeds, angles and fractions in the units that read best, and
how two convergence times compare. Used by the comparison report's findings and by the controller
types' own findings hooks (`controllers.registry.ControllerType.findings`); imports nothing of
the package, so every layer may use it."""

from __future__ import annotations

NA = "—"


def length(x: float) -> str:
    """A length in the unit that reads best (m, cm, mm, µm)."""
    ax = abs(x)
    if ax >= 1:
        return f"{x:.2f} m"
    if ax >= 0.01:
        return f"{x * 100:.1f} cm"
    if ax >= 1e-4:
        return f"{x * 1000:.1f} mm"
    return f"{x * 1e6:.1f} µm"


def speed(x: float) -> str:
    """A speed in m/s, or in mm/s below 0.1 m/s."""
    return f"{x:.2f} m/s" if abs(x) >= 0.1 else f"{x * 1000:.1f} mm/s"


def percent(x: float) -> str:
    """A fraction as a percentage with one decimal."""
    return f"{100 * x:.1f} %"


def number(x) -> str:
    """Three significant digits, — for None."""
    return NA if x is None else f"{x:.3g}"


def length_or(x) -> str:
    return NA if x is None else length(x)


def angle_or(x) -> str:
    return NA if x is None else f"{x:.3g} rad"


def speed_or(x) -> str:
    return NA if x is None else speed(x)


def convergence(a: dict, b: dict, *keys: tuple[str, str]) -> str:
    """"; the distance error settles at 3.10 s instead of 2.00 s" and the like: how the convergence
    times `key` of the kinematic metrics `a` and the physics metrics `b` differ (nothing when they
    agree within 0.5 s), for each (key, what) of `keys`."""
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
