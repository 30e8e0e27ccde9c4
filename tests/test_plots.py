"""Paper-style figures: the matplotlib objects carry the recorded series, not just files.

Also the l–φ geometry they share with the metrics (mjformation.geometry, SPEC §5.2).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from mjformation import plots
from mjformation.geometry import pair_errors, pair_geometry, wrap

from helpers import consensus_scenario, lphi_scenario, write_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "ck": write_run(root / "ck", consensus_scenario(), "kinematic"),
        "cp": write_run(root / "cp", consensus_scenario(), "physics"),
        "lk": write_run(root / "lk", lphi_scenario(), "kinematic"),
        "lp": write_run(root / "lp", lphi_scenario(), "physics"),
    }


def robot_lines(ax):
    """The data lines (labelled `<robot> [<backend>]`), by label."""
    return {ln.get_label(): ln for ln in ax.get_lines() if "[" in ln.get_label()}


def ref_lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines() if "[" not in ln.get_label()}


# ------------------------------------------------------------------------------------- geometry


def test_wrap_range():
    a = np.linspace(-20, 20, 2001)
    w = wrap(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert wrap(np.pi) == -np.pi


def test_pair_geometry_known_configuration():
    # leader at (1, 1) heading 0.3, follower at the origin heading π/4 + 0.2: φ = π/4
    pose = np.array([[1.0, 1.0, 0.3], [0.0, 0.0, np.pi / 4 + 0.2 + 4 * np.pi]])
    D, phi, alpha, beta = pair_geometry(pose, [1], [0])
    assert D.shape == (1,)
    assert D[0] == pytest.approx(np.sqrt(2))
    assert phi[0] == pytest.approx(np.pi / 4)
    assert alpha[0] == pytest.approx(0.2)  # unwrapped θ is wrapped
    assert beta[0] == pytest.approx(0.3 - np.pi / 4)
    e_D, e_a = pair_errors(D, alpha, [1.0], [0.15])
    assert e_D[0] == pytest.approx(1.0 - np.sqrt(2))
    assert e_a[0] == pytest.approx(-0.05)
    # d_min guards coincident robots (the controller's D), the default reports the true distance
    same = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert pair_geometry(same, [1], [0])[0][0] == 0.0
    assert pair_geometry(same, [1], [0], d_min=1e-3)[0][0] == 1e-3


def test_pair_geometry_is_vectorised_over_time_and_pairs():
    rng = np.random.default_rng(0)
    pose = rng.normal(size=(50, 4, 3))
    f, l = np.array([1, 2, 3]), np.array([0, 0, 2])
    D, phi, alpha, beta = pair_geometry(pose, f, l)
    assert D.shape == phi.shape == alpha.shape == beta.shape == (50, 3)
    for k in (0, 17, 49):
        for p in range(3):
            D1, phi1, a1, b1 = pair_geometry(pose[k], f[p:p + 1], l[p:p + 1])
            assert (D[k, p], phi[k, p], alpha[k, p], beta[k, p]) == (D1[0], phi1[0], a1[0], b1[0])


def test_pair_geometry_rates_match_spec_derivation():
    """SPEC §5.2: Ḋ = v_l cos β − v_f cos α and α̇ = w_f − (v_l sin β − v_f sin α)/D."""
    pose = np.array([[1.0, 2.0, 0.4], [-0.5, 0.3, 1.1]])
    vw = np.array([[0.7, 0.2], [0.4, -0.3]])
    h = 1e-6

    def step(p, s):
        return p + s * np.stack([vw[:, 0] * np.cos(p[:, 2]), vw[:, 0] * np.sin(p[:, 2]), vw[:, 1]], axis=1)

    D, _, a, b = pair_geometry(pose, [1], [0])
    Dp, _, ap, _ = pair_geometry(step(pose, h), [1], [0])
    Dm, _, am, _ = pair_geometry(step(pose, -h), [1], [0])
    vl, vf, wf = vw[0, 0], vw[1, 0], vw[1, 1]
    assert (Dp - Dm)[0] / (2 * h) == pytest.approx(vl * np.cos(b[0]) - vf * np.cos(a[0]), rel=1e-6)
    assert (ap - am)[0] / (2 * h) == pytest.approx(wf - (vl * np.sin(b[0]) - vf * np.sin(a[0])) / D[0], rel=1e-6)


# ------------------------------------------------------------------------------ consensus plots


def test_headings_figure_carries_every_robot_and_the_consensus_value(runs):
    run = runs["ck"]
    fig = plots.plot_headings(run)
    title = fig.get_suptitle()
    assert "Figs. 7, 14" in title
    assert "paper-example-1" in title
    (ax,) = fig.axes
    lines = robot_lines(ax)
    names = [str(n) for n in run.arrays["names"]]
    assert sorted(lines) == sorted(f"{n} [kinematic]" for n in names)
    for i, n in enumerate(names):
        ln = lines[f"{n} [kinematic]"]
        np.testing.assert_array_equal(ln.get_xdata(), run.arrays["t"])
        np.testing.assert_array_equal(ln.get_ydata(), run.arrays["pose"][:, i, 2])
        assert ln.get_color() == f"C{i}"
    ref = ref_lines(ax)
    assert list(ref) == ["θ_ref"]
    assert np.allclose(ref["θ_ref"].get_ydata(), np.pi / 4)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "L0 [kinematic]" in legend and "θ_ref" in legend


def test_consensus_value_is_drawn_on_the_leaders_branch(runs):
    """Unwrapped headings may end 2π away from θ_ref; the θ_ref line follows the leader there."""
    run = runs["ck"]
    pose = run.arrays["pose"].copy()
    pose[..., 2] += 2 * np.pi
    turned = dataclasses.replace(run, arrays={**run.arrays, "pose": pose})
    ref = ref_lines(plots.plot_headings(turned).axes[0])["θ_ref"]
    assert np.allclose(ref.get_ydata(), np.pi / 4 + 2 * np.pi)


def test_speed_and_angular_velocity_figures(runs):
    run = runs["ck"]
    for fn, col, fig_no in ((plots.plot_speeds, 0, "8, 12"), (plots.plot_angular_velocities, 1, "13")):
        fig = fn(run)
        assert f"Fig{'s' if ',' in fig_no else ''}. {fig_no}" in fig.get_suptitle()
        lines = robot_lines(fig.axes[0])
        assert len(lines) == 5
        for i, n in enumerate(run.arrays["names"]):
            np.testing.assert_array_equal(lines[f"{n} [kinematic]"].get_ydata(), run.arrays["vel"][:, i, col])
    refs = ref_lines(plots.plot_speeds(run).axes[0])
    assert list(refs) == ["V_ref"] and np.allclose(refs["V_ref"].get_ydata(), 1.0)
    assert ref_lines(plots.plot_angular_velocities(run).axes[0]) == {}


def test_two_backends_share_the_axes(runs):
    k, p = runs["ck"], runs["cp"]
    for fn in (plots.plot_headings, plots.plot_speeds, plots.plot_angular_velocities, plots.plot_trajectories):
        fig = fn([k, p])
        ax = fig.axes[0]
        lines = robot_lines(ax)
        assert len(lines) == 10, fn.__name__
        assert "kinematic" in fig.get_suptitle() and "physics" in fig.get_suptitle()
        for i, n in enumerate(k.arrays["names"]):
            lk, lp = lines[f"{n} [kinematic]"], lines[f"{n} [physics]"]
            assert lk.get_color() == lp.get_color() == f"C{i}"
            assert lk.get_linestyle() == "-" and lp.get_linestyle() == "--"
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "F3 [kinematic]" in legend and "F3 [physics]" in legend
    fig = plots.plot_headings([k, p])
    lines = robot_lines(fig.axes[0])
    np.testing.assert_array_equal(lines["F2 [physics]"].get_ydata(), p.arrays["pose"][:, 2, 2])
    np.testing.assert_array_equal(lines["F2 [kinematic]"].get_ydata(), k.arrays["pose"][:, 2, 2])


def test_two_runs_of_one_backend_are_told_apart(runs):
    k = runs["ck"]
    fig = plots.plot_speeds([k, k])
    labels = sorted(robot_lines(fig.axes[0]))
    assert len(labels) == 10 and len(set(labels)) == 10
    styles = {ln.get_linestyle() for ln in robot_lines(fig.axes[0]).values()}
    assert styles == {"-", ":"}


def test_runs_of_different_scenarios_are_refused(runs):
    with pytest.raises(ValueError, match="different scenarios"):
        plots.plot_headings([runs["ck"], runs["lk"]])


def test_trajectories_mark_start_and_end_poses(runs):
    run = runs["lk"]
    pose = run.arrays["pose"].copy()
    fig = plots.plot_trajectories(run)
    assert "Figs. 9, 15, 20" in fig.get_suptitle()
    (ax,) = fig.axes
    assert ax.get_aspect() == 1.0
    lines = robot_lines(ax)
    assert len(lines) == len(ax.get_lines()) == 3
    for i, n in enumerate(run.arrays["names"]):
        np.testing.assert_array_equal(lines[f"{n} [kinematic]"].get_xdata(), pose[:, i, 0])
        np.testing.assert_array_equal(lines[f"{n} [kinematic]"].get_ydata(), pose[:, i, 1])
    scat = {c.get_label(): c for c in ax.collections if c.get_label().startswith(("start [", "end ["))}
    np.testing.assert_allclose(scat["start [kinematic]"].get_offsets(), pose[0, :, :2])
    np.testing.assert_allclose(scat["end [kinematic]"].get_offsets(), pose[-1, :, :2])
    quiv = {c.get_label(): c for c in ax.collections if "heading" in c.get_label()}
    for what, k in (("start", 0), ("end", -1)):
        q = quiv[f"{what} heading [kinematic]"]
        np.testing.assert_allclose(np.arctan2(q.V, q.U), wrap(pose[k, :, 2]), atol=1e-12)


def test_trajectory_of_a_partial_run_ends_at_its_last_finite_pose(runs):
    run = runs["ck"]
    pose = run.arrays["pose"].copy()
    pose[-30:] = np.nan
    cut = dataclasses.replace(run, arrays={**run.arrays, "pose": pose})
    ax = plots.plot_trajectories(cut).axes[0]
    end = next(c for c in ax.collections if c.get_label() == "end [kinematic]")
    np.testing.assert_allclose(end.get_offsets(), pose[-31, :, :2])


# ---------------------------------------------------------------------------------- l–φ plots


def independent_lphi(run):
    """e_D, e_α etc. written out again from SPEC §5.2, not through mjformation.geometry."""
    p = run.arrays["pose"]
    out = {}
    for f, l, D_d, a_d in ((1, 0, 1.0, 0.5), (2, 0, 1.5, -0.5)):
        dx, dy = p[:, l, 0] - p[:, f, 0], p[:, l, 1] - p[:, f, 1]
        D = np.sqrt(dx**2 + dy**2)
        alpha = (p[:, f, 2] - np.arctan2(dy, dx) + np.pi) % (2 * np.pi) - np.pi
        e_a = (a_d - alpha + np.pi) % (2 * np.pi) - np.pi
        out[f] = {"distances": D, "distance_errors": D_d - D, "angles": alpha, "angle_errors": e_a}
    return out


@pytest.mark.parametrize("key, fig_no, refs", [
    ("distances", "Fig. 16", {"D_d F1": 1.0, "D_d F2": 1.5}),
    ("distance_errors", "Fig. 17", {}),
    ("angles", "Fig. 18", {"α_d F1": 0.5, "α_d F2": -0.5}),
    ("angle_errors", "Fig. 19", {}),
])
def test_lphi_figures(runs, key, fig_no, refs):
    k, p = runs["lk"], runs["lp"]
    fig = plots.PLOTS[key]([k, p])
    assert fig_no in fig.get_suptitle()
    (ax,) = fig.axes
    lines = robot_lines(ax)
    assert sorted(lines) == ["F1 [kinematic]", "F1 [physics]", "F2 [kinematic]", "F2 [physics]"]
    for run, backend in ((k, "kinematic"), (p, "physics")):
        expect = independent_lphi(run)
        for f, name in ((1, "F1"), (2, "F2")):
            ln = lines[f"{name} [{backend}]"]
            np.testing.assert_allclose(ln.get_ydata(), expect[f][key], rtol=0, atol=1e-12)
            assert ln.get_color() == f"C{f}"  # the follower's colour, as in the trajectories
    got = {label: float(ln.get_ydata()[0]) for label, ln in ref_lines(ax).items()}
    assert got == refs


def test_lphi_figures_need_an_lphi_run(runs):
    with pytest.raises(ValueError, match="lphi"):
        plots.plot_distances(runs["ck"])


# ------------------------------------------------------------------------------ physics plots


def test_wheel_speed_figure_one_axes_per_robot(runs):
    k, p = runs["ck"], runs["cp"]
    fig = plots.plot_wheel_speeds([k, p])  # the kinematic run has no wheels: only physics lines
    assert "physics only" in fig.get_suptitle()
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 5
    for i, (ax, n) in enumerate(zip(axes, p.arrays["names"])):
        assert ax.get_title() == n
        lines = robot_lines(ax)
        assert len(lines) == 4
        for w, wheel in enumerate(("ω_R", "ω_L")):
            np.testing.assert_array_equal(lines[f"{n} {wheel} [physics]"].get_ydata(), p.arrays["wheel_speed"][:, i, w])
            np.testing.assert_array_equal(lines[f"{n} {wheel} target [physics]"].get_ydata(),
                                          p.arrays["wheel_target"][:, i, w])


def test_slip_figure(runs):
    p = runs["lp"]
    fig = plots.plot_slip(p)
    ax_lat, ax_long = fig.axes
    lat, lon = robot_lines(ax_lat), robot_lines(ax_long)
    assert len(lat) == 3 and len(lon) == 6
    for i, n in enumerate(p.arrays["names"]):
        np.testing.assert_array_equal(lat[f"{n} [physics]"].get_ydata(), p.arrays["slip_lat"][:, i])
        np.testing.assert_array_equal(lon[f"{n} R wheel [physics]"].get_ydata(), p.arrays["slip_long"][:, i, 0])
        np.testing.assert_array_equal(lon[f"{n} L wheel [physics]"].get_ydata(), p.arrays["slip_long"][:, i, 1])


def test_physics_figures_need_a_physics_run(runs):
    with pytest.raises(ValueError, match="physics run"):
        plots.plot_slip(runs["ck"])


# ------------------------------------------------------------------------------------- files


def test_applicable_figures(runs):
    base = ["headings", "speeds", "angular_velocities", "trajectories"]
    lphi = ["distances", "distance_errors", "angles", "angle_errors"]
    phys = ["wheel_speeds", "slip"]
    assert plots.applicable(runs["ck"]) == base
    assert plots.applicable([runs["ck"], runs["cp"]]) == base + phys
    assert plots.applicable(runs["lk"]) == base + lphi
    assert plots.applicable([runs["lk"], runs["lp"]]) == base + lphi + phys


def test_write_plots_png_kinematic_and_physics(runs, tmp_path):
    paths = plots.write_plots([runs["ck"], runs["cp"]], tmp_path / "plots", dpi=30)
    assert [p.name for p in paths] == [f"{k}.png" for k in plots.applicable([runs["ck"], runs["cp"]])]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_plots_from_run_directories(runs, tmp_path):
    paths = plots.write_plots([str(runs["lk"].path)], tmp_path, dpi=30, only=["distances"])
    assert [p.name for p in paths] == ["distances.png"]


@pytest.mark.parametrize("fmt, magic", [("svg", b"<svg"), ("pdf", b"%PDF")])
def test_write_plots_svg_and_pdf(runs, tmp_path, fmt, magic):
    paths = plots.write_plots(runs["lk"], tmp_path, fmt=fmt, only=["headings", "angles"])
    assert [p.name for p in paths] == [f"headings.{fmt}", f"angles.{fmt}"]
    for p in paths:
        data = p.read_bytes()
        assert magic in data[:400]
    if fmt == "svg":  # the title, with its paper figure, is in the file
        assert "Fig. 18" in paths[1].read_text()


def test_write_plots_rejects_bad_requests(runs, tmp_path):
    with pytest.raises(ValueError, match="format"):
        plots.write_plots(runs["ck"], tmp_path, fmt="jpeg2000")
    with pytest.raises(ValueError, match="does not apply"):
        plots.write_plots(runs["ck"], tmp_path, only=["distances"])
    with pytest.raises(ValueError, match="unknown plot"):
        plots.write_plots(runs["ck"], tmp_path, only=["nope"])
    assert not list(tmp_path.iterdir())


def test_no_pyplot_state(runs):
    """Figures are built without pyplot: nothing registered globally, nothing to close."""
    code = ("import sys, pathlib, tempfile; from mjformation import plots\n"
            "from helpers import consensus_scenario, write_run\n"
            "d = pathlib.Path(tempfile.mkdtemp())\n"
            "plots.figures(write_run(d / 'r', consensus_scenario(duration=1.0)))\n"
            "print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=str(__import__("pathlib").Path(__file__).parent))
    assert out.stdout.strip() == "False"


def test_real_kinematic_run_end_to_end(tmp_path):
    """A short real run of the paper's l–φ scenario: figures and the geometry agree with its npz."""
    from pathlib import Path

    import mjformation.api as mjf

    root = Path(__file__).resolve().parent.parent
    overrides = ["duration=6.0", "leader.inputs=[[0, 0.5, 0.0], [2, 0.5, 0.2]]"]
    sc = mjf.load(root / "scenarios" / "paper_example2_lphi_apart.yaml", overrides)
    out = mjf.run(sc, backend="kinematic", out=tmp_path / "run")
    run = mjf.load_run(out.path)
    assert plots.applicable(run)[-4:] == ["distances", "distance_errors", "angles", "angle_errors"]
    pairs = run.scenario.controller.pairs
    f_idx = np.array([run.names.index(p.follower) for p in pairs])
    l_idx = np.array([run.names.index(p.leader) for p in pairs])
    a_d = np.array([p.angle for p in pairs])
    D, _, alpha, _ = pair_geometry(run.arrays["pose"], f_idx, l_idx)
    lines = robot_lines(plots.plot_angle_errors(run).axes[0])
    for p, f in enumerate(f_idx):
        ln = lines[f"{run.names[f]} [kinematic]"]
        np.testing.assert_array_equal(ln.get_ydata(), wrap(a_d[p] - alpha[:, p]))
    paths = plots.write_plots(run, tmp_path / "plots", fmt="svg", only=["trajectories"])
    assert paths[0].stat().st_size > 0


# ------------------------------------------------------------------------ communication


@pytest.fixture(scope="module")
def comm_runs(tmp_path_factory):
    """Short real runs of Example 2 l–φ (apart) with a lossy, delayed radio, on both backends."""
    from pathlib import Path

    import mjformation.api as mjf

    root = Path(__file__).resolve().parent.parent
    sc = mjf.load(root / "scenarios" / "paper_example2_lphi_apart.yaml",
                  ["duration=2.0", "communication={delay: 0.1, loss: 0.3}"])
    base = tmp_path_factory.mktemp("comm")
    return {b: mjf.load_run(mjf.run(sc, backend=b, out=base / b).path) for b in ("kinematic", "physics")}


def test_link_age_figure_only_for_runs_with_a_channel(runs, comm_runs):
    for r in runs.values():
        assert "link_ages" not in plots.applicable(r)
    with pytest.raises(ValueError, match="link_age"):
        plots.plot_link_ages(runs["lk"])
    assert plots.applicable(comm_runs["kinematic"])[-1] == "link_ages"
    assert "link_ages" in plots.figures([comm_runs["kinematic"], comm_runs["physics"]])


def test_link_age_figure_has_one_line_per_link_with_the_recorded_ages(comm_runs, tmp_path):
    kin, phys = comm_runs["kinematic"], comm_runs["physics"]
    fig = plots.plot_link_ages([kin, phys])
    ax = fig.axes[0]
    lines = robot_lines(ax)
    assert set(lines) == {f"L->{f} [{b}]" for f in ("F1", "F2") for b in ("kinematic", "physics")}
    for run in (kin, phys):
        age = run.arrays["link_age"]
        comm = run.metrics["communication"]
        assert list(comm) == ["L->F1", "L->F2"]  # the metrics' link order: the array's columns
        for e, link in enumerate(comm):
            ln = lines[f"{link} [{run.backend}]"]
            np.testing.assert_array_equal(ln.get_ydata(), age[:, e])
            np.testing.assert_array_equal(ln.get_xdata(), run.arrays["t"])
            frac = plots.delivered_fraction(run.arrays["link_delivered"][:, e])
            assert frac == pytest.approx(comm[link]["delivered_fraction"])
            legend = [t.get_text() for t in ax.get_legend().get_texts()]
            assert f"{link} [{run.backend}]: {100 * frac:.1f} % delivered" in legend
    assert ref_lines(ax)["delay 0.1 s"].get_ydata()[0] == pytest.approx(0.1)
    assert ln.get_linestyle() == "--"  # physics dashed
    paths = plots.write_plots(kin, tmp_path, dpi=30, only=["link_ages"])
    assert paths[0].name == "link_ages.png" and paths[0].read_bytes()[:4] == b"\x89PNG"
