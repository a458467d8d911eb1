#!/usr/bin/env bash
# Bring up whatever is missing, idempotently: .venv with the pinned wheels, the CMake path fix
# the ROS wheels need, and a colcon build of only the packages whose sources changed.
#   scripts/bootstrap.sh          # everything
#   FORCE_BUILD=1 scripts/bootstrap.sh   # rebuild every package
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
STAMPS="$ROOT/build/.visforce-stamps"

mkdir -p "$ROOT/build" "$ROOT/log"
exec 9>"$ROOT/build/.bootstrap.lock"
flock 9   # one bootstrap at a time (parallel make targets, helpers)

log() { printf '[bootstrap] %s\n' "$*"; }

# ---- 1. venv + pinned wheels ------------------------------------------------------------
req_hash="$(sha256sum requirements.lock | cut -c1-16)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$VENV/.visforce-req" 2>/dev/null)" != "$req_hash" ]; then
  ver="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
  case "$ver" in 3.11|3.12) ;; *) echo "bootstrap: need python3 3.11 or 3.12, found $ver ($PY)" >&2; exit 1;; esac
  log "creating $VENV (python $ver) and installing requirements.lock"
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.lock
  # 2. The wheels' exported CMake files carry the wheel builder's include paths; point them
  #    at this venv's Python headers and numpy (else CMake: "Imported target ... includes
  #    non-existent path").
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake.py" "$VENV"
  echo "$req_hash" > "$VENV/.visforce-req"
  rm -rf "$STAMPS"   # new wheels: rebuild everything
fi

# ---- 3. colcon build of changed packages -------------------------------------------------
export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
export PATH="$VENV/bin:$PATH"
mkdir -p "$STAMPS"
changed=()
for pkgdir in src/*/; do
  pkg="$(basename "$pkgdir")"
  [ -f "$pkgdir/package.xml" ] || continue
  extra=()
  [ "$pkg" = visforce_bringup ] && extra=(config)   # top-level config/ installs with visforce_bringup
  h="$(find "$pkgdir" "${extra[@]}" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' ! -path '*.egg-info*' -print0 \
        | sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16)"
  if [ -n "${FORCE_BUILD:-}" ] || [ ! -d "install/$pkg" ] || [ "$(cat "$STAMPS/$pkg" 2>/dev/null)" != "$h" ]; then
    changed+=("$pkg")
  fi
  echo "$h" > "$STAMPS/$pkg.new"
done
if [ ${#changed[@]} -gt 0 ]; then
  log "colcon build: ${changed[*]}"
  colcon --log-base "$ROOT/log" build --base-paths src --build-base build --install-base install \
    --packages-select "${changed[@]}" \
    --event-handlers console_cohesion- status- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
    > "$ROOT/log/colcon-last.log" 2>&1 || { tail -40 "$ROOT/log/colcon-last.log" >&2; exit 1; }
  tail -1 "$ROOT/log/colcon-last.log"
fi
for f in "$STAMPS"/*.new; do [ -e "$f" ] && mv "$f" "${f%.new}"; done

# ---- 4. the `visforce` command in the venv ------------------------------------------------
if [ ! -x "$VENV/bin/visforce" ] || ! grep -q "visforce_cli.cli" "$VENV/bin/visforce"; then
  cat > "$VENV/bin/visforce" <<WRAP
#!/usr/bin/env bash
# visforce CLI: ROS 2-style run/launch/topic/param/bag tools for this workspace.
[ -n "\${VISFORCE_ENV:-}" ] || . "$ROOT/scripts/env.sh"
exec "$VENV/bin/python" -m visforce_cli.cli "\$@"
WRAP
  chmod +x "$VENV/bin/visforce"
fi
