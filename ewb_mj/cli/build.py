"""``ewb-mj build``: regenerate ``models/`` and ``meshes/`` from the parameters."""

from __future__ import annotations

import argparse
from pathlib import Path

from ewb_mj.cli.common import add_params_options, params_from_args, prepare_out_dir

#: The repository root (as :data:`ewb_mj.model.mjcf.REPO_ROOT`; not imported from there, which loads MuJoCo).
REPO_ROOT = Path(__file__).resolve().parents[2]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="write models/ewb_caliper.xml, models/scene.xml and meshes/ from the parameters")
    p.add_argument("--root", type=Path, default=REPO_ROOT, help="directory that receives models/ and meshes/")
    add_params_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ewb_mj.model.mjcf import write_model_files

    params = params_from_args(args)
    root = prepare_out_dir(args.root)
    for path in write_model_files(params, root):
        print(path)
    return 0
