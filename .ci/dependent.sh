#!/usr/bin/env bash
# A throwaway host crate outside this repository that depends on dvr (without the command
# line) must build and run with no `.cargo/config.toml` of its own, from an unrelated
# directory (`cargo run --manifest-path ...` from `/`), with only what .ci/setup.sh set up
# (docs/BUILDING.md).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/src"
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
(cd / && CARGO_TARGET_DIR="$repo/target/dependent" cargo run --quiet --manifest-path "$dir/Cargo.toml")
