#!/usr/bin/env bash
# Everything a fresh machine needs: headless OpenGL system libraries (EGL, OSMesa as
# fallback) if missing, a virtual environment in .venv, torch pinned first (CPU build
# from the local disk, never a CUDA download), then the package with its test and TensorBoard extras,
# every package at the version of the lock, requirements/constraints.txt (scripts/lock.sh writes it).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_egl() { have_lib libEGL.so.1 && have_lib libEGL_mesa.so.0 && ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; }
if ! have_egl && ! have_lib libOSMesa.so; then
  pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6"
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO="sudo"
    echo "installing OpenGL libraries for headless rendering: $pkgs"
    $SUDO apt-get update -qq || true
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $pkgs >/dev/null \
      || echo "warning: could not install $pkgs; rendering may be unavailable" >&2
  else
    echo "warning: no apt-get; install EGL or OSMesa yourself for rendering" >&2
  fi
fi

if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
LOCK=requirements/constraints.txt
.venv/bin/python -m pip install -q -c "$LOCK" pip
.venv/bin/python -m pip install -q -c "$LOCK" "torch==2.13.0"
.venv/bin/python -m pip install -q -c "$LOCK" -e ".[test,tensorboard]"
touch .venv/.installed
echo "environment ready: .venv"
