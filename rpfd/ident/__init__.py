"""Identification stage: choose whom to follow, learn their look online, re-identify them after loss.

Public API::

    from rpfd.ident import make_identifier
    ident = make_identifier(cfg, camera)      # cfg: IdentificationConfig (or None), camera: CameraModel
    target = ident.update(frame, tracks)      # FrameObservations, list[Track] (odom) -> TargetEstimate (base_link)
    ident.select(track_id); ident.reset()
"""

from rpfd.ident.appearance_model import AppearanceModel, normalize_feature
from rpfd.ident.config import IdentificationConfig
from rpfd.ident.identifier import IdentEvent, Identifier, IdentState, make_identifier

__all__ = [
    "AppearanceModel", "IdentEvent", "IdentState", "IdentificationConfig", "Identifier",
    "make_identifier", "normalize_feature",
]
