#!/usr/bin/env bash
# The test command (README.md): installs what the suite needs when it is missing (.ci/setup.sh;
# Debian 12, as root or with sudo), then checks formatting and lints, that the library builds
# without the command line's crates and documents without warnings, that a crate depending on
# it builds from anywhere with no cargo configuration of its own, and runs the whole suite with the Vulkan
# validation layer on (any validation error fails the test that caused it).
set -euo pipefail
cd "$(dirname "$0")/.."

bash .ci/setup.sh

# Headless: lavapipe needs no display; the loader's info chatter is noise in test logs.
export VK_LOADER_DEBUG="${VK_LOADER_DEBUG:-error}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"

rustup component list --installed 2>/dev/null | grep -q rustfmt || rustup component add rustfmt clippy >/dev/null 2>&1 || true
cargo fmt --check
cargo clippy --all-targets --locked -- -D warnings

# Embedders build the library without the command line (`default-features = false`): it must
# compile, pull in none of the CLI-only crates, and document without warnings.
cargo build --lib --no-default-features --locked
tree=$(cargo tree --no-default-features -e normal --prefix none --locked)
cli_only=$(printf '%s\n' "$tree" | grep -E '^(clap|plotters|indicatif|dirs|signal-hook|winit|ash-window) ' | sed 's/ (\*)$//' | sort -u || true)
if [ -n "$cli_only" ]; then
  echo "error: the library without default features depends on CLI-only crates:" >&2
  echo "$cli_only" >&2
  echo "make them optional and enabled only by the \`cli\` feature (Cargo.toml)" >&2
  exit 1
fi
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --lib --locked
bash .ci/dependent.sh

cargo test --locked
