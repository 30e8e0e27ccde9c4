"""What every run answers, whether it is still in memory (`simulate.Result`) or read back from
its directory (`runs.Run`): its typed Scenario, the robot names in index order and the times of
the ticks its arrays hold."""

from __future__ import annotations

import numpy as np


class RunArrays:
    """Base of `simulate.Result` and `runs.Run`: the questions both answer from `arrays` (the
    arrays of results.npz as `mjformation.arrays` declares them, with "t" and "names") and their
    `scenario` (a `Scenario`)."""

    arrays: dict
    scenario: object

    @property
    def names(self) -> list[str]:
        """The robot names, in the order of every per-robot array."""
        return [str(n) for n in self.arrays["names"]]

    @property
    def t(self) -> np.ndarray:
        """The times t_k of the ticks the arrays hold (s): every tick, or those `record_dt` keeps."""
        return self.arrays["t"]
