"""The run's sources of randomness, each on a stream of its own (common random numbers).

A run has one generator (``default_rng(seed)``, or ``default_rng([seed, k])`` for episode k);
the sources listed in :data:`STREAMS` draw from children of its seed sequence instead, so that
what one source draws never shifts another's draws. The line (:mod:`twin.line.sim`), the
calibrated backend (the robot's spread) and the validation replay use them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STREAMS", "source_stream"]

STREAMS = {"human": 0, "stoppages": 1, "robot_spread": 2}
"""The sources of randomness that draw from a stream of their own: name -> child index of the
run's seed sequence. The robot (the backend's draws) keeps the run's generator itself; its
cycle-to-cycle spread (``robot.ct_variability``, the calibrated backend's) draws from
``robot_spread``, so that with the spread at 0 nothing else moves."""


def source_stream(rng: np.random.Generator, source: str) -> np.random.Generator:
    """The generator of ``source`` (:data:`STREAMS`) in a run whose generator is ``rng``:
    child ``STREAMS[source]`` of ``rng``'s seed sequence, as ``SeedSequence.spawn`` numbers
    its children, made without advancing ``rng`` or its seed sequence. So the operator's
    variability and the stoppages are the same draws, in the same order, whatever the
    robot does (common random numbers), and the robot's draws stay on ``rng``, where they
    have always been. A generator not made from a seed sequence is shared by every source."""
    seq = getattr(rng.bit_generator, "seed_seq", None)
    if not isinstance(seq, np.random.SeedSequence):
        return rng
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, STREAMS[source]), pool_size=seq.pool_size)
    return np.random.Generator(type(rng.bit_generator)(child))
