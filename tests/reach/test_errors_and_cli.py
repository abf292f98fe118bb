"""Invalid inputs raise errors naming the argument; the CLI prints JSON tubes and benchmarks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.reach.bench import bench_main
from shared.reach import Disc, ReachInputError, reach_tube
from shared.reach.cli import tube_main

GOOD = {"x_radius": [0.01] * 3, "du": [0.1, 0.1], "dt": 0.1, "steps": 5}


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"x0": [np.nan, 0, 0]}, "x0"),
        ({"x0": [0, 0, np.inf]}, "x0"),
        ({"x0": [0, 0]}, "x0"),
        ({"u": [np.nan, 0]}, "u"),
        ({"dt": -0.1}, "dt"),
        ({"dt": 0.0}, "dt"),
        ({"steps": 0}, "steps"),
        ({"steps": 2.5}, "steps"),
        ({"x_radius": [-0.1, 0, 0]}, "x_radius"),
        ({"du": [0.1, -0.1]}, "du"),
        ({"disturbance": [0.1, 0.1, -1]}, "disturbance"),
        ({"max_order": 2}, "max_order"),
        ({"footprint": "disc"}, "footprint"),
    ],
)
def test_reach_tube_rejects_bad_input_naming_the_argument(kwargs: dict, argument: str) -> None:
    args = {"x0": [0, 0, 0], "u": [1.0, 0.0]} | GOOD | kwargs
    x0, u = args.pop("x0"), args.pop("u")
    with pytest.raises(ReachInputError) as err:
        reach_tube(x0, u, **args)
    assert err.value.argument == argument
    assert argument in str(err.value)


def test_tube_cli_prints_time_ordered_2d_sets(capsys: pytest.CaptureFixture[str]) -> None:
    rc = tube_main(
        [
            "--x",
            "1",
            "2",
            "0.5",
            "--x-radius",
            "0.05",
            "0.05",
            "0.02",
            "--v",
            "0.8",
            "--omega",
            "0.3",
            "--dv",
            "0.05",
            "--domega",
            "0.1",
            "--dt",
            "0.1",
            "--steps",
            "15",
            "--footprint-radius",
            "0.3",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    steps = out["steps"]
    assert len(steps) == 15
    assert [s["t0"] for s in steps] == pytest.approx([0.1 * k for k in range(15)])
    assert all(len(s["center"]) == 2 and all(len(g) == 2 for g in s["generators"]) for s in steps)
    ref = reach_tube(
        [1, 2, 0.5],
        [0.8, 0.3],
        x_radius=[0.05, 0.05, 0.02],
        du=[0.05, 0.1],
        dt=0.1,
        steps=15,
        footprint=Disc(0.3),
    )
    assert np.allclose(steps[7]["center"], ref.pos_centers[0, 7])


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--x", "0", "0", "nan", "--v", "1", "--omega", "0"], "--x"),
        (["--x", "0", "0", "0", "--v", "1", "--omega", "0", "--dt", "-1"], "--dt"),
        (["--x", "0", "0", "0", "--v", "1", "--omega", "0", "--steps", "0"], "--steps"),
        (
            ["--x", "0", "0", "0", "--v", "1", "--omega", "0", "--footprint-radius", "-1"],
            "--footprint-radius",
        ),
        (
            ["--x", "0", "0", "0", "--v", "1", "--omega", "0", "--x-radius", "-1", "0", "0"],
            "--x-radius",
        ),
        (["--x", "0", "0", "--v", "1", "--omega", "0"], "--x"),
    ],
)
def test_tube_cli_bad_input_exits_2_naming_the_argument(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        tube_main(argv)
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err


def test_bench_cli_prints_json_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        bench_main(["--robots", "2", "--obstacles", "3", "--repeats", "3", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["robots"] == 2 and out["p50_ms"] > 0 and out["lp_reference_ratio"] > 1
    assert out["kernel_p50_ms"] > 0 and out["lp_reference_basis"].startswith("per_call")
    # The service path really verified both robots (the scene is the geometry gate's).
    assert set(out["decisions"]) - {"hold"} and out["obstacles"] > 0
    assert out["lp_agreement"] > 0.95 and out["lp_agreement_per_call"] > 0.95
