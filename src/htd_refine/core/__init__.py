"""The lowest layer of htd-refine: imports nothing else from the package.

* :mod:`htd_refine.core.errors` — :class:`InputError` / :class:`OutputError` (bad input / unusable output path);
* :mod:`htd_refine.core.geometry` — rotation and root/camera transform maths (torch or NumPy);
* :mod:`htd_refine.core.safe_pickle` — the restricted unpickler and the joblib container parser;
* :mod:`htd_refine.core.device` — the ``--device`` check;
* :mod:`htd_refine.core.stature` — the accepted range of a user-given standing height (``--height``);
* :mod:`htd_refine.core.cue_gates` — the names of the cue gates (``--cue-gate``) and the default one;
* :mod:`htd_refine.core.lazy` — a package's names resolved on first use (PEP 562), so importing it loads no torch.

Layers above (conventions/sequence < body < io < cues < optim < ... < commands) import these from here
(one address each: there are no re-exports elsewhere).
"""
