"""The scene model (design.md, "Scene model"): every captured wall's points, as the team
believed them, fused into one georeferenced cloud, written and judged.

Each constellation's pairs give their wall's points (``assess.wall_cloud``: dense
stereo with the refined relative orientation, cropped to the row, outliers dropped);
here they are joined and thinned once more where neighbouring rows and walls overlap.
``model/scene.ply`` is east, north, up from the plan's origin; ``model/scene.json``
says so.
"""
from __future__ import annotations

import json
from pathlib import Path

from protocol.plan import Plan

from .model_quality import ModelQuality, judge_model
from .point_cloud import Cloud, voxel_thin, write_ply

MODEL_DIR = "model"


def fuse(clouds: list[Cloud], voxel_m: float) -> Cloud:
    """The walls' clouds as one, one point per voxel where they overlap."""
    joined = Cloud.join(clouds)
    return joined.take(voxel_thin(joined.ned_m, voxel_m))


def write_model(run: Path, plan: Plan, cloud: Cloud) -> Path:
    out = Path(run) / MODEL_DIR
    out.mkdir(exist_ok=True)
    write_ply(out / "scene.ply", cloud)
    origin = plan.origin.to_doc() if plan.origin is not None else None
    doc = {"frame": "ENU", "origin": origin, "points": len(cloud), "file": "scene.ply",
           "properties": ["x: east [m]", "y: north [m]", "z: up [m]", "intensity: grey 0-255",
                          "constellation: the plan's constellation whose images made the point"]}
    tmp = out / "scene.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(out / "scene.json")
    return out / "scene.ply"


def build_model(run: Path, plan: Plan, clouds: list[Cloud], voxel_m: float) -> tuple[Cloud, ModelQuality]:
    """Fuse, write and judge the scene model of a run folder."""
    cloud = fuse(clouds, voxel_m)
    write_model(run, plan, cloud)
    return cloud, judge_model(cloud.ned_m, plan)
