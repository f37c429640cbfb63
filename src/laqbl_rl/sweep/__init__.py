"""The grid study's sweep (issue #11; README "Reproducing the paper", ``make reproduce-grid``): every
(setting, method, seed) of a sweep config trained with :func:`laqbl_rl.training.train`, evaluated with
:func:`laqbl_rl.paper_eval.eval_run` and written as result files, the runs scheduled by Ray Tune.

- :mod:`.config`: the sweep config and its checks (:func:`load_sweep_config`);
- :mod:`.trial`: a run's training config (Hydra) and a trial's work (train or resume, evaluate, write);
- :mod:`.results`: the result files (``runs/*.json``, ``curves/*.csv``);
- :mod:`.progress`: the one progress display;
- :mod:`.engine`: the driver, :func:`run_sweep`.

Ray is imported only when a sweep schedules runs (the ``[sweep]`` extra).
"""

from .config import SweepConfig, SweepConfigError, load_sweep_config, sweep_config_from_dict
from .engine import SweepError, SweepSummary, run_sweep
from .results import trial_name

__all__ = ["SweepConfig", "SweepConfigError", "SweepError", "SweepSummary", "load_sweep_config", "run_sweep",
           "sweep_config_from_dict", "trial_name"]
