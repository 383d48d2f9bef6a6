"""``ewb-mj params``: print the parameter set (SI units in the key names)."""

from __future__ import annotations

import argparse
import sys

from ewb_mj.cli.common import add_params_options, params_from_args
from ewb_mj.files import dumps, write_atomic
from ewb_mj.model.params import PLAUSIBLE_RANGES, BrakeParameters


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("params", help="print the parameter set")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--template", metavar="FILE.toml", nargs="?", const="-",
                   help="write a commented TOML of the set to FILE (or stdout) to start from")
    add_params_options(p)
    p.set_defaults(func=run, uses_mujoco=False)


def toml_template(params: BrakeParameters) -> str:
    docs = BrakeParameters.field_docs()
    lines = ["# ewb-mj parameter file: any subset of these fields overrides the nominal set.",
             "# SI units, as in each field's name. Use with --params FILE.toml.", ""]
    for name, value in params.to_dict().items():
        plausible = ""
        if name in PLAUSIBLE_RANGES:
            low, high, unit, _ = PLAUSIBLE_RANGES[name]
            plausible = f" (plausible: {low:g} to {high:g} {unit})"
        lines.append(f"# {docs[name]}{plausible}")
        lines.append(f'{name} = "{value}"' if isinstance(value, str) else f"{name} = {value!r}")
        lines.append("")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    if args.template is not None:
        text = toml_template(params)
        if args.template == "-":
            sys.stdout.write(text)
        else:
            write_atomic(args.template, text)
        return 0
    if args.json:
        print(dumps(params.to_dict()))
        return 0
    docs = BrakeParameters.field_docs()
    width = max(len(k) for k in docs)
    for name, value in params.to_dict().items():
        print(f"{name:<{width}}  {value!s:<14}  {docs[name]}")
    return 0
