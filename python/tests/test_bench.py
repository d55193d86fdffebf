"""glyphmarch.bench on tiny runs: the summary's documented keys (README, "Outputs of bench"),
the files it writes, a tensor field as the scene. No assertion on any timing."""

from __future__ import annotations

import json

import glyphmarch
from fields import eigen_field

TOP_KEYS = {
    "tool", "device", "size", "threads", "cpus", "load_avg_1m", "frames_in_flight",
    "seconds_per_cell", "warmup_frames", "rounds", "rotation_period_s", "frames_per_cell",
    "culling", "cull", "projection", "scene", "cells", "build", "machine", "date",
}
DEVICE_KEYS = {"name", "type", "driver", "api", "api_path", "vendor_id", "device_id",
               "driver_version"}
CELL_KEYS = {"method", "count", "frames", "seconds", "fps", "cpu_ms", "gpu_ms",
             "fragments_per_frame", "vertices_per_frame", "clipping_primitives_per_frame",
             "bytes_per_glyph", "shared_bytes", "covered_px"}
STAT_KEYS = {"mean", "p50", "p95", "p99", "std", "min", "max", "ci95"}


def test_a_short_timed_run_has_the_documented_keys():
    s = glyphmarch.bench(methods=["sdf"], counts=[20], seconds=0.2, warmup_frames=1,
                         size=(48, 48), rounds=1)
    assert TOP_KEYS <= set(s), TOP_KEYS - set(s)
    assert DEVICE_KEYS <= set(s["device"])
    assert {"commit", "profile"} <= set(s["build"])
    assert {"cpu", "os", "kernel"} <= set(s["machine"])
    assert s["size"] == [48, 48] and s["seconds_per_cell"] == 0.2
    (cell,) = s["cells"]
    assert CELL_KEYS <= set(cell), CELL_KEYS - set(cell)
    assert (cell["method"], cell["count"]) == ("sdf", 20)
    assert cell["frames"] >= 1
    assert STAT_KEYS <= set(cell["cpu_ms"])
    assert s["device"] == glyphmarch.device()


def test_fixed_frames_write_the_files(tmp_path):
    s = glyphmarch.bench(methods="splat,poly100", counts=[30, 60], frames=3, warmup_frames=1,
                         size=(40, 32), rounds=1, out=tmp_path)
    assert [(c["method"], c["count"], c["frames"]) for c in s["cells"]] == [
        ("splat", 30, 3), ("poly100", 30, 3), ("splat", 60, 3), ("poly100", 60, 3)]
    assert s["frames_per_cell"] == 3
    for name in ("summary.json", "frames.csv", "table.md", "fps.svg"):
        assert (tmp_path / name).is_file(), name
    assert json.loads((tmp_path / "summary.json").read_text()) == s
    rows = (tmp_path / "frames.csv").read_text().splitlines()
    assert rows[0].startswith("method,count,frame,cpu_ms,gpu_ms") and len(rows) == 1 + 4 * 3


def test_a_tensor_field_as_the_scene():
    evals, evecs = eigen_field((4, 3, 2))
    drawn = glyphmarch.info(evals, evecs)["glyphs"]
    s = glyphmarch.bench(methods="sdf", field=dict(evals=evals, evecs=evecs), frames=2,
                         warmup_frames=0, size=(32, 32), rounds=1)
    assert s["scene"] == "arrays"
    assert [c["count"] for c in s["cells"]] == [drawn]


def test_the_orthographic_camera():
    s = glyphmarch.bench(methods=["sdf"], counts=[20], frames=2, warmup_frames=1,
                         size=(48, 48), rounds=1, projection="orthographic")
    assert s["projection"] == "orthographic"
    evals, evecs = eigen_field((4, 3, 2))
    field = dict(evals=evals, evecs=evecs)
    t = glyphmarch.bench(methods=["sdf"], frames=2, warmup_frames=1, size=(48, 48),
                         rounds=1, field=field, projection="orthographic")
    assert t["projection"] == "orthographic"
    assert glyphmarch.bench(methods=["sdf"], counts=[20], frames=2, warmup_frames=1,
                            size=(48, 48), rounds=1)["projection"] == "perspective"
