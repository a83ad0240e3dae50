#!/usr/bin/env bash
# System packages Python cannot install: libusb-1.0 under the RealSense SDK (pyrealsense2),
# and Chromium's headless shell, in which the tests load `eil report`'s page. Installs what
# is missing with apt when we may; otherwise says so and goes on (the RealSense tests and
# the browser test then skip; everything else works).
set -u
missing=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || missing+=(libusb-1.0-0)
command -v chromium-headless-shell >/dev/null 2>&1 || command -v chromium >/dev/null 2>&1 \
  || missing+=(chromium-headless-shell)
[ ${#missing[@]} -eq 0 ] && exit 0
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  (apt-get update -qq && apt-get install -y -qq "${missing[@]}") >/dev/null 2>&1 \
    && echo "installed ${missing[*]}" && exit 0
fi
echo "note: ${missing[*]} missing and could not be installed (sudo apt-get install ${missing[*]});" \
  "without libusb-1.0-0 the RealSense camera will not work, without Chromium the browser" \
  "test skips; their tests skip" >&2
exit 0
