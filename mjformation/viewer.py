"""Replay a run in MuJoCo's interactive viewer (`mjformation view RUN_DIR`; needs a display)."""

from __future__ import annotations

import time

import numpy as np

from . import results
from .render import place_robots


def replay(run: results.Run, speed: float = 1.0) -> None:
    """Play the logged ticks at `speed` × real time until the viewer window is closed."""
    import mujoco
    import mujoco.viewer

    from .world import WorldIndex, build_world

    scenario = run.scenario
    model = build_world(scenario).compile()
    data = mujoco.MjData(model)
    index = WorldIndex(model, scenario.names)
    z0 = model.qpos0[index.free_q[:, 2]].copy()
    t, pose = run.arrays["t"], run.arrays["pose"]
    qpos = run.arrays.get("qpos")
    use_qpos = qpos is not None and qpos.ndim == 2 and qpos.shape[1] == model.nq
    with mujoco.viewer.launch_passive(model, data) as viewer:
        while viewer.is_running():
            start = time.perf_counter()
            for k in range(len(t)):
                if not viewer.is_running():
                    return
                if use_qpos:
                    data.qpos[:] = qpos[k]
                elif np.isfinite(pose[k]).all():
                    place_robots(model, data, index, pose[k], z0)
                mujoco.mj_forward(model, data)
                viewer.sync()
                wait = t[k] / speed - (time.perf_counter() - start)
                if wait > 0:
                    time.sleep(wait)
