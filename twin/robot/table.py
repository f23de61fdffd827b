"""The calibrated cycle table: the physics backend swept over speed factors and seeds.

For each speed factor of a grid and each seed (which jitters the housing on
the infeed and picks the buffer slot), one cycle is run in MuJoCo and its
durations are stored: the working time before the place step (pick, join,
glue; the cure is added from the config when sampling, so changing it needs no
rebuild), the place step, and whether the product was scrapped.

Sampling a cycle at speed factor SF draws one seed's row and interpolates it
linearly in 1/SF between the two neighbouring grid points (motion time is
close to affine in 1/SF, so this is nearly exact); scrap is drawn with the
interpolated scrap frequency. So the calibrated backend keeps the physics'
spread and its scrap, not just its mean.

The table is stored as ``robot_cycles-<key>.npz``, where the key hashes the
cell MJCF, the motion parameters and the sweep. The default cell's table is
committed in ``assets/calibration/``; any other key is swept automatically
(about a minute on two cores) and written atomically to the user's cache
(``$TWIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/twin``, else ``~/.cache/twin``),
never into the source tree.
"""

from __future__ import annotations

import bisect
import dataclasses
import hashlib
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from twin.cell.compose import ASSETS, CELL_XML
from twin.errors import TwinError
from twin.motion.routine import (
    CELL_SF_MAX,
    CELL_SF_MIN,
    OP_CURE,
    OP_PLACE,
    OP_RECOVER,
    MotionParams,
)

__all__ = ["CycleTable", "TABLE_DIR", "SPEED_GRID", "SPEED_STEP", "SEEDS"]

TABLE_DIR = ASSETS.parent / "calibration"
SPEED_STEP = 0.1
"""Step of the sweep's speed factors."""
SPEED_GRID = tuple(float(x) for x in np.round(np.arange(CELL_SF_MIN, CELL_SF_MAX + 1e-4, SPEED_STEP), 3))
"""Speed factors of the sweep: the cell's physical range (``MotionParams.cell_sf_min``
.. ``cell_sf_max``, 0.5 .. 3.0) in steps of :data:`SPEED_STEP`, both ends included."""
SEEDS = 8
"""Cycles per speed factor; seed k also places into buffer slot k % 10."""
_FORMAT = 1


def _sweep_chunk(args: tuple[str, dict, list[float], int]) -> list[tuple[float, list]]:
    from twin.robot.physics import PhysicsCell

    mjcf, params, speeds, seeds = args
    cell = PhysicsCell(mjcf, MotionParams(**params))
    out = []
    for sf in speeds:
        rows = []
        for seed in range(seeds):
            cell.reset()
            report = cell.run_cycle(sf, np.random.default_rng(seed), seed % 10)
            ops = {op.name: op.duration_s for op in report.operations}
            pre = sum(d for name, d in ops.items() if name not in (OP_CURE, OP_PLACE, OP_RECOVER))
            if report.scrapped and OP_PLACE not in ops:
                rows.append((pre + ops.get(OP_RECOVER, 0.0), 0.0, 1.0, 0.0))
            else:
                place = ops[OP_PLACE] + ops.get(OP_RECOVER, 0.0)
                rows.append((pre, place, float(report.scrapped), 1.0))
        out.append((sf, rows))
    return out


_PHYSICS_FIELDS = (
    "opt.timestep", "opt.gravity", "opt.integrator", "opt.cone", "opt.impratio", "opt.noslip_iterations",
    "body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_gravcomp",
    "jnt_type", "jnt_range", "jnt_pos", "jnt_axis", "dof_armature", "dof_damping", "dof_frictionloss",
    "geom_type", "geom_size", "geom_pos", "geom_quat", "geom_friction", "geom_contype", "geom_conaffinity",
    "geom_condim", "geom_solref", "geom_solimp", "geom_margin", "geom_gap", "geom_priority",
    "site_pos", "site_quat", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange",
    "actuator_ctrlrange", "eq_data", "eq_solref", "qpos0",
)


def physics_fingerprint(model) -> str:
    """Hash of every model field that can change a cycle (geometry, inertia, contact,
    actuation, sites the routine aims at); cameras, lights and colours are left out,
    so editing a render setting does not trigger a new sweep."""
    h = hashlib.sha256()
    for name in _PHYSICS_FIELDS:
        obj = model
        for part in name.split("."):
            obj = getattr(obj, part)
        h.update(name.encode())
        h.update(np.ascontiguousarray(np.asarray(obj, dtype=float)).tobytes())
    return h.hexdigest()


class CycleTable:
    """Cycle durations sampled from the physics (see the module docstring).

    Arrays, (n_speeds, n_seeds): ``pre_s`` working time before the place step
    (without the cure) [s]; ``place_s`` the place step [s] (0 if scrapped before
    it); ``scrapped`` 0/1; ``cured`` 1 if the cycle reached the cure.
    """

    def __init__(self, speeds: np.ndarray, pre_s: np.ndarray, place_s: np.ndarray,
                 scrapped: np.ndarray, cured: np.ndarray, key: str) -> None:
        self.speeds = np.asarray(speeds, dtype=float)
        self.pre_s, self.place_s = np.asarray(pre_s, float), np.asarray(place_s, float)
        self.scrapped, self.cured = np.asarray(scrapped, float), np.asarray(cured, float)
        self.key = key
        # Plain Python lists: sampling is on the hot path of the calibrated line.
        self._u = [1.0 / s for s in self.speeds[::-1].tolist()]  # increasing
        self._pre = self.pre_s[::-1].tolist()
        self._place = self.place_s[::-1].tolist()
        self._cured = self.cured[::-1].tolist()
        self._scrap_rate = self.scrapped[::-1].mean(axis=1).tolist()
        self._scrap_rows = [np.flatnonzero(r).tolist() for r in self.scrapped[::-1]]
        self._ok_rows = [np.flatnonzero(r == 0).tolist() for r in self.scrapped[::-1]]
        self._n = self.pre_s.shape[1]
        mean_ct = (self.pre_s + self.place_s).mean(axis=1)
        self._mean_ct = mean_ct  # (n_speeds,), without cure

    # -- lookup ----------------------------------------------------------------
    def _bracket(self, sf: float) -> tuple[int, float]:
        u = 1.0 / sf
        i = bisect.bisect_right(self._u, u) - 1
        i = min(max(i, 0), len(self._u) - 2)
        w = (u - self._u[i]) / (self._u[i + 1] - self._u[i])
        return i, min(max(w, 0.0), 1.0)

    def sample(self, sf: float, rng: np.random.Generator) -> tuple[float, float, bool, bool]:
        """One cycle at ``sf``: (pre-place working time without cure [s], place [s],
        scrapped, reached the cure)."""
        i, w = self._bracket(sf)
        rate = (1.0 - w) * self._scrap_rate[i] + w * self._scrap_rate[i + 1]
        near = i if w < 0.5 else i + 1
        if rate > 0.0 and rng.random() < rate:
            rows = self._scrap_rows[near] or self._scrap_rows[i] or self._scrap_rows[i + 1]
            j = rows[int(rng.integers(len(rows)))]
            scrapped = True
        else:
            rows = self._ok_rows[near] or self._ok_rows[i] or self._ok_rows[i + 1]
            j = rows[int(rng.integers(len(rows)))] if len(rows) < self._n else int(rng.integers(self._n))
            scrapped = False
        pre = (1.0 - w) * self._pre[i][j] + w * self._pre[i + 1][j]
        place = (1.0 - w) * self._place[i][j] + w * self._place[i + 1][j]
        return pre, place, scrapped, self._cured[near][j] > 0.5

    def mean_cycle_time(self, sf: float, cure_s: float) -> float:
        """Mean robot cycle time [s] at ``sf`` (working time, cure included)."""
        i, w = self._bracket(sf)
        m = self._mean_ct[::-1]
        return float((1.0 - w) * m[i] + w * m[i + 1]) + cure_s

    def speed_for_cycle_time(self, ct: float, cure_s: float) -> float:
        """The speed factor whose mean cycle time is ``ct`` [s], clipped to the grid."""
        motion = np.asarray(self._mean_ct[::-1])  # by increasing 1/SF: increasing CT
        target = ct - cure_s
        if target <= motion[0]:
            return float(self.speeds[-1])
        if target >= motion[-1]:
            return float(self.speeds[0])
        i = int(np.searchsorted(motion, target)) - 1
        w = (target - motion[i]) / (motion[i + 1] - motion[i])
        u = (1.0 - w) * self._u[i] + w * self._u[i + 1]
        return float(1.0 / u)

    # -- storage ---------------------------------------------------------------
    @staticmethod
    def key_for(mjcf: Path, params: MotionParams) -> str:
        """Hash of the cell's physics (see :func:`physics_fingerprint`), the motion
        parameters (less the cure) and the sweep."""
        from twin.cell.load import load_cell_model

        h = hashlib.sha256()
        h.update(physics_fingerprint(load_cell_model(mjcf)).encode())
        h.update(dataclasses.replace(params, cure_s=0.0).digest().encode())
        h.update(repr((SPEED_GRID, SEEDS, _FORMAT)).encode())
        return h.hexdigest()[:16]

    @classmethod
    def path_for(cls, key: str, directory: Path | None = None) -> Path:
        """Where the table ``key`` lies: in ``directory`` when given; else the
        committed copy in :data:`TABLE_DIR` if there is one, else the user's cache
        (:func:`twin.io.cache_dir`, where a new sweep is written)."""
        name = f"robot_cycles-{key}.npz"
        if directory is not None:
            return Path(directory) / name
        shipped = TABLE_DIR / name
        if shipped.is_file():
            return shipped
        from twin.io import cache_dir

        return cache_dir() / "calibration" / name

    @classmethod
    def load_or_build(cls, mjcf: Path = CELL_XML, params: MotionParams | None = None,
                      directory: Path | None = None, progress=None) -> "CycleTable":
        """The table for this cell and these parameters, from disk or swept anew.

        A new sweep is written (atomically) to ``directory``, by default the
        user's cache folder, never into the source tree; ``progress`` is a
        callable given a one-line message before a sweep starts.
        """
        params = params or MotionParams()
        key = cls.key_for(mjcf, params)
        path = cls.path_for(key, directory)
        if path.is_file():
            try:
                with np.load(path) as z:
                    return cls(z["speeds"], z["pre_s"], z["place_s"], z["scrapped"], z["cured"], key)
            except (OSError, ValueError, KeyError):
                if path.parent == TABLE_DIR:
                    raise TwinError(f"the committed calibration table {path} is damaged; restore it with "
                                    f"`git checkout -- {path}`") from None
                # a damaged cache file is swept again below
        if progress:
            progress(f"sweeping the physics over {len(SPEED_GRID)} speed factors x {SEEDS} seeds for the "
                     f"calibrated backend's table (written to {path})")
        table = cls.build(mjcf, params, progress=progress is not None)
        from twin.io import write_bytes_atomic

        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, lambda f: np.savez(f, speeds=table.speeds, pre_s=table.pre_s,
                                                    place_s=table.place_s, scrapped=table.scrapped,
                                                    cured=table.cured))
        return table

    @classmethod
    def build(cls, mjcf: Path = CELL_XML, params: MotionParams | None = None,
              workers: int | None = None, progress: bool = False) -> "CycleTable":
        """Sweep the physics over ``SPEED_GRID`` x ``SEEDS`` (in parallel over the cores);
        ``progress`` shows a bar of speed factors done on a terminal."""
        from twin.progress import bar

        params = params or MotionParams()
        workers = workers or min(len(SPEED_GRID), os.cpu_count() or 1)
        jobs = [(str(mjcf), dataclasses.asdict(params), [sf], SEEDS) for sf in SPEED_GRID]
        results = []
        with bar(len(jobs), "physics sweep", unit="SF", progress=progress) as b:
            if workers == 1:
                for j in jobs:
                    results.append(_sweep_chunk(j))
                    b.update(1)
            else:
                with ProcessPoolExecutor(workers) as pool:
                    for r in pool.map(_sweep_chunk, jobs):
                        results.append(r)
                        b.update(1)
        by_speed = dict(item for chunk in results for item in chunk)
        rows = np.array([by_speed[sf] for sf in SPEED_GRID])  # (n_speeds, n_seeds, 4)
        if rows.shape != (len(SPEED_GRID), SEEDS, 4):
            raise TwinError("the physics sweep for the calibrated table came back incomplete")
        return cls(np.array(SPEED_GRID), rows[..., 0], rows[..., 1], rows[..., 2], rows[..., 3],
                   cls.key_for(mjcf, params))
