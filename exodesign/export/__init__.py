"""Export a design for other tools: design YAML, OpenSim ``.osim``, MuJoCo MJCF, OpenSim ``.mot``.

``exodesign export RUN_DIR --design ID [--height H] --format yaml|osim|mjcf|mot --out FILE``
(see ``docs/export.md``):

* :mod:`.source` — which design: a run folder's trial, design-file stem or ``recommended``
  (knee point of the ``both`` Pareto set), or a design YAML given directly;
* :mod:`.formats` — the content of each format (models from :mod:`exodesign.engines`);
* :mod:`.command` — :func:`export`: validation, then atomic writes.

Importing this package imports neither opensim nor mujoco.
"""
from __future__ import annotations

from .command import FORMATS, GAIT_CHOICES, export
from .formats import mean_cycle, mot_table, pressure_limits
from .source import DesignSource, resolve_design

__all__ = ["FORMATS", "GAIT_CHOICES", "export", "resolve_design", "DesignSource",
           "pressure_limits", "mean_cycle", "mot_table"]
