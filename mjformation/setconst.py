"""The constants MuJoCo's compiler derives from a model, computed again after the model was edited.

A compiled world whose start poses or masses are written into its `MjModel` (`world.write_parameters`)
needs what the compiler derived from them computed again: body_subtreemass, dof_M0,
body_invweight0, dof_invweight0, actuator_acc0, dof_length, the bodies' bounding-volume boxes, the
cameras' and lights' offsets, and the model statistics (`m.stat`). `mujoco.mj_setConst` computes
the first ones with the compiler's own code, so they come out bit for bit, but it is not linear:
it solves M x = J' with dense vectors of length nv for every body, joint and actuator,
O(nbody · nv), about 2 s of CPU for 1,000 robots and minutes for 10,000 (most of a first compile).
So each robot's are derived on a probe world of that robot alone (`Probe`, below: the same numbers
in O(1) a robot), and the world's own by `world_constants`. MuJoCo 4.2's `mj_setConst` leaves
`m.stat` alone (the compiler computes it itself, after mj_setConst, from the state at qpos0);
`statistics` computes it the same way (bounding box, body sizes, mean mass and mean inertia, each
sum in MuJoCo's order). `m.stat.meaninertia` scales the constraint solver's tolerance, so it
changes results; the others are the viewer's and the renderer's scales.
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


# --- one robot at a time ------------------------------------------------------------------------
# In a world of separate robots every robot is its own kinematic tree, and what mj_setConst
# derives for a robot's bodies, dofs and actuators is computed from that tree alone: the
# composite inertia, the mass matrix and its factor are block diagonal, a solve M x = J' with J'
# zero outside the block is zero outside it, and the dot products over nv add exact zeros (the
# blocks start at a multiple of 8 dofs, so a vectorised sum groups the terms alike). So a probe —
# a world of that one robot — with the robot's pose and masses written in gives the robot's
# derived constants, in O(1) a robot instead of O(nbody · nv). The world's own quantities (the
# world body's subtree mass, the cameras' and lights' offsets, the statistics) are sums and
# differences over the whole world, computed here in MuJoCo's order.
PER_BODY = ("body_subtreemass", "body_invweight0")
PER_DOF = ("dof_M0", "dof_invweight0", "dof_length")
PER_ACTUATOR = ("actuator_acc0", "actuator_length0")


class Probe:
    """A compiled world of one robot (its bodies from 1, dofs and actuators from 0), to derive the
    constants of a robot of the same structure."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        self.nbody, self.nv, self.nu = model.nbody - 1, model.nv, model.nu

    def derive(self, m: mujoco.MjModel, body: int, dof: int, actuator: int) -> None:
        """mj_setConst on the probe (its inputs already written), and the robot's derived
        constants copied into `m` at its first body, dof and actuator."""
        p = self.model
        mujoco.mj_setConst(p, self.data)
        for name in PER_BODY:
            getattr(m, name)[body:body + self.nbody] = getattr(p, name)[1:]
        for name in PER_DOF:
            getattr(m, name)[dof:dof + self.nv] = getattr(p, name)
        for name in PER_ACTUATOR:
            getattr(m, name)[actuator:actuator + self.nu] = getattr(p, name)
        # the bodies' bounding-volume boxes, which are around the inertial frame (a payload moves it)
        for b in range(1, p.nbody):
            n, mine, theirs = p.body_bvhnum[b], p.body_bvhadr[b], m.body_bvhadr[body + b - 1]
            m.bvh_aabb[theirs:theirs + n] = p.bvh_aabb[mine:mine + n]


def world_constants(m: mujoco.MjModel) -> None:
    """The derived constants of the world as a whole, after every robot's (`Probe.derive`): the
    world body's subtree mass, the cameras' and lights' offsets at qpos0, and the statistics."""
    children = np.flatnonzero(m.body_parentid == 0)[1:][::-1]  # mj_setConst adds them from the last
    m.body_subtreemass[0] = _in_order(np.concatenate([[m.body_mass[0]], m.body_subtreemass[children]]))
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    modes = m.cam_mode.copy(), m.light_mode.copy()
    m.cam_mode[:] = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    m.light_mode[:] = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    try:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)
    finally:
        m.cam_mode[:], m.light_mode[:] = modes
    for kind, xpos in (("cam", d.cam_xpos), ("light", d.light_xpos)):
        body, target = getattr(m, f"{kind}_bodyid"), getattr(m, f"{kind}_targetbodyid")
        getattr(m, f"{kind}_pos0")[:] = xpos - d.xpos[body]
        getattr(m, f"{kind}_poscom0")[:] = xpos - d.subtree_com[np.where(target >= 0, target, body)]
    m.cam_mat0[:] = d.cam_xmat
    m.light_dir0[:] = d.light_xdir
    statistics(m, d)
