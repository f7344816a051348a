#!/bin/bash
# An installed dragsim works from its prefix alone: `cmake --install` into a temporary
# prefix, then, from a folder outside the source tree, `dragsim --version`, `dragsim run demo`
# (a scenario by name from PREFIX/share/dragsim/scenarios) and `dragsim fields` with its plot
# drawn by PREFIX/share/dragsim/tools (shown by taking the script away: the note then names
# the prefix's path). Then CPack's .deb, unpacked with dpkg -x (no system-wide install), runs
# the demo the same way and declares Debian's own dependencies.
# Usage: test_install.sh BUILD_DIR
set -euo pipefail
build=$(cd "$1" && pwd)
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
small=(--quiet --steps 600 --set box.lx=40 --set box.ly=30 --set tracer.diameter=6 --set output.checkpoint_every=200)

cmake --install "$build" --prefix "$T/prefix" >/dev/null
bin="$T/prefix/bin/dragsim"
[ -x "$bin" ] || fail "no bin/dragsim in the prefix"
[ -n "$(find "$T/prefix" -path '*/hdf5/plugin/libh5zstd.so')" ] || fail "no HDF5 plugin in the prefix"
version=$("$bin" --version)
[ "$(echo "$version" | wc -l)" = 3 ] || fail "--version printed: $version"
echo "$version" | grep -q "^dragsim [0-9]" || fail "no version line: $version"
echo "$version" | grep -q "^source: " || fail "no source line: $version"
echo "$version" | grep -q "^build: dragsim-ckpt" || fail "no build line: $version"

cd "$T"
"$bin" run demo --out "$T/d" "${small[@]}" || fail "run demo from the prefix"
"$bin" fields "$T/d" --from 300 --to 600 --every 50 >/dev/null 2>"$T/fields.err" || fail "fields from the prefix"
[ -s "$T/d/fields/fields_300_600.png" ] || { cat "$T/fields.err"; fail "fields drew no PNG"; }
mv "$T/prefix/share/dragsim/tools/plot_fields.py" "$T/plot_fields.py"
rm -rf "$T/d/fields"
"$bin" fields "$T/d" --from 300 --to 600 --every 50 >/dev/null 2>"$T/fields.err" || fail "fields without its script"
grep -q "$T/prefix/share/dragsim/tools/plot_fields.py missing" "$T/fields.err" \
  || { cat "$T/fields.err"; fail "the installed dragsim did not look for its script in the prefix"; }

(cd "$build" && cpack -G DEB -B "$T/pkg" >/dev/null) || fail "cpack"
deb=$(ls "$T"/pkg/*.deb)
dpkg-deb -f "$deb" Depends | grep -q "libhdf5" || fail "the .deb does not depend on libhdf5: $(dpkg-deb -f "$deb" Depends)"
dpkg-deb -f "$deb" Depends | grep -q "python3-matplotlib" || fail "the .deb does not depend on python3-matplotlib"
dpkg -x "$deb" "$T/root"
"$T/root/usr/bin/dragsim" run demo --out "$T/deb_run" "${small[@]}" || fail "run demo from the unpacked .deb"
"$T/root/usr/bin/dragsim" fields "$T/deb_run" --from 300 --to 600 --every 50 >/dev/null 2>&1 || fail "fields from the .deb"
[ -s "$T/deb_run/fields/fields_300_600.png" ] || fail "fields from the .deb drew no PNG"
cmp <(grep state_digest "$T/d/summary.json") <(grep state_digest "$T/deb_run/summary.json") \
  || fail "the .deb's demo gives another digest than the prefix's"
echo "OK: install prefix and .deb ($(basename "$deb")) run the demo and fields with their own files"
