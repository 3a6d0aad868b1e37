"""uqspline: uncertainty quantification for friction-induced instability of spline-coupled rotors.

The deterministic model follows Dai et al., Mechanism and Machine Theory 181 (2023) 105200.
``load_rig`` reads a rig file; ``forward`` evaluates it over a table of parameter samples;
``load_study`` / ``run_study`` / ``study_status`` read, run and count a study file. The layout
of the package is in ``docs/architecture.md``.
"""
__version__ = "0.1.0"

from uqspline.rig import Rig, RigError, load_rig  # noqa: E402
from uqspline.forward import forward  # noqa: E402
from uqspline.studies import load_study, run_study, study_status  # noqa: E402

__all__ = ["Rig", "RigError", "load_rig", "forward", "load_study", "run_study", "study_status", "__version__"]
