"""A plan saved as YAML (``armcal plan --out``): the layout a guided session keeps in
``SESSION/plan.yaml`` without the phase."""

from __future__ import annotations

from pathlib import Path

from armcal.capture.guided.planner import Plan
from armcal.capture.store.yaml_io import save_yaml


def save_plan_file(path: Path, plan: Plan) -> None:
    """Write ``plan`` to ``path`` (atomically)."""
    save_yaml(path, plan.to_dict())
