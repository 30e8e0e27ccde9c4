"""Eight robots on a circle swap to the opposite side through the centre; rps's unicycle barrier
certificates keep them apart. A Robotarium (rps) script, runs with rps 2.1 or the PyPI release installed:

    mjformation robotarium examples/robotarium/swap.py --backend both --out reports/swap
"""
import numpy as np

import rps.robotarium as robotarium
try:  # rps 2.1
    from rps.utilities.barrier_certificates import create_uni_barrier_certificate as create_unicycle_barrier_certificate
except ImportError:  # the PyPI release
    from rps.utilities.barrier_certificates import create_unicycle_barrier_certificate
from rps.utilities.controllers import create_si_position_controller
from rps.utilities.transformations import create_si_to_uni_dynamics

N = 8
iterations = 900
angles = np.arange(N) * 2 * np.pi / N
start = np.stack([0.8 * np.cos(angles), 0.8 * np.sin(angles), angles + np.pi])
goals = -start[:2]

r = robotarium.Robotarium(number_of_robots=N, show_figure=False, sim_in_real_time=False, initial_conditions=start)
controller = create_si_position_controller(velocity_magnitude_limit=0.15)
si_to_uni = create_si_to_uni_dynamics()
barrier = create_unicycle_barrier_certificate(safety_radius=0.12)

for k in range(iterations):
    x = r.get_poses()
    dxu = barrier(si_to_uni(controller(x[:2], goals), x), x)
    r.set_velocities(np.arange(N), dxu)
    r.step()

r.debug()
