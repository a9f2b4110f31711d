#!/usr/bin/env bash
# Installs what building and running dvr needs on Debian 12 when it is missing (as root, or
# with sudo): a Vulkan driver (Mesa's lavapipe runs anywhere), the loader, the validation
# layer, and the shaderc/glslang/SPIRV-Tools static libraries build.rs links (docs/BUILDING.md);
# for `dvr view`, the X11 libraries winit opens at run time and Xvfb (tests/viewer.rs).
# Both README commands start with it; it does nothing when everything is there.
set -euo pipefail

packages=(mesa-vulkan-drivers libvulkan1 vulkan-validationlayers libshaderc-dev glslang-dev spirv-tools g++
  libx11-6 libx11-xcb1 libxcursor1 libxi6 libxrandr2 libxkbcommon-x11-0 xvfb xauth)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  as_root=()
  [ "$(id -u)" -eq 0 ] || as_root=(sudo)
  "${as_root[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
command -v cargo >/dev/null || {
  echo "setup: cargo is missing; install Rust (rustup) first" >&2
  exit 2
}
