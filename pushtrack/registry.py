"""Predictors by name: the one place where a predictor is registered."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from predictors.errors import BadInput
from predictors.predictor import Predictor, StaticPredictor


def _physics(*, model_path: str | os.PathLike | None, with_physics: bool, **options: Any) -> Predictor:
    from predictors.physics import load_physics_config
    from predictors.rollout import PhysicsPredictor

    config = load_physics_config(options.pop("config_path", None))
    return PhysicsPredictor(config=config, n_particles=options.pop("n_particles", None))


def _engine(*, model_path: str | os.PathLike | None, with_physics: bool, **options: Any) -> Predictor:
    from sim.engine import EnginePredictor  # lazily: predictors never imports pybullet at module level

    return EnginePredictor(imported_config=options.pop("engine_config", None))


def _static(*, model_path: str | os.PathLike | None, with_physics: bool, **options: Any) -> Predictor:
    return StaticPredictor()


def _poe(*, model_path: str | os.PathLike | None, with_physics: bool, **options: Any) -> Predictor:
    from predictors.physics import load_physics_config
    from predictors.poe import PoEModel, PoEPredictor

    if model_path is None:
        raise BadInput("--model", "the poe predictor needs a model file (train one with pushtrack learn)")
    model = PoEModel.load(model_path)
    physics_config = load_physics_config(options.pop("config_path", None)) if with_physics else None
    settings = model.settings
    if options.get("n_particles") is not None:
        settings = settings.replace(n_particles=int(options.pop("n_particles")))
    if options.get("temperature") is not None:
        settings = settings.replace(temperature=float(options.pop("temperature")))
    return PoEPredictor(model, with_physics=with_physics, settings=settings, physics_config=physics_config)


# name → factory(model_path=..., with_physics=..., **options). The product of experts registers "poe" here.
PREDICTORS: dict[str, Callable[..., Predictor]] = {
    "physics": _physics,
    "engine": _engine,
    "static": _static,
    "poe": _poe,
}


def make_predictor(name: str, *, model_path: str | os.PathLike | None = None, with_physics: bool = False,
                   **options: Any) -> Predictor:
    """A predictor by name.

    Args:
        name: ``physics``, ``engine``, ``static`` (and whatever else is registered in PREDICTORS).
        model_path: a saved model (.npz) for learned predictors.
        with_physics: join the physics expert to a learned product of experts (eq. 20).
        options: predictor-specific options (physics: ``n_particles``, ``config_path``; engine:
            ``engine_config``, the imported world's constants).

    Raises:
        BadInput: an unknown name.
    """
    factory = PREDICTORS.get(name)
    if factory is None:
        raise BadInput("--predictor", f"unknown predictor {name!r}; known: {', '.join(PREDICTORS)}")
    options = {k: v for k, v in options.items() if v is not None}
    return factory(model_path=model_path, with_physics=with_physics, **options)
