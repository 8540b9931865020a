"""Suite-wide settings: ROS discovery stays on this host, and every xdist worker gets its own
ROS_DOMAIN_ID (set before anything imports rclpy), so parallel tests never cross-talk."""
import os
import tempfile

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
_index = int("".join(ch for ch in _worker if ch.isdigit()) or 0)
os.environ.setdefault("MLS_TEST_DOMAIN_BASE", str(100 + 20 * _index))
os.environ["ROS_DOMAIN_ID"] = os.environ["MLS_TEST_DOMAIN_BASE"]
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="mls-roslog-"))
os.environ.setdefault("MPLBACKEND", "Agg")
