#!/usr/bin/env python3
"""Checks that the Rust version the workspace declares is true.

Every crate in Cargo.lock must declare a `rust-version` no higher than the workspace's
`rust-version` (read with `cargo metadata`, from the sources cargo already has), and the
Dockerfile's Rust build image must not be older than it. Prints one line per problem,
naming the crate and its version, and exits 1 when there is any.

Usage: check_versions.py [WORKSPACE_DIR]   (default: the repository this script is in)
"""

import json
import pathlib
import re
import subprocess
import sys
import tomllib


def version(text):
    """'1.88' or '1.88.0' as a comparable tuple."""
    parts = [int(p) for p in text.split(".")]
    return tuple(parts + [0] * (3 - len(parts)))


def problems(root):
    manifest = tomllib.loads((root / "Cargo.toml").read_text())
    declared_text = manifest.get("workspace", {}).get("package", {}).get("rust-version")
    if declared_text is None:
        return ["Cargo.toml: [workspace.package] declares no rust-version"]
    declared = version(declared_text)
    meta = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--locked",
         "--manifest-path", str(root / "Cargo.toml")],
        check=True, capture_output=True, text=True,
    )
    found = []
    for p in json.loads(meta.stdout)["packages"]:
        needs = p.get("rust_version")
        if needs and version(needs) > declared:
            found.append(
                f"{p['name']} {p['version']} needs Rust {needs}, "
                f"but the workspace declares rust-version {declared_text}"
            )
    dockerfile = root / "Dockerfile"
    if dockerfile.exists():
        images = re.findall(r"^FROM\s+rust:(\d+\.\d+(?:\.\d+)?)", dockerfile.read_text(), re.M)
        if not images:
            found.append("Dockerfile: no `FROM rust:<version>` build image with a version")
        for image in images:
            if version(image) < declared:
                found.append(
                    f"Dockerfile: the build image rust:{image} is older than the workspace's "
                    f"rust-version {declared_text}"
                )
    return sorted(found)


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent.parent)
    try:
        found = problems(root.resolve())
    except subprocess.CalledProcessError as e:
        print(f"check_versions: cargo metadata failed: {e.stderr.strip()}", file=sys.stderr)
        return 2
    for line in found:
        print(line)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
