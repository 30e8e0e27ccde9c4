"""The communication channel: delay, loss, bursts, failures, determinism, and consensus."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjformation import api
from mjformation.channel import Burst, Channel, CommunicationSpec, Failure
from mjformation.geometry import wrap
from mjformation.schema import ScenarioError
from mjformation.simulate import simulate

EX1 = "scenarios/paper_example1_consensus.yaml"
EX2 = "scenarios/paper_example2_consensus.yaml"
EX2_LPHI = "scenarios/paper_example2_lphi_apart.yaml"


def drive(channel: Channel, ticks: int, n: int = 2):
    """Feed payload[k, j] = 1000·j + k and return what receivers hold and the records, per tick."""
    held, records = [], {k: np.zeros((ticks + 1, *s), dtype=d) for k, (s, d) in channel.series().items()}
    for k in range(ticks + 1):
        payload = (1000.0 * np.arange(n) + k)[:, None]
        held.append(channel.exchange(k, payload)[:, 0].copy())
        channel.record(k, records)
    return np.array(held), records


def one_link(spec, ticks, seed=0, names=("A", "B")):
    return Channel(np.array([0]), np.array([1]), spec, dt=0.01, ticks=ticks, seed=seed, names=list(names))


def test_without_communication_the_channel_is_the_identity():
    ch = Channel(np.array([0, 0, 1]), np.array([1, 2, 2]), None, dt=0.01, ticks=2, seed=0, names=["A", "B", "C"])
    payload = np.random.default_rng(1).normal(size=(3, 2))
    got = ch.exchange(0, payload)
    np.testing.assert_array_equal(got, payload[[0, 0, 1]])
    assert ch.series() == {}
    again = ch.exchange(1, payload * 2)  # the same buffer, refilled: no allocation per tick
    assert again is got and np.array_equal(again, 2 * payload[[0, 0, 1]])
    np.testing.assert_array_equal(ch.exchange(2, payload[:, :1]), payload[[0, 0, 1], :1])  # another width


def test_delay_shifts_what_the_receiver_sees_by_exactly_the_delay():
    held, rec = drive(one_link(CommunicationSpec(delay=0.25), 200), 200)
    k = np.arange(201)
    sent_tick = held[:, 0] - 0.0  # sender index 0: payload = k
    np.testing.assert_array_equal(sent_tick[25:], k[25:] - 25)
    np.testing.assert_array_equal(sent_tick[:25], 0)  # before the first message: the t_0 state
    np.testing.assert_allclose(rec["link_age"][25:, 0], 0.25, atol=1e-12)


def test_delay_in_a_run_uses_the_senders_logged_state_from_d_earlier():
    """Consensus over L → F1 → F2 with a 0.3 s delay: w_F1(t) = k_h·wrap(θ_L(t − d) − θ_F1(t))."""
    sc = api.load(EX2, ["communication={delay: 0.3}", "duration=8"])
    r = simulate(sc)
    pose, cmd, d = r.arrays["pose"], r.arrays["cmd"], 30
    k = np.arange(d, len(pose))
    expected = wrap(pose[k - d, 0, 2] - pose[k, 1, 2])  # k_heading = 1
    np.testing.assert_allclose(cmd[k, 1, 1], expected, atol=1e-12)
    expected_f2 = wrap(pose[k - d, 1, 2] - pose[k, 2, 2])
    np.testing.assert_allclose(cmd[k, 2, 1], expected_f2, atol=1e-12)


def test_jitter_keeps_the_age_between_delay_and_delay_plus_jitter():
    _, rec = drive(one_link(CommunicationSpec(delay=0.05, jitter=0.04), 3000), 3000)
    age = rec["link_age"][10:, 0]
    assert age.min() >= 0.05 - 1e-12 and age.max() <= 0.09 + 1e-12
    assert len(np.unique(np.round(age, 6))) > 2  # it really varies


@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_bernoulli_loss_delivers_one_minus_p_within_a_binomial_tolerance(p):
    n = 20000
    _, rec = drive(one_link(CommunicationSpec(loss=p), n), n)
    delivered = rec["link_delivered"][:, 0]
    frac = np.mean(delivered[delivered >= 0] == 1)
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(frac - (1 - p)) < 4 * sigma  # 4 standard deviations: fails by chance ~6e-5


def test_gilbert_elliott_produces_bursts_of_the_configured_mean_length():
    n, p_exit = 100_000, 0.2  # mean burst 1/p_exit = 5 messages
    spec = CommunicationSpec(burst=Burst(p_enter=0.02, p_exit=p_exit, loss_bad=1.0, loss_good=0.0))
    _, rec = drive(one_link(spec, n), n)
    lost = rec["link_delivered"][:, 0] == 0
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert len(lengths) > 500
    assert abs(lengths.mean() - 1 / p_exit) < 0.1 * (1 / p_exit)  # within 10 %
    # stationary loss fraction p_enter / (p_enter + p_exit)
    assert abs(lost.mean() - 0.02 / 0.22) < 0.01
    # and the losses are bursty: far longer runs than Bernoulli loss at the same rate would give
    assert lengths.mean() > 3 * (1 / (1 - lost.mean()))


def test_link_failure_holds_the_last_state_and_recovers_after():
    spec = CommunicationSpec(delay=0.1, failures=(Failure(sender="A", receiver="B", t_from=2.0, t_to=3.0),))
    held, rec = drive(one_link(spec, 500), 500)
    age = rec["link_age"][:, 0]
    t = np.arange(501) * 0.01
    # the newest message that made it was sent just before t_from (arrival must precede it too)
    during = (t >= 2.0) & (t < 3.1)
    last_ok = int(np.round((2.0 - 0.1) / 0.01)) - 1  # sent at 1.89 s, arrives 1.99 s
    assert np.all(held[during, 0] == last_ok)
    np.testing.assert_allclose(age[during], t[during] - last_ok * 0.01, atol=1e-9)
    # recovered: the first message sent at or after t_to arrives d later, then the age is d again
    after = t >= 3.1 - 1e-9
    np.testing.assert_allclose(age[after], 0.1, atol=1e-9)


def test_a_failed_link_in_a_run_recovers_and_consensus_still_converges():
    sc = api.load(EX1, ["communication={failures: [[L0, F2, 2, 6]]}"])
    r = simulate(sc)
    links = list(zip(sc.links.src.tolist(), sc.links.dst.tolist()))
    e = links.index((0, 2))
    age = r.arrays["link_age"][:, e]
    assert age.max() == pytest.approx(4.0, abs=0.011)
    assert np.all(np.abs(wrap(r.arrays["pose"][-1, :, 2] - math.pi / 4)) < 1e-3)


def test_same_seed_same_losses_different_seed_different_losses():
    spec = CommunicationSpec(loss=0.3, jitter=0.05)
    a = drive(one_link(spec, 2000, seed=7), 2000)[1]["link_delivered"]
    b = drive(one_link(spec, 2000, seed=7), 2000)[1]["link_delivered"]
    c = drive(one_link(spec, 2000, seed=8), 2000)[1]["link_delivered"]
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)
    sc = api.load(EX2_LPHI, ["communication={loss: 0.3}", "duration=5", "leader.inputs=[[0, 0.5, 0.0]]"])
    r1, r2 = simulate(sc), simulate(sc)
    for key in r1.arrays:
        np.testing.assert_array_equal(r1.arrays[key], r2.arrays[key])


@pytest.mark.parametrize("delay", [0.25, 0.5, 1.0])
def test_consensus_over_a_tree_converges_for_delays_up_to_one_second(delay):
    """Own state is local, so delays give no delayed self-feedback on a tree (Example 1)."""
    r = simulate(api.load(EX1, [f"communication={{delay: {delay}}}"]))
    pose, vel = r.arrays["pose"], r.arrays["vel"]
    assert np.all(np.abs(wrap(pose[-1, :, 2] - math.pi / 4)) < 1e-3)
    assert np.all(np.abs(vel[-1, :, 0] - 1.0) < 1e-3)
    assert r.arrays["link_age"][-1].max() == pytest.approx(delay)


def test_the_followers_lag_behind_a_turning_leader_grows_with_the_delay():
    lags = []
    for delay in (0.0, 0.25, 0.5, 1.0):
        r = simulate(api.load(EX2, [f"communication={{delay: {delay}}}"]))
        pose, t = r.arrays["pose"], r.t
        turning = (t >= 6) & (t <= 15)  # the leader turns at 0.2 rad/s from t = 5 s
        lags.append(float(np.mean(np.abs(wrap(pose[turning, 0, 2] - pose[turning, 2, 2])))))
    assert all(b > a + 0.02 for a, b in zip(lags, lags[1:])), lags


def test_metrics_report_delivered_fraction_and_age_per_link(tmp_path):
    sc = api.load(EX2, ["communication={delay: 0.2, loss: 0.5}", "duration=10"])
    out = api.run(sc, out=tmp_path / "run")
    comm = out.metrics["communication"]
    assert set(comm) == {"L->F1", "F1->F2"}
    for link in comm.values():
        assert 0.45 < link["delivered_fraction"] < 0.55
        assert link["max_age"] >= link["mean_age"] >= 0.2 - 1e-9


@pytest.mark.parametrize(
    "setting, message",
    [
        ("communication={delay: 0.005}", "communication.delay"),
        ("communication={loss: 1.5}", "communication.loss"),
        ("communication={failures: [[F2, L, 1, 2]]}", "not a link"),
        ("communication={failures: [[L, F1, 3, 2]]}", "t_from < t_to"),
        ("communication={burst: {p_enter: 0.1, p_exit: 0}}", "p_exit"),
        ("communication={dealy: 0.1}", "did you mean 'delay'"),
    ],
)
def test_bad_communication_settings_are_clear_errors(setting, message):
    with pytest.raises(ScenarioError, match=message):
        api.load(EX2, [setting])
