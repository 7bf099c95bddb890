"""Grasps on a cloud file (or the demo scene) from Python: python3 detect.py [cloud.pcd] [config.yaml]"""
import sys

import tongs

cloud = tongs.read_cloud(sys.argv[1]) if len(sys.argv) > 1 else None
points, viewpoint = (cloud.points, cloud.viewpoint) if cloud else tongs.demo_cloud(seed=1)
planner = tongs.Planner(sys.argv[2] if len(sys.argv) > 2 else None)  # or a dict, e.g. {"seed": 3}
result = planner.plan(points, viewpoint=viewpoint, deadline_ms=1000)  # GIL released meanwhile
print(f"{len(result)} grasps in {result.times['total']:.1f} ms{' (partial)' if result.partial else ''}")
for pose, width, score in zip(result.poses[:5], result.widths, result.scores):
    print(f"score {score:7.2f}  width {width * 1e3:5.1f} mm  palm {pose[:3, 3].round(3)}  approach {pose[:3, 0].round(2)}")
tongs.draw("grasps.png", points, result, viewpoint=viewpoint, title="tongs from Python")
print("wrote grasps.png")
