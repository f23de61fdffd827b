import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from twin.robot.physics import PhysicsCell


@pytest.fixture(scope="session")
def shared_cell() -> PhysicsCell:
    """One physics cell for tests that reset it first; building the path caches costs ~0.2 s.
    It has the paper's process window (twin/configs/paper.toml), so that no speed makes
    a defect: the tests of motion and placement; tests/test_consequences.py builds its own."""
    from twin.config import PAPER_CONFIG, load_config

    return PhysicsCell(process=load_config(PAPER_CONFIG).process)


@pytest.fixture
def cell(shared_cell: PhysicsCell) -> PhysicsCell:
    shared_cell.reset()
    return shared_cell


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.fixture(scope="session")
def calibrated():
    from twin.config import PAPER_CONFIG, load_config
    from twin.robot.backends import CalibratedBackend

    return CalibratedBackend(load_config(PAPER_CONFIG))  # the paper's case study, no defect at any speed


@pytest.fixture(autouse=True)
def _no_ray_between_tests():
    """A test that started Ray (a sweep, a study, --seeds) stops it when it ends, so that no
    test sees another's Ray processes among its children (the render tests check that a
    killed encoder leaves no child behind, and kill children they find)."""
    yield
    import sys

    if "ray" in sys.modules and sys.modules["ray"].is_initialized():
        from twin.parallel import shutdown

        shutdown()
