#!/usr/bin/env bash
# Gather, on this machine (which reaches PyPI and Debian), what a bare GPU machine without network needs to run
# scripts/gpu_paper_check.sh: the Python 3.12 wheels of the packages its image lacks (MuJoCo, mink, PyAV,
# Gymnasium, python-can; torch, numpy, scipy, onnxruntime are there) in .whl/, and the EGL/OpenGL loaders
# in .gl/ (both git-ignored). Then, from an agent session with a device lent:
#   run(command="bash scripts/gpu_paper_check.sh", carry=[".whl", ".gl"], timeout_s=540)
# About 55 MB travel (the limit is 64 MiB with the working tree).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
PYVER=${DEVICE_PYTHON:-3.12}  # the device image's interpreter
pins=$("$PY" - <<'EOF'
from importlib.metadata import version
print(" ".join(f"{n}=={version(n)}" for n in ("mujoco", "mink", "gymnasium", "python-can")))
EOF
)
rm -rf .whl && mkdir -p .whl
# shellcheck disable=SC2086
"$PY" -m pip download -q --disable-pip-version-check --only-binary=:all: --python-version "$PYVER" \
  --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 \
  -d .whl $pins av
# already in the device image (KINDS.md): a second copy would only take room
rm -f .whl/numpy-* .whl/scipy-* .whl/packaging-* .whl/typing_extensions-* .whl/cloudpickle-*
rm -rf .gl && mkdir -p .gl /tmp/filic_apt/partial
apt_opts=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/filic_apt)
apt-get "${apt_opts[@]}" update -qq
(cd .gl && apt-get "${apt_opts[@]}" download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2 >/dev/null)
du -sh .whl .gl
