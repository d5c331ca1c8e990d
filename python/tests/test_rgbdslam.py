"""Tests of the Python module rgbdslam (python/rgbdslam_module.cpp), run by ctest (tests/python.cmake) as
PYTHONPATH=build/python /usr/bin/python3 -m pytest python/tests. Needs RGBDSLAM_BIN (the rgbdslam binary, for
the synthetic sequence and the command-line runs to compare with); real data from RGBDSLAM_DATA_DIR, skipped
when absent."""
import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import rgbdslam

BIN = os.environ.get("RGBDSLAM_BIN", "")
DATA = Path(os.environ.get("RGBDSLAM_DATA_DIR", "/nonexistent"))
RPY = DATA / "tum_fr1_rpy_100"


def run_bin(*args):
    if not BIN or not Path(BIN).exists():
        pytest.skip("RGBDSLAM_BIN (the rgbdslam binary) not set")
    subprocess.run([BIN, *map(str, args)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.fixture(scope="module")
def synth_seq(tmp_path_factory):
    """A 12-frame synthetic TUM-layout sequence with exact ground truth."""
    out = tmp_path_factory.mktemp("synth") / "room"
    run_bin("synth", "--scene", "room", "--trajectory", "handheld", "--frames", 12, "--out", out)
    return out


def read_tum(path):
    rows = [l.split() for l in Path(path).read_text().splitlines() if l.strip() and not l.startswith("#")]
    return np.array([[float(x) for x in r[:8]] for r in rows])


def test_camera_from_yaml(tmp_path):
    p = tmp_path / "camera.yaml"
    p.write_text("width: 640\nheight: 480\nfx: 517.3\nfy: 516.5\ncx: 318.6\ncy: 255.3\n"
                 "distortion: [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]\ndepth_scale: 5000\n")
    cam = rgbdslam.Camera.from_yaml(str(p))
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == pytest.approx(517.3) and cam.cy == pytest.approx(255.3)
    assert cam.depth_scale == 5000
    assert cam.distortion == pytest.approx([0.2624, -0.9531, -0.0054, 0.0026, 1.1633])
    with pytest.raises(RuntimeError, match="nope.yaml"):
        rgbdslam.Camera.from_yaml(str(tmp_path / "nope.yaml"))


def test_read_dataset(synth_seq):
    ds = rgbdslam.read_dataset(str(synth_seq))
    assert len(ds) == 12
    frames = list(ds)
    assert len(frames) == 12
    f = frames[3]
    assert f.index == 3
    assert f.depth.dtype == np.uint16 and f.depth.shape == (ds.camera.height, ds.camera.width)
    assert f.colour.dtype == np.uint8 and f.colour.shape == (ds.camera.height, ds.camera.width, 3)
    assert f.depth.flags["C_CONTIGUOUS"] and f.colour.flags["C_CONTIGUOUS"]
    assert (f.depth > 0).mean() > 0.5
    assert frames[4].timestamp > f.timestamp
    stamps, poses = ds.groundtruth
    assert poses.shape == (len(stamps), 4, 4)
    with pytest.raises(IndexError):
        ds[12]
    with pytest.raises(RuntimeError, match="missing_folder"):
        rgbdslam.read_dataset(str(synth_seq.parent / "missing_folder"))


def test_evaluate_matches_eval_json(synth_seq, tmp_path):
    gt = read_tum(synth_seq / "groundtruth.txt")
    est = gt.copy()
    rng = np.random.default_rng(1)
    est[:, 1:4] += rng.normal(0, 0.01, size=(len(est), 3))
    lines = ["%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f" % tuple(r) for r in est]
    (tmp_path / "est.txt").write_text("\n".join(lines) + "\n")
    got = rgbdslam.evaluate(str(synth_seq / "groundtruth.txt"), str(tmp_path / "est.txt"), delta=2, delta_unit="f")
    run_bin("eval", "--gt", synth_seq / "groundtruth.txt", "--est", tmp_path / "est.txt", "--delta", 2,
            "--delta-unit", "f", "--json", tmp_path / "eval.json")
    want = json.loads((tmp_path / "eval.json").read_text())

    def same(a, b):
        assert type(a) == type(b) or (isinstance(a, (int, float)) and isinstance(b, (int, float)))
        if isinstance(a, dict):
            assert a.keys() == b.keys()
            for k in a:
                same(a[k], b[k])
        elif isinstance(a, float):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
        else:
            assert a == b

    same(got, want)
    assert 0.005 < got["ate"]["rmse"] < 0.03


def test_bad_arrays(synth_seq):
    ds = rgbdslam.read_dataset(str(synth_seq))
    slam = rgbdslam.Slam(ds.camera, backend=False)
    f = ds[0]
    h, w = f.depth.shape
    with pytest.raises(ValueError, match="depth.*uint16"):
        slam.process(f.depth.astype(np.float32), f.colour, f.timestamp)
    with pytest.raises(ValueError, match="depth.*shape"):
        slam.process(f.depth[: h - 1], f.colour, f.timestamp)
    with pytest.raises(ValueError, match="depth.*dimensions"):
        slam.process(f.depth.reshape(-1), f.colour, f.timestamp)
    with pytest.raises(ValueError, match="depth.*contiguous"):
        slam.process(np.asfortranarray(f.depth), f.colour, f.timestamp)
    with pytest.raises(ValueError, match="depth.*numpy"):
        slam.process([[1, 2], [3, 4]], f.colour, f.timestamp)
    with pytest.raises(ValueError, match="colour.*uint8"):
        slam.process(f.depth, f.colour.astype(np.uint16), f.timestamp)
    with pytest.raises(ValueError, match="colour.*shape"):
        slam.process(f.depth, f.colour[:, :, :2].copy(), f.timestamp)
    with pytest.raises(ValueError, match="colour.*contiguous"):
        slam.process(f.depth, f.colour[:, ::-1], f.timestamp)
    assert slam.frames == 0  # nothing was processed
    T = slam.process(f.depth, f.colour, f.timestamp)
    assert T.shape == (4, 4) and np.allclose(T, np.eye(4))


def test_synthetic_tracks_and_meshes(synth_seq):
    ds = rgbdslam.read_dataset(str(synth_seq))
    slam = rgbdslam.Slam(ds.camera, backend=False)
    for f in ds:
        T = slam.process(f.depth, f.colour, f.timestamp)
        assert T.shape == (4, 4)
    slam.finish()
    stamps, poses = slam.trajectory()
    assert poses.shape == (12, 4, 4)
    gt_stamps, gt = ds.groundtruth
    # Relative to the first frame, the estimate follows the ground truth (the synthetic motion is small).
    g = {round(t, 6): p for t, p in zip(gt_stamps, gt)}
    g0 = np.linalg.inv(g[round(stamps[0], 6)])
    err = [np.linalg.norm((g0 @ g[round(t, 6)])[:3, 3] - p[:3, 3]) for t, p in zip(stamps, poses) if round(t, 6) in g]
    assert len(err) >= 10 and max(err) < 0.02
    v, t, c = slam.mesh()
    assert v.dtype == np.float32 and v.shape[1] == 3 and len(v) > 1000
    assert t.dtype == np.int32 and t.shape[1] == 3 and t.max() < len(v)
    assert c.dtype == np.uint8 and c.shape == v.shape


@pytest.mark.parametrize("mode", ["no-backend", "sync"])
def test_matches_command_line_fr1_rpy(mode, tmp_path):
    if not RPY.is_dir():
        pytest.skip(f"{RPY} not found (real data, RGBDSLAM_DATA_DIR)")
    flags = ["--no-backend"] if mode == "no-backend" else ["--sync"]
    run_bin("run", "--dataset", RPY, "--max-frames", 30, "--out", tmp_path / "cli", "--quiet", "--no-report", *flags)
    cli = read_tum(tmp_path / "cli" / "trajectory.txt")

    ds = rgbdslam.read_dataset(str(RPY))
    slam = rgbdslam.Slam(ds.camera, backend=(mode != "no-backend"), sync=(mode == "sync"))
    for i in range(30):
        f = ds[i]
        slam.process(f.depth, f.colour, f.timestamp)
    slam.finish()
    stamps, poses = slam.trajectory()
    assert len(stamps) == len(cli) == 30
    assert np.allclose(stamps, cli[:, 0], atol=1e-6)
    diff = np.linalg.norm(poses[:, :3, 3] - cli[:, 1:4], axis=1)
    assert diff.max() < 1e-3, f"max translation difference {diff.max():.6f} m"
    # Rotations too: the angle between the two orientations, under 0.01 deg.
    for p, row in zip(poses, cli):
        x, y, z, w = row[4:8]
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        c = (np.trace(p[:3, :3].T @ R) - 1) / 2
        assert math.degrees(math.acos(min(1.0, max(-1.0, c)))) < 0.01
