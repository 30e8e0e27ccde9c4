"""Calibrate the physics backend against the exact unicycle (SPEC §6 measurements).

One robot (default p3dx) is driven through `robot.apply_limits` exactly as the run loop does, and
its MuJoCo pose is compared with the exact arc integration (SPEC §3) of the same applied commands:

  straight  5 m at 1 m/s:           lateral deviation, length error
  spin      one full turn in place: heading error
  circle    (v, w) = (1, 0.5) 10 s: position and heading error, at several frictions μ

Usage:  python bench/calibrate_physics.py [--preset p3dx] [--mu 1 0.3 0.1 0.05] [--timestep 0.002]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from mjformation import scenario as scenario_mod
from mjformation.calibration import drive



def one_robot(preset="p3dx", mu=1.0, timestep=0.002, duration=10.0, patches=(), pose=(0.0, 0.0, 0.0),
              **physics):
    """A one-robot Scenario (the controller is not used: commands come from the caller)."""
    data = dict(
        name="calibrate", duration=duration, control_dt=0.01, robot=preset,
        robots=[dict(name="R0", pose=list(pose))],
        leader=dict(robot="R0", inputs=[[0, 0.0, 0.0]]),
        graph=dict(edges=[]), controller=dict(type="consensus"),
        physics=dict(timestep=timestep, friction=mu, patches=list(patches), **physics),
    )
    return scenario_mod.from_dict(data)


def straight(preset="p3dx", mu=1.0, timestep=0.002, length=5.0, speed=1.0):
    """Drive `length` m at `speed` (ramped by the acceleration limit), then stop."""
    t_cruise = length / speed
    scn = one_robot(preset, mu, timestep, duration=round(t_cruise + 3.0, 2))
    stop = int(round(t_cruise / scn.control_dt))
    phys, kin, ex, be = drive(scn, lambda k, s: [[speed if k < stop else 0.0, 0.0]])
    p, q = phys[-1, 0], kin[-1, 0]
    lateral = np.max(np.abs(phys[:, 0, 1]))
    return dict(length_kin=q[0], length_phys=p[0], length_err=abs(p[0] - q[0]) / q[0],
                lateral_dev=lateral, heading_err=abs(p[2] - q[2]))


def spin(preset="p3dx", mu=1.0, timestep=0.002, rate=1.0):
    """Turn in place at `rate` rad/s for one full turn (2π / rate s), then stop."""
    scn = one_robot(preset, mu, timestep, duration=round(2 * math.pi / rate + 2.0, 2))
    stop = int(round(2 * math.pi / rate / scn.control_dt))
    phys, kin, ex, be = drive(scn, lambda k, s: [[0.0, rate if k < stop else 0.0]])
    p, q = phys[-1, 0], kin[-1, 0]
    return dict(turn_kin=q[2], turn_phys=p[2], heading_err=abs(p[2] - q[2]),
                drift=math.hypot(p[0] - q[0], p[1] - q[1]))


def circle(preset="p3dx", mu=1.0, timestep=0.002, v=1.0, w=0.5, duration=10.0, **physics):
    """Hold (v, w) for `duration` s (ramped by the limits)."""
    scn = one_robot(preset, mu, timestep, duration=duration, **physics)
    phys, kin, ex, be = drive(scn, lambda k, s: [[v, w]])
    p, q = phys[-1, 0], kin[-1, 0]
    return dict(pos_err=math.hypot(p[0] - q[0], p[1] - q[1]), heading_err=abs(p[2] - q[2]),
                slip_lat_rms=float(np.sqrt(np.mean(ex["slip_lat"] ** 2))),
                slip_lat_max=float(np.abs(ex["slip_lat"]).max()),
                slip_long_max=float(np.abs(ex["slip_long"]).max()),
                torque_max=float(np.abs(ex["wheel_torque"]).max()),
                phys=phys, kin=kin, extras=ex)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="p3dx")
    ap.add_argument("--mu", type=float, nargs="+", default=[1.0, 0.3, 0.1, 0.05])
    ap.add_argument("--timestep", type=float, default=0.002)
    a = ap.parse_args()
    t0 = time.perf_counter()
    s = straight(a.preset, 1.0, a.timestep)
    print(f"straight 5 m @ 1 m/s, μ=1: length {s['length_phys']:.4f} m vs {s['length_kin']:.4f} m "
          f"(error {100 * s['length_err']:.3f} %), lateral deviation {1000 * s['lateral_dev']:.3f} mm, "
          f"heading {math.degrees(s['heading_err']):.4f}°")
    r = spin(a.preset, 1.0, a.timestep)
    print(f"spin 2π @ 1 rad/s, μ=1: turned {math.degrees(r['turn_phys']):.3f}° vs "
          f"{math.degrees(r['turn_kin']):.3f}° (error {math.degrees(r['heading_err']):.4f}°), "
          f"drift {1000 * r['drift']:.3f} mm")
    for mu in a.mu:
        c = circle(a.preset, mu, a.timestep)
        print(f"circle (1, 0.5) 10 s, μ={mu:<5g}: position error {1000 * c['pos_err']:9.3f} mm, heading "
              f"{math.degrees(c['heading_err']):8.4f}°, lateral slip rms {c['slip_lat_rms']:.4f} m/s "
              f"max {c['slip_lat_max']:.4f}, long. slip max {c['slip_long_max']:.4f} m/s, "
              f"|τ| max {c['torque_max']:.3f} N·m")
    print(f"(preset {a.preset}, timestep {a.timestep:g} s; commands pass the preset's limits; {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
