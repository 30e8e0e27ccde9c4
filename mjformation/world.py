"""The MuJoCo world of a scenario (SPEC §6): compose it, export it, index it.

`build_world(scenario)` writes the world as one MJCF text — models/arena.xml with, in its
worldbody, one copy of models/robot.xml's chassis body per scenario robot, named "<robot
name>/..." and rescaled to the robot's preset and per-robot overrides — parses it once into an
MjSpec, and adds the floor friction, friction patches, obstacles and camera placement. Composing
is linear in the robots: robots of equal parameters share one rescaled copy of the template, so
each robot costs one string substitution (MjSpec.attach, by contrast, costs time in the size of
the world it attaches to, so attaching robots one by one is quadratic). Numbers are written in
their shortest round-trip form, so the compiled model is the one the MjSpec API would build.
`export_mjcf` writes the composed world as one MJCF file that `mujoco.MjModel.from_xml_path` and
MuJoCo's viewer open. `structure_of`, `fits` and `write_parameters` split a world into what its
compiled structure depends on and what can be written into a compiled model as the compiler would
store it (friction, motor gains, start poses, payloads; `mjformation.setconst` derives what the
compiler derives from them), for `mjformation.worldcache`. `mjdata_memory` estimates the memory
an MjData of the world touches and reserves, for the check before a run.
`WorldIndex` is built once from the compiled model: it holds, as numpy index arrays with one row
per robot, every address the physics backend reads or writes, so that the state of all N robots
is a handful of fancy-index operations (dm_control style named accessors are on top).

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

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from xml.sax.saxutils import escape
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

# --- MjData memory: its buffer and its arena (contacts, constraints and scratch) ---------------
# MuJoCo sizes the arena by a heuristic quadratic in the degrees of freedom: 78 MB for 100 robots,
# 2.9 GB for 1,000, 10.6 GB for 2,000 (address space, mostly never touched), and allocating the
# 264 GB it asks for 10,000 robots fails ("Could not allocate memory", already in the compiler).
# What a step uses grows with the bodies too — the broadphase takes scratch of about 4 bytes per
# pair of bodies (ARENA_USE_PER_BODY_PAIR; 35 MB at 1,000 robots, 138 MB at 2,000, measured by
# maxuse_arena), contacts and constraint rows about 4 kB per robot — so fleets above ARENA_FLEET
# get an explicit arena of ARENA_PER_BODY_PAIR bytes per pair of bodies plus ARENA_PER_ROBOT per
# robot, a 3× margin over the measured use. Fleets up to ARENA_FLEET keep MuJoCo's default, so
# their compiled models are unchanged. The MjData buffer (state, Jacobians' rows, ...) is at most
# DATA_FIXED + DATA_PER_ROBOT bytes a robot (MjData.nbuffer: 2.1 kB + 8,961 B a robot, fitted at
# 100 and 300 robots).
ARENA_FLEET = 1_000
ARENA_USE_PER_BODY_PAIR = 4
ARENA_USE_PER_ROBOT = 4_000
ARENA_PER_BODY_PAIR = 3 * ARENA_USE_PER_BODY_PAIR
ARENA_PER_ROBOT = 200_000
DATA_PER_ROBOT = 9_000
DATA_FIXED = 8_192
BODIES_PER_ROBOT = 3  # chassis and two wheels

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


def _normalized(q: np.ndarray) -> np.ndarray:
    """Rows of `q` (M, 4) normalized as MuJoCo's compiler does (mjuu_normvec): the squares summed
    in order, and rows within 1e-14 of unit norm left as they are."""
    norm = np.sqrt(((q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) + q[:, 2] * q[:, 2]) + q[:, 3] * q[:, 3])
    scale = np.abs(norm - 1.0) > 1e-14
    q = q.copy()
    q[scale] /= norm[scale, None]
    return q


def chassis_frames(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Position (N, 3) and orientation (N, 4) of every chassis body in the compiled world, computed
    as MuJoCo's compiler composes a body (0, 0, r_real) in its <frame> at the start pose (x, y, θ)
    (mjuu_frameaccum: the frame's quaternion normalized, the body position rotated by it and
    added, the quaternions multiplied and normalized), so that they are the compiled numbers."""
    poses = _start_poses(scenario)
    rr = np.array([p.r_real for p in robot_physics_of(scenario)])
    q = _normalized(np.array([_yaw_quat(float(theta)) for theta in poses[:, 2]]).reshape(-1, 4))
    w, x, y, z = q.T
    # the rotation matrix (mjuu_quat2mat) times (0, 0, r_real) (mjuu_mulvecmat), row by row
    mat = [[w * w + x * x - y * y - z * z, 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
           [2.0 * (x * y + w * z), w * w - x * x + y * y - z * z, 2.0 * (y * z - w * x)],
           [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z]]
    identity = (w == 1.0) & (x == 0.0) & (y == 0.0) & (z == 0.0)
    mat = [[np.where(identity, float(i == j), mat[i][j]) for j in range(3)] for i in range(3)]
    origin = (poses[:, 0], poses[:, 1], np.zeros(len(rr)))
    pos = np.column_stack([o + ((row[0] * 0.0 + row[1] * 0.0) + row[2] * rr) for o, row in zip(origin, mat)])
    # q ⊗ (1, 0, 0, 0) as mjuu_mulquat writes it, then normalized again
    prod = np.column_stack([w * 1.0 - x * 0.0 - y * 0.0 - z * 0.0, w * 0.0 + x * 1.0 + y * 0.0 - z * 0.0,
                            w * 0.0 - x * 0.0 + y * 1.0 + z * 0.0, w * 0.0 + x * 0.0 - y * 0.0 + z * 1.0])
    return pos, _normalized(prod)


def _num(values) -> str:
    """Numbers as MJCF text that MuJoCo's parser reads back to the same doubles (shortest repr)."""
    return " ".join(repr(float(v)) for v in values)


class _RobotTemplate:
    """models/robot.xml as MJCF elements: the chassis body subtree, the actuators and the sensors,
    with every name (and every reference to one) marked by NAME_MARK, where a robot's prefix goes."""

    NAME_MARK = "\x00/"  # cannot occur in MJCF text, so replacing it touches nothing else
    REFERENCES = ("name", "joint", "actuator")

    def __init__(self, path: Path = ROBOT_XML):
        root = ET.parse(path).getroot()
        self.body = root.find("worldbody/body[@name='chassis']")
        self.actuators = list(root.find("actuator"))
        self.sensors = list(root.find("sensor"))
        for el in (self.body, *self.actuators, *self.sensors):
            for sub in el.iter():
                for key in self.REFERENCES:
                    if key in sub.attrib:
                        sub.set(key, self.NAME_MARK + sub.get(key))

    def shaped(self, p: RobotPhysics, mu: float, nstep: int) -> tuple[str, str, str]:
        """MJCF text (body, actuators, sensors) of robot `p` with wheel friction `mu` and `nstep`
        samples of sensor history, names still marked."""
        body = copy.deepcopy(self.body)
        acts = [copy.deepcopy(a) for a in self.actuators]
        sensors = [copy.deepcopy(s) for s in self.sensors]
        named = {(el.tag, el.get("name")[len(self.NAME_MARK):]): el
                 for top in (body, *acts, *sensors) for el in top.iter() if el.get("name")}
        _shape_robot(named, body, p, mu)
        for s in sensors:
            s.set("nsample", str(int(nstep)))
        text = lambda els: "".join(ET.tostring(e, encoding="unicode") for e in els)  # noqa: E731
        return text([body]), text(acts), text(sensors)


def _chassis_box(p: RobotPhysics) -> tuple[float, float]:
    """Half height of the chassis box (the footprint, from CLEARANCE·r above the floor to the body
    height) and its centre's height above the axle."""
    z_bottom = CLEARANCE * p.r
    z_top = max(BODY_HEIGHT.get(p.preset.name, DEFAULT_BODY_HEIGHT), z_bottom + 0.05)
    return 0.5 * (z_top - z_bottom), 0.5 * (z_top + z_bottom) - p.r_real


def _caster(p: RobotPhysics) -> tuple[float, float]:
    """Radius of the caster sphere and its x in the chassis frame (inside the footprint's rear edge)."""
    rc = CASTER_RADIUS * p.r_real
    return rc, -(p.preset.length / 2.0 - rc - CASTER_INSET)


def chassis_inertial(p: RobotPhysics) -> tuple[list[float], float, list[float]]:
    """The chassis body's inertial (position, mass, diagonal inertia), payload included: the CoM
    placed so that the whole robot's CoM is at CASTER_LOAD·x_caster, the inertia a solid box's."""
    m_wheel = WHEEL_MASS_FRACTION * p.preset.mass
    m_chassis = p.mass - 2.0 * m_wheel
    hz, box_z = _chassis_box(p)
    x_com = CASTER_LOAD * _caster(p)[1] * (m_chassis + 2.0 * m_wheel) / m_chassis
    hx, hy = p.preset.length / 2.0, p.preset.width / 2.0
    return ([x_com, 0.0, box_z], m_chassis,
            [m_chassis / 3.0 * (hy**2 + hz**2), m_chassis / 3.0 * (hx**2 + hz**2), m_chassis / 3.0 * (hx**2 + hy**2)])


def _shape_robot(named: dict, chassis_el, p: RobotPhysics, mu: float) -> None:
    """Rescale the robot template's elements in place to the robot `p` with wheel friction `mu`.

    `named` maps (tag, template name) to the element; inertials are the unnamed <inertial> child
    of their body."""
    pre = p.preset
    rr, b, L, W = p.r_real, p.b, pre.length, pre.width
    m_wheel = WHEEL_MASS_FRACTION * pre.mass
    geom = lambda name: named[("geom", name)]  # noqa: E731
    hz, box_z = _chassis_box(p)
    chassis_el.set("pos", _num([0.0, 0.0, rr]))
    geom("chassis").set("size", _num([L / 2.0, W / 2.0, hz]))
    geom("chassis").set("pos", _num([0.0, 0.0, box_z]))
    mark_size = [HEADING_MARK[0] * L / 0.455, HEADING_MARK[1] * W / 0.381, HEADING_MARK[2]]
    geom("heading").set("size", _num(mark_size))
    geom("heading").set("pos", _num([L / 2.0 - 1.2 * mark_size[0], 0.0, box_z + hz + mark_size[2]]))
    rc, x_caster = _caster(p)
    geom("caster").set("size", _num([rc]))
    geom("caster").set("pos", _num([x_caster, 0.0, rc - rr]))
    ipos, mass, inertia = chassis_inertial(p)
    inertial = chassis_el.find("inertial")
    inertial.set("pos", _num(ipos))
    inertial.set("mass", _num([mass]))
    inertial.set("diaginertia", _num(inertia))
    i_axle = 0.5 * m_wheel * rr**2
    for side, y in (("right", -b / 2.0), ("left", b / 2.0)):
        body = named[("body", f"wheel_{side}")]
        body.set("pos", _num([0.0, y, 0.0]))
        i_diam = m_wheel * rr**2 * (0.25 + WHEEL_HALF_WIDTH**2 / 3.0)  # disc of width 2·0.25 r
        wheel_inertial = body.find("inertial")
        wheel_inertial.set("mass", _num([m_wheel]))
        wheel_inertial.set("diaginertia", _num([i_diam, i_axle, i_diam]))
        wheel_inertial.set("pos", _num([0.0, 0.0, 0.0]))
        named[("joint", f"wheel_{side}")].set("armature", _num([p.armature]))
        g = geom(f"wheel_{side}")
        g.set("size", _num([rr]))
        g.set("friction", _num([mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]))
        g.set("priority", str(WHEEL_PRIORITY))
        g.set("solref", _num(WHEEL_SOLREF))
        g.set("solimp", _num(list(WHEEL_SOLIMP) + [0.5, 2.0]))
        geom(f"wheel_{side}_visual").set("size", _num([rr, WHEEL_HALF_WIDTH * rr]))
        act = named[("general", f"wheel_{side}")]
        act.set("gainprm", _num([p.kp]))
        act.set("biasprm", _num([0.0, -p.kp, -p.kv]))
        act.set("ctrlrange", _num([-pre.omega_max, pre.omega_max]))
        act.set("forcerange", _num([-p.torque, p.torque]))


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


def _start_poses(scenario) -> np.ndarray:
    return np.array([[float(c) for c in rb.pose] for rb in scenario.robots]).reshape(-1, 3)


def camera_positions(poses: np.ndarray) -> dict[str, list[float]]:
    """Positions of the arena's cameras ("top", "perspective") over the fleet's starting area."""
    lo, hi = poses[:, :2].min(axis=0) - 2.0, poses[:, :2].max(axis=0) + 2.0
    cx, cy = (float(c) for c in (lo + hi) / 2.0)
    extent = float(max(hi[0] - lo[0], (hi[1] - lo[1]) * 16.0 / 9.0, 4.0))
    height = extent / 2.0 / math.tan(math.radians(45.0) / 2.0) * 9.0 / 16.0 + 1.0
    return {"top": [cx, cy, height], "perspective": [cx, cy - 0.75 * height, 0.6 * height]}


def _place_cameras(spec: mujoco.MjSpec, poses: np.ndarray) -> None:
    """Point the arena's cameras at the fleet's starting area."""
    for name, pos in camera_positions(poses).items():
        camera = spec.camera(name)
        if camera is not None:
            camera.pos = pos


def fleet_mjcf(scenario) -> tuple[str, str, str]:
    """MJCF text of the scenario's robots: (worldbody frames, actuators, sensors).

    Robot i is a <frame> at its initial pose (x, y, θ) holding a copy of models/robot.xml's chassis
    body, rescaled to its preset and override, every name prefixed "<robot name>/". Robots with the
    same parameters share one shaped copy of the template, so the cost is one string substitution
    per robot."""
    phys = scenario.physics
    mu = float(phys.friction)
    nstep = steps_per_tick(float(scenario.control_dt), float(phys.timestep))
    template = _RobotTemplate()
    shaped: dict[RobotPhysics, tuple[str, str, str]] = {}
    bodies, acts, sensors = [], [], []
    for p, rb in zip(robot_physics_of(scenario), scenario.robots):
        key = replace(p, name="")
        if key not in shaped:
            shaped[key] = template.shaped(p, mu, nstep)
        body, act, sensor = shaped[key]
        prefix = escape(rb.name, {'"': "&quot;"}) + "/"
        x, y, theta = (float(c) for c in rb.pose)
        bodies.append(f'<frame pos="{_num([x, y, 0.0])}" quat="{_num(_yaw_quat(theta))}">'
                      + body.replace(_RobotTemplate.NAME_MARK, prefix) + "</frame>")
        acts.append(act.replace(_RobotTemplate.NAME_MARK, prefix))
        sensors.append(sensor.replace(_RobotTemplate.NAME_MARK, prefix))
    return "".join(bodies), "".join(acts), "".join(sensors)


def world_mjcf(scenario) -> str:
    """models/arena.xml with the scenario's robots (`fleet_mjcf`) in its worldbody, as MJCF text."""
    root = ET.parse(ARENA_XML).getroot()
    marks = {}
    for tag in ("worldbody", "actuator", "sensor"):
        el = root.find(tag)
        if el is None:
            el = ET.SubElement(root, tag)
        el.append(ET.Comment(tag))  # replaced by the fleet's text below
        marks[tag] = f"<!--{tag}-->"
    xml = ET.tostring(root, encoding="unicode")
    for tag, text in zip(("worldbody", "actuator", "sensor"), fleet_mjcf(scenario)):
        xml = xml.replace(marks[tag], text, 1)
    return xml


def build_world(scenario) -> mujoco.MjSpec:
    """Compose the MuJoCo world of a scenario: arena, patches, obstacles and one robot per scenario robot.

    Robot i is named with the prefix "<name>/" (so "F1/chassis", "F1/wheel_left", ...), in
    scenario order, at its initial pose (x, y, θ) with the chassis frame (axle midpoint) at the
    wheel-radius height. The robots are written as MJCF text and parsed once (`world_mjcf`): the
    time is linear in the robots (MjSpec.attach costs time in the size of the world it attaches
    to, which makes attaching robots one by one quadratic). The arena's own additions (floor
    friction, patches, obstacles, cameras) are small and go through the MjSpec API; they are world
    geoms, so their geom ids come before every robot's whatever the order they are added in.
    Returns the MjSpec (compile it with `spec.compile()`, or `compile_world` to use the cache).
    """
    phys = scenario.physics
    mu, timestep = float(phys.friction), float(phys.timestep)
    world = mujoco.MjSpec.from_string(world_mjcf(scenario))
    world.option.timestep = timestep
    n = len(scenario.robots)
    if n > ARENA_FLEET:
        world.memory = _explicit_arena(n)
    world.geom("floor").friction = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
    _add_patches(world, phys.patches)
    geoms.add_obstacles(world, scenario.obstacles or ())
    poses = _start_poses(scenario)
    if len(poses):
        _place_cameras(world, poses)
    return world


def _explicit_arena(n: int) -> int:
    nbody = 1 + BODIES_PER_ROBOT * n
    return ARENA_PER_BODY_PAIR * nbody * nbody + ARENA_PER_ROBOT * n


def mjdata_memory(scenario, model: mujoco.MjModel | None = None) -> tuple[int, int | None]:
    """Bytes an MjData of the scenario's world is expected to touch, and the address space it
    reserves (None when not known: MuJoCo's default arena of a world not yet compiled).

    Touched: its buffer (DATA_FIXED + DATA_PER_ROBOT a robot) and the part of its arena a step uses
    (ARENA_USE_PER_BODY_PAIR per pair of bodies, ARENA_USE_PER_ROBOT a robot; at most the arena).
    Reserved: the buffer and the whole arena, which MuJoCo allocates at once (`model.narena` of a
    compiled world; before compiling, the explicit arena of a fleet above ARENA_FLEET)."""
    n = len(scenario.robots)
    nbody = 1 + BODIES_PER_ROBOT * n
    buffer = DATA_FIXED + DATA_PER_ROBOT * n
    arena = int(model.narena) if model is not None else _explicit_arena(n) if n > ARENA_FLEET else None
    use = ARENA_USE_PER_BODY_PAIR * nbody * nbody + ARENA_USE_PER_ROBOT * n
    touched = buffer + (use if arena is None else min(use, arena))
    return touched, (None if arena is None else buffer + arena)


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
        root_robot = np.full(model.nbody, -1, dtype=np.intp)  # bodies of robot i: the chassis subtree
        root_robot[model.body_rootid[self.chassis]] = np.arange(self.n)
        body_robot = root_robot[model.body_rootid]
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


# --- the compiled world: what its structure is made of, and the parameters written into it ------


def structure_of(scenario) -> dict:
    """Everything the compiled structure of the scenario's world depends on, as plain data; what
    is left out (`write_parameters`) is written into a compiled model as the compiler stores it."""
    phys = scenario.physics
    robots = []
    for p, rb in zip(robot_physics_of(scenario), scenario.robots):
        pre = p.preset
        robots.append([rb.name, pre.name, pre.wheel_radius, pre.track, pre.mass, pre.length, pre.width, p.r_real,
                       p.armature])
    return {
        "robots": robots,
        "timestep": float(phys.timestep),
        "nstep": steps_per_tick(float(scenario.control_dt), float(phys.timestep)),
        "patches": [[[float(c) for c in pt.center], [float(c) for c in pt.size]] for pt in phys.patches],
        "obstacles": repr(tuple(scenario.obstacles or ())),
    }


def fits(model: mujoco.MjModel, scenario) -> bool:
    """Whether a (cached) model has the shape of the scenario's world: robots, actuators, timestep."""
    n = len(scenario.robots)
    if model.nu != 2 * n or model.opt.timestep != float(scenario.physics.timestep):
        return False
    return all(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{rb.name}/chassis") >= 0
               for rb in scenario.robots[:1] + scenario.robots[-1:])


def write_parameters(model: mujoco.MjModel, scenario) -> None:
    """Write into a compiled world the parameters that change no structure, exactly as the compiler
    stores them: the friction of the floor, the wheels and the patches; each wheel motor's gains
    (gainprm kp; biasprm 0, −kp, −kv), speed range ±ω_max and torque range ±τ_max; and, where they
    differ from the model's, the start poses (chassis body frames, qpos0 and qpos_spring of the
    freejoints, the cameras over the fleet) and the chassis inertials (payloads), after which the
    constants the compiler derives from them are computed again (`_derive_constants`)."""
    phys = scenario.physics
    mu = float(phys.friction)
    geom = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    model.geom_friction[geom("floor")] = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
    for i, patch in enumerate(phys.patches):
        model.geom_friction[geom(f"patch{i}")] = [float(patch.friction), WHEEL_FRICTION_TORSION,
                                                  WHEEL_FRICTION_ROLLING]
    ix = WorldIndex(model, [rb.name for rb in scenario.robots])
    params = robot_physics_of(scenario)
    model.geom_friction[ix.wheel_geom.ravel()] = [mu, WHEEL_FRICTION_TORSION, WHEEL_FRICTION_ROLLING]
    kp = np.repeat([p.kp for p in params], 2)
    kv = np.repeat([p.kv for p in params], 2)
    torque = np.repeat([p.torque for p in params], 2)
    omega_max = np.repeat([p.preset.omega_max for p in params], 2)
    act = ix.actuator.ravel()
    model.actuator_gainprm[act, 0] = kp
    model.actuator_biasprm[act, 0] = 0.0
    model.actuator_biasprm[act, 1] = -kp
    model.actuator_biasprm[act, 2] = -kv
    model.actuator_ctrlrange[act] = np.column_stack([-omega_max, omega_max])
    model.actuator_forcerange[act] = np.column_stack([-torque, torque])
    moved = _write_bodies(model, scenario, ix, params)
    if moved is not None:
        _derive_constants(model, scenario, ix, params, moved)


def _derive_constants(model: mujoco.MjModel, scenario, ix: WorldIndex, params, moved: np.ndarray) -> None:
    """The constants MuJoCo's compiler derives, computed again after `_write_bodies`: for each robot
    in `moved` from a probe world of that robot alone (`setconst.Probe`), then the world's own."""
    from types import SimpleNamespace

    from .setconst import Probe, world_constants

    probes: dict[RobotPhysics, Probe] = {}
    for i in moved:
        rb, p = scenario.robots[i], params[i]
        key = replace(p, name="", mass=0.0, payload=0.0)
        if key not in probes:  # one robot of this structure, alone in the arena
            alone = SimpleNamespace(physics=scenario.physics, control_dt=scenario.control_dt, robots=[rb],
                                    obstacles=None)
            probes[key] = Probe(build_world(alone).compile())
        probe = probes[key]
        pm, root = probe.model, ix.chassis[i]
        for name in ("body_pos", "body_quat", "body_ipos", "body_mass", "body_inertia"):
            getattr(pm, name)[1] = getattr(model, name)[root]
        pm.qpos0[:7] = model.qpos0[ix.free_q[i]]
        pm.qpos_spring[:7] = model.qpos_spring[ix.free_q[i]]
        probe.derive(model, root, ix.free_v[i, 0], ix.actuator[i, 0])
    world_constants(model)


def _write_bodies(model: mujoco.MjModel, scenario, ix: WorldIndex, params) -> np.ndarray | None:
    """Write the start poses and the chassis inertials into `model`: the robots whose numbers
    changed (an index array), or None when no number changed."""
    pos, quat = chassis_frames(scenario)
    inertials = [chassis_inertial(p) for p in params]
    body = ix.chassis
    qpos = np.column_stack([pos, quat])
    new = {
        "body_pos": (body, pos), "body_quat": (body, quat),
        "qpos0": (ix.free_q, qpos), "qpos_spring": (ix.free_q, qpos),
        "body_ipos": (body, np.array([i[0] for i in inertials]).reshape(-1, 3)),
        "body_mass": (body, np.array([i[1] for i in inertials])),
        "body_inertia": (body, np.array([i[2] for i in inertials]).reshape(-1, 3)),
    }
    moved = np.zeros(len(params), dtype=bool)
    for field, (rows, values) in new.items():
        array = getattr(model, field)
        differs = (array[rows] != values).reshape(len(params), -1).any(axis=1)
        array[rows[differs]] = values[differs]
        moved |= differs
    cameras = camera_positions(_start_poses(scenario)) if len(params) else {}
    camera_moved = False
    for name, place in cameras.items():
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if i >= 0 and not np.array_equal(model.cam_pos[i], place):
            model.cam_pos[i] = place
            camera_moved = True
    return np.flatnonzero(moved) if moved.any() or camera_moved else None
