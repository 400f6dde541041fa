"""The scene model (design.md, "Scene model"): every captured wall's points, as the team
believed them, fused into one georeferenced cloud, written and judged.

Each constellation's pairs give their wall's points (``assess.wall_cloud``: dense
stereo with the refined relative orientation, cropped to the row, outliers dropped).
Here each building's walls are joined and thinned once more where its rows and walls
overlap, and judged (``model_quality.judge_building``): one task per building of the
assessment's engine, after the walls' (a city's buildings spread over the cluster as
its constellations do). ``model/scene.ply`` is every building's, east, north, up from
the plan's origin; ``model/scene.json`` says so.
"""
from __future__ import annotations

import json
from pathlib import Path

from protocol.plan import Plan

from .distributed_assessment import InProcess
from .model_quality import BuildingJudgement, ModelQuality, combine, judge_building, segment_buildings, walls_of
from .point_cloud import Cloud, voxel_thin, write_ply
from .true_surface import TrueSurface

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


def model_building(plan: Plan, voxel_m: float, building: int,
                   walls: tuple[tuple[int, ...], list[Cloud]]) -> tuple[Cloud, BuildingJudgement]:
    """One building's part of the model, fused, and its judging (an engine's task)."""
    segments, clouds = walls
    cloud = fuse(clouds, voxel_m)
    return cloud, judge_building(plan, building, cloud.ned_m, segments)


def build_model(run: Path, plan: Plan, walls: list[tuple[int, Cloud]], voxel_m: float,
                engine: InProcess | None = None) -> tuple[Cloud, ModelQuality]:
    """Fuse, write and judge the scene model of a run folder from its walls' clouds
    (segment id, cloud), each building one task of ``engine`` (None: here)."""
    truth = TrueSurface(plan)
    owner = segment_buildings(plan, truth)
    items = [(b, (walls_of(owner, b), [c for s, c in walls if owner.get(s) == b]))
             for b in range(truth.buildings)]              # every building: one not captured counts in the recall
    parts = (engine or InProcess()).map(model_building, (plan, voxel_m), items)
    cloud = Cloud.join([c for c, _ in parts])
    write_model(run, plan, cloud)
    return cloud, combine([j for _, j in parts], truth.buildings)
