"""The communication channel between robots: delay, jitter, loss, bursts and link failures.

Every link of the communication graph (a consensus edge j → i, or an l–φ pair leader → follower)
carries, once per control tick, a message with the sender's state at that tick. A message sent at
tick k on link e

- is lost with probability `loss` (Bernoulli), or by the link's Gilbert–Elliott burst state;
- is dropped if the link is down (a scheduled failure) at its send tick or at its arrival tick;
- otherwise arrives at tick k + delay + jitter_k, with jitter_k uniform on {0, …, jitter} ticks.

A receiver uses the newest message it has (by send time), however old: a zero-order hold on the last
received state. Its own state is measured locally and never goes through the channel. Before the
run starts every receiver knows its senders' initial states (a message stamped t_0), so a receiver
always has something to use.

All randomness comes from the scenario seed (its own stream, independent of sensor noise). Without
a `communication:` key the channel is the identity — `payload[src]` — so results are bit-for-bit
those of a perfect network.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .schema import ScenarioError, convert, join, option, parse_number
from .ticks import whole_ratio

RNG_STREAM = 0xC0FFEE  # seed stream of the channel: np.random.default_rng([seed, RNG_STREAM])


# --- scenario keys --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Burst:
    p_enter: float = option(doc="per-message probability that a link in the good state turns bad")
    p_exit: float = option(doc="per-message probability that a bad link recovers (mean burst 1/p_exit)")
    loss_bad: float = option(1.0, "loss probability in the bad state")
    loss_good: float = option(0.0, "loss probability in the good state")

    def check(self, path: str) -> None:
        for key in ("p_enter", "p_exit", "loss_bad", "loss_good"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ScenarioError(join(path, key), "must be a probability in [0, 1]")
        if self.p_exit == 0:
            raise ScenarioError(join(path, "p_exit"), "must be positive (a burst must be able to end)")


@dataclass(frozen=True, kw_only=True)
class Failure:
    sender: str
    receiver: str
    t_from: float
    t_to: float

    def to_plain(self):
        return [self.sender, self.receiver, self.t_from, self.t_to]


def _parse_failures(value, path: str) -> tuple[Failure, ...]:
    if not isinstance(value, list):
        raise ScenarioError(path, "expected a list of [sender, receiver, t_from, t_to]")
    out = []
    for i, item in enumerate(value):
        where = join(path, i)
        if not isinstance(item, list) or len(item) != 4:
            raise ScenarioError(where, f"expected [sender, receiver, t_from, t_to], got {item!r}")
        f = Failure(
            sender=convert(str, item[0], join(where, 0)),
            receiver=convert(str, item[1], join(where, 1)),
            t_from=parse_number(item[2], join(where, 2)),
            t_to=parse_number(item[3], join(where, 3)),
        )
        if not f.t_to > f.t_from >= 0:
            raise ScenarioError(where, "needs 0 <= t_from < t_to")
        out.append(f)
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class CommunicationSpec:
    delay: float = option(0.0, "constant delay of every message (s), a multiple of control_dt")
    jitter: float = option(0.0, "largest random extra delay (s), a multiple of control_dt; uniform in ticks")
    loss: float = option(0.0, "Bernoulli packet loss probability per message")
    burst: Burst | None = option(None, "bursty loss: a two-state Gilbert–Elliott model per link")
    failures: tuple[Failure, ...] = option(
        (), "scheduled link failures [sender, receiver, t_from, t_to]: down on [t_from, t_to)",
        parse=_parse_failures, shown="list of [sender, receiver, t_from, t_to]",
    )

    def check(self, path: str) -> None:
        for key in ("delay", "jitter"):
            if getattr(self, key) < 0:
                raise ScenarioError(join(path, key), "must not be negative")
        if not 0.0 <= self.loss <= 1.0:
            raise ScenarioError(join(path, "loss"), "must be a probability in [0, 1]")


def ticks_of(seconds: float, dt: float, path: str) -> int:
    """A duration that must be a whole number of control ticks (0 allowed)."""
    q = seconds / dt
    if not np.isfinite(q) or q > 1e8:
        raise ScenarioError(path, f"{seconds:g} s is more than 10^8 control ticks")
    n = whole_ratio(seconds, dt, allow_zero=True)
    if n is None:
        raise ScenarioError(path, f"{seconds:g} s is not a whole number of control ticks of {dt:g} s")
    return n


# --- the channel ----------------------------------------------------------------------------------


class Channel:
    """What every receiver knows of its senders, tick by tick, for one run.

    The links (`src`, `dst`) are distinct pairs: a pair listed twice would be two independent
    lossy links between the same robots. `exchange(k, payload)` is called by a controller once per tick with its per-robot payload
    (N, m) — e.g. (θ, s) for consensus — and returns the payload each link's receiver uses (E, m),
    in link order (`src`, `dst`). The returned array is the channel's own buffer, overwritten by
    the next exchange (copy it to keep it): nothing is allocated per tick.

    `spec` is a validated `CommunicationSpec` (delay and jitter whole ticks, each failure on a
    link: the scenario checks both); `dt`, `ticks`, `seed` and `names` are the scenario's
    control_dt, tick count, seed and robot names, as `make_channel` passes them.
    """

    def __init__(self, src: np.ndarray, dst: np.ndarray, spec: CommunicationSpec | None, *,
                 dt: float, ticks: int, seed: int, names):
        self.src, self.dst = np.asarray(src, dtype=np.intp), np.asarray(dst, dtype=np.intp)
        self.spec, self.dt, self.T = spec, dt, ticks
        self.E = len(self.src)
        if len(set(zip(self.src.tolist(), self.dst.tolist()))) != self.E:
            raise ValueError("a link is listed twice: each sender -> receiver pair is one link of the channel")
        self.ideal = spec is None
        self._gathered, self._payload_shape = None, None  # ideal channel: the buffer of payload[src]
        if self.ideal:
            return
        # whole numbers of ticks and every failure a link: the scenario's validation checked both
        self.delay = whole_ratio(spec.delay, dt, allow_zero=True)
        self.jitter = whole_ratio(spec.jitter, dt, allow_zero=True)
        self.rng = np.random.default_rng([seed, RNG_STREAM])
        self.size = self.delay + self.jitter + 1  # ring buffer of arrival ticks
        self.down = self._down_table(names)
        self.bad = np.zeros(self.E, dtype=bool)  # Gilbert–Elliott state, all links start good
        self.held = None  # (E, m) the newest message each receiver has
        self.held_sent = np.zeros(self.E, dtype=np.int64)
        self.buf = None
        self.buf_sent = np.full((self.size, self.E), -1, dtype=np.int64)
        self.arrived = np.zeros(self.E, dtype=bool)
        self.delivered = np.zeros(self.E, dtype=np.int8)
        self._links = np.arange(self.E)

    def _down_table(self, names) -> np.ndarray | None:
        """(T+1, E) bool: link e is down at tick k (scheduled failures), or None if none."""
        if not self.spec.failures:
            return None
        index = {n: i for i, n in enumerate(names)}
        table = np.zeros((self.T + 1, self.E), dtype=bool)
        t = np.arange(self.T + 1) * self.dt
        for f in self.spec.failures:
            match = np.flatnonzero((self.src == index[f.sender]) & (self.dst == index[f.receiver]))
            table[:, match] |= ((t >= f.t_from - 1e-9) & (t < f.t_to - 1e-9))[:, None]
        return table

    def exchange(self, k: int, payload: np.ndarray) -> np.ndarray:
        """Send this tick's messages, deliver what arrives now, return what each receiver uses."""
        if self.ideal:
            out = self._gathered
            if payload.shape != self._payload_shape or out.dtype != payload.dtype:
                if self.E and (payload.ndim == 0 or len(payload) <= self.src.max()):
                    raise ValueError(f"a payload of shape {payload.shape} has no row for robot {self.src.max()}, "
                                     "a sender of a link")
                out = self._gathered = np.empty((self.E, *payload.shape[1:]), dtype=payload.dtype)
                self._payload_shape = payload.shape
            # NumPy's take, not a compiled kernel: nothing to compile for each dtype, layout and
            # number of dimensions a controller's payload has; `clip` writes `out` unbuffered (the
            # links' senders are robots of the fleet)
            np.take(payload, self.src, axis=0, out=out, mode="clip")
            return out
        if self.held is None:  # t_0: receivers know their senders' initial states
            self.held = payload[self.src].copy()
            self.buf = np.zeros((self.size, self.E, payload.shape[1]))
        self._send(k, payload)
        self._receive(k)
        return self.held

    def _send(self, k: int, payload: np.ndarray) -> None:
        spec, rng, E = self.spec, self.rng, self.E
        lost = rng.random(E) < spec.loss if spec.loss > 0 else np.zeros(E, dtype=bool)
        if spec.burst is not None:
            b = spec.burst
            flip = rng.random(E)
            self.bad = np.where(self.bad, flip >= b.p_exit, flip < b.p_enter)
            p = np.where(self.bad, b.loss_bad, b.loss_good)
            lost |= rng.random(E) < p
        extra = rng.integers(0, self.jitter + 1, E) if self.jitter else 0
        arrival = k + self.delay + extra
        if self.down is not None:
            lost |= self.down[k]
            inside = arrival <= self.T
            at = np.minimum(arrival, self.T)
            lost |= self.down[at, self._links] & inside
        ok = ~lost
        self.delivered = np.where(arrival > self.T, -1, ok.astype(np.int8)).astype(np.int8)
        slot = np.mod(arrival, self.size)
        links = self._links[ok]
        if len(links):
            slot = slot[links] if np.ndim(slot) else np.full(len(links), slot)
            self.buf[slot, links] = payload[self.src[links]]
            self.buf_sent[slot, links] = k

    def _receive(self, k: int) -> None:
        slot = k % self.size
        sent = self.buf_sent[slot]
        newer = sent > self.held_sent
        self.arrived = sent >= 0
        if newer.any():
            self.held[newer] = self.buf[slot, newer]
            self.held_sent[newer] = sent[newer]
        self.buf_sent[slot] = -1

    # -- what the run records --
    def series(self) -> dict:
        if self.ideal:
            return {}
        from .arrays import series

        return series("channel", {"E": self.E})

    def record(self, k: int, out: dict, row: int | None = None) -> None:
        """Write tick k's link records into row `row` (default k) of the arrays `out`."""
        if self.ideal:
            return
        row = k if row is None else row
        out["link_arrived"][row] = self.arrived
        out["link_age"][row] = (k - self.held_sent) * self.dt
        out["link_delivered"][row] = self.delivered


def make_channel(scenario) -> Channel:
    links = scenario.links
    return Channel(links.src, links.dst, scenario.communication, dt=scenario.control_dt,
                   ticks=scenario.ticks, seed=scenario.seed, names=scenario.names)


def delivered_fraction(delivered: np.ndarray) -> float | None:
    """Share of the messages due within the run (`link_delivered` ≥ 0) that arrived (== 1)."""
    d = np.asarray(delivered)
    due = d >= 0
    return float(np.mean(d[due] == 1)) if due.any() else None


class LinkMetrics:
    """metrics.json's `communication` (SPEC §7): per link, the delivered fraction of the messages
    due within the run, the mean and the max age (s) of the message the receiver holds,
    accumulated over blocks of consecutive ticks (`add`), to the last bit what the whole arrays
    give: counts for the delivered fractions (NumPy's mean of 0/1 is exact), NumPy's
    pairwise sum of each link's ages (`streaming.PairwiseSum`, one tree for all links over the
    `ticks` planned: a run that stopped early sums its ticks as if the rest were 0) for the mean,
    and the running maximum."""

    def __init__(self, links: int, ticks: int):
        from .streaming import PairwiseSum

        self.k = 0
        self.due = np.zeros(links, dtype=np.int64)
        self.arrived = np.zeros(links, dtype=np.int64)
        self.age_sum = PairwiseSum(ticks, lanes=links)
        self.age_max = np.full(links, -np.inf)

    def add(self, arrays) -> None:
        """Feed the next ticks' `link_delivered` and `link_age` (rows, E)."""
        delivered, age = arrays["link_delivered"], arrays["link_age"]
        if len(age) == 0:
            return
        self.due += np.count_nonzero(delivered >= 0, axis=0)
        self.arrived += np.count_nonzero(delivered == 1, axis=0)
        self.age_sum.add(age)
        if age.shape[1]:
            self.age_max = np.maximum(self.age_max, age.max(axis=0))  # NaN stays, as in NumPy's max
        self.k += len(age)

    def entries(self, names, src, dst) -> dict:
        """metrics.json's `communication`: {"S->R": {delivered_fraction, mean_age, max_age}}."""
        mean = self.age_sum.total() / self.k
        return {f"{names[s]}->{names[r]}": {
            "delivered_fraction": float(self.arrived[e] / self.due[e]) if self.due[e] else None,
            "mean_age": float(mean[e]),
            "max_age": float(self.age_max[e]),
        } for e, (s, r) in enumerate(zip(src, dst))}
