"""A dm_env / dm_control reinforcement-learning environment over a scenario's MuJoCo world.

    from mjformation.env import make_env
    env = make_env("scenarios/paper_example2_lphi_apart.yaml", seed=1, time_limit=10.0)
    ts = env.reset()                      # dm_env.TimeStep, FIRST, reward None
    while not ts.last():
        ts = env.step(policy(ts))         # action: (F, 2) array of follower (v, w)

`make_env` takes the scenario's compiled world (`mjformation.worldcache.compiled_world`: composed
by `mjformation.world`, compiled once and kept on disk), wraps it in a `dm_control.mujoco.Physics`
(`Physics.from_model`, no XML round trip) with `physics.threads` MuJoCo threads, and returns a
`dm_control.rl.control.Environment` running a `FormationTask`. The task keeps the specs,
observations, reward and termination; everything that touches MuJoCo for the robots (their reset,
the wheel motors' targets, the state read, the health rule) is `mjformation.backends.fleet.Fleet`,
the same object the physics backend steps. `python -m mjformation.env SCENARIO` opens it in
`dm_control.viewer` (needs a display). Importing this module changes no environment variable:
for off-screen `physics.render()` without a display, set `MUJOCO_GL=egl` before importing it, as
dm_control reads it on its first import.

Agent and fleet
  The agent commands the F followers (every robot but the fleet leader, in scenario order:
  `task.follower_names`). The fleet leader moves by its scenario reference or schedule
  (`mjformation.controllers.leader.Leader`, SPEC §5.0), on the measured state at each tick.

Action: BoundedArray (F, 2), float64, row f = raw (v, w) of follower f; bounds ±max_speed of the
  robot's preset (m/s) and ±w_max = ±ω_max·r·2/b = ±2·max_speed/b (rad/s), the yaw rate of the
  wheels at ±ω_max in opposite directions. An action outside the bounds is CLIPPED, not rejected:
  a row (v, w) outside the box is scaled back onto it along its ray, s = min(v_max/|v|, w_max/|w|),
  keeping w/v as the robot's own wheel speed limit does, so the applied command is the one the run
  loop applies to the same raw command (to rounding) (componentwise clipping would change the direction of
  travel). A flat (2F,) array is accepted and reshaped; a wrong size or a non-finite value raises
  ValueError. The leader's and followers' raw commands then go, as one fleet, through the same
  limits as every backend (`mjformation.robot.Limiter`, SPEC §2: wheel mapping, wheel speed limit
  keeping w/v, per-wheel acceleration limit), and the applied wheel speeds become the wheel
  motors' targets exactly as in the physics backend (ctrl = ω*, feed-forward biasprm[0] = kv·ω*,
  anti-windup of the integrated target angle). One agent step is one control tick,
  control_dt / timestep MuJoCo steps (`mj_step(m, d, nstep)`).

Observation: OrderedDict of float64 arrays, one row per follower; the "reference robot" of a
  follower and its formation error are what the controller type's `tracking` gives: its pair
  leader (lphi) or the fleet leader (consensus, and the default for other controllers):
    relative_pose   (F, 3)  (dx, dy, dθ): the follower's pose in its reference robot's frame,
                            (dx, dy) = R(−θ_l)(p_f − p_l), dθ = wrap(θ_f − θ_l)
    formation_error (F, 2)  lphi: (e_D, e_α) = (D_d − D, wrap(α_d − α)) of SPEC §5.2 (true distance,
                            no d_min guard);  default: (e_θ, e_v) = (wrap(θ_L − θ_f), v_L − v_f),
                            the signed heading and speed disagreement with the fleet leader (the
                            quantities of the consensus metrics, SPEC §7)
    velocity        (F, 2)  the follower's own measured (v, w) (chassis velocity, SPEC §6 "truth")
    leader_velocity (F, 2)  its reference robot's measured (v, w) (what the l–φ law feeds forward)
  The l–φ law is a function of these observations alone (`controllers.lphi.lphi_policy`, what
  `expert_policy` gives for an lphi scenario; others get `agreement_policy`): the law depends only on
  relative geometry, so the follower's pose in the leader's frame is enough.

Reward (per step, after the tick, float64):
    r = − mean_f [ w_1 e_1,f² + w_2 e_2,f² ]  − λ · mean_f ( v_f² + w_f² )
  with (e_1, e_2) the formation error above at t_{k+1}, (v_f, w_f) the follower's APPLIED command
  over the tick (after the limits, as the `control_effort` metric), `error_weights` (w_1, w_2)
  default (1 /m², 1 /rad²) for lphi and (1 /rad², 1 s²/m²) for consensus, `effort_weight` λ default
  0.01. A negative quadratic cost is kept on purpose (dm_control.utils.rewards.tolerance would
  bound it to [0, 1] and flatten it far from the formation).

Episodes: `initialize_episode` places every follower at its scenario pose plus a perturbation
  drawn from the Task's `random` (np.random.RandomState, seeded): uniform ±position_noise (m) in x
  and y and ±heading_noise (rad) in θ (redrawn while two footprints' circumscribed circles would
  overlap, if they do not at the nominal poses); the leader starts at its scenario pose; every
  robot at its scenario `speed`. Deterministic under a seed: the same seed and actions give the
  same observations. `seed=None` uses the scenario's `seed`. `randomize=False`: the scenario's
  poses exactly. An episode lasts `time_limit` (default: the scenario's duration, a whole number of
  ticks) and ends with LAST and discount 1.0 (truncation, as dm_control's own time limit), or
  earlier with discount 0.0 where the physics backend would stop as diverged (`Fleet`'s health
  rule: a robot tipped over or off the floor, a non-finite state, a MuJoCo warning). A MuJoCo
  breakdown (bad qacc) raises dm_control's PhysicsError first.

Not modelled here (the run loop's features): the scenario's `communication` (the observation is
  the true state), `physics.sensing: odometry`, pose/encoder noise and actuation latency.
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict

import numpy as np


# dm_control picks its GL backend from MUJOCO_GL when it is first imported; unset, it tries GLFW,
# then EGL and OSMesa. `python -m mjformation.env` (a program that renders) sets it first, by the
# package's one rule; an importer of this module chooses for itself.
if __name__ == "__main__":
    from mjformation.render.gl import configure

    configure(window=True)

with warnings.catch_warnings():  # headless: dm_control probes GLFW first and warns; EGL/OSMesa follow
    warnings.filterwarnings("ignore", message=r".*DISPLAY environment variable is missing")
    from dm_control import mujoco as dm_mujoco
    from dm_control.mujoco import wrapper as dm_wrapper
    from dm_control.rl import control
from dm_env import specs

from . import scenario as _scenario
from .backends.base import FleetState
from .backends.fleet import HEALTHY, Fleet
from .backends.physics import steps_per_tick, use_threads
from .controllers.leader import Leader
from .geometry import circumscribed_radius, wrap
from .robot import Limiter
from .render.gl import has_display
from .schema import ScenarioError
from .world import WorldIndex
from .worldcache import compiled_world

__all__ = ["FormationTask", "make_env", "agreement_policy", "expert_policy", "main"]

MAX_PLACEMENT_TRIES = 100


def _resolve(scenario_or_path, time_limit=None, control_dt=None):
    """A Scenario from a Scenario, a YAML path or a dict, with duration/control_dt overridden."""
    if isinstance(scenario_or_path, _scenario.Scenario):
        sc = scenario_or_path
    elif isinstance(scenario_or_path, dict):
        sc = _scenario.from_dict(scenario_or_path)
    else:
        sc = _scenario.load(scenario_or_path)
    if time_limit is None and control_dt is None:
        return sc
    data = sc.to_dict()
    if control_dt is not None:
        data["control_dt"] = float(control_dt)
    if time_limit is not None:
        if not (math.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"time_limit must be a finite positive time (s), got {time_limit!r}")
        data["duration"] = float(time_limit)
    return _scenario.from_dict(data)  # re-validated: whole number of ticks, schedule on ticks


class FormationTask(control.Task):
    """The formation task of one scenario: the agent drives the followers, the leader its reference.

    Args:
      scenario: a validated `mjformation.scenario.Scenario` (its duration is the episode length).
      random: seed (int), np.random.RandomState or None (dm_control convention).
      randomize: perturb the followers' initial poses each episode.
      position_noise, heading_noise: half widths of the uniform perturbation (m, rad).
      error_weights: (w_1, w_2) of the squared formation errors; effort_weight: λ.
    """

    def __init__(self, scenario, random=None, *, randomize: bool = True, position_noise: float = 0.2,
                 heading_noise: float = 0.2, error_weights=(1.0, 1.0), effort_weight: float = 0.01):
        if not isinstance(random, np.random.RandomState):
            random = np.random.RandomState(random)
        self._random = random
        self.scenario = sc = scenario
        self.randomize = bool(randomize)
        self.position_noise = float(position_noise)
        self.heading_noise = float(heading_noise)
        self.error_weights = np.asarray(error_weights, dtype=float).reshape(2)
        self.effort_weight = float(effort_weight)
        self.dt = float(sc.control_dt)
        self.ticks = int(sc.ticks)
        self.names = list(sc.names)
        self.n = n = len(self.names)
        self.leader_index = sc.index(sc.leader.robot)
        self.followers = np.array([i for i in range(n) if i != self.leader_index], dtype=np.intp)
        self.follower_names = [self.names[i] for i in self.followers]
        self.nf = nf = len(self.followers)
        if nf == 0:
            raise ValueError("the scenario has no follower: the agent would command nothing")
        # what each follower tracks, as the controller type says (l–φ: its pair leader, else the leader)
        self.tracking = sc.controller_type.tracking(sc, self.followers)
        self.ref = self.tracking.reference
        self.leader_gains = tuple(float(g) for g in self.tracking.gains)
        self.limits = lim = sc.fleet_limits
        presets = [r.preset for r in sc.robots]
        v_max = np.array([presets[i].max_speed for i in self.followers])
        w_max = np.array([2.0 * presets[i].max_speed / presets[i].track for i in self.followers])
        self.action_max = np.stack([v_max, w_max], axis=1)
        self._action_spec = specs.BoundedArray((nf, 2), np.float64, -self.action_max, self.action_max,
                                               name="follower_v_w")
        self._obs_spec = OrderedDict(
            relative_pose=specs.Array((nf, 3), np.float64, "relative_pose"),
            formation_error=specs.Array((nf, 2), np.float64, "formation_error"),
            velocity=specs.Array((nf, 2), np.float64, "velocity"),
            leader_velocity=specs.Array((nf, 2), np.float64, "leader_velocity"),
        )
        self.pose0 = np.array([r.pose for r in sc.robots], dtype=float).reshape(n, 3)
        self.speed0 = np.array([r.speed for r in sc.robots], dtype=float)
        self.radius = circumscribed_radius([p.length for p in presets], [p.width for p in presets])
        self._limiter = Limiter(lim, self.dt)
        self._cmd = np.zeros((n, 2))
        self._omega_prev = np.zeros((n, 2))
        self.applied = np.zeros((n, 2))  # applied (v, w) of every robot over the last tick
        self.saturated = np.zeros(n, dtype=bool)
        self.tick = 0
        self.leader = None
        self._fleet = None
        self._episode = 0
        self._state_key = None
        self._state_cache = None
        self.initial_pose = self.pose0.copy()

    @property
    def random(self) -> np.random.RandomState:
        """The Task's RandomState: every random start is drawn from it (dm_control convention)."""
        return self._random

    # --- physics helpers --------------------------------------------------------------------
    def fleet(self, physics) -> Fleet:
        """The MuJoCo-facing half of the fleet in this physics (built once per model)."""
        if self._fleet is None or self._fleet.model is not physics.model.ptr:
            self._fleet = Fleet(physics.model.ptr, physics.data.ptr, self.scenario)
        return self._fleet

    def index(self, physics) -> WorldIndex:
        """The WorldIndex of this physics' model."""
        return self.fleet(physics).index

    def fleet_state(self, physics) -> FleetState:
        """Measured state of every robot (the physics backend's "truth"), θ wrapped; a fresh copy.

        v = ẋ cos θ + ẏ sin θ; w = ẑ_world · ω (the freejoint's angular velocity is in the body frame).
        """
        s = self._state(physics)
        return FleetState(s.pose.copy(), s.vel.copy())

    def _state(self, physics) -> FleetState:
        """`fleet_state`, read once per physics state (keyed by simulation time and tick)."""
        fleet, d = self.fleet(physics), physics.data.ptr
        key = (d.time, self.tick, self._episode)
        if key == self._state_key:
            return self._state_cache
        fleet.read_truth()  # the verdict is get_termination's
        pose = fleet.true_pose.copy()
        pose[:, 2] = wrap(pose[:, 2])
        state = FleetState(pose, fleet.true_vel.copy())
        self._state_cache = state
        self._err_cache = self._errors(state)
        self._state_key = key
        return state

    # --- dm_control Task interface ----------------------------------------------------------
    def action_spec(self, physics):
        return self._action_spec

    def observation_spec(self, physics):
        return self._obs_spec

    def initialize_episode(self, physics):
        """Place the fleet (followers perturbed), set initial speeds, reset leader and limiter."""
        pose = self.pose0.copy()
        if self.randomize and (self.position_noise > 0 or self.heading_noise > 0):
            pose = self._perturbed_poses()
        self.initial_pose = pose
        fleet = self.fleet(physics)
        fleet.reset(pose)
        self.leader = Leader(self.scenario, default_gains=self.leader_gains)
        self._omega_prev[:] = fleet.omega0
        self.applied[:] = 0.0
        self.applied[:, 0] = self.speed0
        self.saturated[:] = False
        self.tick = 0
        self._episode += 1
        self._state_key = None

    def _perturbed_poses(self) -> np.ndarray:
        f, nominal = self.followers, self.pose0
        lo = np.array([self.position_noise, self.position_noise, self.heading_noise])
        need_clear = self._clear(nominal)
        for _ in range(MAX_PLACEMENT_TRIES):
            pose = nominal.copy()
            pose[f] += self.random.uniform(-1.0, 1.0, size=(self.nf, 3)) * lo
            if not need_clear or self._clear(pose):
                return pose
        return nominal.copy()

    def _clear(self, pose) -> bool:
        """No two robots' circumscribed footprint circles overlap."""
        d = np.hypot(*(pose[:, None, :2] - pose[None, :, :2]).transpose(2, 0, 1))
        gap = d - (self.radius[:, None] + self.radius[None, :])
        np.fill_diagonal(gap, np.inf)
        return bool((gap > 0).all())

    def before_step(self, action, physics):
        """Leader command, clipped follower actions, fleet limits, wheel targets for the tick."""
        a = np.asarray(getattr(action, "continuous_actions", action), dtype=float)
        if a.size != 2 * self.nf:
            raise ValueError(f"action must have shape ({self.nf}, 2) (or ({2 * self.nf},)), got {a.shape}")
        a = a.reshape(self.nf, 2)
        if not np.isfinite(a).all():
            raise ValueError("action must be finite")
        k = min(self.tick, self.ticks)
        cmd, lead = self._cmd, self.leader
        state = self._state(physics)
        lead.begin(k)
        cmd[lead.index] = lead.command(state.pose[lead.index, 2], k)
        lead.end()
        over = np.abs(a) > self.action_max
        if over.any():  # back onto the bounds along the ray: w/v kept, as the robot's speed limit does
            rows = over.any(axis=1)
            scale = np.min(self.action_max[rows] / np.maximum(np.abs(a[rows]), self.action_max[rows]), axis=1)
            a = a.copy()
            a[rows] *= scale[:, None]
        cmd[self.followers] = a
        applied, omega, sat = self._limiter(cmd, self._omega_prev)
        self.applied[:] = applied
        self.saturated[:] = sat
        self._omega_prev[:] = omega
        self.fleet(physics).write_targets(omega)  # anti-windup around the wheel angles just read

    def after_step(self, physics):
        self.tick += 1

    def _errors(self, state: FleetState):
        return self.tracking.error(state)

    def get_observation(self, physics):
        state = self._state(physics)
        f, ref = self.followers, self.ref
        dp = state.pose[f, :2] - state.pose[ref, :2]
        th = state.pose[ref, 2]
        c, s = np.cos(th), np.sin(th)
        rel = np.column_stack([c * dp[:, 0] + s * dp[:, 1], -s * dp[:, 0] + c * dp[:, 1],
                               wrap(state.pose[f, 2] - th)])
        return OrderedDict(
            relative_pose=rel,
            formation_error=self._err_cache.copy(),
            velocity=state.vel[f].copy(),
            leader_velocity=state.vel[ref].copy(),
        )

    def get_reward(self, physics):
        self._state(physics)
        err = self._err_cache
        cost = (err * err) @ self.error_weights
        u = self.applied[self.followers]
        effort = (u * u).sum(axis=1)
        return float(-cost.mean() - self.effort_weight * effort.mean())

    def get_termination(self, physics):
        if self.fleet(physics).read_truth() != HEALTHY:  # the state as it is now, read again (cheap)
            return 0.0
        if self.tick >= self.ticks:
            return 1.0  # time limit: truncation, as dm_control's own time limit
        return None


def make_env(scenario_or_path, *, seed=None, randomize: bool = True, time_limit=None, control_dt=None,
             legacy_step: bool = False, **task_options) -> control.Environment:
    """The dm_control Environment of a scenario (Scenario, YAML path or dict).

    seed: the Task's RandomState seed (None: the scenario's `seed`); randomize: perturb the
    followers' starting poses; time_limit: episode length in s (default the scenario's duration;
    a whole number of control ticks); control_dt: agent interval (default the scenario's; a whole
    number of physics timesteps). `legacy_step=False` steps with `mj_step(m, d, nstep)` exactly as
    the physics backend. Other keywords go to FormationTask (position_noise, heading_noise,
    error_weights, effort_weight).
    """
    sc = _resolve(scenario_or_path, time_limit, control_dt)
    nstep = steps_per_tick(float(sc.control_dt), float(sc.physics.timestep))
    task = FormationTask(sc, random=sc.seed if seed is None else seed, randomize=randomize, **task_options)
    model, _ = compiled_world(sc)
    physics = dm_mujoco.Physics.from_model(dm_wrapper.MjModel(model))
    use_threads(physics.data.ptr, sc.physics.threads)
    # The task ends the episode at tick T itself (integer ticks: dm_control's float step limit
    # time_limit / (timestep · n_sub_steps) can land one step late); no time limit here.
    return control.Environment(physics, task, n_sub_steps=nstep, legacy_step=legacy_step)


# --- reference policies (from observations only) -----------------------------------------------
def agreement_policy(task: FormationTask):
    """Heading and speed agreement with the fleet leader, from the default `(e_θ, e_v)`
    observations: w = k_heading e_θ, v = v_f + control_dt · k_speed e_v (a first-order speed
    update), with the gains of `task.tracking`. Not the consensus law, which averages over each
    follower's neighbours in the graph: here every follower listens to the fleet leader alone."""
    k_h, k_s = task.leader_gains

    def policy(time_step):
        obs = time_step.observation
        e = obs["formation_error"]
        return np.column_stack([obs["velocity"][:, 0] + task.dt * k_s * e[:, 1], k_h * e[:, 0]])

    return policy


def expert_policy(env):
    """The scenario's own law as a policy on observations, as its controller type gives it (l–φ:
    `controllers.lphi.lphi_policy`); `agreement_policy` for a type that gives none."""
    task = env.task
    return (task.tracking.policy or agreement_policy)(task)


# --- viewer ----------------------------------------------------------------------------------

def main(argv=None) -> int:
    """`python -m mjformation.env SCENARIO`: the environment in dm_control's interactive viewer.
    Parsing, messages and exit codes are the command line's (`command.execute`)."""
    from .command import execute, make_parser, parse

    def work() -> tuple[int, list[str]]:
        ap = make_parser(prog="python -m mjformation.env", description=main.__doc__.splitlines()[0])
        ap.add_argument("scenario", help="scenario YAML file")
        ap.add_argument("--policy", choices=("expert", "zero", "random"), default="expert",
                        help="who drives the followers: the scenario's law from observations (default), "
                             "zero commands, or uniform random actions")
        ap.add_argument("--seed", type=int, default=None)
        ap.add_argument("--no-randomize", action="store_true", help="start at the scenario's poses exactly")
        args = parse(ap, argv)
        try:
            env = make_env(args.scenario, seed=args.seed, randomize=not args.no_randomize)
        except ScenarioError as exc:  # names the file and key itself
            return 2, [f"error: {exc}"]
        except (OSError, ValueError) as exc:
            return 2, [f"error: {args.scenario}: {exc}"]
        if not has_display():
            return 2, ["error: no display (DISPLAY/WAYLAND_DISPLAY unset): dm_control.viewer needs a window; "
                       "run on a machine with a display, or drive make_env(...) headless"]
        spec = env.action_spec()
        if args.policy == "expert":
            policy = expert_policy(env)
        elif args.policy == "zero":
            def policy(time_step):
                return np.zeros(spec.shape)
        else:
            rng = np.random.RandomState(args.seed)

            def policy(time_step):
                return rng.uniform(spec.minimum, spec.maximum)
        from dm_control import viewer

        viewer.launch(env, policy=policy, title=f"mjformation: {env.task.scenario.name}")
        return 0, []

    return execute(work, program=argv is None)


if __name__ == "__main__":
    raise SystemExit(main())
