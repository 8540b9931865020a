"""Print the pinned requirements of a venv: every distribution pip installed from the index.

The ROS wheels also carry egg-info folders of their inner ROS packages (rclpy, sensor_msgs, ...)
that pip freeze lists under names PyPI does not know; only dist-info folders that pip installed
(an INSTALLER file saying pip), and that are not editable or locally built, are real pins."""
import json
import sys
from importlib.metadata import distributions

SKIP = {"pip", "mls", "tf2-msgs", "tf2_msgs"}
pins = {}
for dist in distributions():
    path = getattr(dist, "_path", None)
    if path is None or not str(path).endswith(".dist-info"):
        continue
    installer = (dist.read_text("INSTALLER") or "").strip()
    if installer != "pip":
        continue
    direct = dist.read_text("direct_url.json")
    if direct and ("editable" in json.loads(direct).get("dir_info", {}) or json.loads(direct).get("url", "").startswith("file:")):
        continue
    name = dist.metadata["Name"]
    if name.lower() in SKIP:
        continue
    pins[name.lower()] = f"{name}=={dist.version}"
print("# Generated from requirements.in by './dev lock' (tools/lock.py on a fresh venv); Python 3.11-3.13, x86-64.")
for key in sorted(pins):
    print(pins[key])
sys.exit(0)
