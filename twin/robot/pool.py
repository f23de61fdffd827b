"""The cell's fixed pool of products: where each one's parts are, and which products are free.

The composed cell has ``buffer.slots + product.in_flight`` products (one body with a free
joint per part, and the joins' welds), parked on the floor behind the cell; the model never
changes size. A cycle takes a parked product and poses its parts at their spawn frames;
once it leaves the cell (scrapped, or finished by the operator) it is parked again and goes
back to the end of the free list.
"""

from __future__ import annotations

import mujoco
import numpy as np
import numpy.typing as npt

from twin.cell.names import pool_prefix
from twin.errors import TwinError

__all__ = ["ProductPool"]


class _Product:
    """Indices of one pool product in the model: per part its qpos and dof addresses and geom,
    per join its equality."""

    __slots__ = ("index", "q", "v", "geom", "joins")

    def __init__(self, model: mujoco.MjModel, index: int, parts: tuple[str, ...], joins: tuple[str, ...]) -> None:
        prefix = pool_prefix(index)
        self.index = index
        self.q = {p: int(model.joint(prefix + p).qposadr[0]) for p in parts}
        self.v = {p: int(model.joint(prefix + p).dofadr[0]) for p in parts}
        self.geom = {p: int(model.geom(prefix + p).id) for p in parts}
        self.joins = {j: int(model.equality(prefix + j).id) for j in joins}


class ProductPool:
    """The pool products of one cell model, on the cell's ``data``.

    A product's coordinates are its parts' free-joint coordinates, 7 per part in part order:
    position [m] and unit quaternion (w, x, y, z). Methods that take ``data`` read or write
    another ``MjData`` of the same model (rendering replays); by default the cell's own.

    Args:
        model: the compiled cell.
        data: the cell's data.
        size: products in the pool.
        parts: the product's parts, in body order; the first is the base part.
        joins: the names of its welds.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, size: int, parts: tuple[str, ...],
                 joins: tuple[str, ...] = ()) -> None:
        self.model, self.data, self.size = model, data, size
        self.parts, self.base = tuple(parts), parts[0]
        self._products = [_Product(model, k, self.parts, tuple(joins)) for k in range(size)]
        self._free = list(range(size))

    def reset(self) -> None:
        """Every product free again (the cell's reset puts their coordinates back)."""
        self._free = list(range(self.size))

    @property
    def free(self) -> tuple[int, ...]:
        """Parked products, in the order they will be taken."""
        return tuple(self._free)

    # -- taking and parking ----------------------------------------------------
    def take(self) -> int:
        """The next parked product's index, now in use.

        Raises:
            TwinError: every product is in use.
        """
        if not self._free:
            raise TwinError(f"all {self.size} pool products are in use; empty the buffer before the next cycle")
        return self._free.pop(0)

    def put(self, index: int, poses: dict[str, tuple[npt.ArrayLike, float]]) -> None:
        """Pose product ``index``'s parts: part -> (position (3,) [m], yaw [rad] about z); all at rest."""
        p = self._products[index]
        for part, (pos, yaw) in poses.items():
            self._pose(p.q[part], pos, yaw)
        self.stop(index)

    def park(self, index: int) -> None:
        """Welds off, product ``index`` back in its parking spot at rest, and free."""
        for eq in self._products[index].joins.values():
            self.data.eq_active[eq] = 0
        self.set_qpos(index, self.parked_qpos(index))
        self.stop(index)
        self._free.append(index)

    def stop(self, index: int) -> None:
        """Product ``index``'s parts at rest (zero velocities)."""
        p, d = self._products[index], self.data
        for v in p.v.values():
            d.qvel[v : v + 6] = 0.0

    def _pose(self, q: int, pos: npt.ArrayLike, yaw: float) -> None:
        d = self.data
        d.qpos[q : q + 3] = pos
        d.qpos[q + 3 : q + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]

    # -- coordinates -----------------------------------------------------------
    def qpos(self, index: int, data: mujoco.MjData | None = None) -> np.ndarray:
        """Free-joint coordinates (7 n_parts,) of product ``index``."""
        p, d = self._products[index], self.data if data is None else data
        return np.concatenate([d.qpos[p.q[part] : p.q[part] + 7] for part in self.parts])

    def set_qpos(self, index: int, qpos: np.ndarray, data: mujoco.MjData | None = None) -> None:
        """Put product ``index`` at free-joint coordinates ``qpos`` (7 n_parts,)."""
        p, d = self._products[index], self.data if data is None else data
        for k, part in enumerate(self.parts):
            d.qpos[p.q[part] : p.q[part] + 7] = qpos[7 * k : 7 * k + 7]

    def parked_qpos(self, index: int) -> np.ndarray:
        """Free-joint coordinates (7 n_parts,) of product ``index`` in its parking spot (the model's qpos0)."""
        p, q0 = self._products[index], self.model.qpos0
        return np.concatenate([q0[p.q[part] : p.q[part] + 7] for part in self.parts])

    def position(self, index: int, part: str) -> np.ndarray:
        """World position (3,) [m] of ``part`` of product ``index`` (a copy)."""
        q = self._products[index].q[part]
        return self.data.qpos[q : q + 3].copy()

    def positions(self, index: int) -> tuple[np.ndarray, ...]:
        """World positions (3,) [m] of every part of product ``index``, in part order (copies)."""
        return tuple(self.position(index, part) for part in self.parts)

    def quat(self, index: int, part: str | None = None) -> np.ndarray:
        """Unit quaternion (4,) (w, x, y, z) of ``part`` (default: the base part) of product ``index`` (a view)."""
        q = self._products[index].q[part or self.base]
        return self.data.qpos[q + 3 : q + 7]

    def qposadr(self, index: int, part: str | None = None) -> int:
        """Address in ``qpos`` of ``part``'s (default: the base part's) free joint (position first)."""
        return self._products[index].q[part or self.base]

    def geoms(self, index: int) -> tuple[int, ...]:
        """Geom ids of product ``index``'s parts, in part order."""
        p = self._products[index]
        return tuple(p.geom[part] for part in self.parts)

    # -- the welds ---------------------------------------------------------------
    def engaged(self, index: int, join: str | None = None) -> bool:
        """Whether product ``index``'s weld ``join`` (default: all of them) is on."""
        joins = self._products[index].joins
        names = [join] if join is not None else list(joins)
        return bool(names) and all(bool(self.data.eq_active[joins[n]]) for n in names)

    def engage(self, index: int, join: str) -> None:
        """Switch product ``index``'s weld ``join`` on."""
        self.data.eq_active[self._products[index].joins[join]] = 1
