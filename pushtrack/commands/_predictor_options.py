"""The options that choose and set up a predictor, shared by ``pushtrack predict`` and ``pushtrack evaluate``."""

from __future__ import annotations

import argparse


def add_predictor_options(p: argparse.ArgumentParser) -> None:
    """``--predictor``, ``--model``, ``--with-physics``, ``--temperature``, ``--particles``, ``--physics-config``,
    ``--engine-config``."""
    p.add_argument("--predictor", required=True, metavar="NAME", help="physics, engine, static or poe")
    p.add_argument("--model", default=None, metavar="M.npz", help="poe: the model file (pushtrack learn)")
    p.add_argument("--with-physics", action="store_true",
                   help="poe: the Boltzmann expert replaces the learned global expert (eq. 20)")
    p.add_argument("--temperature", type=float, default=None, metavar="T",
                   help="poe --with-physics: the Boltzmann expert's log density is -E/(kT*T) (default: the"
                        " model's, from configs/predictors/poe.yaml when it was trained)")
    p.add_argument("--particles", type=int, default=None, metavar="N",
                   help="physics: particles per object (default: configs/predictors/physics.yaml, 256)")
    p.add_argument("--physics-config", default=None, metavar="YAML", help="physics: constants (default: shipped)")
    p.add_argument("--engine-config", default=None, metavar="YAML",
                   help="engine on imported trials: the imported world's constants and friction, replacing"
                        " configs/predictors/engine_imported.yaml's and the trial's own (docs/import.md)")
