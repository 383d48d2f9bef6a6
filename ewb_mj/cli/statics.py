"""``ewb-mj statics``: the caliper's statics, run to equilibrium in the multibody model."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ewb_mj.cli.common import (
    UsageError,
    add_params_options,
    dumps,
    finite_float,
    params_from_args,
)
from ewb_mj.loop.scenarios import DIRECTIONS

TABLE_KEYS = (
    ("clamp_force_n", "clamp force [N]", "{:.0f}"),
    ("spindle_force_n", "spindle force [N]", "{:.1f}"),
    ("analytic_spindle_force_n", "analytic spindle force [N]", "{:.1f}"),
    ("motor_torque_nm", "motor torque [N m]", "{:.4f}"),
    ("motor_current_a", "motor current [A]", "{:.3f}"),
    ("hold_power_w", "hold power [W]", "{:.2f}"),
    ("pad_friction_ratio", "pad friction ratio [-]", "{:.5f}"),
    ("brake_torque_nm", "brake torque [N m]", "{:.1f}"),
    ("ramp_forward_force_n", "forward flank force [N]", "{:.1f}"),
    ("ramp_backward_force_n", "backward flank force [N]", "{:.1f}"),
    ("max_penetration_m", "max penetration [m]", "{:.3g}"),
    ("caliper_deflection_m", "caliper deflection [m]", "{:.4g}"),
    ("wedge_position_m", "wedge position x_W [m]", "{:.4g}"),
    ("clamp_stiffness_n_per_m", "clamp stiffness [N/m]", "{:.4g}"),
    ("least_hold_current_a", "least holding current [A]", "{:.3f}"),
    ("least_hold_power_w", "least holding power [W]", "{:.2f}"),
    ("holdable", "holdable", "{}"),
    ("max_holdable_force_n", "max holdable force [N]", "{:.0f}"),
    ("approach_limit_force_n", "approach limit [N]", "{:.0f}"),
    ("hold_limit_force_n", "hold limit [N]", "{:.0f}"),
    ("standstill_approach_limit_force_n", "standstill approach limit [N]", "{:.0f}"),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("statics", help="statics at one operating point, run to equilibrium in MuJoCo")
    p.add_argument("--mu", type=finite_float, default=0.4, help="pad/disc friction coefficient, 0 to 1.5")
    p.add_argument("--direction", default="forward", help="forward | backward")
    p.add_argument("--force", type=finite_float, default=10e3, help="clamp force to hold, N")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", type=Path, default=None, metavar="FILE.xml",
                   help="MJCF file to simulate (default: the model built from the parameters)")
    add_params_options(p)
    p.set_defaults(func=run)


def _check(args: argparse.Namespace, force_range_n: float) -> None:
    if args.direction not in DIRECTIONS:
        raise UsageError(f"--direction: must be forward or backward, got {args.direction!r}")
    if not 0.0 <= args.mu <= 1.5:
        raise UsageError(f"--mu: must be in [0, 1.5], got {args.mu:g}")
    if not 0.0 < args.force <= force_range_n:
        raise UsageError(f"--force: must be in (0, {force_range_n:g}] N (the caliper's range), got {args.force:g}")


def run(args: argparse.Namespace) -> int:
    from ewb_mj.studies.statics import solve_statics

    params = params_from_args(args)
    _check(args, params.force_sensor_range_n)
    result = solve_statics(params, args.mu, args.direction, args.force, model_path=args.model)
    if args.json:
        print(dumps(result))
    else:
        print(f"statics: mu = {args.mu:g}, {args.direction} braking, requested {args.force:.0f} N")
        for key, label, fmt in TABLE_KEYS:
            if key in result:
                print(f"  {label:<30} {fmt.format(result[key])}")
    if not result.get("settled", True):
        # The figures above belong to no equilibrium: an error, as a diverged run is.
        sys.stdout.flush()
        sys.stderr.write(f"ewb-mj statics: error: did not settle at {args.force:g} N (mu = {args.mu:g}, "
                         f"{args.direction}); the figures are not an equilibrium\n")
        return 3
    return 0
