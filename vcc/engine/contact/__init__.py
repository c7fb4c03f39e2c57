"""Contact laws: one module per law, each a frozen self-validating parameter object and a pure numba kernel.

The laws are composed into one packed float64 parameter vector by :class:`vcc.engine.contact.model.ContactModel`
and evaluated by :func:`vcc.engine.contact.core.contact_force`, the single kernel that particle pairs, walls and the
cone all call (a wall is a partner of infinite radius).
"""
from .linear import LinearSpring
from .hertz import HertzMindlin
from .rolling import RollingResistance
from .damping import ViscousDamping, LocalDamping
from .model import ContactModel

__all__ = ["LinearSpring", "HertzMindlin", "RollingResistance", "ViscousDamping", "LocalDamping", "ContactModel"]
