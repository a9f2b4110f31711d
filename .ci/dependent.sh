#!/usr/bin/env bash
# A throwaway host crate outside this repository that depends on dvr (without the command
# line) must build with nothing but the `.cargo/config.toml` snippet docs/EMBEDDING.md gives
# for Debian 12, and run. The snippet is taken from the document itself, so the two cannot
# drift apart.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/src" "$dir/.cargo"
awk '/<!-- cargo-config-snippet -->/ {found = 1; next}
     found && /^```/ {if (inside) exit; inside = 1; next}
     inside {print}' "$repo/docs/EMBEDDING.md" > "$dir/.cargo/config.toml"
if ! grep -q 'shaderc' "$dir/.cargo/config.toml"; then
  echo "error: docs/EMBEDDING.md has no cargo-config snippet" >&2
  exit 1
fi
cat > "$dir/Cargo.toml" <<TOML
[package]
name = "host-engine"
version = "0.0.0"
edition = "2021"
publish = false

[dependencies]
dvr = { path = "$repo", default-features = false }
TOML
cat > "$dir/src/main.rs" <<'RUST'
// A host's first lines: what dvr needs its device to enable, through dvr's own ash.
fn main() {
    let features = dvr::vulkan::required_device_features();
    let vulkan13: dvr::ash::vk::PhysicalDeviceVulkan13Features = features.vulkan13();
    assert_eq!(vulkan13.dynamic_rendering, dvr::ash::vk::TRUE);
    println!("host-engine: built against dvr; it needs {features:?}");
}
RUST
# The repository's lock keeps the same versions; its target directory keeps the build short.
cp "$repo/Cargo.lock" "$dir/Cargo.lock"
(cd "$dir" && CARGO_TARGET_DIR="$repo/target/dependent" cargo run --quiet)
