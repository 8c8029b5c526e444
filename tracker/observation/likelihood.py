"""The observation model: how well each particle's rendered silhouette agrees with the observed one.

log p(z | x) = sharpness · IoU(S(x), O) over the pixels that are not hidden, where S(x) is the particle's
silhouette and O the object's pixels in the frame. Pixels hidden by the arm or finger are left out of
both the intersection and the union, so occlusion neither confirms nor contradicts a particle; a frame
without any object pixels gives every particle the same likelihood (no information).

With ``creases``, the object's internal edges add their chamfer term (tracker/observation/creases.py):
log p(z | x) = sharpness · IoU − weight · mean crease distance to the frame's edges.
With ``shading``, the spread of brightness over each visible plane of the object adds its term
(tracker/observation/shading.py): − weight · mean absolute deviation from the plane's mean grey level.
"""

from __future__ import annotations

import numpy as np

from tracker.observation.creases import CreaseLikelihood
from tracker.observation.segmentation import Observation
from tracker.observation.shading import ShadingLikelihood
from tracker.observation.silhouette import SilhouetteRenderer


class SilhouetteLikelihood:
    """IoU likelihood of particle poses against an :class:`Observation`.

    Args:
        renderer: draws the object's silhouette.
        sharpness: log-likelihood gained per unit of IoU (higher trusts the image more).
        creases: the internal-edge term, used for observations that carry ``edge_distance``; None: without it.
        shading: the shading term, used for observations that carry ``brightness``; None: without it.
    """

    def __init__(self, renderer: SilhouetteRenderer, *, sharpness: float,
                 creases: CreaseLikelihood | None = None, shading: ShadingLikelihood | None = None) -> None:
        self.renderer = renderer
        self.sharpness = float(sharpness)
        self.creases = creases
        self.shading = shading

    def iou(self, T_world_object: np.ndarray, observation: Observation) -> np.ndarray:
        """Visible-pixel IoU of each pose's silhouette with the observed silhouette.

        Args:
            T_world_object: array, shape (N, 4, 4).

        Returns:
            array, shape (N,), in [0, 1].
        """
        n = len(T_world_object)
        visible = ~observation.unknown
        observed = observation.object_mask & visible
        n_observed = int(observed.sum())
        roi = self.renderer.bounds(T_world_object)
        if roi is None:
            return np.zeros(n)
        x0, y0, w, h = roi
        silhouettes = self.renderer.render_batch(T_world_object, roi).reshape(n, -1).view(bool)
        obs_roi = observed[y0:y0 + h, x0:x0 + w].reshape(-1)
        vis_roi = visible[y0:y0 + h, x0:x0 + w].reshape(-1)
        inter = np.count_nonzero(silhouettes & obs_roi, axis=1)
        drawn = np.count_nonzero(silhouettes & vis_roi, axis=1)
        union = drawn + n_observed - inter
        return np.where(union > 0, inter / np.maximum(union, 1), 0.0)

    def log_likelihood(self, T_world_object: np.ndarray, observation: Observation) -> np.ndarray:
        """log p(observation | pose) up to a constant.

        Args:
            T_world_object: array, shape (N, 4, 4).

        Returns:
            array, shape (N,); all zeros for an uninformative frame.
        """
        return self.log_likelihood_and_iou(T_world_object, observation)[0]

    def log_likelihood_and_fit(self, T_world_object: np.ndarray, observation: Observation
                               ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`log_likelihood` and a fit without the crease term: the IoU plus the shading term over the
        sharpness (IoU units). One rendering.

        Returns:
            Two arrays, shape (N,) each; zeros for an uninformative frame.
        """
        iou, creases, shading = self._terms(T_world_object, observation)
        return self.sharpness * iou + creases + shading, iou + shading / self.sharpness

    def log_likelihood_and_iou(self, T_world_object: np.ndarray, observation: Observation
                               ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`log_likelihood` and :meth:`iou` of the same poses, from one rendering.

        Returns:
            Two arrays, shape (N,) each; zeros for an uninformative frame.
        """
        iou, creases, shading = self._terms(T_world_object, observation)
        return self.sharpness * iou + creases + shading, iou

    def _terms(self, T_world_object: np.ndarray, observation: Observation
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The IoU, the crease term and the shading term (nats; 0 without them), arrays of shape (N,); all
        zeros for an uninformative frame."""
        zeros = np.zeros(len(T_world_object))
        if not observation.informative:
            return zeros, zeros, zeros
        iou = self.iou(T_world_object, observation)
        creases = shading = zeros
        if self.creases is not None and observation.edge_distance is not None:
            creases = self.creases.log_likelihood(T_world_object, observation.edge_distance, observation.unknown)
        if self.shading is not None and observation.brightness is not None:
            shading = self.shading.log_likelihood(T_world_object, observation.brightness, observation.object_mask,
                                                  observation.unknown)
        return iou, creases, shading
