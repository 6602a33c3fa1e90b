#!/usr/bin/env bash
# Create .venv/ at the repo root if missing and install spartn (+ test extras) into it.
# Idempotent and fast when nothing changed: the install is keyed on a hash of pyproject.toml.
# `--robosuite` also installs the optional robosuite benchmark (docs/robosuite.md): the [robosuite] extra
# (MuJoCo 3.3.0) and robosuite 1.5.2 with --no-deps. CI and the default set-up never download MuJoCo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
robosuite=0
for arg in "$@"; do
  case "$arg" in
    --robosuite) robosuite=1 ;;
    *) echo "bootstrap.sh: unknown option $arg (known: --robosuite)" >&2; exit 2 ;;
  esac
done
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "[spartn] creating .venv with $($python --version)" >&2
  "$python" -m venv .venv
fi
stamp=.venv/.spartn-install-stamp
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c "import spartn" 2>/dev/null; then
  echo "[spartn] installing the package and its dependencies into .venv (first time: a few minutes)" >&2
  .venv/bin/python -m pip install -q --upgrade pip setuptools wheel
  .venv/bin/python -m pip install -q -e ".[test]"
  # robomimic's loader is used by the tests to prove our files are robomimic datasets (no-deps: see pyproject).
  .venv/bin/python -m pip install -q --no-deps "robomimic==0.3.0"
  # LeRobot's dataset library for export-lerobot/import-lerobot and its tests; --no-deps because lerobot's metadata
  # pins torch<2.11 (for its policies), while its dataset module runs on our torch. Its imports: the [lerobot] extra.
  .venv/bin/python -m pip install -q --no-deps "lerobot==0.4.4"
  echo "$want" > "$stamp"
fi
if [ "$robosuite" = 1 ] && ! .venv/bin/python -c "import importlib.metadata as m; assert m.version('robosuite') == '1.5.2' and m.version('mujoco') == '3.3.0'" 2>/dev/null; then
  echo "[spartn] installing robosuite 1.5.2 + MuJoCo 3.3.0 (the [robosuite] extra)" >&2
  .venv/bin/python -m pip install -q -e ".[test,robosuite]"
  # --no-deps: robosuite's metadata pins mink==0.0.5 → numpy<2 (see pyproject); its imports are the extra.
  .venv/bin/python -m pip install -q --no-deps "robosuite==1.5.2"
fi
if [ "$robosuite" = 1 ]; then
  # MuJoCo renders offscreen through EGL here (docs/robosuite.md): check that the GL libraries are there.
  if ! MUJOCO_GL=egl PYOPENGL_PLATFORM=egl .venv/bin/python -c "import mujoco; mujoco.GLContext(8, 8).make_current()" 2>/dev/null; then
    echo "[spartn] warning: MuJoCo cannot open an EGL context. Install the EGL/Mesa libraries (Debian/Ubuntu:" \
         "sudo apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri), or set MUJOCO_GL (docs/robosuite.md)." >&2
  fi
fi
