"""Body models: the protocol, its Anny implementation and linear blend skinning."""

from clothlayer.body.anny_model import AnnyBody, load_body_model, posed_body_mesh
from clothlayer.body.protocol import BodyModel

__all__ = ["AnnyBody", "BodyModel", "load_body_model", "posed_body_mesh"]
