"""``twin bench``: speed figures, each against a baseline measured in the same run.

One module per thing measured (:mod:`~twin.bench.cell` the physics cell against raw
``mj_step``, :mod:`~twin.bench.line` the calibrated line, :mod:`~twin.bench.parallel`
Ray, :mod:`~twin.bench.rl` the environment and training against Stable-Baselines3,
:mod:`~twin.bench.render` the video pipeline against the raw renderer) and one printer
(:mod:`~twin.bench.report`). This machine is shared and noisy: every figure is a median
of repeats, and ratios to the same-run baseline matter more than absolute times.
"""

__all__ = ["cell", "line", "parallel", "report", "rl", "render"]
