"""The package's shape: its modules in layers with no import cycle and no upward import (as
crates/cimkit-core/tests/layers.rs guards the core's), the simulator never loads a planner,
constants have one definition (the core's), and every error the core raises arrives as its own
subclass of CimkitError."""

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import cimkit
from cimkit import _core, edge
from cimkit import scenarios as S
from cimkit import simulation as sim

PACKAGE = Path(cimkit.__file__).parent

LAYERS = {
    "cimkit._core": 0,
    "cimkit.errors": 1,
    "cimkit.map": 2,
    "cimkit": 3,  # the package's front: Map, errors, the version
    "cimkit.edge": 3,
    "cimkit.scenarios": 3,
    "cimkit.plotting": 3,
    "cimkit.perception": 4,
    "cimkit.scenario_file": 4,
    "cimkit.simulation": 5,
    "cimkit.metrics": 6,
    "cimkit.plotting.map_plot": 6,
    "cimkit.plotting.run_plot": 6,
    "cimkit.plotting.mcap_file": 6,
    "cimkit.plotting.replay": 7,
    "cimkit.demand": 7,
    "cimkit.driver_model": 7,
    "cimkit.service": 7,
    "cimkit.planners": 8,
    "cimkit.rl": 8,
    "cimkit.sumo": 8,
    "cimkit.evaluation": 9,
    "cimkit.report": 10,
    "cimkit.cli": 11,
}
"""Bottom to top (docs/architecture.md): a module imports only modules of lower layers, or of its
own package (`cimkit.<unit>.*`) without a cycle. A module's layer is its longest prefix's here."""


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(tree: ast.AST, modules: set[str]) -> Iterator[str]:
    """Every cimkit module a source imports, anywhere in it (functions and TYPE_CHECKING too)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.split(".")[0] == "cimkit")
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "cimkit":
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                yield sub if sub in modules else node.module


def layer(module: str) -> int:
    prefix = module
    while prefix not in LAYERS:
        if "." not in prefix:
            raise AssertionError(f"{module} has no layer in LAYERS: give it one")
        prefix = prefix.rsplit(".", 1)[0]
    return LAYERS[prefix]


def unit(module: str) -> str:
    return ".".join(module.split(".")[:2])


def layer_violations(sources: dict[str, str]) -> list[str]:
    """Upward imports and import cycles among `sources` (module name -> source text)."""
    modules = set(sources) | {"cimkit._core"}
    graph: dict[str, set[str]] = {}
    out = []
    for m, text in sources.items():
        deps = {d for d in imports(ast.parse(text), modules) if d != m}
        graph[m] = deps
        for d in sorted(deps):
            if unit(d) != unit(m) and layer(d) >= layer(m):
                out.append(f"{m} (layer {layer(m)}) imports {d} (layer {layer(d)})")
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                out.append("import cycle: " + " -> ".join([*path[path.index(d) :], d]))
            elif d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return out


def package_sources() -> dict[str, str]:
    return {module_name(f, PACKAGE): f.read_text() for f in PACKAGE.rglob("*.py")}


def test_every_module_imports_only_lower_layers_and_no_cycle():
    assert layer_violations(package_sources()) == []


def test_the_layer_check_fails_on_an_upward_import_and_on_a_cycle():
    sources = package_sources()
    upward = {**sources, "cimkit.map": sources["cimkit.map"] + "\nfrom cimkit.planners import PLANNERS\n"}
    assert "cimkit.map (layer 2) imports cimkit.planners (layer 8)" in layer_violations(upward)
    opt = sources["cimkit.planners.opt"]
    cycle = {
        **sources,
        "cimkit.planners.base": sources["cimkit.planners.base"] + "\nimport cimkit.planners.opt\n",
    }
    assert "import cycle:" in " ".join(layer_violations(cycle)) and "from cimkit.planners.base" in opt


def test_no_environment_variable_carries_what_the_command_line_was_told():
    text = (PACKAGE / "cli.py").read_text()
    assert "os.environ" not in text and "setenv" not in text and "putenv" not in text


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


def test_each_run_setting_is_defined_once_and_read_everywhere(monkeypatch):
    """The core's `SimConfig::default()` is the one definition (`_core.SIM_DEFAULTS`): change a
    default there and every config and every subcommand's flag sees it."""
    from cimkit import cli
    from cimkit.evaluation import EvalConfig
    from cimkit.sumo.cosim import SumoConfig

    core = dict(_core.SIM_DEFAULTS)
    assert core == {
        "t_max": 120.0,
        "comm_latency": 0.015,
        "follow_time": 0.0,
        "arrival_gap": 5.0,
        "human_driver": "predictive",
        "human_margin": 1.0,
    }
    changed: dict[str, object] = {k: v + 1.5 for k, v in core.items() if k != "human_driver"}
    changed["human_driver"] = "gap-acceptance"
    for k, v in changed.items():
        monkeypatch.setitem(_core.SIM_DEFAULTS, k, v)
    for cfg in (sim.SimConfig(), SumoConfig().sim, EvalConfig().sim):
        assert {k: getattr(cfg, k) for k in changed} == changed
    flags = {
        "t_max": "t_max",
        "cav_follow_time": "follow_time",
        "cav_arrival_gap": "arrival_gap",
        "human_driver": "human_driver",
        "human_margin": "human_margin",
    }
    for argv in (
        ["simulate", "--scenario", "x"],
        ["evaluate"],
        ["sumo", "--scenario", "x"],
        ["study", "pilot-site"],
    ):
        args = cli.build_parser().parse_args(argv)
        assert {f: getattr(args, f) for f in flags} == {f: changed[k] for f, k in flags.items()}, argv


def test_a_bad_run_setting_is_refused_by_the_core_naming_it():
    from cimkit.sumo.cosim import SumoConfig

    bad_settings = (
        ("t_max", 0.0),
        ("comm_latency", -1.0),
        ("follow_time", float("nan")),
        ("human_margin", 0.0),
        ("human_driver", "reckless"),
    )
    for name, bad in bad_settings:
        with pytest.raises(cimkit.errors.ConfigError, match=name):
            sim.SimConfig(**{name: bad})
        with pytest.raises(cimkit.errors.ConfigError, match=name):
            SumoConfig(sim=sim.SimConfig(**{name: bad}))
        with pytest.raises(cimkit.errors.ConfigError, match=name):
            _core.simulate(cimkit.Map.builtin()._inner, _spawn(), **{name: bad})


def test_values_both_languages_use_have_one_home_in_the_core():
    from cimkit import rl
    from cimkit.planners import opt as opt_planner
    from cimkit.planners import rl as rl_planner

    # The service's key layout: the same function the Rust vehicle client calls.
    assert _core.edge_key(7, "maneuver", "3") == "cimkit/site/7/maneuver/3"
    # The planners' timing, as the service's sites and the in-process planners both run it.
    assert (opt_planner.PERIOD, opt_planner.LATENCY) == (_core.OPT_PERIOD, _core.OPT_LATENCY) == (0.2, 0.05)
    assert (rl_planner.PERIOD, rl_planner.LATENCY) == (_core.RL_PERIOD, _core.RL_LATENCY) == (2.0, 0.3)
    assert rl.EDGE_TYPES is _core.EDGE_TYPES and rl.EDGE_TYPES == {"same_lane": 0, "crossing": 1}
    pytest.importorskip("zenoh")
    from cimkit.service import client, config, wire

    assert wire.key(7, "maneuver", 3) == _core.edge_key(7, "maneuver", "3")
    assert client.SILENCE_TIMEOUT * 1000 == _core.EDGE_SILENCE_TIMEOUT_MS == 1000
    assert config.PERIODS == {"opt": (0.2, 0.05), "rl": (2.0, 0.3)}


def test_every_planner_meets_the_planner_protocol():
    from cimkit.planners import opt, rl

    for planner in (opt.OptPlanner(cimkit.Map.builtin()), rl.RlPlanner(cimkit.Map.builtin())):
        recorded = edge.Recorder(planner)
        assert not planner.wall_clock and planner.stats() is not None
        r = sim.simulate(S.pilot_site(), "full", planner=recorded)
        assert r.outcome == "completed" and recorded.cycles and recorded.sent
        assert recorded.stats() == planner.stats()
        recorded.close()
