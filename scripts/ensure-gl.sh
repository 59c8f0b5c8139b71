#!/usr/bin/env bash
# MuJoCo renders off-screen through EGL (Mesa) or OSMesa. Check that one works; when it
# doesn't and we are root on Debian/Ubuntu, install Mesa's packages; else say what to run.
set -u
py=${1:-python3}
probe() {
  MUJOCO_GL=$1 PYOPENGL_PLATFORM=$1 "$py" - <<'PY' >/dev/null 2>&1
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render()
PY
}
probe "${MUJOCO_GL:-egl}" && exit 0
pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2"
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "==> MuJoCo cannot render off-screen yet; installing $pkgs"
  (apt-get install -y -qq $pkgs >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq $pkgs; }) >/dev/null
  probe egl && exit 0
fi
echo "error: MuJoCo cannot render off-screen (MUJOCO_GL=${MUJOCO_GL:-egl})." >&2
echo "  Install Mesa's EGL:   sudo apt-get install $pkgs" >&2
echo "  or OSMesa instead:    sudo apt-get install libosmesa6 && export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa" >&2
exit 1
