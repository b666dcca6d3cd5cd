"""Deprecated: the old home of the studies, kept for one release as aliases.

``omnihinf.studies.X`` is the module that moved; importing it warns
(``DeprecationWarning``) and gives the new module itself (the same object):

========================================  =========================================
old                                       new
========================================  =========================================
``omnihinf.studies.reproduce``            :mod:`omnihinf.experiments.reproduce`
``omnihinf.studies.compare``              :mod:`omnihinf.experiments.compare`
``omnihinf.studies.compare_catalogue``    :mod:`omnihinf.experiments.compare_catalogue`
``omnihinf.studies.compare_tables``       :mod:`omnihinf.experiments.compare_tables`
``omnihinf.studies.montecarlo``           :mod:`omnihinf.experiments.montecarlo`
``omnihinf.studies.sweep``                :mod:`omnihinf.experiments.sweep`
``omnihinf.studies.certify``              :mod:`omnihinf.experiments.certify`
``omnihinf.studies.points``               :mod:`omnihinf.experiments.points`
``omnihinf.studies.plotting``             :mod:`omnihinf.plotting`
``omnihinf.studies.report``               :mod:`omnihinf.presentation.report`
``omnihinf.studies.report_figs``          :mod:`omnihinf.presentation.report_figs`
``omnihinf.studies.animate``              :mod:`omnihinf.presentation.animate`
``omnihinf.studies.sweep_report``         :mod:`omnihinf.presentation.sweep_report`
``omnihinf.studies.identify_report``      :mod:`omnihinf.presentation.identify_report`
``omnihinf.studies.dist``                 :mod:`omnihinf.runtime.dist`
``omnihinf.studies.workers``              :mod:`omnihinf.runtime.workers`
``omnihinf.studies.bench``                :mod:`omnihinf.bench`
========================================  =========================================
"""

from __future__ import annotations

import importlib
import sys
import warnings

#: Old module name -> the module it moved to.
MOVED = {
    "reproduce": "omnihinf.experiments.reproduce",
    "compare": "omnihinf.experiments.compare",
    "compare_catalogue": "omnihinf.experiments.compare_catalogue",
    "compare_tables": "omnihinf.experiments.compare_tables",
    "montecarlo": "omnihinf.experiments.montecarlo",
    "sweep": "omnihinf.experiments.sweep",
    "certify": "omnihinf.experiments.certify",
    "points": "omnihinf.experiments.points",
    "plotting": "omnihinf.plotting",
    "report": "omnihinf.presentation.report",
    "report_figs": "omnihinf.presentation.report_figs",
    "animate": "omnihinf.presentation.animate",
    "sweep_report": "omnihinf.presentation.sweep_report",
    "identify_report": "omnihinf.presentation.identify_report",
    "dist": "omnihinf.runtime.dist",
    "workers": "omnihinf.runtime.workers",
    "bench": "omnihinf.bench",
}


def alias(old: str):
    """Warn that ``omnihinf.studies.<old>`` moved and put the new module in its place.

    Called by each alias module; ``sys.modules`` then holds the new module under the old
    name too, so ``from omnihinf.studies.<old> import name`` (private names included) and
    ``mock.patch("omnihinf.studies.<old>.name")`` act on the module that moved.
    """
    new = MOVED[old]
    warnings.warn(
        f"omnihinf.studies.{old} moved to {new}; the old name is removed in the next release",
        DeprecationWarning,
        stacklevel=3,
    )
    module = importlib.import_module(new)
    sys.modules[f"{__name__}.{old}"] = module
    return module
