"""The package's shape: the simulator never loads a planner, constants have one definition (the
core's), and every error the core raises arrives as its own subclass of CimkitError."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cimkit
from cimkit import _core, edge
from cimkit import scenarios as S
from cimkit import simulation as sim

PACKAGE = Path(cimkit.__file__).parent


def test_the_simulator_loads_no_planner():
    code = "import sys, cimkit.simulation; print([m for m in sys.modules if m.startswith('cimkit.planners')])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    tree = ast.parse((PACKAGE / "simulation.py").read_text())
    runtime_imports = [
        n.module
        for n in tree.body
        if isinstance(n, ast.ImportFrom) and n.module  # module level, outside `if TYPE_CHECKING`
    ]
    assert not [m for m in runtime_imports if m.startswith("cimkit.planners")]


def test_no_module_redefines_a_constant_the_core_exports():
    exported = {n for n in _core.__all__ if n.isupper()}
    redefined = []
    for f in PACKAGE.rglob("*.py"):
        for node in ast.parse(f.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else []
            targets += [node.target] if isinstance(node, ast.AnnAssign) else []
            for t in targets:
                if isinstance(t, ast.Name) and t.id in exported:
                    redefined.append(f"{f.relative_to(PACKAGE)}: {t.id}")
    assert not redefined


def test_the_planners_speak_the_edge_vocabulary():
    from cimkit.planners import PLANNERS, base, make_planner

    assert base.Maneuver is edge.Maneuver and base.EnvironmentModel is edge.EnvironmentModel
    assert set(PLANNERS) == {"none", "opt", "rl", "remote", "clients"}
    with pytest.raises(
        cimkit.CimkitError, match="unknown planner 'fifo' \\(available: clients, none, opt, remote, rl\\)"
    ):
        make_planner("fifo", cimkit.Map.builtin())


def _spawn(speed: float = 8.0):
    sc = S.Scenario("x", (S.VehicleSpawn(0, "W_to_N", 0, -65.0, speed, S.VehicleKind.CAV),))
    return sim.spawn_arrays(sc, cimkit.Map.builtin())


def _em(x: float):
    return {
        "id": np.array([1], np.uint32),
        "x": np.array([x]),
        "y": np.array([0.0]),
        "heading": np.array([0.0]),
        "speed": np.array([5.0]),
        "length": np.array([4.6]),
        "is_cav": np.array([True]),
        "route": np.array([0], np.int64),
    }


def test_each_kind_of_core_error_is_its_own_exception():
    m = cimkit.Map.builtin()._inner
    cases = [
        (cimkit.errors.MapError, lambda: _core.Map.from_json("{")),
        (cimkit.errors.QueryError, lambda: m.sample_route("W_to_N", -1.0)),
        (cimkit.errors.ScenarioError, lambda: _core.simulate(m, _spawn(speed=1e9))),
        (cimkit.errors.ConfigError, lambda: _core.simulate(m, _spawn(), t_max=float("nan"))),
        (cimkit.errors.PlanError, lambda: _core.OptPlanner(m).plan(_em(float("nan")), 0.0)),
        (cimkit.errors.ModelError, lambda: _core.DriverModel.from_json('{"format": "x"}')),
    ]
    for kind, call in cases:
        with pytest.raises(kind) as e:
            call()
        assert isinstance(e.value, cimkit.CimkitError)
        assert type(e.value) is kind, f"{kind.__name__}: got {type(e.value).__name__}: {e.value}"


def test_a_speed_of_1e9_is_refused_naming_the_plausible_range():
    with pytest.raises(
        cimkit.errors.ScenarioError, match=r"speed 1000000000 m/s is outside the plausible range"
    ):
        _core.simulate(cimkit.Map.builtin()._inner, _spawn(speed=1e9))


def test_the_record_carries_every_vehicles_box():
    r = sim.simulate(S.pilot_site(), "mixed")
    kinds = r.record["is_cav"]
    assert np.all(r.record["length"] > 4.0) and np.all(r.record["width"] > 1.7)
    # CAVs and HDVs differ in size; the metrics read the record's, not a guess.
    assert set(np.unique(r.record["length"][kinds])) != set(np.unique(r.record["length"][~kinds]))
