"""Tests of the pybind11 module `tongs` (issue 9), run by ctest (python_module) with Debian's
/usr/bin/python3 -m pytest and PYTHONPATH set to the module's build directory.

The planner needs weights: the embedded default model when the build has one, otherwise GPD's
params directory with the deterministic ip1 substitute of the conformance README (generated here
into a temp dir, never committed). Clouds and params are read from TONGS_SHARED_DIR.
"""
import hashlib
import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

tongs = pytest.importorskip("tongs")

SHARED = os.environ.get("TONGS_SHARED_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared"))
KRYLON = os.path.join(SHARED, "data", "clouds", "krylon.pcd")
LENET = os.path.join(SHARED, "reference", "gpd", "lenet15")
IP1_SHA256 = "b46e7287106003cb93de07f808de211d25473dd2560332abc7b6e46ac0269f60"


def xorshift_ip1(count=3_600_000, seed=0x2545F491, lanes=2048):
    """GPD's ip1 substitute (conformance README): xorshift32 from 0x2545F491, value
    ((int32)(s >> 9) - 4194304) * 2^-29. The recurrence is linear over GF(2), so every lane jumps
    to its start with the 32x32 bit matrix A^L and the lanes then step together in numpy."""
    m32 = 0xFFFFFFFF

    def step(s):
        s ^= (s << 13) & m32
        s ^= s >> 17
        s ^= (s << 5) & m32
        return s

    length = -(-count // lanes)
    cols = []
    for b in range(32):
        s = 1 << b
        for _ in range(length):
            s = step(s)
        cols.append(s)
    starts = np.empty(lanes, np.uint32)
    s = seed
    for i in range(lanes):
        starts[i] = s
        t = 0
        for b in range(32):
            if (s >> b) & 1:
                t ^= cols[b]
        s = t
    out = np.empty((length, lanes), np.uint32)
    st = starts.copy()
    for k in range(length):
        st ^= st << np.uint32(13)
        st ^= st >> np.uint32(17)
        st ^= st << np.uint32(5)
        out[k] = st
    seq = out.T.reshape(-1)[:count]
    vals = ((seq >> np.uint32(9)).astype(np.int32) - 4194304).astype(np.float32) * np.float32(2.0**-29)
    return vals.astype("<f4")


@pytest.fixture(scope="session")
def model_config(tmp_path_factory):
    """{"model": ...} for the Planner: the embedded model if built in, else GPD params + substitute."""
    if tongs.has_default_model() and not os.environ.get("TONGS_PY_TEST_GPD_PARAMS"):
        return {}
    if not os.path.isdir(LENET):
        pytest.skip("no embedded model and no GPD params in TONGS_SHARED_DIR")
    d = tmp_path_factory.mktemp("gpd_params")
    for name in os.listdir(LENET):
        if name.endswith(".bin"):
            os.symlink(os.path.join(LENET, name), d / name)
    w = xorshift_ip1()
    assert hashlib.sha256(w.tobytes()).hexdigest() == IP1_SHA256
    w.tofile(d / "ip1_weights.bin")
    return {"model": {"gpd_params_dir": str(d)}}


def small_config(model_config, **extra):
    cfg = {"threads": 2, "seed": 7, "candidates": {"sampler": {"num_samples": 40}}}
    cfg.update(model_config)
    cfg.update(extra)
    return cfg


@pytest.fixture(scope="session")
def krylon():
    if not os.path.exists(KRYLON):
        pytest.skip("krylon.pcd not in TONGS_SHARED_DIR")
    return tongs.read_cloud(KRYLON)


@pytest.fixture(scope="session")
def planner(model_config):
    return tongs.Planner(small_config(model_config))


# --- results ------------------------------------------------------------------------------------

def test_plan_result_shapes(planner, krylon):
    r = planner.plan(krylon.points, viewpoint=krylon.viewpoint)
    k = len(r)
    assert k > 0
    assert r.poses.shape == (k, 4, 4) and r.poses.dtype == np.float64
    for a in (r.widths, r.depths, r.finger_lengths):
        assert a.shape == (k,) and a.dtype == np.float64
    for a in (r.scores, r.score_cnn, r.score_cluster):
        assert a.shape == (k,) and a.dtype == np.float32
    assert np.all(np.diff(r.scores) <= 0), "best first"
    np.testing.assert_allclose(r.poses[:, 3], np.tile([0, 0, 0, 1], (k, 1)))
    R = r.poses[:, :3, :3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (k, 1, 1)), atol=1e-6)
    assert set(r.times) >= {"input", "preprocess", "score", "select", "total"}
    assert r.times["total"] > 0
    assert r.stats["points_in"] == len(krylon.points)
    assert r.stats["samples"] == 40
    assert not r.partial


def test_same_result_for_all_input_layouts(planner, krylon):
    a = planner.plan(krylon.points, viewpoint=krylon.viewpoint)
    pts = krylon.points
    soa = tuple(np.ascontiguousarray(pts[:, i]) for i in range(3))
    b = planner.plan(soa, viewpoint=krylon.viewpoint)
    c = planner.plan(krylon)  # a tongs.Cloud carries its viewpoint
    for r in (b, c):
        np.testing.assert_array_equal(a.poses, r.poses)
        np.testing.assert_array_equal(a.scores, r.scores)


def test_T_base_camera_transforms_points(planner, krylon):
    # Points given in the camera frame with its pose are planned in the base frame: the same as
    # transforming them first (a pure translation, so numpy's float64 sum rounds like the module's).
    T = np.eye(4)
    T[:3, 3] = [0.5, -0.25, 0.125]
    shifted = (krylon.points.astype(np.float64) + T[:3, 3]).astype(np.float32)
    vp = krylon.viewpoint + T[:3, 3]
    a = planner.plan(krylon.points, T_base_camera=T, viewpoint=vp)
    b = planner.plan(shifted, viewpoint=vp)
    assert len(a) > 0
    np.testing.assert_array_equal(a.poses, b.poses)
    # Without an explicit viewpoint, the camera origin is T_base_camera's translation.
    c = planner.plan(krylon.points, T_base_camera=T)
    d = planner.plan(shifted, viewpoint=T[:3, 3])
    np.testing.assert_array_equal(c.poses, d.poses)


def test_identical_to_cli(model_config, krylon, tmp_path):
    """The tongs CLI (C++ API) and the module give bit-identical grasps on the same file+config."""
    exe = os.environ.get("TONGS_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TONGS_BIN (the tongs executable) not given")
    cfg = small_config(model_config)
    cfg_path = tmp_path / "cfg.yaml"
    cfg_path.write_text(json.dumps(cfg))  # JSON is YAML
    out = tmp_path / "out"
    run = subprocess.run([exe, "detect", "--input", KRYLON, "--out", str(out), "--config", str(cfg_path)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    cli = json.loads((out / "grasps.json").read_text())
    r = tongs.Planner(str(cfg_path)).plan(krylon.points, viewpoint=krylon.viewpoint)
    assert len(cli["grasps"]) == len(r) > 0
    assert cli["stats"]["candidates"] == r.stats["candidates"]
    assert cli["stats"]["points_kept"] == r.stats["points_kept"]
    poses = np.array([g["T_base_grasp"] for g in cli["grasps"]], np.float64)
    np.testing.assert_array_equal(poses, r.poses)
    np.testing.assert_array_equal(np.array([g["score"] for g in cli["grasps"]], np.float32), r.scores)
    np.testing.assert_array_equal(np.array([g["score_cnn"] for g in cli["grasps"]], np.float32), r.score_cnn)
    np.testing.assert_array_equal(np.array([g["width_m"] for g in cli["grasps"]]), r.widths)
    np.testing.assert_array_equal(np.array([g["depth_m"] for g in cli["grasps"]]), r.depths)


def test_config_dict_and_file_agree(model_config, tmp_path):
    cfg = small_config(model_config)
    p = tmp_path / "c.yaml"
    p.write_text(json.dumps(cfg))
    assert tongs.Planner(cfg).config_yaml == tongs.Planner(str(p)).config_yaml
    assert tongs.Planner(cfg).mode == "improved"


# --- zero copy ----------------------------------------------------------------------------------

def test_zero_copy_soa_tuple(krylon):
    x, y, z = (np.ascontiguousarray(krylon.points[:, i]) for i in range(3))
    px, py, pz = tongs._observation_pointers((x, y, z))
    assert (px, py, pz) == (x.ctypes.data, y.ctypes.data, z.ctypes.data)
    # (N, 3) is interleaved: one documented copy into SoA columns, not the caller's memory.
    qx, _, _ = tongs._observation_pointers(krylon.points)
    base = krylon.points.ctypes.data
    assert not (base <= qx < base + krylon.points.nbytes)
    # With a transform the adapter must write transformed points: a copy as well.
    tx, _, _ = tongs._observation_pointers((x, y, z), T_base_camera=np.eye(4))
    assert tx != x.ctypes.data


# --- errors -------------------------------------------------------------------------------------

def test_wrong_dtype_shape_layout(planner, krylon):
    with pytest.raises(TypeError, match="float32, got float64"):
        planner.plan(krylon.points.astype(np.float64))
    with pytest.raises(TypeError, match="numpy.ndarray"):
        planner.plan("points.pcd")
    with pytest.raises(ValueError, match="3 arrays"):
        planner.plan(krylon.points.tolist())  # a list of N rows, not (x, y, z)
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got \(.*, 4\)"):
        planner.plan(np.zeros((10, 4), np.float32))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        planner.plan(np.zeros(30, np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        planner.plan(np.asfortranarray(krylon.points))
    with pytest.raises(ValueError, match="C-contiguous"):
        planner.plan(np.zeros((20, 6), np.float32)[:, ::2])
    x = np.zeros(10, np.float32)
    with pytest.raises(ValueError, match=r"points\[1\] \(y\) must have shape \(10,\)"):
        planner.plan((x, np.zeros(9, np.float32), x))
    with pytest.raises(TypeError, match="float32"):
        planner.plan((x, x.astype(np.float64), x))
    with pytest.raises(ValueError, match=r"normals must have shape \(10, 3\)"):
        planner.plan(np.zeros((10, 3), np.float32), normals=np.zeros((9, 3), np.float32))
    with pytest.raises(ValueError, match="T_base_camera must be a \\(4, 4\\)"):
        planner.plan(krylon.points, T_base_camera=np.eye(3))


def test_nan_and_planner_errors_keep_cpp_messages(planner, krylon):
    with pytest.raises(ValueError, match=r"^observation.cloud has no finite point \(5 points, all NaN or Inf\)$"):
        planner.plan(np.full((5, 3), np.nan, np.float32))
    with pytest.raises(ValueError, match=r"^observation.viewpoint must be finite"):
        planner.plan(krylon.points, viewpoint=[np.nan, 0, 0])
    with pytest.raises(ValueError, match="^observation.cloud is empty$"):
        planner.plan(np.zeros((0, 3), np.float32))
    with pytest.raises(ValueError, match="T_base_camera must be finite"):
        planner.plan(krylon.points, T_base_camera=np.full((4, 4), np.nan))
    # Some NaN rows are what organised clouds carry: the planner drops them (as the C++ API does).
    pts = krylon.points.copy()
    pts[::7] = np.nan
    r = planner.plan(pts, viewpoint=krylon.viewpoint)
    assert r.stats["points_in"] == len(pts)


def test_config_errors(model_config, tmp_path):
    with pytest.raises(ValueError) as e:
        tongs.Planner({"candidates": {"sampler": {"num_samples": -3}}, **model_config})
    assert "num_samples" in str(e.value) and "-3" in str(e.value)
    with pytest.raises(ValueError, match="no_such_key"):
        tongs.Planner({"no_such_key": 1, **model_config})
    # Same message for the same bad value from a file (only the source name differs).
    p = tmp_path / "bad.yaml"
    p.write_text("candidates:\n  sampler:\n    num_samples: -3\n")
    with pytest.raises(ValueError) as f:
        tongs.Planner(str(p))
    assert str(e.value).split("num_samples")[-1] == str(f.value).split("num_samples")[-1]
    with pytest.raises(OSError):
        tongs.Planner(str(tmp_path / "missing.yaml"))
    with pytest.raises(TypeError):
        tongs.Planner(42)


def test_io_errors(tmp_path):
    with pytest.raises(OSError, match="missing.pcd"):
        tongs.read_cloud(tmp_path / "missing.pcd")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(OSError, match="bad.ply"):
        tongs.read_cloud(bad)


# --- GIL ----------------------------------------------------------------------------------------

def test_gil_released_during_plan(model_config, krylon):
    """With a 10 s switch interval a thread holding the GIL is never preempted: the worker can only
    count while plan() has released it."""
    planner = tongs.Planner(small_config(model_config, threads=1))
    ready, go = threading.Event(), threading.Event()
    count = [0]

    def worker():
        ready.set()
        go.wait()
        for _ in range(1000):
            count[0] += 1

    old = sys.getswitchinterval()
    t = threading.Thread(target=worker)
    t.start()
    ready.wait()
    sys.setswitchinterval(10.0)
    try:
        go.set()
        planner.plan(krylon.points, viewpoint=krylon.viewpoint)
        seen = count[0]
    finally:
        sys.setswitchinterval(old)
        t.join()
    assert seen == 1000


# --- readers, demo, drawing ---------------------------------------------------------------------

def test_read_write_roundtrip(krylon, tmp_path):
    assert krylon.points.dtype == np.float32 and krylon.points.shape[1] == 3
    assert len(krylon) == krylon.points_in_file - krylon.dropped_non_finite
    for ext in ("ply", "pcd"):
        p = tmp_path / f"k.{ext}"
        tongs.write_cloud(p, krylon.points, viewpoint=krylon.viewpoint)
        back = tongs.read_cloud(p)
        np.testing.assert_array_equal(back.points, krylon.points)
        np.testing.assert_array_equal(back.viewpoint, krylon.viewpoint)


def test_depth_image_and_back_projection(tmp_path):
    depth = np.zeros((4, 5), np.float32)
    depth[1, 2] = 1.0
    depth[3, 4] = 2.0
    np.save(tmp_path / "d.npy", depth)
    d = tongs.read_depth_image(tmp_path / "d.npy")
    np.testing.assert_array_equal(d, depth)
    K = (10.0, 10.0, 2.0, 1.0)
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    c = tongs.cloud_from_depth(d, K, T)
    np.testing.assert_allclose(c.points, [[1, 2, 4], [1.4, 2.4, 5]], atol=1e-6)
    np.testing.assert_array_equal(c.viewpoint, [1, 2, 3])
    np.testing.assert_array_equal(c.source_index, [7, 19])
    with pytest.raises(TypeError, match="float32"):
        tongs.cloud_from_depth(depth.astype(np.float64), K)
    c2 = tongs.read_cloud(tmp_path / "d.npy", intrinsics=K, T_base_file=T)
    np.testing.assert_allclose(c2.points, c.points, atol=1e-6)


def test_demo_and_draw(planner, tmp_path):
    pts, vp = tongs.demo_cloud(3)
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 1000
    assert vp.shape == (3,)
    pts2, _ = tongs.demo_cloud(3)
    np.testing.assert_array_equal(pts, pts2)  # seeded, deterministic
    frame = tongs.demo_frame(3)
    np.testing.assert_array_equal(frame["points"], pts)
    r = planner.plan(pts, viewpoint=vp, deadline_ms=10_000)
    png = tmp_path / "g.png"
    tongs.draw(png, pts, r, camera=frame["camera"], title="pytest")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    tongs.draw(tmp_path / "fit.png", pts, r, viewpoint=vp)  # camera fitted to the cloud
    assert (tmp_path / "fit.png").stat().st_size > 0
    with pytest.raises(OSError):
        tongs.draw(tmp_path / "no_dir" / "x.png", pts, r, viewpoint=vp)


def test_deadline_zero_is_partial(planner, krylon):
    r = planner.plan(krylon.points, viewpoint=krylon.viewpoint, deadline_ms=0)
    assert r.partial


def test_seed_per_call_equals_configured_seed(model_config, krylon):
    cfg = small_config(model_config)
    seeded = tongs.Planner(dict(cfg, seed=12345))
    p = tongs.Planner(cfg)
    a = p.plan(krylon.points, viewpoint=krylon.viewpoint, seed=12345)
    b = seeded.plan(krylon.points, viewpoint=krylon.viewpoint)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.scores, b.scores)
    c = p.plan(krylon.points, viewpoint=krylon.viewpoint)  # back to the config's seed
    d = tongs.Planner(cfg).plan(krylon.points, viewpoint=krylon.viewpoint)
    np.testing.assert_array_equal(c.poses, d.poses)
