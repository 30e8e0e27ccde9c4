"""Consensus (rendezvous) of 6 robots over a complete graph; runs with rps 2.1 or the PyPI release installed."""
import sys

import numpy as np

import rps.robotarium as robotarium
from rps.utilities.graph import completeGL, topological_neighbors
from rps.utilities.transformations import create_si_to_uni_mapping

N = 6
iterations = int(sys.argv[1]) if len(sys.argv) > 1 else 400
speed = 0.15  # m/s: a bound on each robot's single-integrator velocity

try:  # rps 2.1
    from rps.utilities.misc import generate_random_poses
except ImportError:  # the PyPI release
    from rps.utilities.misc import generate_initial_conditions as generate_random_poses
initial_conditions = generate_random_poses(N, spacing=0.4, width=2.4, height=1.4)
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, sim_in_real_time=False,
                          initial_conditions=initial_conditions)
L = completeGL(N)
si_to_uni_dyn, uni_to_si_states = create_si_to_uni_mapping()

for k in range(iterations):
    x = r.get_poses()
    xi = uni_to_si_states(x)
    dxi = np.zeros((2, N))
    for i in range(N):
        for j in topological_neighbors(L, i):
            dxi[:, i] += xi[:, j] - xi[:, i]
    norms = np.linalg.norm(dxi, axis=0)
    dxi[:, norms > speed] *= speed / norms[norms > speed]
    r.set_velocities(np.arange(N), si_to_uni_dyn(dxi, x))
    r.step()

r.debug()
