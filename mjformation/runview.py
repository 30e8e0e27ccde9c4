"""What every run answers from its arrays, whether it is still in memory (`simulate.Result`) or
read back from its directory (`results.Run`): the robot names in index order and the tick times."""

from __future__ import annotations

import numpy as np


class RunArrays:
    """Base of `simulate.Result` and `results.Run`: the questions both answer from `arrays`
    (the per-tick arrays of SPEC §8.3, with "t" and "names")."""

    arrays: dict

    @property
    def names(self) -> list[str]:
        """The robot names, in the order of every per-robot array."""
        return [str(n) for n in self.arrays["names"]]

    @property
    def t(self) -> np.ndarray:
        """The times t_k of the ticks the arrays hold (s)."""
        return self.arrays["t"]
