"""``ewb-mj design``: the state-feedback design and its closed loop against mu.

Prints the Riccati and Kalman gains of the PI state feedback (designed on the
reduced model at mu = 1) and, for the design without the outer PI loop, the
closed loop's static gain clamp force / reference and its spectral radius
against mu (observer included): the paper's Fig. 14 as numbers.
"""

from __future__ import annotations

import argparse

import numpy as np

from ewb_mj.cli.common import add_params_options, params_from_args
from ewb_mj.files import dumps


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="state-feedback design: gains, closed-loop static gain against mu")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_params_options(p)
    p.set_defaults(func=run, uses_mujoco=False)


def run(args: argparse.Namespace) -> int:
    from ewb_mj.controllers.state_feedback import closed_loop_static_gain, design_state_feedback

    params = params_from_args(args)
    mus = np.round(np.linspace(0.0, 1.0, 11), 2)
    out = {"mu": mus.tolist()}
    for name, integral in (("no_pi", False), ("pi", True)):
        design = design_state_feedback(params, integral=integral)
        gain = closed_loop_static_gain(params, design, mus)
        out[name] = {
            "riccati_gain": design.K.tolist(),
            "integral_gain_v_per_n_s": design.k_integral,
            "kalman_gain": design.L.tolist(),
            "static_gain": gain[:, 0].tolist(),
            "spectral_radius": gain[:, 1].tolist(),
        }
    if args.json:
        print(dumps(out))
        return 0
    units = ("V/m", "V s/m", "V/rad", "V s/rad", "V/A")
    states = ("x_W", "v_W", "theta_M", "omega_M", "i_M")
    print("State feedback, designed on the reduced model at mu = 1 (sample time 0.1 ms)")
    for name, label in (("no_pi", "without PI"), ("pi", "with PI (the integral on the force error)")):
        gains = ", ".join(f"{k:.4g} {u} ({x})" for k, u, x in zip(out[name]["riccati_gain"], units, states,
                                                                  strict=True))
        print(f"  {label}: Riccati gain K = {gains}")
    print(f"  with PI: integral gain k_i = {out['pi']['integral_gain_v_per_n_s']:.4g} V/(N s)")
    print()
    print("| mu | static gain, no PI | spectral radius, no PI | static gain, with PI | spectral radius, with PI |")
    print("|---|---|---|---|---|")
    for i, mu in enumerate(mus):
        print(f"| {mu:.1f} | {out['no_pi']['static_gain'][i]:.4f} | {out['no_pi']['spectral_radius'][i]:.5f} | "
              f"{out['pi']['static_gain'][i]:.4f} | {out['pi']['spectral_radius'][i]:.5f} |")
    return 0
