"""pushtrack's shipped configuration (installed as the package ``pushtrack_configs``): world profiles,
objects, the scene, predictor constants, tracking settings and experiments, as YAML.

Read a file through ``predictors.io.config_path("worlds", "real.yaml")``.
"""
