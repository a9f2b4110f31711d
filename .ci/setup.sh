#!/usr/bin/env bash
# Installs what building and running dvr needs on Debian 12 when it is missing (as root, or
# with sudo): a Vulkan driver (Mesa's lavapipe runs anywhere), the loader, the validation
# layer, and the shaderc/glslang/SPIRV-Tools static libraries build.rs links (docs/BUILDING.md);
# for `dvr view`, the X11 libraries winit opens at run time and Xvfb (tests/viewer.rs).
# On x86-64 Debian it also adds shaderc's link override (.ci/shaderc-debian12.toml) to the
# user's cargo configuration once, so that dvr and any crate depending on it build from any
# directory (DVR_NO_CARGO_CONFIG=1 skips that; docs/BUILDING.md).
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

# Cargo reads a `links` override from the user's configuration wherever it builds; the
# repository's own directory is not enough for a crate outside it that depends on dvr.
config="${CARGO_HOME:-$HOME/.cargo}/config.toml"
override="$(dirname "$0")/shaderc-debian12.toml"
if [ -z "${DVR_NO_CARGO_CONFIG:-}" ] && [ "$(uname -m)" = x86_64 ] \
  && [ -f /usr/lib/x86_64-linux-gnu/libshaderc_combined.a ] \
  && ! grep -qs '^\[target\.x86_64-unknown-linux-gnu\.shaderc\]' "$config"; then
  mkdir -p "$(dirname "$config")"
  { [ -s "$config" ] && echo; cat "$override"; } >> "$config"
  echo "setup: added shaderc's link override to $config (docs/BUILDING.md)"
fi
