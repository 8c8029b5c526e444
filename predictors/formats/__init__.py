"""pushtrack's file formats, one module per file, each with a writer and a reader that raises BadInput naming
the file:

- ``trial``: the trial directory (meta.json, object.obj, finger.txt, object.txt, joints.txt);
- ``tum``: TUM trajectories (predictions, tracks, finger.txt, object.txt);
- ``video``: a trial's video.mp4, and the tracker's overlay;
- ``camera``: the calibration file of ``pushtrack track --camera C.json``;
- ``samples``: ``<prediction>.samples.npz``, trajectories drawn from a predictor;
- ``particle_log``: the tracker's ``--particles-log P.npz``, read by the viewer;
- ``confidence``: the tracker's ``TRACK.txt.confidence.txt``.

The .npz files are read by :func:`predictors.io.read_npz` (never with pickles).
"""
