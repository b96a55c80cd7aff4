#!/usr/bin/env bash
# Builds the git-ignored folders that bench/gpu_suite.sh's device calls carry (cp312 wheels for a
# GPU machine without a package index; each call carries at most 64 MiB in all):
#   .wheels        jax's companions, mujoco, mjx without its test models, flax, optax, orbax, h5py
#   .wheels_tfds   tensorflow-datasets, array-record and their small dependencies
#   .wheels_gl     PyOpenGL (MuJoCo's renderer in the one-at-a-time evaluation baseline)
#   .wheels_orbax  tensorstore, unzipped and xz-packed (tensorstore-*.tar.xz: 15 MB where the wheel
#                  is 22 MB); a call unpacks it with `tar xJf .wheels_orbax/*.tar.xz -C /tmp/pk`
#   .gl            the Debian packages of the GL and EGL loaders MuJoCo's EGL backend opens
#   usage: bash bench/device_wheels.sh   (from the repository root; needs pip, apt-get, xz)
set -euo pipefail
fetch=../shared/device/fetch-wheels.sh
[ -x "$fetch" ] || fetch="bash $fetch"
$fetch .wheels flax==0.12.8 optax==0.2.9 orbax-checkpoint==0.12.13 chex==0.1.92 \
  ml-collections==1.1.0 mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 h5py==3.16.0 tqdm \
  etils==1.15.0 msgpack treescope humanize simplejson nest-asyncio aiofiles protobuf toolz glfw \
  trimesh absl-py pyyaml rich markdown-it-py mdurl pygments importlib-resources zipp psutil
# The GPU machine's torch environment has these two already.
rm -f .wheels/fsspec-*.whl .wheels/typing_extensions-*.whl .wheels/mujoco_studio-*.whl
# mjx's wheel ships test models the benchmarks never open: repack it without them.
for w in .wheels/mujoco_mjx-*.whl; do
  python3 - "$w" <<'EOF'
import os, sys, zipfile
src = sys.argv[1]
tmp = src + '.part'
with zipfile.ZipFile(src) as zin, zipfile.ZipFile(tmp, 'w', zipfile.ZIP_DEFLATED) as zout:
  for item in zin.infolist():
    if '/test_data/' not in item.filename:
      zout.writestr(item, zin.read(item.filename))
os.replace(tmp, src)
EOF
done
$fetch .wheels_tfds tensorflow-datasets==4.9.10 array-record==0.10.0 dm-tree==0.1.10 \
  immutabledict six simple-parsing docstring-parser tensorflow-metadata==1.21.0 termcolor toml \
  wrapt googleapis-common-protos
# promise has no wheel on the index: build one (pure Python).
python3 -m pip wheel -q --no-deps -w .wheels_tfds promise==2.3
$fetch .wheels_gl pyopengl
mkdir -p .wheels_orbax /tmp/device_wheels_ts
$fetch /tmp/device_wheels_ts tensorstore==0.1.87
rm -rf /tmp/device_wheels_ts/unzipped && mkdir /tmp/device_wheels_ts/unzipped
python3 -m zipfile -e /tmp/device_wheels_ts/tensorstore-*.whl /tmp/device_wheels_ts/unzipped
tar cJf .wheels_orbax/tensorstore-0.1.87-cp312.tar.xz.part -C /tmp/device_wheels_ts/unzipped .
mv .wheels_orbax/tensorstore-0.1.87-cp312.tar.xz.part .wheels_orbax/tensorstore-0.1.87-cp312.tar.xz
mkdir -p .gl
(cd .gl && apt-get download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2 \
  >/dev/null)
du -sb .wheels .wheels_tfds .wheels_gl .wheels_orbax .gl
