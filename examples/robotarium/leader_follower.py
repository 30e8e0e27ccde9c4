"""A leader visits waypoints, three followers keep a formation, unicycle barrier certificates keep
them apart: in the current release's style (keyword arguments, class constants, r.debug())."""
import sys

import numpy as np

import rps.robotarium as robotarium
try:  # rps 2.1
    from rps.utilities.barrier_certificates import create_uni_barrier_certificate as create_unicycle_barrier_certificate
except ImportError:  # the PyPI release
    from rps.utilities.barrier_certificates import create_unicycle_barrier_certificate
from rps.utilities.controllers import create_si_position_controller
from rps.utilities.graph import completeGL, topological_neighbors
from rps.utilities.transformations import create_si_to_uni_dynamics

N = 4
iterations = int(sys.argv[1]) if len(sys.argv) > 1 else 600
gain = 10.0
desired_distance = 0.25

initial_conditions = np.array([[0.0, -0.4, 0.4, 0.0], [0.0, 0.3, 0.3, -0.4], [0.0, 0.5, -0.5, 1.5]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=True, sim_in_real_time=False,
                          initial_conditions=initial_conditions, use_distance_sensors=False,
                          show_arena_boundaries=True)

followers = -completeGL(N - 1)
L = np.zeros((N, N))
L[1:, 1:] = followers
L[1, 1] += 1
L[1, 0] = -1

si_to_uni_dyn = create_si_to_uni_dynamics(linear_velocity_gain=0.8, angular_velocity_limit=np.pi)
barrier = create_unicycle_barrier_certificate(safety_radius=0.12)
leader_controller = create_si_position_controller(velocity_magnitude_limit=0.1)
waypoints = np.array([[-1.0, -1.0, 1.0, 1.0], [0.6, -0.6, -0.6, 0.6]])
state = 0
threshold = 0.75 * r.MAX_LINEAR_VELOCITY

for t in range(iterations):
    x = r.get_poses()
    dxi = np.zeros((2, N))
    for i in range(1, N):
        for j in topological_neighbors(L, i):
            d2 = np.linalg.norm(x[:2, j] - x[:2, i]) ** 2
            dxi[:, i] += gain * (d2 - desired_distance ** 2) * (x[:2, j] - x[:2, i])
    waypoint = waypoints[:, state].reshape(2, 1)
    dxi[:, [0]] = leader_controller(x[:2, [0]], waypoint)
    if np.linalg.norm(x[:2, [0]] - waypoint) < 0.05:
        state = (state + 1) % waypoints.shape[1]
    norms = np.linalg.norm(dxi, axis=0)
    big = norms > threshold
    big[0] = False
    dxi[:, big] *= threshold / norms[big]
    dxu = barrier(si_to_uni_dyn(dxi, x), x)
    dxu[1] = np.clip(dxu[1], -np.pi, np.pi)  # within the Robotarium's angular velocity limit
    r.set_velocities(np.arange(N), dxu)
    r.step()

r.debug()
