"""What each install carries: the server's is lean, extras load only where they are used."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PLOTTING = {"matplotlib", "plotly", "seaborn", "bokeh", "pyqtgraph", "altair", "pillow-simd"}
OPTIONAL = {"matplotlib", "rich", "scipy", "cyclonedds", "rosbags"}


def _name(requirement: str) -> str:
    return re.split(r"[\s<>=!~;\[]", requirement.strip(), maxsplit=1)[0].lower()


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def image_requirements() -> set[str]:
    """Distribution names the server image installs, from the Dockerfile's `pip install`
    lines and pyproject (the project's dependencies plus the extras it names)."""
    text = (ROOT / "deploy" / "Dockerfile").read_text().replace("\\\n", " ")
    project = _project()
    names: set[str] = set()
    installs = [m.group(1) for m in re.finditer(r"pip install ([^&\n]+)", text)]
    assert installs, "no `pip install` in deploy/Dockerfile"
    for args in installs:
        for arg in args.split():
            if arg.startswith("-"):
                continue
            spec = re.fullmatch(r"\.(?:\[([\w,-]+)\])?", arg)
            if spec is None:  # a package named directly
                names.add(_name(arg))
                continue
            names |= {_name(r) for r in project["dependencies"]}
            for extra in filter(None, (spec.group(1) or "").split(",")):
                names |= {_name(r) for r in project["optional-dependencies"][extra]}
    return names


def test_the_server_image_installs_no_plotting_library_and_no_extras() -> None:
    names = image_requirements()
    assert {"pydantic", "aiomqtt", "paho-mqtt", "structlog", "numpy", "shapely"} <= names
    assert not names & PLOTTING, names & PLOTTING
    assert not names & OPTIONAL, names & OPTIONAL


def test_the_extras_hold_what_their_commands_need() -> None:
    extras = {k: {_name(r) for r in v} for k, v in _project()["optional-dependencies"].items()}
    assert {"matplotlib", "rich"} <= extras["sim"]
    assert "scipy" in extras["bench"]
    assert {"cyclonedds", "rosbags"} <= extras["ros2"]
    assert not {_name(r) for r in _project()["dependencies"]} & OPTIONAL


# A finder that makes the optional packages look uninstalled, as in the server image.
_BLOCK = textwrap.dedent("""
    import importlib.abc, sys
    BLOCKED = {blocked!r}
    class Uninstalled(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None
    sys.meta_path.insert(0, Uninstalled())
""")


def _without_extras(code: str, blocked: set[str] = OPTIONAL) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _BLOCK.format(blocked=sorted(blocked)) + textwrap.dedent(code)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_every_server_module_imports_without_the_extras() -> None:
    proc = _without_extras("""
        import importlib, json, pkgutil
        import shared, services, contracts
        failed = {}
        for pkg in (contracts, services, shared):
            for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
                try:
                    importlib.import_module(m.name)
                except ModuleNotFoundError as exc:
                    failed[m.name] = exc.name.split(".")[0]
        # What `reachgate serve X` and `reachgate agent --sim` build, for real.
        from services.settings import Settings
        from shared.stack import build_services
        build_services(Settings())
        import shared.process, shared.sim.standalone, services.agent.transport
        print(json.dumps(failed))
    """)
    assert proc.returncode == 0, proc.stderr
    failed = json.loads(proc.stdout)
    # Only modules that exist to use an extra may need one, and only that extra.
    assert failed.get("shared.sim.figures") == "matplotlib"
    assert failed.get("shared.reach.bench") == "scipy"
    others = {m: pkg for m, pkg in failed.items() if m not in ("shared.sim.figures", "shared.reach.bench")}
    assert all(pkg in ("cyclonedds", "rosbags") for pkg in others.values()), others


def test_a_command_without_its_extra_names_the_extra_to_install(tmp_path: Path) -> None:
    proc = _without_extras(f"""
        import sys
        from shared.cli import main
        sys.exit(main(["sim", "--scenario", "S3", "--duration", "0.2", "--out", {str(tmp_path)!r}]))
    """, {"matplotlib"})
    assert proc.returncode == 1, proc.stderr
    assert not (tmp_path / "report.json").exists()  # refused before the run, not after it
    assert proc.stderr.strip().splitlines() == [
        "reachgate: matplotlib is not installed; it is needed for the simulated lab's figures (reachgate sim). "
        "Install the 'sim' extra: pip install 'reachgate[sim]' (from a checkout: pip install -e '.[sim]')"]
    proc = _without_extras("""
        import sys
        from shared.cli import main
        sys.exit(main(["bench", "reach", "--robots", "2", "--repeats", "1"]))
    """)
    assert proc.returncode == 1
    assert "Install the 'bench' extra: pip install 'reachgate[bench]'" in proc.stderr
    # The server's own commands do not need any extra; nor does `status --json`.
    from shared.process import free_port

    proc = _without_extras(f"""
        import sys
        from shared.cli import main
        sys.exit(main(["status", "--broker", "mqtt://127.0.0.1:{free_port()}", "--json", "--window", "0.5"]))
    """)
    assert proc.returncode == 1 and json.loads(proc.stdout)["broker"]["connected"] is False, proc.stderr
    assert "could not connect to the broker" in proc.stderr and "extra" not in proc.stderr
    proc = _without_extras("""
        import sys
        from shared.cli import main
        sys.exit(main(["tube", "--x", "0", "0", "0", "--v", "0.3", "--omega", "0", "--steps", "3"]))
    """)
    assert proc.returncode == 0, proc.stderr
