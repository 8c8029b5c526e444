"""The observation model: the object's pixels in a frame (segmentation), each particle's rendered silhouette
(silhouette), the object's visible creases (creases), and their agreement as a log-likelihood (likelihood)."""
