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


@pytest.fixture(scope="session", autouse=True)
def _one_ray_per_session():
    """Ray starts once, at the first test that fans out (a few seconds), and stays for the
    rest of the session; it stops when the session ends. Tests that look for their own
    child processes (the render tests' encoder) look for those by name, so Ray's processes
    among the children do not count."""
    yield
    import sys

    if "ray" in sys.modules and sys.modules["ray"].is_initialized():
        from twin.parallel import shutdown

        shutdown()



@pytest.fixture(scope="session")
def postgres_url():
    """The URL of a real PostgreSQL server: ``$TWIN_TEST_POSTGRES_URL`` (``.ci/run`` starts one), else one
    started here for the session (tests/pg_server.py). Without a server the test fails, unless
    ``TWIN_TEST_NO_POSTGRES=1`` says that none is expected (never in CI), where it skips."""
    from pg_server import NO_SERVER_VAR, URL_VAR, start, stop

    url = os.environ.get(URL_VAR)
    if url:
        yield url
        return
    if os.environ.get(NO_SERVER_VAR) == "1":
        pytest.skip(f"{NO_SERVER_VAR}=1: no PostgreSQL server expected")
    try:
        url, folder = start()
    except RuntimeError as exc:
        pytest.fail(f"{exc}; set {URL_VAR} to a server's URL, or {NO_SERVER_VAR}=1 where no server is expected")
    yield url
    stop(folder)


def pytest_collection_modifyitems(config, items):
    """Tests marked ``ray`` fan out on Ray: under pytest-xdist (``-n 2 --dist loadgroup``, the
    default run) they all go to one worker, so that one Ray starts for the session, not one
    per worker on a two-core machine."""
    for item in items:
        if item.get_closest_marker("ray") is not None:
            item.add_marker(pytest.mark.xdist_group("ray"))
