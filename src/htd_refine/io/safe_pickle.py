"""Re-export of :mod:`htd_refine.core.safe_pickle` (the restricted unpickler now lives in the lowest layer).

Kept so that ``from htd_refine.io.safe_pickle import safe_load`` keeps working.
"""
from ..core.safe_pickle import *  # noqa: F401,F403
from ..core.safe_pickle import __all__  # noqa: F401
from ..core.safe_pickle import SAFE_GLOBALS, _load_stream  # noqa: F401
