"""The pushtrack program: the command line, the predictor registry, the browser viewer, overlays, progress
and the paper's experiments, on top of the libraries ``predictors`` (prediction), ``sim`` (the pybullet
world) and ``tracker`` (tracking)."""
