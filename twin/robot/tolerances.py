"""How close is close enough: the tolerances of the physics cell's success checks.

An operation ends when the arm has settled **and** the product is where it
should be (:mod:`twin.robot.physics`); these are the "where it should be"
tolerances, in one place, each with its reason. The settle tolerances belong
to the routine and stay in :class:`twin.motion.params.MotionParams`
(``settle_q_tol`` 2 mrad, ``settle_qd_tol`` 0.05 rad/s, ``settle_timeout_s``
3 s), because the calibrated table's key hashes them with the motion.

These are not part of the table's key: changing one changes which cycles
count as scrapped, so a table swept with other tolerances would be stale
without its key saying so. Change them only together with a new sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SuccessTolerances"]


@dataclass(frozen=True)
class SuccessTolerances:
    """Tolerances of the success checks [m, deg]; the defaults are the cell's.

    "Measured" below is the largest value over delivered cycles of the default
    cell at SF 0.5, 1, 1.5, 2, 2.5 and 3, seeds 0-3 (24 cycles, 2026-12).
    """

    seat_xy_m: float = 0.002
    """The snap-fit engages (the join weld switches on) only when the pressed cap's
    centre is within this of the housing's axis, horizontally [m]: the seat the
    product's README gives for the snap-fit (assets/mjcf/parts/README.md); a cap
    further off sits on the housing's edge rather than on its face. Measured: 1.2 mm."""
    seat_z_m: float = 0.0015
    """...and its height above the housing's centre is within this of the seated
    35 mm [m] (the same README): the press aims 1.5 mm into the seat, so a cap
    that stopped higher was not pressed home. Measured: 0.06 mm."""
    joined_m: float = 0.002
    """A product counts as joined when the weld is on and the cap sits within this
    of its seated pose, in the housing's frame [m]: the seat's 2 mm, so that a cap
    that the (soft) weld holds but that has been pulled off its seat does not count."""
    jig_xy_m: float = 0.003
    """After ``pick_upstream`` the housing's centre is within this of the jig's
    seat, horizontally [m]. The jig's locating walls leave 4 mm a side
    (workcell.xml); under that, the housing came to rest in the pocket between
    the walls, where the cap's press aims. Measured: 0.7 mm."""
    cure_xy_m: float = 0.010
    """After ``glue`` the housing is within this of the cure plate's seat,
    horizontally [m]: as :attr:`slot_xy_m`, for the same creep of the held
    product across the pad on the transit from the dispenser. Measured: 2.2 mm."""
    slot_xy_m: float = 0.010
    """After ``place`` the housing is within this of its buffer slot's seat,
    horizontally [m]. The held product creeps across the pad under the
    centripetal load of the 4.4 rad cure-to-buffer transit, about 3 mm at SF 1
    and 9 mm at SF 3, whatever the friction or solver settings (docs/findings.md
    "Findings", soft-contact creep); 10 mm keeps the 50 mm housing on its 70 mm
    slot marker. Measured: 3.9 mm at SF 1, 8.6 mm at SF 2.5."""
    rest_z_m: float = 0.002
    """A housing at a seat (jig, cure plate, slot) has its centre within this of the
    seat site's height [m]. A seat site is the centre of a housing resting flat on
    the surface; one resting on a jig wall (16 mm above the plate) or on another
    part is far higher. Measured: 0.01 mm (contact penetration)."""
    upright_deg: float = 5.0
    """A housing at a seat stands upright: its z axis within this of vertical [deg].
    One resting on its bottom face is level, one that tipped over is at 90 deg or
    leans on a wall; 5 deg lies well between. Measured: 1.5 deg."""
    cap_in_cup_m: float = 0.003
    """After ``pick_component`` the cap's centre is within this of where it hangs
    from the cup (the TCP, less half the cap's height) [m]: the cap has not slid
    on the pad during the lift and the transit to the jig; it is then pressed
    within :attr:`seat_xy_m` of the housing's axis. Measured: 1.05 mm."""
