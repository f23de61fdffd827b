import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from twin.robot.physics import PhysicsCell


@pytest.fixture(scope="session")
def shared_cell() -> PhysicsCell:
    """One physics cell for tests that reset it first; building the path caches costs ~0.2 s."""
    return PhysicsCell()


@pytest.fixture
def cell(shared_cell: PhysicsCell) -> PhysicsCell:
    shared_cell.reset()
    return shared_cell


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.fixture(scope="session")
def calibrated():
    from twin.config import load_config
    from twin.robot.backends import CalibratedBackend

    return CalibratedBackend(load_config())
