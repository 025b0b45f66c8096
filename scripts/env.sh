# Environment shared by every project script: where the project-owned toolchain lives and how
# binaries find libmujoco/libtorch at run time. Source it: `source scripts/env.sh`.
#
# The heavy Python-side installs (PyTorch for libtorch, MuJoCo, the dora CLI) go to one directory
# owned by this project, outside the clone, so that fresh clones and CI reuse them instead of
# reinstalling gigabytes. Override with GAZE2ACT_DEPS.
GAZE2ACT_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export GAZE2ACT_ROOT
export GAZE2ACT_DEPS="${GAZE2ACT_DEPS:-${XDG_CACHE_HOME:-$HOME/.cache}/gaze2act/deps}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/gaze2act/target}"
export PIP_CACHE_DIR="${PIP_CACHE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/pip}"

GAZE2ACT_PY="$GAZE2ACT_DEPS/python"
export PYTHONPATH="$GAZE2ACT_PY${PYTHONPATH:+:$PYTHONPATH}"
export PATH="$GAZE2ACT_PY/bin:$PATH"

# libmujoco.so.3.17.0 from the mujoco==3.17.0 wheel, behind the `libmujoco.so` name mujoco-rs links.
export MUJOCO_DYNAMIC_LINK_DIR="$GAZE2ACT_DEPS/mujoco/lib"
# libtorch from the torch==2.13.0 wheel (tch's build finds it through Python).
export LIBTORCH_USE_PYTORCH=1
# Rpaths so that built binaries run without LD_LIBRARY_PATH. The paths are stable across clones,
# so the flags (and with them the cargo cache) stay the same.
export RUSTFLAGS="-C link-arg=-Wl,-rpath,$MUJOCO_DYNAMIC_LINK_DIR -C link-arg=-Wl,-rpath,$GAZE2ACT_PY/torch/lib ${GAZE2ACT_EXTRA_RUSTFLAGS:-}"
# MuJoCo renders offscreen through Mesa's EGL on the CPU.
export MUJOCO_GL="${MUJOCO_GL:-egl}"
