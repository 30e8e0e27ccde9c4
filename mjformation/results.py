"""Run directories and the files of the output verbs (SPEC §8.2, §8.3): the public names, from
the modules that own them.

  places      path checks before any work, transient names (`check_place`, `check_output`)
  atomic      the all-or-none writer of every output (`write_files`, `write_file`)
  rundir      a run directory planned and written atomically (`plan`, `write`, `Target`)
  provenance  metrics.json: status, metrics and provenance of a Result (`metrics_of`)
  runs        the `Run` type and its validating loader (`load`)
  arrays      the one declaration of results.npz's arrays
"""

from __future__ import annotations

from .atomic import write_file, write_files
from .places import RunDirError, check_output, check_place, check_writable, transient
from .provenance import metrics_of, provenance
from .rundir import DEFAULT_ROOT, RESULT_FILES, RunWriteError, Target, holds_results, plan, save_npz, write
from .runs import Run, controller_of, load, load_scenario, rerun_scenario

__all__ = ["Run", "RunDirError", "RunWriteError", "Target", "plan", "write", "load", "load_scenario", "rerun_scenario",
           "controller_of", "check_place", "check_output", "check_writable", "write_files", "write_file",
           "transient", "metrics_of", "provenance", "holds_results", "save_npz", "DEFAULT_ROOT", "RESULT_FILES"]
