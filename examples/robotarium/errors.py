"""Three robots that break the Robotarium's rules: r0 drives out of the arena, commanding more
than its wheels can do; r2 drives into r1. Runs with rps 2.1 or the PyPI release installed."""
import numpy as np

import rps.robotarium as robotarium

N = 3
initial_conditions = np.array([[1.3, 0.0, 0.25], [0.0, 0.0, 0.0], [0.0, 0.0, np.pi]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, initial_conditions=initial_conditions,
                          sim_in_real_time=False)
for k in range(150):
    x = r.get_poses()
    r.set_velocities(np.arange(N), np.array([[0.2, 0.0, 0.05], [0.3, 0.0, 0.0]]))
    r.step()
r.debug()
