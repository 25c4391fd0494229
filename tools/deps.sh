#!/usr/bin/env bash
# Installs the Debian packages nemf's commands need, if any is missing (sourced by the other scripts).
#   NEMF_DEPS: space-separated package list (the callers set it).
nemf_install_deps() {
  local missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "== installing: ${missing[*]}"
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
}
NEMF_BASE_DEPS=(cmake make g++ libglm-dev doctest-dev libcli11-dev nlohmann-json3-dev
                python3-torch python3-numpy libopenblas0-pthread)
