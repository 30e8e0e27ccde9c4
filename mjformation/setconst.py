"""The constants MuJoCo's compiler derives from a model, recomputed after the model was edited.

A compiled world whose start poses or masses are written into its `MjModel` (`world.write_parameters`)
needs what the compiler derived from them computed again: `mujoco.mj_setConst` recomputes the
quantities that depend on qpos0 and the masses (body_subtreemass, dof_M0, body_invweight0,
dof_invweight0, actuator_acc0, dof_length, the cameras' and lights' offsets), with the same code
the compiler runs, so they come out bit for bit. MuJoCo 4.2's `mj_setConst` leaves the model
statistics (`m.stat`) alone: the compiler computes them itself, after mj_setConst, from the state
at qpos0. `statistics` computes them the same way (bounding box, body sizes, mean mass and mean
inertia, each sum in MuJoCo's order), so that the edited model equals a fresh compile.
`m.stat.meaninertia` scales the constraint solver's tolerance, so it changes results; the others
are the viewer's and the renderer's scales.

`mj_setConst` is not linear: it solves M x = J' with dense vectors of length nv for every body,
joint and actuator, O(nbody · nv), about 2 s of CPU for 1,000 robots (most of a first compile).
"""

from __future__ import annotations

import mujoco
import numpy as np

_SIZE_MIN = 1e-5  # MuJoCo's lower bound of a body size and of the extent


def _in_order(values: np.ndarray) -> float:
    """Sum from the first element to the last, as a C loop adds (np.sum adds pairwise)."""
    return float(np.add.accumulate(values)[-1]) if len(values) else 0.0


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def _geom_radius(m: mujoco.MjModel) -> np.ndarray:
    """The radius each geom adds to the bounding box: its rbound, a tenth of a finite plane's or a
    height field's largest size, 0.01 for an infinite plane."""
    radius = m.geom_rbound.copy()
    plane = (radius <= 0) & (m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    size = np.maximum(m.geom_size[:, 0], m.geom_size[:, 1])
    radius[plane] = np.where(size[plane] > 0, size[plane] * 0.1, 0.01)
    hfield = (radius <= 0) & (m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD)
    if hfield.any():
        radius[hfield] = m.hfield_size[m.geom_dataid[hfield]].max(axis=1) * 0.1
    return np.where(radius > 0, radius, 0.0)


def statistics(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Write into `m.stat` the center, extent, meansize, meanmass and meaninertia MuJoCo's compiler
    computes; `d` is scratch (its state is set to qpos0)."""
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_tendon(m, d)
    mujoco.mj_makeM(m, d)
    radius = _geom_radius(m)
    points = [d.xpos[1:], d.xipos[1:], d.xanchor, d.site_xpos]
    lo = np.min([p.min(axis=0) for p in points if len(p)] + [(d.geom_xpos - radius[:, None]).min(axis=0)], axis=0)
    hi = np.max([p.max(axis=0) for p in points if len(p)] + [(d.geom_xpos + radius[:, None]).max(axis=0)], axis=0)
    lo, hi = np.minimum(lo, 1e10), np.maximum(hi, -1e10)
    m.stat.center[:] = (lo + hi) * 0.5
    extent = m.stat.extent
    if hi[0] > lo[0]:
        extent = max(_SIZE_MIN, max(hi[0] - lo[0], max(hi[1] - lo[1], hi[2] - lo[2])))
    # body size: the largest distance from its CoM to a joint of it or of a child, or to the far
    # side of one of its geoms
    body = np.zeros(m.nbody)
    joint_body = m.jnt_bodyid
    for owner in (joint_body, m.body_parentid[joint_body]):
        np.maximum.at(body, owner, _dist(d.xipos[owner], d.xanchor))
    body[0] = 0.0
    sized = (m.geom_rbound > 0) & (m.geom_bodyid > 0)
    g_body = m.geom_bodyid[sized]
    np.maximum.at(body, g_body, m.geom_rbound[sized] + _dist(d.xipos[g_body], d.geom_xpos[sized]))
    if m.nbody > 1:
        m.stat.meansize = _in_order(np.maximum(body[1:], _SIZE_MIN) / (m.nbody - 1))
        m.stat.meanmass = _in_order(m.body_mass[1:]) / (m.nbody - 1)
    m.stat.extent = max(extent, 2 * m.stat.meansize)
    if m.nv:
        m.stat.meaninertia = _in_order(d.M[m.M_rowadr + m.M_rownnz - 1]) / m.nv


def recompute(m: mujoco.MjModel) -> None:
    """Derive every constant of an edited model again, as MuJoCo's compiler does."""
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    statistics(m, d)
