#!/usr/bin/env bash
# The container's root file system from a dynamically linked skyhold binary:
# the binary stripped to /skyhold, and every shared library it loads (as ldd
# resolves them on the building machine, the dynamic loader included) at the
# same path, so an empty base runs it. The image ships the release binary
# the tests ran, not a second build of it: a static one would compile every
# dependency again for another target (and its C library's resolver would
# still want these libraries at run time).
# Usage: scripts/image_root.sh BINARY DEST
set -euo pipefail

BIN=${1:?usage: $0 BINARY DEST}
DEST=${2:?usage: $0 BINARY DEST}

rm -rf "$DEST"
mkdir -p "$DEST"
strip -o "$DEST/skyhold" "$BIN"

# ldd prints `name => /path (addr)` for a library and `/path (addr)` for the
# loader; the vDSO has no file. A name that does not resolve fails the build.
libs=$(ldd "$BIN") || { echo "image_root: ldd failed on $BIN" >&2; exit 1; }
if grep -q "not found" <<<"$libs"; then
    echo "image_root: $BIN needs a library this machine lacks:" >&2
    grep "not found" <<<"$libs" >&2
    exit 1
fi
for lib in $(awk '/=> \// { print $3; next } /^[[:space:]]*\// { print $1 }' <<<"$libs"); do
    mkdir -p "$DEST$(dirname "$lib")"
    cp -L "$lib" "$DEST$lib"
done
