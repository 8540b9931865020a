#!/usr/bin/env bash
# Build the tf2_msgs interface package (only TFMessage) against the ROS 2 Jazzy wheels in a venv.
# PyPI has no tf2_msgs wheel; the rosidl/ament wheels can generate it (recipe and pitfalls:
# shared research ros2-wheels.md §1.4). Usage: tools/build_tf2_msgs.sh VENV
set -euo pipefail
VENV=$(cd "$1" && pwd)
HERE=$(cd "$(dirname "$0")/.." && pwd)
PY="$VENV/bin/python"
if "$PY" -c "import tf2_msgs.msg" 2>/dev/null; then exit 0; fi
for tool in cmake g++ make; do
  command -v "$tool" >/dev/null || { echo "tf2_msgs build needs '$tool' (Debian: apt-get install cmake g++ make python3-dev)" >&2; exit 1; }
done
# The wheels' exported CMake targets carry their manylinux build paths: point them at this venv.
inc=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
npinc=$("$PY" -c 'import numpy; print(numpy.get_include())')
[ -f "$inc/Python.h" ] || { echo "tf2_msgs build needs the Python headers ($inc/Python.h; Debian: python3-dev)" >&2; exit 1; }
pyver=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
tag="cp${pyver/./}-cp${pyver/./}"
sed -i -e "s#/opt/python/$tag/include/python$pyver#$inc#g" \
       -e "s#/opt/python/$tag/lib/python$pyver/site-packages/numpy/_core/include#$npinc#g" \
       "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true
BUILD=$(mktemp -d)
trap 'rm -rf "$BUILD"' EXIT
LDP=$("$PY" -c "import ros_wheels_bootstrapper as b; print(b.get_ros_paths())" 2>/dev/null || echo "$VENV/lib")
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 LD_LIBRARY_PATH="$LDP" AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
cmake -S "$HERE/interfaces/tf2_msgs" -B "$BUILD" -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" \
  -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release >"$BUILD/cmake.log" 2>&1 \
  || { tail -30 "$BUILD/cmake.log" >&2; echo "tf2_msgs: cmake configure failed" >&2; exit 1; }
make -C "$BUILD" -j2 install >"$BUILD/make.log" 2>&1 || { tail -30 "$BUILD/make.log" >&2; echo "tf2_msgs: build failed" >&2; exit 1; }
# The generated Python package lands under the venv's lib/pythonX.Y/site-packages (ament_cmake_python layout).
"$PY" -c "import tf2_msgs.msg" || { echo "tf2_msgs built but does not import" >&2; exit 1; }
