"""The paper's experiments on our worlds: Fig. 9 (:mod:`~pushtrack.experiments.fig9`) and novel-object
transfer (:mod:`~pushtrack.experiments.transfer`)."""
