"""The safety filter's certificate (mjformation.safety) as pure functions.

- against an independent reference: the Robotarium's `create_unicycle_barrier_certificate` (rps,
  solved by cvxopt) on random fleet states with the same parameters;
- the QP is skipped when the controller's command is already safe, and the range cut-off drops
  only constraints that cannot bind;
- infeasible problems: relaxed, then stop; never a NaN.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjformation import qp, safety
from mjformation.obstacles import Obstacle, ObstacleSet
from mjformation.safety import Barrier, constraints, point_speed, projected_points, quiet_reach, safe_command

# rps's certificate as this project's: pair distance D = safety_radius_rps + l, so ρ = D/2 per robot
RPS_RADIUS, RPS_L, RPS_GAIN = 0.12, 0.05, 100.0
# Both solvers minimise the change of the projected points' velocity J (u − û); they agree on it to
# TOL m/s (cvxopt at 1e-12, Clarabel at 1e-11; measured ≤ 7e-7 m/s), that is |Δv| ≤ TOL and
# |Δw| ≤ TOL / l. A constraint that is active with a tiny multiplier (α(h) ≈ 1e-4 with the cubic
# α) is where an interior point stops furthest from the exact vertex.
TOL = 1e-6


def _fleet(rng, n, spread, min_distance, l):
    """Random poses whose projected points are at least `min_distance` apart (barriers ≥ 0)."""
    while True:
        pose = np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        p = projected_points(pose, l)
        d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)) + np.eye(n) * 1e9
        if d.min() > min_distance:
            return pose


def _si_to_uni(dxi, pose, l):
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    return np.column_stack([c * dxi[:, 0] + s * dxi[:, 1], (-s * dxi[:, 0] + c * dxi[:, 1]) / l])


@pytest.fixture
def rps_certificate():
    bc = pytest.importorskip("rps.utilities.barrier_certificates")
    from cvxopt import solvers

    saved = dict(solvers.options)
    cert = bc.create_unicycle_barrier_certificate(barrier_gain=RPS_GAIN, safety_radius=RPS_RADIUS,
                                                  projection_distance=RPS_L, magnitude_limit=0.2)
    # rps loosens cvxopt to 1e-2 for speed; the comparison needs both solvers at their best
    solvers.options.update(reltol=1e-12, abstol=1e-12, feastol=1e-12, maxiters=200)
    yield cert
    solvers.options.clear()
    solvers.options.update(saved)


def _compare_with_rps(rps_certificate, pose, cmd, workspace=None):
    """Our command and rps's for one fleet: asserts they agree to TOL; returns (our answer, worst
    projected-point difference)."""
    n = len(pose)
    D = RPS_RADIUS + RPS_L
    ref = rps_certificate(cmd.T.copy(), pose.T.copy()).T
    barrier = Barrier(np.full(n, D / 2), RPS_L, RPS_GAIN, True,
                      quiet_reach(0.2, D / 2, RPS_GAIN, True), np.ones(n, dtype=bool))
    out = safe_command(pose, cmd, barrier, workspace=workspace)
    ours = out.cmd.copy()
    ours[:, 1] = np.clip(ours[:, 1], -np.pi, np.pi)
    np.testing.assert_allclose(ours[:, 0], ref[:, 0], rtol=0, atol=TOL)
    np.testing.assert_allclose(ours[:, 1], ref[:, 1], rtol=0, atol=TOL / RPS_L)
    return out, float(np.max(np.hypot(ours[:, 0] - ref[:, 0], RPS_L * (ours[:, 1] - ref[:, 1]))))


def _rps_commands(rng, pose):
    dxi = rng.normal(size=(len(pose), 2))
    dxi *= (rng.uniform(0.0, 0.199, len(pose)) / np.linalg.norm(dxi, axis=1))[:, None]
    return _si_to_uni(dxi, pose, RPS_L)


def test_matches_robotarium_certificate(rps_certificate):
    """Same commands as rps on 150 random fleets of 2–8 robots, about half the robots corrected.

    The commands' projected-point speeds stay below rps's magnitude_limit 0.2 (which rps clips
    before its QP); rps also caps |w| at π after it, so the comparison caps ours the same way.
    """
    rng = np.random.default_rng(7)
    D = RPS_RADIUS + RPS_L
    changed = total = 0
    worst = 0.0
    for _ in range(150):
        n = int(rng.integers(2, 9))
        pose = _fleet(rng, n, 0.4, D, RPS_L)
        out, diff = _compare_with_rps(rps_certificate, pose, _rps_commands(rng, pose))
        worst = max(worst, diff)
        changed += int(out.active.sum())
        total += n
    assert worst <= TOL
    assert 0.3 < changed / total < 0.8  # the constraints were really exercised


def test_matches_robotarium_certificate_with_several_components(rps_certificate):
    """Fleets of three to five clusters of 2–8 robots 3 m apart (rps sees every pair; ours only
    those in range): several components bind at once, solved exactly (closed form, active-set
    search) and by the compiled dual active set in the same tick, and the commands still equal
    rps's."""
    rng = np.random.default_rng(17)
    D = RPS_RADIUS + RPS_L
    worst, several, mixed = 0.0, 0, 0
    for _ in range(40):
        clusters = int(rng.integers(3, 6))
        pose = np.concatenate([_fleet(rng, int(rng.integers(2, 9)), 0.3, D, RPS_L) + [3.0 * c, 0.0, 0.0]
                               for c in range(clusters)])
        ws = qp.Workspace(len(pose), RPS_L)
        worst = max(worst, _compare_with_rps(rps_certificate, pose, _rps_commands(rng, pose), ws)[1])
        several += ws.stats["component_ticks"]
        mixed += 0 < ws.stats["dual_components"] < ws.stats["components"]
    assert worst <= TOL
    assert several > 20  # ticks with several binding components
    assert mixed > 5  # small components in closed form and a larger one by the dual active set in one tick


def _p3dx_barrier(n, gain=2.0, cubic=False, l=0.05, reach=None, filtered=None):
    rho = np.full(n, 0.2975 + l)
    speed = float(point_speed(1.2, 0.33, l))
    reach = quiet_reach(speed, float(rho.min()), gain, cubic) if reach is None else reach
    return Barrier(rho, l, gain, cubic, reach, np.ones(n, dtype=bool) if filtered is None else filtered)


def test_safe_command_is_kept_without_solving(monkeypatch):
    """Robots far apart (or moving apart): the controller's command is returned exactly, no QP."""
    monkeypatch.setattr(safety, "_solve", lambda *a: pytest.fail("no QP should be solved"))
    pose = np.array([[0.0, 0.0, 0.0], [0.9, 0.0, np.pi], [5.0, 5.0, 0.0]])
    cmd = np.array([[-0.5, 0.1], [-0.5, 0.0], [1.0, 0.3]])  # the first two back away from each other
    out = safe_command(pose, cmd, _p3dx_barrier(3))
    assert np.array_equal(out.cmd, cmd) and not out.active.any() and not out.infeasible


def test_head_on_pair_is_slowed_to_the_barrier_rate():
    """Two robots driving at each other on a line: by symmetry each projected point may close at
    α(h)/(4|e|) (closed form of the one-constraint QP), and nothing else changes."""
    l, gain = 0.05, 2.0
    barrier = _p3dx_barrier(2, gain=gain, l=l)
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi]])
    cmd = np.array([[1.0, 0.0], [1.0, 0.0]])
    out = safe_command(pose, cmd, barrier)
    e = 1.0 - 2 * l
    h = e * e - (2 * barrier.radius[0]) ** 2
    np.testing.assert_allclose(out.cmd, [[gain * h / (4 * e), 0.0]] * 2, atol=1e-9)
    assert out.active.all()
    np.testing.assert_allclose(out.correction, 1.0 - gain * h / (4 * e), atol=1e-9)


def test_range_cut_off_drops_only_constraints_that_cannot_bind():
    """With the default range, random fleets with commands within the speed limits get the same
    commands as with every pair in range."""
    rng = np.random.default_rng(3)
    for cubic, gain in ((False, 2.0), (True, 20.0)):
        near = far = 0
        for _ in range(60):
            n = 12
            pose = _fleet(rng, n, 3.0, 2 * 0.3475, 0.05)
            wheel = rng.uniform(-1.0, 1.0, (n, 2)) * (1.2 / 0.0975)  # wheel speeds within ω_max
            cmd = np.column_stack([0.0975 * wheel.sum(1) / 2, 0.0975 * (wheel[:, 0] - wheel[:, 1]) / 0.33])
            cut = _p3dx_barrier(n, gain, cubic)
            everything = _p3dx_barrier(n, gain, cubic, reach=100.0)
            a, b = safe_command(pose, cmd, cut), safe_command(pose, cmd, everything)
            np.testing.assert_allclose(a.cmd, b.cmd, atol=1e-7)
            near += len(constraints(pose, cut).i)
            far += len(constraints(pose, everything).i)
        assert near < 0.6 * far  # the cut-off really dropped pairs


def test_unfiltered_robot_is_a_moving_obstacle():
    """Only robot 0 is filtered: robot 1 keeps its command and robot 0 gives way alone."""
    barrier = _p3dx_barrier(2, filtered=np.array([True, False]))
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi]])
    cmd = np.array([[1.0, 0.0], [1.0, 0.0]])
    out = safe_command(pose, cmd, barrier)
    e = 1.0 - 0.1
    h = e * e - (2 * barrier.radius[0]) ** 2
    assert np.array_equal(out.cmd[1], cmd[1])
    np.testing.assert_allclose(out.cmd[0], [barrier.gain * h / (2 * e) - 1.0, 0.0], atol=1e-9)


def test_obstacle_barrier_closed_form():
    """A robot driving straight at a wall (box side facing it) may approach at the rate the barrier
    allows: ḣ = 2(s + ρ) ṡ ≥ −γ h with h = (s + ρ)² − (2ρ)², s the gap of its projected point."""
    l, gain = 0.05, 2.0
    barrier = _p3dx_barrier(1, gain=gain, l=l)
    rho = barrier.radius[0]
    wall = ObstacleSet.of([Obstacle(shape="box", center=(1.5, 0.0), size=(0.4, 3.0))])
    pose = np.array([[0.4, 0.0, 0.0]])
    out = safe_command(pose, np.array([[1.0, 0.0]]), barrier, wall)
    s = 1.3 - (0.4 + l)
    h = (s + rho) ** 2 - 4 * rho**2
    np.testing.assert_allclose(out.cmd, [[gain * h / (2 * (s + rho)), 0.0]], atol=1e-9)


def test_infeasible_problem_is_relaxed_and_finite():
    """Robot 0 already inside the safety distance of two unfiltered robots on either side: no
    command satisfies both barriers. The relaxed answer is finite, flagged, and violates the
    constraints less than the controller's command."""
    barrier = _p3dx_barrier(3, filtered=np.array([True, False, False]))
    pose = np.array([[0.0, 0.0, 0.0], [0.55, 0.0, np.pi], [-0.65, 0.0, 0.0]])  # on one line
    cmd = np.array([[0.8, 0.5], [0.0, 0.0], [0.0, 0.0]])
    out = safe_command(pose, cmd, barrier)
    assert out.infeasible and np.isfinite(out.cmd).all()
    con = constraints(pose, barrier)

    def violation(u):
        lhs = np.einsum("ij,ij->i", con.ai, u[con.i]) + np.einsum("ij,ij->i", con.aj, u[np.maximum(con.j, 0)])
        return float(np.sum(np.maximum(lhs - con.b, 0.0) ** 2))

    assert violation(out.cmd) < 0.5 * violation(cmd)
    assert np.array_equal(out.cmd[1:], cmd[1:])


def _ring(n=3, radius=0.6):
    """n robots on a ring driving at its centre, and one far away: the ring's pair constraints
    make one component (three rows: active-set search; more than qp.ENUMERATED_ROWS: the dual
    active set, or the solver)."""
    angles = 2 * np.pi * np.arange(n) / n
    pose = np.column_stack([radius * np.cos(angles), radius * np.sin(angles), angles + np.pi])
    return np.concatenate([pose, [[8.0, 0.0, 0.0]]]), np.array([[1.0, 0.0]] * n + [[0.7, 0.1]])


def test_solver_failure_is_told_from_infeasibility_and_stops_the_robots(monkeypatch):
    """If the solver fails on the strict and the relaxed problem, those robots get (0, 0), the tick
    is recorded as a failure (not as infeasible); a robot outside the problem keeps its command."""
    monkeypatch.setattr(qp, "solve_rows", lambda *a, **k: qp.FAILED)
    monkeypatch.setattr(qp, "COMPILED_ROWS", qp.ENUMERATED_ROWS)  # the ring's component goes to the solver
    pose, cmd = _ring(6, 1.0)
    out = safe_command(pose, cmd, _p3dx_barrier(7))
    assert out.failed and not out.infeasible
    assert np.array_equal(out.cmd, [[0.0, 0.0]] * 6 + [[0.7, 0.1]])


@pytest.mark.parametrize("speed", [1.0, 1e12, 1e20])
@pytest.mark.parametrize("dual", [True, False])
def test_huge_commands_are_solved_not_infeasible(speed, dual, monkeypatch):
    """The problem is scaled: commands of 1e20 m/s are solved, neither infeasible nor failed, and
    meet the barriers; a pair (closed form), a triangle (active-set search) and a ring of six (the
    dual active set, or with it off the solver) alike."""
    if not dual:
        monkeypatch.setattr(qp, "COMPILED_ROWS", qp.ENUMERATED_ROWS)
    for pose, cmd in (_ring(), _ring(6, 1.0), (np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi]]), np.array([[1.0, 0.0]] * 2))):
        barrier = _p3dx_barrier(len(pose))
        out = safe_command(pose, cmd * speed, barrier)
        assert not out.infeasible and not out.failed and np.isfinite(out.cmd).all()
        con = constraints(pose, barrier)
        lhs = np.einsum("ij,ij->i", con.ai, out.cmd[con.i]) + np.einsum("ij,ij->i", con.aj, out.cmd[np.maximum(con.j, 0)])
        assert (lhs <= con.b + 1e-7 * speed).all()
        # slowed to the barrier's rate (below 1 m/s), up to the rounding of u = û + δ at this scale
        assert out.active[:2].all() and np.abs(out.cmd[:2, 0]).max() < 1.0 + 1e-7 * speed


def test_quiet_reach_is_the_root():
    """At the default range the bound holds with equality, inside it fails (both class-K forms)."""
    for cubic, gain in ((False, 2.0), (True, 100.0)):
        g = quiet_reach(1.2, 0.35, gain, cubic)
        d, D, S = 0.7 + g, 0.7, 2.4
        alpha = (lambda h: gain * h**3) if cubic else (lambda h: gain * h)
        assert 2 * d * S == pytest.approx(alpha(d * d - D * D), rel=1e-9)
        assert 2 * (d - 1e-3) * S > alpha((d - 1e-3) ** 2 - D * D)


def _whole_problem(pose, cmd, barrier):
    """The certificate as one QP over every constraint in range, solved by Clarabel in one call."""
    import clarabel
    from scipy.sparse import csc_matrix, diags

    con = constraints(pose, barrier)
    n, K = len(pose), len(con.i)
    A = np.zeros((K, 2 * n))
    A[np.arange(K), 2 * con.i], A[np.arange(K), 2 * con.i + 1] = con.ai[:, 0], con.ai[:, 1]
    pair = con.j >= 0
    A[np.flatnonzero(pair), 2 * con.j[pair]], A[np.flatnonzero(pair), 2 * con.j[pair] + 1] = con.aj[pair, 0], con.aj[pair, 1]
    w = np.tile([1.0, barrier.projection ** 2], n)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
    sol = clarabel.DefaultSolver(diags(w).tocsc(), -w * cmd.ravel(), csc_matrix(A), con.b,
                                 [clarabel.NonnegativeConeT(K)], settings).solve()
    assert str(sol.status) == "Solved"
    return np.asarray(sol.x).reshape(n, 2), K


def test_constraint_generation_gives_the_whole_problems_answer(monkeypatch):
    """Up to 60 robots in clusters: the working-set rounds, split into components, give the
    commands of one QP over every constraint in range, with far fewer constraints given to the
    solver."""
    rng = np.random.default_rng(11)
    centres = rng.uniform(-30, 30, (6, 2))
    pose = np.concatenate([np.column_stack([c + rng.uniform(-1.5, 1.5, (10, 2)), rng.uniform(-np.pi, np.pi, 10)])
                           for c in centres])
    keep = [0]
    for k in range(1, len(pose)):  # drop robots that start inside another's safety distance
        p = projected_points(pose[keep + [k]], 0.05)
        if np.hypot(*(p[:-1] - p[-1]).T).min() > 0.7:
            keep.append(k)
    pose = pose[keep]
    cmd = np.column_stack([rng.uniform(-1, 1, len(pose)), rng.uniform(-2, 2, len(pose))])
    barrier = _p3dx_barrier(len(pose))
    sizes = []
    solve = qp.solve_rows

    def counted(ws, rows, relaxed):
        sizes.append(len(rows))
        return solve(ws, rows, relaxed)

    monkeypatch.setattr(qp, "solve_rows", counted)
    split = safe_command(pose, cmd, barrier)
    whole, K = _whole_problem(pose, cmd, barrier)
    assert K > 3 * max(sizes, default=0)
    assert split.active.any() and not split.active.all()
    np.testing.assert_allclose(split.cmd, whole, atol=1e-7)
    monkeypatch.setattr(safety, "MAX_ROUNDS", 0)  # straight to the whole set, by components
    np.testing.assert_allclose(safe_command(pose, cmd, barrier).cmd, whole, atol=1e-7)


def test_cell_lists_and_every_pair_give_the_same_constraints(monkeypatch):
    """The spatial queries (cell lists, with an obstacle larger than a cell) find exactly the
    constraints the all-pairs loops find."""
    rng = np.random.default_rng(4)
    pose = _fleet(rng, 30, 4.0, 0.7, 0.05)
    obs = ObstacleSet.of([Obstacle(shape="cylinder", center=tuple(rng.uniform(-4, 4, 2)), radius=0.2) for _ in range(10)]
                         + [Obstacle(shape="box", center=tuple(rng.uniform(-4, 4, 2)), size=(0.5, 0.3), yaw=1.0)
                            for _ in range(10)]
                         + [Obstacle(shape="box", center=(0.0, -12.0), size=(30.0, 0.5), yaw=0.1)])
    pose[:3, 1] = -10.0  # three robots near the long wall
    barrier = _p3dx_barrier(30, filtered=rng.uniform(size=30) < 0.8)

    def rows(c):
        order = np.lexsort((c.b, c.j, c.i))  # an obstacle row has j = −1: told apart by b
        return np.column_stack([c.i[order], c.j[order], c.ai[order], c.aj[order], c.b[order]])

    every = rows(constraints(pose, barrier, obs))
    monkeypatch.setattr(safety, "BRUTE_FORCE_ROBOTS", 0)
    monkeypatch.setattr(safety, "BRUTE_FORCE_OBSTACLE_PAIRS", 0)
    cells = rows(constraints(pose, barrier, obs))
    assert len(every) > 50 and (every[:, 1] < 0).sum() > 5
    np.testing.assert_allclose(cells, every, rtol=0, atol=1e-12)


def test_cell_lists_give_the_all_pairs_and_the_whole_problems_answer(monkeypatch):
    """240 robots on a jittered grid among posts (cell lists for pairs and obstacles): the filter
    gives the command of the all-pairs loops, and without the posts that of one QP over every
    constraint in range, to the solver's tolerance (Clarabel's, on ~10,000 rows: compared in the
    objective's metric, where w counts times l)."""
    rng = np.random.default_rng(8)
    cols, rows = np.meshgrid(np.arange(16), np.arange(15))
    xy = 1.2 * np.column_stack([cols.ravel(), rows.ravel()]) + rng.uniform(-0.1, 0.1, (240, 2))
    pose = np.column_stack([xy, rng.uniform(-np.pi, np.pi, 240)])
    cmd = np.column_stack([rng.uniform(-1, 1, 240), rng.uniform(-2, 2, 240)])
    posts = ObstacleSet.of([Obstacle(shape="cylinder", center=tuple(1.2 * (np.array(c) + 0.5)), radius=0.1)
                            for c in rng.integers(0, 14, (24, 2))])
    barrier = _p3dx_barrier(240)
    cells_posts, cells_alone = safe_command(pose, cmd, barrier, posts), safe_command(pose, cmd, barrier)
    whole, _ = _whole_problem(pose, cmd, barrier)
    monkeypatch.setattr(safety, "BRUTE_FORCE_ROBOTS", 10 ** 6)
    monkeypatch.setattr(safety, "BRUTE_FORCE_OBSTACLE_PAIRS", 10 ** 9)
    every = safe_command(pose, cmd, barrier, posts)
    assert 20 < cells_posts.active.sum() < 200
    np.testing.assert_allclose(cells_posts.cmd, every.cmd, rtol=0, atol=1e-9)
    change = (cells_alone.cmd - whole) * [1.0, barrier.projection]  # in the objective's metric (m/s)
    np.testing.assert_allclose(change, 0.0, rtol=0, atol=1e-7)


def test_a_component_no_row_joins_keeps_its_answer_through_the_rounds():
    """A ring of 12 robots driving at its centre (one component for the dual active set) and, far
    away, three robots in a line where the first drives into the second: the answer pushes the
    second into the third, so a second round adds that row. The ring gains no row, so it is solved
    once and keeps its answer, bit for bit that of the ring alone, and the whole answer is that of
    one QP over every constraint."""
    ring, ring_cmd = _ring(12, 1.4)
    ring, ring_cmd = ring[:12], ring_cmd[:12]
    line = np.array([[30.0, 0.0, 0.0], [30.75, 0.0, 0.0], [31.5, 0.0, 0.0]])
    pose = np.concatenate([ring, line])
    cmd = np.concatenate([ring_cmd, [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]])
    barrier = _p3dx_barrier(len(pose))
    ws = qp.Workspace(len(pose), barrier.projection)
    out = safe_command(pose, cmd, barrier, workspace=ws)
    assert ws.round[0] >= 1 and out.active[12:].all()  # a second round, and the third robot pushed
    assert ws.stats["dual_components"] == 1 and ws.stats["solver_calls"] == 0
    alone = safe_command(ring, ring_cmd, _p3dx_barrier(12))
    assert np.array_equal(out.cmd[:12], alone.cmd)
    whole, _ = _whole_problem(pose, cmd, barrier)
    np.testing.assert_allclose(out.cmd, whole, atol=1e-7)


def test_the_obstacle_cell_list_gives_the_all_obstacles_answer_exactly(monkeypatch):
    """60 robots among 300 posts and a long wall (a cell list of the posts, the wall checked
    against every robot): each robot's obstacles in range are listed in index order, as by the
    loop over every obstacle, so the two list the same rows in the same order and give the same
    command bit for bit."""
    rng = np.random.default_rng(11)
    cols, rows = np.meshgrid(np.arange(10), np.arange(6))
    xy = 1.2 * np.column_stack([cols.ravel(), rows.ravel()]) + rng.uniform(-0.1, 0.1, (60, 2))
    pose = np.column_stack([xy, rng.uniform(-np.pi, np.pi, 60)])
    cmd = np.column_stack([rng.uniform(-1, 1, 60), rng.uniform(-2, 2, 60)])
    centres = rng.uniform([-3.0, -3.0], [15.0, 9.0], (300, 2))
    clear = np.min(np.linalg.norm(centres[:, None] - xy[None], axis=2), axis=1) > 0.5  # no post on a robot
    posts = [Obstacle(shape="cylinder", center=tuple(c), radius=0.08) for c in centres[clear]]
    wall = Obstacle(shape="box", center=(5.4, -0.9), size=(40.0, 0.3), yaw=0.0)  # larger than a cell
    obstacles = ObstacleSet.of(posts[:150] + [wall] + posts[150:])
    barrier = _p3dx_barrier(60)
    assert 60 * len(obstacles) > safety.BRUTE_FORCE_OBSTACLE_PAIRS
    cells, listed = safe_command(pose, cmd, barrier, obstacles), constraints(pose, barrier, obstacles)
    monkeypatch.setattr(safety, "BRUTE_FORCE_OBSTACLE_PAIRS", 10 ** 9)
    every, every_listed = safe_command(pose, cmd, barrier, obstacles), constraints(pose, barrier, obstacles)
    assert 10 < cells.active.sum() < 60 and (listed.j < 0).sum() > 100
    for name in ("i", "j", "ai", "aj", "b", "h"):
        assert np.array_equal(getattr(listed, name), getattr(every_listed, name)), name
    assert np.array_equal(cells.cmd, every.cmd) and np.array_equal(cells.correction, every.correction)


def test_dual_active_set_gives_the_whole_problems_answer():
    """A ring of 12 robots driving at its centre binds as one component of more than
    qp.ENUMERATED_ROWS rows: the compiled dual active set solves it, without a solver call, to the
    answer of one QP over every constraint."""
    pose, cmd = _ring(12, 1.4)
    barrier = _p3dx_barrier(len(pose))
    ws = qp.Workspace(len(pose), barrier.projection)
    out = safe_command(pose, cmd, barrier, workspace=ws)
    whole, _ = _whole_problem(pose, cmd, barrier)
    assert ws.stats["dual_components"] >= 1 and ws.stats["solver_calls"] == 0
    assert ws.stats["largest_component"] == 0 and out.active[:12].all()
    np.testing.assert_allclose(out.cmd, whole, atol=1e-7)
