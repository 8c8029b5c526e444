"""The browser viewer: :mod:`~pushtrack.viewer.scene` reads what to draw into plain arrays,
:mod:`~pushtrack.viewer.server` draws it with viser."""
