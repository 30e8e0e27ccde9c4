"""Three robots drive to goal poses with the hybrid pose controller (`from ... import`; rps 2.1 or the PyPI release)."""
import numpy as np

from rps.robotarium import Robotarium
try:  # rps 2.1
    from rps.utilities.controllers import create_pose_controller_hybrid as create_hybrid_unicycle_pose_controller
    from rps.utilities.misc import create_at_pose

    def at_pose(states, poses, position_error, rotation_error):
        return np.flatnonzero(create_at_pose(position_error=position_error, rotation_error=rotation_error)(states, poses)[1])
except ImportError:  # the PyPI release
    from rps.utilities.controllers import create_hybrid_unicycle_pose_controller
    from rps.utilities.misc import at_pose

N = 3
initial_conditions = np.array([[-1.0, 0.0, 1.0], [-0.5, 0.5, -0.5], [0.0, -np.pi / 2, np.pi]])
goals = np.array([[0.8, -0.8, 0.0], [0.5, 0.0, -0.6], [np.pi / 2, np.pi, 0.0]])
r = Robotarium(number_of_robots=N, show_figure=False, initial_conditions=initial_conditions, sim_in_real_time=False)
controller = create_hybrid_unicycle_pose_controller(velocity_magnitude_limit=0.15)

x = r.get_poses()
r.step()
steps = 0
while np.size(at_pose(x, goals, position_error=0.05, rotation_error=0.2)) != N and steps < 1500:
    x = r.get_poses()
    r.set_velocities(np.arange(N), controller(x, goals))
    r.step()
    steps += 1

r.debug()
