#!/usr/bin/env bash
# System packages Python cannot install: libusb-1.0 under the RealSense SDK (pyrealsense2).
# Installs it with apt when it is missing and we may; otherwise says so and goes on (the
# RealSense tests then skip; everything else works).
set -u
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null 2>&1 \
    && echo "installed libusb-1.0-0" && exit 0
fi
echo "note: libusb-1.0-0 is missing and could not be installed (sudo apt-get install libusb-1.0-0);" \
  "the RealSense camera will not work, its tests skip" >&2
exit 0
