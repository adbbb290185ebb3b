# Sourced by the device scripts (scripts/device-check.sh, scripts/device-general.sh) with
# OUT and G (the gchain binary) set: brings the carried Vulkan loader where the machine has
# none, points the loader at NVIDIA's driver, requires a GPU of every run, and writes the
# adapter ($OUT/adapter.txt) and the GPU test binaries' log ($OUT/tests.log, where .dev
# holds them).
mkdir -p "$OUT"
if ! ldconfig -p | grep -q 'libvulkan.so.1 '; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
if [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export GCHAIN_REQUIRE_GPU=1 WGPU_BACKEND=vulkan
{ nvidia-smi --query-gpu=name,driver_version,clocks.max.sm,memory.total --format=csv || true; $G info; } 2>&1 |
    tee "$OUT/adapter.txt"
if [ -x .dev/gpu_engine ]; then
    for t in gpu_shaders gpu_engine; do
        timeout 60 .dev/$t --test-threads 1 2>&1 | tee -a "$OUT/tests.log" | tail -3
    done
fi
