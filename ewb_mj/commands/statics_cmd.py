"""``ewb-mj statics``: the caliper's statics, run to equilibrium in the multibody model.

``ewb-mj statics-table`` runs the README's table: spindle force, motor current and
hold power against mu at 40 kN and 10 kN, and the capability envelope.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..reduced import max_holdable_force_n
from ..statics import DIRECTIONS, solve_statics
from .common import UsageError, add_params_options, dumps, finite_float, params_from_args, prepare_out_dir, write_atomic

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
    ("holdable", "holdable", "{}"),
    ("max_holdable_force_n", "max holdable force [N]", "{:.0f}"),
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
    t = sub.add_parser("statics-table", help="the README's statics table and capability envelope")
    t.add_argument("--out", type=Path, default=Path("out"), help="directory for statics.md and statics.json")
    add_params_options(t)
    t.set_defaults(func=run_table)


def _check(args: argparse.Namespace, force_range_n: float) -> None:
    if args.direction not in DIRECTIONS:
        raise UsageError(f"--direction: must be forward or backward, got {args.direction!r}")
    if not 0.0 <= args.mu <= 1.5:
        raise UsageError(f"--mu: must be in [0, 1.5], got {args.mu:g}")
    if not 0.0 < args.force <= force_range_n:
        raise UsageError(f"--force: must be in (0, {force_range_n:g}] N (the caliper's range), got {args.force:g}")


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    _check(args, params.force_sensor_range_n)
    result = solve_statics(params, args.mu, args.direction, args.force, model_path=args.model)
    if args.json:
        print(dumps(result))
        return 0
    print(f"statics: mu = {args.mu:g}, {args.direction} braking, requested {args.force:.0f} N")
    for key, label, fmt in TABLE_KEYS:
        if key in result:
            print(f"  {label:<30} {fmt.format(result[key])}")
    return 0


def run_table(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    out = prepare_out_dir(args.out)
    mus = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    rows = []
    lines = ["## Statics (multibody model run to equilibrium, forward braking, disc turning)", "",
             "| F_N [kN] | mu | spindle force [N] | analytic [N] | motor current [A] | hold power [W] | "
             "brake torque [N m] | holdable |", "|---|---|---|---|---|---|---|---|"]
    for force in (40e3, 10e3):
        for mu in mus:
            r = solve_statics(params, mu, "forward", force)
            rows.append(r)
            if r["holdable"]:
                lines.append(f"| {force / 1e3:.0f} | {mu:.1f} | {r['spindle_force_n']:.0f} | "
                             f"{r['analytic_spindle_force_n']:.0f} | {r['motor_current_a']:.2f} | "
                             f"{r['hold_power_w']:.2f} | {r['brake_torque_nm']:.0f} | yes |")
            else:
                lines.append(f"| {force / 1e3:.0f} | {mu:.1f} | - | - | - | - | - | no (max "
                             f"{r['max_holdable_force_n'] / 1e3:.1f} kN) |")
            print(lines[-1], flush=True)
    env_mu = np.round(np.linspace(0.0, 1.0, 11), 2)
    lines += ["", "## Capability envelope: largest holdable clamp force at 12 V", "",
              "| mu | forward [kN] | backward [kN] |", "|---|---|---|"]
    envelope = []
    for mu in env_mu:
        f_fwd = max_holdable_force_n(params, float(mu), "forward")
        f_bwd = max_holdable_force_n(params, float(mu), "backward")
        envelope.append({"mu": float(mu), "forward_n": f_fwd, "backward_n": f_bwd})
        lines.append(f"| {mu:.1f} | {f_fwd / 1e3:.1f} | {f_bwd / 1e3:.1f} |")
    text = "\n".join(lines) + "\n"
    write_atomic(out / "statics.json", dumps({"statics": rows, "envelope": envelope}))
    write_atomic(out / "statics.md", text)
    print("\n".join(lines[-(len(env_mu) + 4):]))
    print(f"wrote {out / 'statics.md'} and {out / 'statics.json'}")
    return 0
