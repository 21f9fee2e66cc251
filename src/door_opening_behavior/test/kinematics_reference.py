"""An independent, slow reference for the straight-drive prediction (test helper).

It walks the straight line in small steps, solving the IK at each step by continuity with the
previous solution (the model's `inverse(..., near=...)`), and refines the step where the chain
fails (workspace exit, door stop, travel end, re-closing) by bisection. Nothing of the closed form
is used, so an error in it cannot hide here.
"""

from __future__ import annotations

import math


def _jump(a: float, b: float) -> bool:
    """A step of theta3 this large means the IK flipped to the mirrored branch."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) > 0.5


def walk_straight(model, theta3_0: float, gamma: float, step_m: float = 1e-3,
                  max_travel_m: float = 6.0):
    """(max_opening, travel_m, reason) with reason in exit | stop | end | close | none."""
    x0, y0, phi = model.start_pose(theta3_0, gamma)
    cap = model.stop_angle_rad if model.kind == 'door' else model.travel_m

    def at(s, near):
        return model.inverse(x0 - s * math.sin(gamma), y0 + s * math.cos(gamma), phi, near=near)

    def failed(sol):
        if sol is None:
            return 'exit'
        if sol[0] > cap:
            return 'stop' if model.kind == 'door' else 'end'
        if sol[0] < -1e-9:
            return 'close'
        return None

    near = (0.0, theta3_0)
    # With theta4 just past +-90 deg the start dips the door into its frame only over the first
    # ~2 a |cos theta4| of travel (0.45 mm at 0.03 deg past 90) before it swings open; a fixed
    # step can jump that dip and report an opening the shut door never gets to. theta1 along
    # the dip is a parabola, so halving the first step from step_m/2 always lands a probe where
    # it is at least 3/4 of its depth. Tighter threshold than `failed`: IK noise is ~1e-15 here.
    probe = step_m
    for _ in range(40):
        probe *= 0.5
        sol = at(probe, near)
        if sol is not None and sol[0] < -1e-12 and not _jump(sol[1], near[1]):
            return 0.0, 0.0, 'close'
    best, best_s, s = 0.0, 0.0, 0.0
    while s < max_travel_m:
        s_next = s + step_m
        sol = at(s_next, near)
        reason = failed(sol)
        # A jump between the two branches near the workspace boundary counts as an exit.
        if reason is None and _jump(sol[1], near[1]):
            reason = 'exit'
        if reason is not None:
            lo, hi, lo_sol = s, s_next, near
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                m_sol = at(mid, lo_sol)
                if failed(m_sol) is None and not _jump(m_sol[1], lo_sol[1]):
                    lo, lo_sol = mid, m_sol
                else:
                    hi = mid
            hi_sol = at(hi, lo_sol)
            reason = failed(hi_sol) or ('exit' if _jump(hi_sol[1], lo_sol[1]) else reason)
            if lo_sol[0] > best:
                best, best_s = lo_sol[0], lo
            if reason == 'stop' or reason == 'end':
                best, best_s = cap, lo
            return best, best_s, reason
        if sol[0] > best:
            best, best_s = sol[0], s_next
        near, s = sol[:2], s_next
    return best, best_s, 'none'
