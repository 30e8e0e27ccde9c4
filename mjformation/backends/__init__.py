"""Backends: the exact kinematic unicycle and MuJoCo physics, behind one interface (base.Backend)."""

from __future__ import annotations

from .base import Backend, Diverged, FleetState

BACKENDS = ("kinematic", "physics")


def make_backend(name: str, scenario) -> Backend:
    """The backend called `name` for `scenario` (imported lazily: physics pulls in MuJoCo)."""
    if name == "kinematic":
        from .kinematic import KinematicBackend

        return KinematicBackend(scenario)
    if name == "physics":
        from .physics import PhysicsBackend

        scenario.check_for_physics()
        return PhysicsBackend(scenario)
    raise ValueError(f"unknown backend {name!r} (choose from {', '.join(BACKENDS)})")


__all__ = ["BACKENDS", "Backend", "Diverged", "FleetState", "make_backend"]
