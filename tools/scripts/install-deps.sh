#!/usr/bin/env bash
# Installs what Kestrel needs beyond the Rust toolchain. Idempotent; safe to re-run.
set -euo pipefail
need=()
command -v cc >/dev/null 2>&1 || need+=(gcc)
# The MCAP logs' zstd: the build links Debian's static libzstd, found by pkg-config,
# rather than compiling zstd's C sources again in every profile.
if ! command -v pkg-config >/dev/null 2>&1; then
  need+=(pkg-config libzstd-dev)
elif ! pkg-config --exists libzstd; then
  need+=(libzstd-dev)
fi
# Optional: cyclictest, which `kestrel jitter --probe` runs beside its own bare loop.
if [ "${KESTREL_INSTALL_CYCLICTEST:-0}" = 1 ]; then
  command -v cyclictest >/dev/null 2>&1 || need+=(rt-tests)
fi
# A one-node Slurm (munge, slurmctld, slurmd, sbatch) that the suite starts in a
# scratch directory to run the README's job array and `kestrel sweep --slurm`; nothing
# is started here. Without recommends: no MariaDB, no mail server (8 s, ~10 MB).
# Root only: the test that starts it skips without root, so a user's install needs none.
slurm=()
if [ "$(id -u)" -eq 0 ]; then
  command -v slurmctld >/dev/null 2>&1 && command -v slurmd >/dev/null 2>&1 && command -v sbatch >/dev/null 2>&1 \
    && command -v munged >/dev/null 2>&1 || slurm+=(slurmctld slurmd slurm-client munge)
fi
if [ ${#need[@]} -gt 0 ] || [ ${#slurm[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    apt-get update -qq
    if [ ${#need[@]} -gt 0 ]; then
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}"
    fi
    if [ ${#slurm[@]} -gt 0 ]; then
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${slurm[@]}"
    fi
  else
    echo "install-deps: please install: ${need[*]} ${slurm[*]}" >&2
    exit 1
  fi
fi
# The Python MCAP reader (a reader we did not write): the tests check that our logs,
# a killed logger's included, open in it.
if ! python3 -c "import mcap, zstandard" >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "mcap==1.6.0" "zstandard>=0.22"
fi
# The live link's independent client: `websockets` speaks foxglove.websocket.v1 to
# `kestrel bridge`, and mcap-ros2-support's CDR decoder (not ours) reads its messages.
if ! python3 -c "import websockets, mcap_ros2.decoder" >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "websockets>=13" "mcap-ros2-support==0.6.0"
fi
# PyYAML: the test that the example CI workflow (tools/deploy/ci) is valid YAML.
if ! python3 -c "import yaml" >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "pyyaml>=6"
fi
# kubernetes-validate: the README's Kubernetes Indexed Job (tools/deploy/kubernetes/)
# checked against Kubernetes' own schema, offline (it ships the schemas).
if ! command -v kubernetes-validate >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "kubernetes-validate==1.37.0"
fi
# The virtual clients' independent checkers: fastkml parses the KML (and ships the
# OGC KML 2.2 and Google gx schemas, which lxml validates against), pymap3d converts
# the log's local positions to WGS-84 (a second implementation beside map_3d).
if ! python3 -c "import fastkml, lxml, pymap3d" >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "fastkml==1.1.0" "lxml>=5" "pymap3d==3.1.0"
fi
# pymavlink, the ground station the MAVLink link is checked with (MAVProxy's and
# QGroundControl's message definitions, not ours).
if ! python3 -c "import pymavlink.mavutil" >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "pymavlink==2.4.49"
fi
echo "install-deps: ok"
