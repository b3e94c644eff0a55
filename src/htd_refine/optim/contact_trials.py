"""The soft contact term's rejected opt-ins (issue 21, rounds 6–7), out of the public :class:`ContactEnergyConfig`.

Each was measured and rejected (docs/optimizer.md, rounds 6 and 7); they stay so that the benchmarks reproduce those
negatives (``benchmarks/feet_contact_energy.py``'s and ``feet_heldout.py --contact-spec``'s ``@FIELD=VALUE``, e.g.
``on@refit_max_rms=0.03``, build a :class:`ContactTrials`). The library reads them with ``getattr(cfg, name, None)``,
so a plain :class:`ContactEnergyConfig` behaves as each field's None (off).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .energy_contact import ContactEnergyConfig
from .trials import as_trials, trial_fields


@dataclass
class ContactTrials(ContactEnergyConfig):
    """:class:`ContactEnergyConfig` plus the rejected opt-ins (module docstring); None: off (as without them)."""

    #: the LM's ``ftol`` while the term is on (None: the solver's, 1e-6; round 6, a negative: 1e-4 stops sooner at
    #: other figures; ``radial_curvature`` is the fix for the slow convergence)
    lm_ftol: Optional[float] = None
    #: the largest rms (m) of the init fit's inliers for the term's ground part to run (None: any; round 6, a
    #: negative): 5 of 143 dev-pool fits scatter by 6–21 cm (TRAM-like, camera from the roots), but dropping their
    #: ground part let more feet into the floor (docs/optimizer.md)
    ground_max_rms: Optional[float] = None
    #: the largest rms (m) of the *refit's* inliers (pass 1's feet, ``ground_refit``) for pass 2's ground part to
    #: run (None: any; round 7): where the solved planted feet lie on no one plane (TRAM-like, camera from the
    #: roots: 3–4 cm rms), pulling them onto a tilted best fit sank them by 3 cm on the metric's plane; there
    #: pass 2 keeps the velocity part only and the post-processing's ground does the rest
    refit_max_rms: Optional[float] = None
    #: the refit's own tilt limit (degrees; None: ``ground_tilt_deg``; round 7): the refit to pass 1's feet falls
    #: back to a level plane beyond it, the init's fit (and so p) keeps ``ground_tilt_deg``
    refit_tilt_deg: Optional[float] = None
    #: issue 21, round 11 (not the contact term's, but read from here so that every feet benchmark's contact spec
    #: can set it, e.g. ``off@reg_target_sigma=2.0``): E_reg's target low-passed by a Gaussian of this many frames
    #: (:mod:`.reg_target`; the solve still starts at the init). None: the paper's target, the init itself
    reg_target_sigma: Optional[float] = None
    #: issue 21, round 11 (read from here as ``reg_target_sigma``): λ_reg times the acceleration cue's jerk power
    #: over the init's, at most 1 (:func:`.reg_target.reg_scale`); ``"pose"``: on θ only (Γ, τ keep the paper's);
    #: ``"legs"``: on the legs' θ only (``reg_target.LEG_JOINTS``). None: the paper's λ_reg
    reg_adapt: Optional[object] = None


#: the fields only :class:`ContactTrials` has
TRIAL_FIELDS = trial_fields(ContactTrials)


def with_trials(cfg: ContactEnergyConfig) -> ContactTrials:
    """``cfg`` as a :class:`ContactTrials` (its trial fields None unless it is one already)."""
    return as_trials(cfg, ContactTrials)
