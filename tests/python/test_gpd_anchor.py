"""scripts/gpd-anchor reads GPD's printed timings (the same-host references of issues 3-5)."""
import importlib.machinery
import importlib.util
import math
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def load_anchor():
    path = os.path.join(ROOT, "scripts", "gpd-anchor")
    loader = importlib.machinery.SourceFileLoader("gpd_anchor", path)
    spec = importlib.util.spec_from_loader("gpd_anchor", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


# The timing lines of one detect_grasps run (krylon.pcd, 500 samples, 1 thread), with some of the
# lines GPD prints around them.
GPD_OUTPUT = """\
NET SETUP runtime: 0.0862565
 runtime(computeNormals): 0.1253
Calculated 3366 surface normals in 0.1265s (mode: OpenMP).
Estimated 500 frames in 0.0034s.
Finding hand poses ...
Found 500 hand sets in 0.63s
====> HAND SEARCH TIME: 0.630303
neighborhoods search time: 0.1525
Created 1599 images in 3.6094s
======== RUNTIMES ========
 1. Candidate generation: 0.6304s
 2. Descriptor extraction: 3.6096s
 3. Classification: 7.1570s
==========
 TOTAL: 11.3974s
"""


def test_parses_every_figure():
    fig = load_anchor().parse_output(GPD_OUTPUT)
    assert fig == {"total_s": 11.3974, "normals_s": 0.1253, "candidates_s": 0.6304, "descriptors_s": 3.6096,
                   "classification_s": 7.1570, "hand_sets": 500, "images": 1599}


def test_per_unit_figures():
    a = load_anchor()
    fig = a.parse_output(GPD_OUTPUT)
    assert a.per_unit_ms(fig["candidates_s"], fig["hand_sets"]) == pytest.approx(1.2608)
    assert a.per_unit_ms(fig["classification_s"], fig["images"]) == pytest.approx(4.4759, abs=1e-4)
    assert math.isnan(a.per_unit_ms(1.0, 0))


@pytest.mark.parametrize("line", [" TOTAL: 11.3974s", " runtime(computeNormals): 0.1253",
                                  " 1. Candidate generation: 0.6304s", " 3. Classification: 7.1570s"])
def test_missing_line_is_none(line):
    assert load_anchor().parse_output(GPD_OUTPUT.replace(line, "")) is None
