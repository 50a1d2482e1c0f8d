#!/usr/bin/env bash
# Idempotent setup: system libraries, .venv with pinned packages, the Anny body data.
# Fast when done already: each step checks a stamp or the thing itself first.
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV=.venv
PY=${PYTHON:-python3}

# 1. System libraries: Open3D needs libusb; moderngl renders headless through EGL with Mesa's llvmpipe.
need=()
for pkg in libusb-1.0-0 libegl1 libegl-mesa0 libgl1-mesa-dri libgomp1; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing system packages: ${need[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

# 2. The virtual environment with pinned packages (reinstalled when requirements.txt changes).
if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.requirements.sha"
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing Python packages (requirements.txt)"
  "$VENV/bin/pip" install -q --disable-pip-version-check -r requirements.txt 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" -c "import numpy, cv2, open3d, moderngl, trimesh, snakemake, body_models" 
  echo "$want" > "$stamp"
fi

# The package itself runs from this checkout: a .pth file puts the repository on the path.
site=$("$VENV/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
[ -f "$site/avatar_steps.pth" ] && [ "$(cat "$site/avatar_steps.pth")" = "$PWD" ] || echo "$PWD" > "$site/avatar_steps.pth"

# 3. The Anny body's MakeHuman data (CC0), taken from the anny wheel without its code:
#    anny's own code needs torch, which this project does not use. Only data/ is extracted.
ANNY_DIR="$VENV/share/anny"
if [ ! -f "$ANNY_DIR/.complete" ]; then
  echo "setup: extracting the Anny body data into $ANNY_DIR"
  tmp=$(mktemp -d)
  "$VENV/bin/pip" download -q --disable-pip-version-check --no-deps anny==0.6.2 -d "$tmp" 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" workflow/scripts/extract_anny_data.py "$tmp"/anny-0.6.2-py3-none-any.whl "$ANNY_DIR"
  rm -rf "$tmp"
  touch "$ANNY_DIR/.complete"
fi

# 4. The real clients the tests check the exports with (the Khronos glTF Validator), from npm,
#    pinned in workflow/node/package.json; skipped, with a line, where npm is missing (the tests
#    that need them then skip and say why).
NODE_DIR="$VENV/node"
node_want=$(sha256sum workflow/node/package.json | cut -d' ' -f1)
if command -v npm >/dev/null 2>&1; then
  if [ ! -f "$NODE_DIR/.package.sha" ] || [ "$(cat "$NODE_DIR/.package.sha")" != "$node_want" ]; then
    echo "setup: installing the glTF Validator and three.js (npm) into $NODE_DIR"
    mkdir -p "$NODE_DIR"
    cp workflow/node/package.json "$NODE_DIR/package.json"
    if npm install --silent --no-audit --no-fund --prefix "$NODE_DIR" >/dev/null 2>&1; then
      echo "$node_want" > "$NODE_DIR/.package.sha"
    else
      echo "setup: npm could not install the glTF Validator; its tests will be skipped"
    fi
  fi
else
  echo "setup: npm not found: the glTF Validator is not installed and its tests will be skipped"
fi

# 5. A headless browser for the viewer's and three.js's tests: Debian's chromium (apt); skipped,
#    with a line, where apt-get is missing (the browser tests then skip and say why).
if ! command -v chromium >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing chromium (apt) for the browser tests"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
    { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium; } >/dev/null 2>&1 \
      || echo "setup: apt-get could not install chromium; the browser tests will be skipped"
  else
    echo "setup: apt-get not found: chromium is not installed and the browser tests will be skipped"
  fi
fi
