"""Optional packages and the extra that installs each (pyproject `[project.optional-dependencies]`).

The server's own install (and its container image) carries only what the services need.
Plotting, the rich terminal views, scipy's LP reference and the ROS 2 transport are
extras, imported only inside the modules that use them; when one is missing, the CLI
says which extra to install instead of printing a traceback.
"""

from __future__ import annotations

#: Top-level import name → (extra, what needs it).
OPTIONAL: dict[str, tuple[str, str]] = {
    "matplotlib": ("sim", "the simulated lab's figures (reachgate sim)"),
    "rich": ("sim", "the progress bar, tables and live status view (reachgate sim/run/up/status)"),
    "scipy": ("bench", "the LP reference of `reachgate bench reach`"),
    "cyclonedds": ("ros2", "the ROS 2 robot adapter (a team-file robot with `adapter: {kind: ros2}`)"),
    "rosbags": ("ros2", "reading rosbag2 files (reachgate replay)"),
}


def missing_extra_message(exc: ModuleNotFoundError) -> str | None:
    """The sentence to print for a missing optional package, or None if it is not one."""
    top = (exc.name or "").split(".")[0]
    if top not in OPTIONAL:
        return None
    extra, purpose = OPTIONAL[top]
    return (f"reachgate: {top} is not installed; it is needed for {purpose}. "
            f"Install the '{extra}' extra: pip install 'reachgate[{extra}]' (from a checkout: pip install -e '.[{extra}]')")


__all__ = ["OPTIONAL", "missing_extra_message"]
