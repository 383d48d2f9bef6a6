"""``ewb-mj statics``: the caliper's statics, run to equilibrium in the multibody model.

``ewb-mj statics-table`` runs the README's table: spindle force, motor current and
hold power against mu at 40 kN and 10 kN, and the capability envelope.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ewb_mj.cli.common import (
    UsageError,
    add_params_options,
    dumps,
    finite_float,
    params_from_args,
    prepare_out_dir,
    write_atomic,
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
    from ewb_mj.studies.statics import solve_statics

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
    from ewb_mj.model.reduced import (
        approach_limit_force_n,
        hold_limit_force_n,
        max_holdable_force_n,
        regularised_envelope_force_n,
        standstill_approach_limit_force_n,
    )
    from ewb_mj.studies.statics import solve_statics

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
    lines += ["", "## Capability envelope at 12 V (forward / backward, kN)", "",
              "closed loop: bring up, hold and bring back down (the controllers' envelope); approach: "
              "bring up with the disc turning (a constant 12 V stalls here); hold: keep once there (the "
              "screw sticks, eta_b); standstill: bring up with the disc at rest (the pads' static friction "
              "opposes the apply, mu_s = static_friction_ratio mu); without stick: the envelope of the "
              "regularised screw before the model had stick.", "",
              "| mu | closed loop | approach | hold | standstill approach | without stick |",
              "|---|---|---|---|---|---|"]
    envelope = []
    for mu in env_mu:
        m = float(mu)
        row = {"mu": m}
        cells = []
        for key, fn in (("closed_loop", max_holdable_force_n), ("approach", approach_limit_force_n),
                        ("hold", hold_limit_force_n),
                        ("standstill_approach", lambda p, mu, d: standstill_approach_limit_force_n(
                            p, p.static_friction_ratio * mu, d)),
                        ("without_stick", regularised_envelope_force_n)):
            f_fwd, f_bwd = fn(params, m, "forward"), fn(params, m, "backward")
            row[f"{key}_forward_n"], row[f"{key}_backward_n"] = f_fwd, f_bwd
            cells.append(f"{f_fwd / 1e3:.1f} / {f_bwd / 1e3:.1f}")
        row["forward_n"], row["backward_n"] = row["closed_loop_forward_n"], row["closed_loop_backward_n"]
        envelope.append(row)
        lines.append(f"| {m:.1f} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    write_atomic(out / "statics.json", dumps({"statics": rows, "envelope": envelope}))
    write_atomic(out / "statics.md", text)
    print("\n".join(lines[-(len(env_mu) + 6):]))
    print(f"wrote {out / 'statics.md'} and {out / 'statics.json'}")
    return 0
