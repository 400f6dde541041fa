"""One mc-demo mission in a fresh run folder, for the benchmarks that compare runs."""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_demo(scene: str, *args: str, tag: str = "bench") -> dict:
    """Fly ``scenes/<scene>.yaml`` (or a path) in lockstep with extra mc-demo args;
    its summary.json plus run_dir and wall_s."""
    path = Path(scene) if scene.endswith(".yaml") else ROOT / "scenes" / f"{scene}.yaml"
    out = Path(tempfile.mkdtemp(prefix=f"mc-{tag}-")) / "run"
    t0 = time.perf_counter()
    subprocess.run([str(Path(sys.executable).with_name("mc-demo")), "--scene", str(path), "--lockstep",
                    "--out", str(out), "--fleet", f"{tag}{time.monotonic_ns() % 100000}", *args],
                   capture_output=True, timeout=1800)
    s = json.loads((out / "summary.json").read_text())
    s["run_dir"], s["wall_s"] = str(out), time.perf_counter() - t0
    return s
