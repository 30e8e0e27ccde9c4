"""The MuJoCo world of a scenario (SPEC §6): compose it with MjSpec, export it, index it.

`build_world(scenario)` loads `models/arena.xml`, sets the floor and wheel friction, adds the
friction patches, and attaches one copy of `models/robot.xml` per scenario robot, named
"<robot name>/..." and rescaled to the robot's preset and per-robot overrides. `export_mjcf` writes
the composed world as one MJCF file that `mujoco.MjModel.from_xml_path` and MuJoCo's viewer open.
`WorldIndex` is built once from the compiled model: it holds, as numpy index arrays with one row per
robot, every address the physics backend reads or writes, so that the state of all N robots is a
handful of fancy-index operations (dm_control style named accessors are on top).

Robot geometry from the preset (r, b, m, L × W), see the header of models/robot.xml:
  - chassis frame at the axle midpoint, height r above the floor (wheel sphere touching it);
  - chassis box = footprint L × W, from 0.5 r above the floor to the preset's body height;
  - wheels at y = ∓b/2, each m_w = 5 % of m, a disc (I_axle = m_w r²/2);
  - caster sphere of radius 0.35 r at the rear of the footprint; the chassis CoM is placed behind
    the axle so that the caster carries 20 % of the weight: x_com = 0.2 x_caster (whole robot).
Per-robot overrides: `payload` kg added to the chassis (at its CoM, box inertia scaled with the
mass); `wheel_radius_error` ε: the real wheel radius is r (1 + ε) (the controller and odometry
keep the nominal r); `motor_torque` τ_max (N·m) replaces the scaled default.
Wheel motor gains are calibrated on the p3dx (`bench/calibrate_physics.py`) and scaled to a preset
with J = m r² (gains, armature) and m r (torque), so that every preset has the same closed-loop
wheel dynamics; kv is capped so that kv·dt/(I_wheel + armature) ≤ 0.9 at the scenario timestep
(with kp scaled alike, keeping the integral time kv/kp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjformation import geoms
from mjformation.resources import model_path
from mjformation.robot import Preset
from mjformation.scenario import RobotOverride
from mjformation.ticks import steps_per_tick

ROBOT_XML = model_path("robot.xml")
ARENA_XML = model_path("arena.xml")

# --- p3dx calibration of the wheel motor (bench/calibrate_physics.py) -------------------------
REF_MR2 = 9.0 * 0.0975**2  # m r² of the preset the gains were calibrated on (kg·m²)
REF_MR = 9.0 * 0.0975  # m r (kg·m)
KV_REF = 5.0  # PI proportional gain on wheel speed error (N·m·s/rad)
KP_REF = 100.0  # PI integral gain (N·m/rad): τ = kp ∫e dt + kv e
ARMATURE_REF = 0.01  # wheel + gearbox reflected inertia (kg·m²)
TORQUE_REF = 4.0  # motor torque limit (N·m)
KV_DT_MAX = 0.9  # bound on kv·dt/(I_wheel + armature) (SPEC §6 pitfall)

# --- geometry -------------------------------------------------------------------------------
WHEEL_MASS_FRACTION = 0.05  # of the robot's mass, per wheel
WHEEL_HALF_WIDTH = 0.25  # × r (visual only)
CASTER_RADIUS = 0.35  # × r
CASTER_INSET = 0.005  # m, caster sphere inside the rear edge of the footprint
CASTER_LOAD = 0.2  # share of the weight on the caster
CLEARANCE = 0.5  # × r: bottom of the chassis box above the floor
BODY_HEIGHT = {"p3dx": 0.237, "burger": 0.192, "gritsbot": 0.07}  # top of the chassis box above the floor (m)
DEFAULT_BODY_HEIGHT = 0.2
HEADING_MARK = (0.04, 0.02, 0.004)  # half sizes × (L/0.455, W/0.381, 1) of the marker box

# --- contact ---------------------------------------------------------------------------------
WHEEL_FRICTION_TORSION = 0.005
WHEEL_FRICTION_ROLLING = 0.0001
WHEEL_SOLREF = (0.005, 1.0)
WHEEL_SOLIMP = (0.95, 0.99, 0.001)
WHEEL_PRIORITY = 1
PATCH_PRIORITY = 2  # > wheel: a patch's friction wins over the wheel's (MuJoCo takes the max otherwise)
PATCH_THICKNESS = 0.004  # m; the patch top stands this far above the floor, deeper than a wheel's
# contact penetration, so a wheel on a patch has no contact with the floor below it.
PATCH_RGBA = (0.55, 0.8, 1.0, 0.9)

STANDALONE = ("standalone_floor", "standalone_light")  # robot.xml elements for the viewer only


@dataclass(frozen=True)
class RobotPhysics:
    """The physical parameters of one robot instance, derived from its preset and overrides."""

    name: str
    preset: Preset
    r: float  # nominal wheel radius (the controller's and odometry's)
    r_real: float  # simulated wheel radius r (1 + ε)
    b: float  # track
    mass: float  # total, payload included
    payload: float
    kv: float
    kp: float
    armature: float
    torque: float  # motor torque limit τ_max


def robot_physics(name: str, preset: Preset, override: RobotOverride, timestep: float) -> RobotPhysics:
    """Parameters of one robot from its preset, its override (validated by the scenario; a default
    `RobotOverride()` for a robot without one) and the physics timestep."""
    r, m = preset.wheel_radius, preset.mass
    r_real = r * (1.0 + override.wheel_radius_error)
    scale_j = m * r * r / REF_MR2
    armature = ARMATURE_REF * scale_j
    kv, kp = KV_REF * scale_j, KP_REF * scale_j
    i_wheel = 0.5 * WHEEL_MASS_FRACTION * m * r_real**2
    kv_cap = KV_DT_MAX * (i_wheel + armature) / timestep
    if kv > kv_cap:  # larger timesteps: keep the servo stable at the force limit
        kp *= kv_cap / kv
        kv = kv_cap
    torque = TORQUE_REF * m * r / REF_MR if override.motor_torque is None else float(override.motor_torque)
    return RobotPhysics(name, preset, r, r_real, preset.track, m + override.payload, override.payload, kv, kp,
                        armature, torque)


def _yaw_quat(theta: float) -> list[float]:
    return [math.cos(theta / 2.0), 0.0, 0.0, math.sin(theta / 2.0)]


def _shape_robot(spec: mujoco.MjSpec, p: RobotPhysics, mu: float) -> None:
    """Rescale the (unattached) robot spec in place to the robot `p` with wheel friction `mu`."""
    pre = p.preset
    r, rr, b, L, W = p.r, p.r_real, p.b, pre.length, pre.width
    m_wheel = WHEEL_MASS_FRACTION * pre.mass
    m_chassis = p.mass - 2.0 * m_wheel
    # chassis box: the footprint, from CLEARANCE·r above the floor to the body height
    z_bottom = CLEARANCE * r
    z_top = max(BODY_HEIGHT.get(pre.name, DEFAULT_BODY_HEIGHT), z_bottom + 0.05)
    hz = 0.5 * (z_top - z_bottom)
    box_z = 0.5 * (z_top + z_bottom) - rr  # relative to the axle
    chassis = spec.body("chassis")
    chassis.pos = [0.0, 0.0, rr]
    box = spec.geom("chassis")
    box.size = [L / 2.0, W / 2.0, hz]
    box.pos = [0.0, 0.0, box_z]
    mark = spec.geom("heading")
    mark.size = [HEADING_MARK[0] * L / 0.455, HEADING_MARK[1] * W / 0.381, HEADING_MARK[2]]
    mark.pos = [L / 2.0 - 1.2 * mark.size[0], 0.0, box_z + hz + mark.size[2]]
    rc = CASTER_RADIUS * rr
    x_caster = -(L / 2.0 - rc - CASTER_INSET)
    caster = spec.geom("caster")
    caster.size = [rc, 0.0, 0.0]
    caster.pos = [x_caster, 0.0, rc - rr]
    # chassis inertial: CoM so that the whole robot's CoM is at CASTER_LOAD·x_caster; box inertia
    x_com = CASTER_LOAD * x_caster * (m_chassis + 2.0 * m_wheel) / m_chassis
    hx, hy = L / 2.0, W / 2.0
    chassis.ipos = [x_com, 0.0, box_z]
    chassis.mass = m_chassis
    chassis.inertia = [m_chassis / 3.0 * (hy**2 + hz**2), m_chassis / 3.0 * (hx**2 + hz**2),
                       m_chassis / 3.0 * (hx**2 + hy**2)]
    i_axle = 0.5 * m_wheel * rr**2
    for side, y in (("right", -b / 2.0), ("left", b / 2.0)):
        spec.body(f"wheel_{side}").pos = [0.0, y, 0.0]
        body = spec.body(f"wheel_{side}")
        body.mass = m_wheel
        i_diam = m_wheel * rr**2 * (0.25 + WHEEL_HALF_WIDTH**2 / 3.0)  # disc of width 2·0.25 r
        body.inertia = [i_diam, i_axle, i_diam]
        body.ipos = [0.0, 0.0, 0.0]
        spec.joint(f"wheel_{side}").armature = p.armature
        g = spec.geom(f"wheel_{side}")
        g.size = [rr, 0.0, 0.0]
        g.friction = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
        g.priority = WHEEL_PRIORITY
        g.solref = list(WHEEL_SOLREF)
        g.solimp = list(WHEEL_SOLIMP) + [0.5, 2.0]
        spec.geom(f"wheel_{side}_visual").size = [rr, WHEEL_HALF_WIDTH * rr, 0.0]
        act = spec.actuator(f"wheel_{side}")
        act.gainprm[0] = p.kp
        act.biasprm[0], act.biasprm[1], act.biasprm[2] = 0.0, -p.kp, -p.kv
        act.ctrlrange = [-pre.omega_max, pre.omega_max]
        act.forcerange = [-p.torque, p.torque]


def _set_history(spec: mujoco.MjSpec, nstep: int) -> None:
    """Keep the last `nstep` physics-step samples of the wheel torque and speed sensors: exactly
    one control tick's worth, read by the backend after each mj_step(m, d, nstep)."""
    for side in ("right", "left"):
        for quantity in ("torque", "speed"):
            spec.sensor(f"wheel_{side}_{quantity}").nsample = nstep


def load_robot_spec() -> mujoco.MjSpec:
    """models/robot.xml as an MjSpec, without its standalone-viewing floor and light."""
    spec = mujoco.MjSpec.from_file(str(ROBOT_XML))
    for name in STANDALONE:
        el = spec.geom(name) or spec.light(name)
        if el is not None:
            spec.delete(el)
    return spec


def _add_patches(spec: mujoco.MjSpec, patches) -> None:
    """Friction patches: thin boxes on the floor whose friction overrides the wheel's."""
    for i, patch in enumerate(patches):
        (cx, cy), (sx, sy), mu = patch.center, patch.size, float(patch.friction)
        g = spec.worldbody.add_geom()
        g.name = f"patch{i}"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [sx / 2.0, sy / 2.0, PATCH_THICKNESS / 2.0]
        g.pos = [float(cx), float(cy), PATCH_THICKNESS / 2.0]
        g.friction = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
        g.priority = PATCH_PRIORITY
        g.condim = 3
        g.solref = list(WHEEL_SOLREF)
        g.solimp = list(WHEEL_SOLIMP) + [0.5, 2.0]
        g.contype, g.conaffinity = 1, 1
        g.rgba = list(PATCH_RGBA)


def _place_cameras(spec: mujoco.MjSpec, poses: np.ndarray) -> None:
    """Point the arena's cameras at the fleet's starting area."""
    lo, hi = poses[:, :2].min(axis=0) - 2.0, poses[:, :2].max(axis=0) + 2.0
    cx, cy = (lo + hi) / 2.0
    extent = float(max(hi[0] - lo[0], (hi[1] - lo[1]) * 16.0 / 9.0, 4.0))
    height = extent / 2.0 / math.tan(math.radians(45.0) / 2.0) * 9.0 / 16.0 + 1.0
    top = spec.camera("top")
    if top is not None:
        top.pos = [cx, cy, height]
    persp = spec.camera("perspective")
    if persp is not None:
        persp.pos = [cx, cy - 0.75 * height, 0.6 * height]


def build_world(scenario) -> mujoco.MjSpec:
    """Compose the MuJoCo world of a scenario: arena, patches, obstacles and one robot per scenario robot.

    Robot i is attached with the prefix "<name>/" (so "F1/chassis", "F1/wheel_left", ...), in
    scenario order, at its initial pose (x, y, θ) with the chassis frame (axle midpoint) at the
    wheel-radius height. Returns the MjSpec (compile it with `spec.compile()`).
    """
    phys = scenario.physics
    mu, timestep = float(phys.friction), float(phys.timestep)
    world = mujoco.MjSpec.from_file(str(ARENA_XML))
    world.copy_during_attach = True  # MuJoCo 4: set on the PARENT to attach one child many times
    world.option.timestep = timestep
    floor = world.geom("floor")
    floor.friction = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
    _add_patches(world, phys.patches)
    geoms.add_obstacles(world, scenario.obstacles or ())
    robot = load_robot_spec()
    robot.option.timestep = timestep  # same options in parent and child: no attach conflict
    _set_history(robot, steps_per_tick(float(scenario.control_dt), timestep))
    for p, rb in zip(robot_physics_of(scenario), scenario.robots):
        _shape_robot(robot, p, mu)
        x, y, theta = (float(c) for c in rb.pose)
        frame = world.worldbody.add_frame()
        frame.pos = [x, y, 0.0]
        frame.quat = _yaw_quat(theta)
        world.attach(robot, prefix=f"{rb.name}/", frame=frame)
    poses = np.array([[float(c) for c in rb.pose] for rb in scenario.robots]).reshape(-1, 3)
    if len(poses):
        _place_cameras(world, poses)
    return world


def robot_physics_of(scenario) -> list[RobotPhysics]:
    """The RobotPhysics of every scenario robot, in scenario order (as build_world uses them)."""
    phys = scenario.physics
    return [robot_physics(rb.name, rb.preset, phys.overrides.get(rb.name, RobotOverride()), float(phys.timestep))
            for rb in scenario.robots]


def export_mjcf(spec: mujoco.MjSpec, path) -> Path:
    """Write the composed world as one MJCF file (loadable with MjModel.from_xml_path)."""
    from .results import check_output, write_file

    path = check_output(path)
    spec.compile()  # to_xml needs a compiled spec; raises on an invalid world
    xml = spec.to_xml()
    return write_file(path, lambda tmp: tmp.write_text(xml))


class WorldIndex:
    """Addresses of every robot in a compiled world, as index arrays with one row per robot.

    Built once from the compiled model; row i is scenario robot i, column 0/1 of the wheel arrays
    is the right/left wheel (ω_R, ω_L order). All arrays are int arrays ready for np.take:

      free_q (N, 7)   qpos of the chassis freejoint: x, y, z, qw, qx, qy, qz
      free_v (N, 6)   qvel of the freejoint: world linear velocity, body-frame angular velocity
      wheel_q (N, 2)  qpos of the wheel hinges;  wheel_v (N, 2) their qvel (dof) addresses
      actuator (N, 2) actuator ids;  ctrl (N, 2) their d.ctrl addresses (model.actuator_ctrladr);
      act (N, 2)      their d.act addresses (the integrated wheel angle target θ*)
      chassis (N,)    chassis body ids;  chassis_geom (N,) chassis box geom ids
      wheel_geom (N, 2) wheel collision geom ids
      geom_robot (ngeom,) robot index of every geom, −1 for the world (arena, patches)
    """

    def __init__(self, model: mujoco.MjModel, names):
        self.names = tuple(names)
        self.n = len(self.names)
        idx = {name: i for i, name in enumerate(self.names)}
        self._robot = idx

        def ids(kind, fmt, cols):
            return np.array([[mujoco.mj_name2id(model, kind, fmt.format(n=n, s=s)) for s in cols]
                             for n in self.names], dtype=np.intp).reshape(self.n, len(cols))

        OBJ = mujoco.mjtObj
        root = ids(OBJ.mjOBJ_JOINT, "{n}/root", [""])[:, 0]
        wheels = ids(OBJ.mjOBJ_JOINT, "{n}/wheel_{s}", ["right", "left"])
        self.actuator = ids(OBJ.mjOBJ_ACTUATOR, "{n}/wheel_{s}", ["right", "left"])
        self.chassis = ids(OBJ.mjOBJ_BODY, "{n}/chassis", [""])[:, 0]
        self.chassis_geom = ids(OBJ.mjOBJ_GEOM, "{n}/chassis", [""])[:, 0]
        self.wheel_geom = ids(OBJ.mjOBJ_GEOM, "{n}/wheel_{s}", ["right", "left"])
        for label, arr in (("joint", root), ("joint", wheels), ("actuator", self.actuator),
                           ("body", self.chassis), ("geom", self.wheel_geom)):
            if (arr < 0).any():
                raise ValueError(f"world model lacks a robot {label}: is it built by build_world?")
        self.free_q = model.jnt_qposadr[root][:, None] + np.arange(7)
        self.free_v = model.jnt_dofadr[root][:, None] + np.arange(6)
        self.wheel_q = model.jnt_qposadr[wheels]
        self.wheel_v = model.jnt_dofadr[wheels]
        self.ctrl = model.actuator_ctrladr[self.actuator].astype(np.intp)
        self.act = model.actuator_actadr[self.actuator].astype(np.intp)
        body_robot = np.full(model.nbody, -1, dtype=np.intp)
        for i in range(self.n):  # bodies of robot i: the chassis subtree
            body_robot[model.body_rootid == model.body_rootid[self.chassis[i]]] = i
        self.body_robot = body_robot
        self.geom_robot = body_robot[model.geom_bodyid]
        self.wheel_radius = model.geom_size[self.wheel_geom, 0].copy()  # real radius (N, 2)
        # wheel centre offsets along y in the chassis frame (right −b/2, left +b/2)
        self.wheel_y = model.body_pos[model.jnt_bodyid[wheels], 1].copy()
        self.kv = -model.actuator_biasprm[self.actuator, 2]  # (N, 2)
        self.kp = model.actuator_gainprm[self.actuator, 0]
        self.torque = model.actuator_forcerange[self.actuator, 1].copy()
        # sensor histories of wheel torque and speed (models/robot.xml), one physics step a sample
        torque_sensor = ids(OBJ.mjOBJ_SENSOR, "{n}/wheel_{s}_torque", ["right", "left"])
        speed_sensor = ids(OBJ.mjOBJ_SENSOR, "{n}/wheel_{s}_speed", ["right", "left"])
        if (torque_sensor < 0).any() or (speed_sensor < 0).any():
            raise ValueError("world model lacks the wheel torque/speed sensors of models/robot.xml")
        self.torque_history = model.sensor_historyadr[torque_sensor].astype(np.intp)
        self.speed_history = model.sensor_historyadr[speed_sensor].astype(np.intp)
        self.history_samples = int(model.sensor_history[torque_sensor[0, 0], 0]) if self.n else 0

    # --- named accessors (allocate; for tests, tools and one-off reads) ---------------------
    def robot(self, name: str) -> int:
        """Row index of a robot by name."""
        return self._robot[name]

    def position(self, data: mujoco.MjData) -> np.ndarray:
        """Axle-midpoint positions (N, 3) in the world frame."""
        return data.qpos[self.free_q[:, :3]]

    def heading(self, data: mujoco.MjData) -> np.ndarray:
        """Chassis yaw θ (N,), wrapped to (−π, π]: atan2(2(qw qz + qx qy), 1 − 2(qy² + qz²))."""
        qw, qx, qy, qz = data.qpos[self.free_q[:, 3:]].T
        return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """(x, y, θ) per robot (N, 3), θ wrapped."""
        return np.column_stack([self.position(data)[:, :2], self.heading(data)])

    def up_z(self, data: mujoco.MjData) -> np.ndarray:
        """z component of each chassis's up axis: 1 − 2(qx² + qy²) (1 upright, < 0 upside down)."""
        q = data.qpos[self.free_q[:, 4:6]]
        return 1.0 - 2.0 * (q * q).sum(axis=1)

    def wheel_speed(self, data: mujoco.MjData) -> np.ndarray:
        """Wheel joint speeds (ω_R, ω_L) per robot (N, 2), relative to the chassis."""
        return data.qvel[self.wheel_v]

    def wheel_torque(self, data: mujoco.MjData) -> np.ndarray:
        """Motor torques (N, 2) after the force limit."""
        return data.actuator_force[self.actuator]

    def robot_contacts(self, data: mujoco.MjData) -> np.ndarray:
        """Robot index pairs (i < j) in contact, unique, shape (P, 2)."""
        if data.ncon == 0:
            return np.zeros((0, 2), dtype=np.intp)
        rob = self.geom_robot[data.contact.geom]
        keep = (rob[:, 0] >= 0) & (rob[:, 1] >= 0) & (rob[:, 0] != rob[:, 1])
        return np.unique(np.sort(rob[keep], axis=1), axis=0)
