"""The Vulkan check of the pipe env's renderer: SAPIEN (ManiSkill3's renderer) needs a Vulkan driver;
:func:`check_vulkan` turns a missing or too old one into :class:`VulkanDriverError`, naming the fix
(``scripts/install_vulkan.sh``), and :func:`default_render_backend` picks ManiSkill's ``render_backend``.
Imports ``sapien`` only inside the probe.
"""

from __future__ import annotations

import shutil
import subprocess

__all__ = ["INSTALL_COMMAND", "VulkanDriverError", "check_vulkan", "default_render_backend", "is_driver_error",
           "vulkan_fix_message", "vulkaninfo_summary"]


class VulkanDriverError(RuntimeError):
    """No Vulkan driver that SAPIEN can render with (none installed, or Mesa's lavapipe older than 24)."""


INSTALL_COMMAND = "apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1 vulkan-tools"


def vulkan_fix_message(detail: str = "") -> str:
    """The error text: what is wrong and the fix (scripts/install_vulkan.sh, i.e. the backports install)."""
    return (
        "SAPIEN (ManiSkill3's renderer) found no usable Vulkan driver"
        + (f" ({detail})" if detail else "")
        + ". Without a GPU it needs Mesa's lavapipe (llvmpipe) Vulkan driver, version 24 or newer; Debian "
        "bookworm's own mesa-vulkan-drivers (22.3) is too old (ErrorFeatureNotPresent) and no driver at all "
        "gives ErrorIncompatibleDriver. Fix, as root: `bash scripts/install_vulkan.sh` (or `make setup-pipe`), "
        "which adds the bookworm-backports apt source (deb822: Suites: bookworm-backports, the URIs and "
        f"Signed-By of debian.sources) and runs `apt-get update && {INSTALL_COMMAND}`. "
        "With an NVIDIA GPU, install the NVIDIA driver instead (it brings its own Vulkan driver). "
        "`vulkaninfo --summary` then lists the device."
    )


def vulkaninfo_summary() -> str:
    """The device lines of ``vulkaninfo --summary`` ('' when vulkaninfo is missing or finds no device)."""
    exe = shutil.which("vulkaninfo")
    if exe is None:
        return ""
    try:
        out = subprocess.run([exe, "--summary"], check=False, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    keep = ("deviceName", "driverInfo", "apiVersion")
    return "; ".join(ln.strip() for ln in out.stdout.splitlines() if any(k in ln for k in keep))


def _probe_render_system(device: str) -> None:
    """Create one SAPIEN RenderSystem: this is where a missing or too old driver fails (RuntimeError)."""
    import sapien

    sapien.render.RenderSystem(sapien.Device(device))


_DRIVER_ERRORS = ("ErrorIncompatibleDriver", "ErrorFeatureNotPresent", "ErrorInitializationFailed",
                  "ErrorExtensionNotPresent", "ErrorLayerNotPresent", "rendering device", "Vulkan", "vk::")
_vulkan_ok: set = set()


def is_driver_error(message: str) -> bool:
    return any(k in message for k in _DRIVER_ERRORS)


def check_vulkan(device: str = "cpu") -> None:
    """Raise :class:`VulkanDriverError`, naming the fix, unless SAPIEN can render on ``device``.

    Probes by creating a SAPIEN RenderSystem (~0.1 s; once per process and device) and turns its
    failures (``vk::createInstanceUnique: ErrorIncompatibleDriver`` without a driver,
    ``vk::PhysicalDevice::createDeviceUnique: ErrorFeatureNotPresent`` with Mesa < 24, "failed to find a
    rendering device") into :func:`vulkan_fix_message`, with ``vulkaninfo --summary``'s device lines.
    """
    if device in _vulkan_ok:
        return
    try:
        _probe_render_system(device)
    except RuntimeError as e:
        if not is_driver_error(str(e)):
            raise
        info = vulkaninfo_summary() or "no device, or vulkaninfo (vulkan-tools) not installed"
        raise VulkanDriverError(vulkan_fix_message(f"SAPIEN: {e}; vulkaninfo: {info}")) from None
    _vulkan_ok.add(device)


def default_render_backend() -> str:
    """ManiSkill's ``render_backend`` for the scene: ``"cpu"`` (lavapipe) when SAPIEN can render there, else
    ``"gpu"`` when an NVIDIA Vulkan driver can (a GPU machine without lavapipe; untested here), else the
    CPU check's :class:`VulkanDriverError`."""
    try:
        check_vulkan("cpu")
        return "cpu"
    except VulkanDriverError as cpu_error:
        try:
            check_vulkan("cuda")
        except Exception:  # noqa: BLE001 - no CUDA device either: report the CPU driver's problem
            raise cpu_error from None
        return "gpu"
