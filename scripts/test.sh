#!/usr/bin/env bash
# Installs what the tests need on a fresh Debian machine, then runs every check and test:
# the compose file, the declared Rust version, formatting, lints, the whole workspace's tests (unit, property, end-to-end over Zenoh on
# loopback, the CLI, the web server, the README's Python example), and the web UI in
# headless Chromium.
set -euo pipefail
cd "$(dirname "$0")/.."

# Each phase says when it starts, in seconds since this script began.
phase() { echo "test.sh: $* (at ${SECONDS} s)"; }
# The tests run optimised code that a fresh checkout builds from nothing: without
# incremental compilation that build is quicker and its code (simulations, mostly) faster.
export CARGO_PROFILE_RELEASE_INCREMENTAL=false

apt_install() {
    if command -v apt-get >/dev/null 2>&1; then
        if [ "$(id -u)" = 0 ]; then
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
        else
            sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
        fi
    else
        echo "test.sh: please install: $*" >&2
        exit 1
    fi
}

# Rust: the toolchain itself comes from rustup; the linker from the C compiler.
if ! command -v cargo >/dev/null 2>&1; then
    echo "test.sh: cargo not found; install Rust with rustup (https://rustup.rs)" >&2
    exit 1
fi
command -v cc >/dev/null 2>&1 || apt_install build-essential
if command -v rustup >/dev/null 2>&1; then
    rustup component add rustfmt clippy >/dev/null 2>&1 || true
fi

# Python with the stock eclipse-zenoh, mcap and rosbags (ROS 2's CDR and type hashes)
# packages, in a private virtual environment.
command -v python3 >/dev/null 2>&1 || apt_install python3
python3 -m venv --help >/dev/null 2>&1 || apt_install python3-venv
venv=target/python
if ! "$venv/bin/python" -c "import zenoh, mcap, rosbags" >/dev/null 2>&1; then
    rm -rf "$venv"
    python3 -m venv "$venv" || { apt_install python3-venv && python3 -m venv "$venv"; }
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "eclipse-zenoh==1.10.2" "mcap==1.6.0" "rosbags==0.11.9"
fi
export CONAV_PYTHON="$PWD/$venv/bin/python"

# A TrueType font for the study's figures (their text).
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || apt_install fonts-dejavu-core

# The simulated RGB-D camera renders with wgpu on Vulkan: Mesa's CPU device (lavapipe) where
# there is no GPU. (Without any adapter the camera casts on the CPU, more slowly, and
# `cargo test` alone skips the test of the GPU's depth.)
if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1 || ! ldconfig -p | grep -q libvulkan.so.1; then
    apt_install mesa-vulkan-drivers libvulkan1
fi
# With it installed, the camera's tests must find an adapter (not skip the GPU half).
export CONAV_REQUIRE_GPU=1
# Mesa's Vulkan loader wants a runtime directory (without one every process says so).
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "$XDG_RUNTIME_DIR" ]; then
    XDG_RUNTIME_DIR="$(mktemp -d)"
    export XDG_RUNTIME_DIR
fi

# The gamepad driver (gilrs) links libudev, found by pkg-config.
if ! pkg-config --exists libudev 2>/dev/null; then
    apt_install libudev-dev pkg-config
fi

# OpenSSL makes the test certificates for Zenoh's TLS.
command -v openssl >/dev/null 2>&1 || apt_install openssl

# Chromium (Debian's package) and Node.js with playwright-core for the browser tests.
command -v chromium >/dev/null 2>&1 || apt_install chromium
command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || apt_install nodejs npm
(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)

# The compose file, parsed without an engine (Debian's docker-compose).
command -v docker-compose >/dev/null 2>&1 || apt_install docker-compose
docker-compose config -q

phase "formatting"
cargo fmt --all -- --check
# The libraries run no doctests (`doctest = false`: rustdoc's pass over every crate cost
# a minute of the suite for none): a code block in a doc comment must be a `text` one.
python3 - <<'PY'
import os, re, sys
bad = []
for root, dirs, files in os.walk("."):
    dirs[:] = [d for d in dirs if d not in ("target", "node_modules", ".git")]
    for name in files:
        if not name.endswith(".rs"):
            continue
        path = os.path.join(root, name)
        inside = False
        for n, line in enumerate(open(path, encoding="utf-8"), 1):
            m = re.match(r"\s*//[/!]\s?(```+)(.*)$", line)
            if not m:
                continue
            if not inside and m.group(2).strip() != "text":
                bad.append(f"{path}:{n}: a doc code block that is not ```text (doctests are off)")
            inside = not inside
if bad:
    print("\n".join(bad), file=sys.stderr)
    sys.exit(1)
PY

# One build serves the lints, the survey and the tests. Clippy's driver compiles the
# workspace's own crates (and lints them as `cargo clippy --all-targets -- -D warnings`
# does) in the same build the tests run, so no dependency is compiled twice: `cargo
# clippy` would check every dependency once more, and a plain `cargo run` would build them
# again without the tests' features.
clippy_driver="$(rustc --print sysroot)/bin/clippy-driver"
if [ ! -x "$clippy_driver" ]; then
    echo "test.sh: clippy-driver not found at $clippy_driver; install it: rustup component add clippy" >&2
    exit 1
fi
export RUSTC_WORKSPACE_WRAPPER="$clippy_driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
features=(--features conav-drivers/gamepad)
phase "the build of the binaries and of the closed-loop drives, with lints"
# With test targets selected cargo resolves the dependencies' features as for the tests,
# so the binaries are built with the features every later build uses and no dependency is
# compiled twice (`--bins` alone would leave the dev-dependencies' features out: three
# minutes more). The simulator's closed-loop drives are built here too, so that they can
# start as soon as the corridor is surveyed; cargo names their executable.
drives_exe="$(cargo build --release --workspace --bins --test drivers --test closed_loop "${features[@]}" \
    --message-format=json-render-diagnostics | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "closed_loop" and m.get("executable"):
        print(m["executable"])
')"
if [ ! -x "$drives_exe" ]; then
    echo "test.sh: the build did not name the closed-loop drives' executable" >&2
    exit 1
fi
target="${CARGO_TARGET_DIR:-$PWD/target}"
export CONAV_CACHE_DIR="$target/conav-cache"

# From here three things run at once. In the background: the build of everything else
# (the tests, the benches, the examples) under `nice -n 10`, and, once the corridor is
# surveyed, the simulator's closed-loop drives under `nice -n 19`, which run in simulated
# time and give the same result however slowly they go (their executable run as `cargo
# test` runs it, in its crate's folder: cargo itself would wait on the build's lock). In
# the foreground, at normal priority: the survey and the browser tests, whose chair runs
# in real time, then, once the background's build is done, the rest of the workspace's
# tests. The build goes before the drives (the rest of the tests wait on it, nothing waits
# on the drives) and both take only what the foreground leaves.
drives_log="$target/test-drives.log"
build_log="$target/test-build.log"
phase "in the background: the build of the tests (log: $build_log)"
nice -n 10 cargo build --release --workspace --all-targets "${features[@]}" >"$build_log" 2>&1 &
build=$!
drives=""
# A foreground failure stops the background too.
trap 'kill $build $drives 2>/dev/null || true' EXIT
failed() {
    cat "$1"
    echo "test.sh: $2 failed (above)" >&2
    exit 1
}

# The declared rust-version is true for every locked crate and for the Dockerfile (after
# the build, so that cargo has fetched the registry).
python3 scripts/check_versions.py
# The robot's map of the corridor, surveyed once into a cache of this checkout (the tests'
# chairs drive on it, as `conav sim` does), by the binary the build made.
phase "the corridor's survey"
"$target/release/conav" map survey --scenario corridor
phase "in the background: the simulator's closed-loop drives (log: $drives_log)"
(cd sim && exec nice -n 19 "$drives_exe") >"$drives_log" 2>&1 &
drives=$!

phase "the browser tests"
CONAV_BIN="$target/release/conav" node --test tests/browser/

phase "waiting for the background's build"
wait "$build" || failed "$build_log" "the build of the tests"
cat "$build_log"

# The rest of the workspace's tests, beside the closed-loop drives: every test target but
# theirs, named from the manifest so that a new one is never left out. The drives run at
# the lowest priority, so the chair's process on the simulated hardware (in `end_to_end`),
# which runs in real time, is not held back by them.
phase "the workspace's other tests, beside the closed-loop drives"
mapfile -t others < <(cargo metadata --format-version 1 --no-deps | python3 -c '
import json, sys
for p in json.load(sys.stdin)["packages"]:
    for t in p["targets"]:
        if t["kind"] == ["test"] and t["name"] != "closed_loop":
            print("--test"); print(t["name"])
')
cargo test --release --workspace "${features[@]}" --lib --bins "${others[@]}"

phase "waiting for the closed-loop drives"
wait "$drives" || failed "$drives_log" "the closed-loop drives"
trap - EXIT
cat "$drives_log"
phase "done"
