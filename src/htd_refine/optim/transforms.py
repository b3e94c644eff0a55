"""Re-export of :mod:`htd_refine.core.geometry` (root/camera transform maths now live in the lowest layer).

Kept so that ``from htd_refine.optim.transforms import incam_to_world`` keeps working.
"""
from ..core.geometry import *  # noqa: F401,F403
from ..core.geometry import __all__  # noqa: F401
