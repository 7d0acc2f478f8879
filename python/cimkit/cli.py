"""The `cimkit` command line: one subcommand group per topic, errors as one line and exit code 2."""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from cimkit import __version__
from cimkit.errors import CimkitError, MapError
from cimkit.map import DEFAULT_MAP, Arm, JunctionParams, Map

if TYPE_CHECKING:
    from cimkit.rl.training import TD3Config


def _map_info(args: argparse.Namespace) -> None:
    m = Map.open(args.map)
    info = m.info()
    if args.json:
        print(json.dumps(info, indent=2))
        return
    print(f"map {info['name']}: {len(info['lanes'])} lanes, {len(info['routes'])} routes")
    print("arms:")
    for a in info["arms"]:
        print(f"  {a['id']:<4} {a['rank']:<6} speed limit {a['speed_limit']:.2f} m/s  {a.get('name') or ''}")
    print("routes (s = 0 at the intersection entry):")
    for r in info["routes"]:
        print(
            f"  {r['id']:<8} {r['turn']:<17} s in [{r['s_min']:7.1f}, {r['s_max']:6.1f}] m,"
            f" exit at {r['exit_s']:5.1f} m"
        )
    print("conflicts (zones in each route's arc length):")
    for c in info["conflicts"]:
        (za, zb) = c["zones"]
        print(
            f"  {c['routes'][0]} x {c['routes'][1]}: {c['kind']:<8}"
            f" [{za['s'][0]:5.1f}, {za['s'][1]:5.1f}] / [{zb['s'][0]:5.1f}, {zb['s'][1]:5.1f}] m,"
            f" {c['yielding']} yields ({c['rule']})"
        )


def _map_show(args: argparse.Namespace) -> None:
    from cimkit.plotting.map_plot import plot_map

    m = Map.open(args.map)
    out = plot_map(m, args.output or f"{m.name}.png")
    print(f"wrote {out}")


def _map_sample(args: argparse.Namespace) -> None:
    if not (np.isfinite(args.step) and args.step > 0):
        raise MapError(f"--step must be > 0 m, got {args.step}")
    m = Map.open(args.map)
    writer = csv.writer(sys.stdout, lineterminator="\n", delimiter="," if args.csv else "\t")
    writer.writerow(["route", "s", "x", "y", "heading", "curvature", "speed_limit"])
    for route in m.route_ids:
        p = m.sample_route(route, args.step)
        columns = (p["s"], p["x"], p["y"], p["heading"], p["curvature"], p["speed_limit"])
        for row in zip(*columns, strict=True):
            writer.writerow([route, *(f"{v:.4f}" for v in row)])


def _parse_arm(text: str) -> Arm:
    parts = text.split(":")
    if len(parts) not in (4, 5):
        raise MapError(f"--arm '{text}': expected ID:ANGLE_DEG:major|minor:SPEED_LIMIT[:BEND_DEG]")
    rank: Literal["major", "minor"]
    if parts[2] == "major":
        rank = "major"
    elif parts[2] == "minor":
        rank = "minor"
    else:
        raise MapError(f"--arm '{text}': rank must be major or minor, got '{parts[2]}'")
    try:
        nums = [float(v) for v in [parts[1], parts[3], *parts[4:]]]
    except ValueError:
        raise MapError(f"--arm '{text}': angle, speed limit and bend must be numbers") from None
    return Arm(
        id=parts[0],
        angle_deg=nums[0],
        rank=rank,
        speed_limit=nums[1],
        bend_deg=nums[2] if len(nums) > 2 else 0.0,
    )


def _map_generate(args: argparse.Namespace) -> None:
    params = JunctionParams(
        arms=[_parse_arm(a) for a in args.arm],
        name=args.name,
        lane_width=args.lane_width,
        junction_radius=args.junction_radius,
        arm_length=args.arm_length,
    )
    m = Map.junction(params)
    m.save(args.output)
    print(f"wrote {args.output}: {m!r}")


def _reference(text: str | None) -> tuple[float, float, float] | None:
    """`LAT,LON[,ORIENTATION]` [deg] as a site reference (orientation 0: x points east)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3):
        raise CimkitError(f"--reference '{text}' is not LAT,LON[,ORIENTATION] in degrees")
    return (values[0], values[1], values[2] if len(values) == 3 else 0.0)


MAPEM_SUFFIXES = (".mapem", ".uper")
"""Files `cimkit map import` reads as a MAPEM (UPER), by their suffix."""


def _map_export(args: argparse.Namespace) -> None:
    m = Map.open(args.map)
    out = args.output or Path(f"{m.name}.mapem")
    data = m.to_mapem(args.intersection, _reference(args.reference))
    out.write_bytes(data)
    print(f"wrote {out}: the MAPEM of {m.name} (intersection {args.intersection}, {len(data)} bytes)")


def _map_import_mapem(args: argparse.Namespace) -> None:
    try:
        data = args.source.read_bytes()
    except OSError as e:
        raise CimkitError(f"{args.source}: cannot read: {e.strerror}") from None
    m = Map.from_mapem(data, _reference(args.reference))
    if args.name:
        spec = json.loads(m.to_json())
        spec["name"] = args.name
        m = Map.from_json(json.dumps(spec))
    out = args.output or Path(f"{m.name}.json")
    m.save(out)
    print(f"wrote {out}: {m!r}")


def _map_import(args: argparse.Namespace) -> None:
    from cimkit.sumo.network_import import import_network, list_junctions

    if args.source.suffix.lower() in MAPEM_SUFFIXES:
        return _map_import_mapem(args)
    if args.reference:
        raise CimkitError("--reference applies to a MAPEM (.mapem, .uper)")
    if args.list:
        rows = list_junctions(args.source)
        for r in rows:
            print(f"{r['junction']}\t{r['type']}\t{r['arms']} arms\t{', '.join(r['streets'])}")
        print(f"{len(rows)} junctions an import can take in {args.source}", file=sys.stderr)
        return
    m, report = import_network(args.source, args.junction, args.name)
    out = args.output or Path(f"{m.name}.json")
    m.save(out)
    report_file = out.with_suffix(".import.json")
    report_file.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    print(f"wrote {out}: {m!r}")
    for line in report.lines():
        print(f"  {line}")
    print(f"  (the comparison with SUMO in {report_file})")


def _scenarios_dump(args: argparse.Namespace) -> None:
    from cimkit import scenario_file, scenarios

    m = Map.open(args.map)
    # a map file is named relative to the scenario file, as its loader reads it
    name = (
        args.map
        if args.map in Map.builtin_names()
        else os.path.relpath(Path(args.map).resolve(), args.output.resolve().parent)
    )
    args.output.write_text(scenario_file.dump(scenarios.by_id(args.scenario, m), map_name=name) + "\n")
    print(f"wrote {args.output}")


def _scenario_set(args: argparse.Namespace) -> tuple[Map, list[Any]]:
    """`--map` and the paper's kind of set on it (on Ulm-Lehr with the pilot-site maneuver)."""
    from cimkit import scenarios

    m = Map.open(args.map)
    items = scenarios.paper_set(m)
    if m.name == DEFAULT_MAP:
        items.append(scenarios.pilot_site())
    return m, [s.with_traffic(args.traffic) for s in items] if args.traffic else items


def _scenario_set_json(args: argparse.Namespace, items: list[Any]) -> str:
    from cimkit import scenarios

    return json.dumps(
        {
            "version": scenarios.SCENARIO_SET_VERSION,
            "map": args.map,
            "scenarios": [s.to_dict() for s in items],
        }
    )


def _scenarios_generate(args: argparse.Namespace) -> None:
    m, items = _scenario_set(args)
    args.output.write_text(_scenario_set_json(args, items) + "\n")
    n_enum = sum(1 for s in items if s.id.startswith("enum-"))
    print(
        f"wrote {args.output}: {len(items)} scenarios on map {m.name}"
        f" ({n_enum} enumerated, {sum(1 for s in items if s.id.startswith('rand-'))} random)"
    )


def _scenarios_list(args: argparse.Namespace) -> None:
    from cimkit import scenarios

    _, items = _scenario_set(args)
    if args.json:
        print(_scenario_set_json(args, items))
        return
    print(f"scenario set {scenarios.SCENARIO_SET_VERSION}: {len(items)} scenarios")
    for s in items:
        routes = " ".join(
            f"{v.route}@{-v.s:.0f}m" + (f"[{v.kind.value}]" if args.traffic else "") for v in s.vehicles
        )
        print(f"  {s.id:<12} {len(s.vehicles)} vehicles: {routes}")


def _scenario_and_map(spec: str, map_spec: str | None, demand: Any = None) -> tuple[Any, Map]:
    """A scenario id or file and the map it runs on: `--map` if given (for a file too), else the
    map a scenario file names, else the default. A `demand-<veh/h>-<seed>` id is continuous
    traffic of the shape `demand` (`cimkit.demand.Demand`) gives."""
    from cimkit import scenario_file, scenarios
    from cimkit.demand import Demand, demand_scenario, is_demand

    m = Map.open(map_spec) if map_spec else None
    if spec.endswith(".json") or Path(spec).exists():
        return scenario_file.open_with_map(spec, m)
    m = m or Map.builtin(DEFAULT_MAP)
    if is_demand(spec):
        return demand_scenario(m, demand or Demand(), spec), m
    return scenarios.by_id(spec, m), m


def _write_run(result: Any, m: Map, out: Path, args: argparse.Namespace) -> None:
    """A run's folder: its record, a picture, and what the flags ask for (animation, replay,
    MCAP); the map beside it where it is not built in, for 'cimkit replay'."""
    from cimkit.plotting.run_plot import animate_run, plot_run

    result.save(out)
    if m.name not in Map.builtin_names():
        m.save(out / "map.json")
    plot_run(result, m, out / "run.png")
    if getattr(args, "animate", False):
        animate_run(result, m, out / "run.gif")
    if args.replay:
        from cimkit.plotting.replay import write_replay

        write_replay(result, m, out / "replay.html")
    if args.mcap:
        from cimkit.plotting.mcap_file import write_mcap

        write_mcap(result, m, out / "run.mcap")


def _add_run_outputs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--replay", action="store_true", help="also write replay.html (see 'cimkit replay')")
    parser.add_argument(
        "--mcap", action="store_true", help="also write run.mcap (Foxglove schemas; the mcap extra)"
    )


def _simulate(args: argparse.Namespace) -> None:
    from cimkit import simulation
    from cimkit.demand import is_demand, run_config
    from cimkit.planners import opened_planner

    demand = _demand(args)
    scenario, m = _scenario_and_map(args.scenario, args.map, demand)
    cfg = _sim_config(args, measured_latency=args.measured_latency)
    if is_demand(scenario.id):
        cfg = run_config(cfg, demand)
    with opened_planner(args.planner, m, _planner_options(args)) as planner:
        result = simulation.simulate(scenario, args.traffic, m, planner, cfg)
    out = Path(args.output or f"runs/{scenario.id}-{args.traffic}-{args.planner}")
    _write_run(result, m, out, args)
    left = sum(1 for e in result.events if e[2] == "left")
    print(
        f"{scenario.id}: {args.traffic} traffic, planner {args.planner}: {result.outcome}"
        f" at t = {result.t_end:.1f} s, {left}/{len(scenario.vehicles)} vehicles left,"
        f" {len(result.collisions)} collisions -> {out}/"
    )
    if "clock" in result.config:
        c = result.config["clock"]
        print(
            f"real time x{c['pace']:g}: {c['cycles']} planner cycles ({c['skipped_cycles']} skipped),"
            f" latency p50 {1000 * c['latency_p50']:.0f} ms, max {1000 * c['latency_max']:.0f} ms"
            f" (simulated time), at most {1000 * c['behind_max']:.0f} ms behind the clock"
        )


def _replay(args: argparse.Namespace) -> None:
    from cimkit.plotting.mcap_file import write_mcap
    from cimkit.plotting.replay import write_replay
    from cimkit.simulation import SimResult

    result = SimResult.load(args.run)
    name = result.config.get("map", DEFAULT_MAP)
    if args.map:
        m = Map.open(args.map)
    elif (args.run / "map.json").exists():
        m = Map.load(args.run / "map.json")
    elif name in Map.builtin_names():
        m = Map.builtin(name)
    else:
        raise MapError(f"{args.run} ran on map '{name}', which is not built in: give its file with --map")
    if m.name != name:
        raise MapError(f"{args.run} ran on map '{name}', not on '{m.name}'")
    out = args.output or args.run / "replay.html"
    write_replay(result, m, out)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    if args.mcap:
        write_mcap(result, m, args.mcap)
        print(f"wrote {args.mcap} ({args.mcap.stat().st_size / 1e6:.1f} MB)")


def _sumo(args: argparse.Namespace) -> None:
    from cimkit.metrics import criticality, crossing_order, efficiency
    from cimkit.planners import opened_planner
    from cimkit.sumo.cosim import Cosimulation, SumoConfig

    scenario, m = _scenario_and_map(args.scenario, args.map)
    out = Path(args.output or f"runs/sumo-{scenario.id}-{args.traffic}-{args.planner}")
    cosim = Cosimulation(m, out)
    if args.export_only:
        from cimkit.sumo.routes import write_routes

        routes = write_routes(
            scenario.with_traffic(args.traffic), m, cosim.network, out / f"{scenario.id}.rou.xml"
        )
        print(f"wrote {cosim.network.net} and {routes}")
        return
    with opened_planner(args.planner, m, _planner_options(args)) as planner:
        run = cosim.run(scenario, args.traffic, planner, SumoConfig(sim=_sim_config(args)))
    r = run.result
    _write_run(r, m, out, args)
    order = crossing_order(efficiency(r, m))
    names = {v: k for k, v in scenario.meta.get("nu", {}).items()}
    crit = criticality(r, m)
    print(
        f"{scenario.id} in SUMO: {args.traffic} traffic, planner {args.planner}: {r.outcome}"
        f" at t = {r.t_end:.1f} s, {sum(1 for e in r.events if e[2] == 'left')}/{len(scenario.vehicles)}"
        f" vehicles left, {len(r.collisions)} SUMO collisions, {run.teleports} teleports"
        f" ({run.seconds:.2f} s)\n"
        f"crossing order: {', '.join(names.get(v, str(v)) for v in order)}\n"
        f"SUMO SSM: TTC min {run.ssm['ttc_min']:.2f} s, DRAC max {run.ssm['drac_max']:.2f} m/s², PET min"
        f" {run.ssm['pet_min']:.2f} s; cimkit on the same trajectories: TTC min {crit['ttc_min']:.2f} s,"
        f" DRAC max {crit['drac_max']:.2f} m/s², PET min {crit['pet_min']:.2f} s -> {out}/"
    )


def _sim_config(args: argparse.Namespace, **more: Any) -> Any:
    """The run settings a subcommand's flags give (`cimkit.simulation.SimConfig`)."""
    from cimkit.simulation import SimConfig

    given = {
        "t_max": getattr(args, "t_max", None),
        "realtime": getattr(args, "realtime", None),
        "follow_time": getattr(args, "cav_follow_time", None),
        "arrival_gap": getattr(args, "cav_arrival_gap", None),
        "human_driver": getattr(args, "human_driver", None),
        "human_margin": getattr(args, "human_margin", None),
        "perception_noise": getattr(args, "perception_noise", None),
        "perception_latency": getattr(args, "perception_latency", None),
        "message_loss": getattr(args, "message_loss", None),
    }
    return SimConfig(**{k: v for k, v in given.items() if v is not None}, **more)


def _planner_options(args: argparse.Namespace) -> Any:
    """What the planner flags give the planner factory (`cimkit.planners.PlannerOptions`)."""
    from cimkit.planners import PlannerOptions

    return PlannerOptions(
        margin=getattr(args, "opt_margin", 0.0),
        policy=str(args.rl_policy) if getattr(args, "rl_policy", None) else None,
        endpoint=getattr(args, "endpoint", None),
        site=getattr(args, "site", None) or 1,
        driver_model=str(args.driver_model) if getattr(args, "driver_model", None) else None,
        closure=not getattr(args, "opt_single_changes", False),
        v2x=getattr(args, "v2x", None) or "cimkit",
    )


CLOSE_TIMEOUT = 5.0
"""[s] a stopped service or router waits this long for its network session to close; then it
exits anyway (a zenoh session whose peers died can take longer, seen in the test of three
services behind two routers, and a service manager's stop must not hang)."""


def _run_until_stopped(server: Any, duration: float | None) -> None:
    """Runs a service or router until `duration`, Ctrl-C or SIGTERM (a service manager's stop),
    then closes it (at most `CLOSE_TIMEOUT`) and says so."""
    import signal
    import threading

    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    try:
        server.run(duration)
    except KeyboardInterrupt:
        pass
    finally:
        closing = threading.Thread(target=server.close, daemon=True)
        closing.start()
        closing.join(CLOSE_TIMEOUT)
        if closing.is_alive():
            print(f"stopped (the network session did not close within {CLOSE_TIMEOUT:g} s)", flush=True)
            sys.stderr.flush()
            os._exit(0)  # the session's own threads would hold the interpreter's exit
        print("stopped", flush=True)


def _warn_open(endpoints: list[str]) -> None:
    if endpoints:
        warning = f"warning: {', '.join(endpoints)} takes peers without a certificate (no TLS)"
        print(warning, file=sys.stderr, flush=True)


def _serve(args: argparse.Namespace) -> None:
    from cimkit.service.config import ServiceConfig
    from cimkit.service.server import EdgeService

    cfg = ServiceConfig.load(args.config)
    if args.listen:
        cfg = replace(cfg, listen=tuple(args.listen))
    service = EdgeService(cfg)
    sites = ", ".join(f"site {s.id} ({s.planner} on {s.map})" for s in cfg.sites)
    print(
        f"serving {sites}; zenoh {cfg.mode}, listen {list(cfg.listen)}, connect {list(cfg.connect)}",
        flush=True,
    )
    if cfg.metrics is not None:
        print(f"metrics at http://{cfg.metrics[0]}:{cfg.metrics[1]}/metrics", flush=True)
    _warn_open(cfg.open_without_tls)
    _run_until_stopped(service, args.duration)


def _router(args: argparse.Namespace) -> None:
    from cimkit.service.router import Router
    from cimkit.service.wire import Tls

    files = (args.ca, args.cert, args.key)
    if any(files) and not all(files):
        raise CimkitError("a router with TLS needs --ca, --cert and --key (scripts/site-ca.sh makes them)")
    tls = Tls(*(str(f) for f in files)) if all(files) else None
    router = Router(tuple(args.listen or ()), tuple(args.connect or ()), args.unauthenticated, tls)
    print(f"routing; zenoh router, listen {list(router.listen)}, connect {list(router.connect)}", flush=True)
    _warn_open(router.open_without_tls)
    _run_until_stopped(router, args.duration)


def _add_run_settings(p: argparse.ArgumentParser) -> None:
    """The run settings a subcommand may set (`cimkit.simulation.SimConfig`; defaults the core's)."""
    from cimkit._core import HUMAN_DRIVERS
    from cimkit.simulation import SimConfig

    d = SimConfig()
    p.add_argument(
        "--t-max", type=float, default=d.t_max, help=f"timeout [s] of simulated time (default {d.t_max:g})"
    )
    p.add_argument(
        "--cav-follow-time",
        type=float,
        default=d.follow_time,
        help="[s] a CAV keeps after a vehicle its maneuver says to let go first has left their zone "
        f"(default {d.follow_time:g}: the planner's plan alone, as the paper's; 1: its own safety time"
        " on top)",
    )
    p.add_argument(
        "--cav-arrival-gap",
        type=float,
        default=d.arrival_gap,
        help="[s] a CAV goes before a prioritized vehicle only if that one would reach their zone this "
        f"long after it (default {d.arrival_gap:g}, uulm-mrm/tpl's rule; 0: any gap its 1 s safety time"
        " allows)",
    )
    p.add_argument(
        "--human-driver",
        choices=HUMAN_DRIVERS,
        default=d.human_driver,
        help=f"how the simulated human drivers decide at the junction (default {d.human_driver}):"
        " predictive, the paper's kind (the most progressing motion that keeps a margin to what it"
        " predicts of the others), or gap-acceptance (HCM critical gaps)",
    )
    p.add_argument(
        "--human-margin",
        type=float,
        default=d.human_margin,
        help=f"[s] the predictive drivers' mean margin to the others (default {d.human_margin:g}, our"
        " assumption)",
    )
    p.add_argument(
        "--perception-noise",
        type=float,
        help="[m] the environment model's position error (std, along the lane)",
    )
    p.add_argument("--perception-latency", type=float, help="[s] the environment model's age")
    p.add_argument("--message-loss", type=float, help="probability that an update or a maneuver is lost")


def _add_planner_options(p: argparse.ArgumentParser) -> None:
    """What a planner by name may take (`cimkit.planners.PlannerOptions`)."""
    p.add_argument(
        "--rl-policy", type=Path, help="the rl planner's policy.safetensors (default: the shipped)"
    )
    p.add_argument("--endpoint", help="the edge service's zenoh endpoint, for --planner remote / clients")
    p.add_argument(
        "--site", type=int, help="the service's site id, for --planner remote / clients (default 1)"
    )
    p.add_argument(
        "--v2x",
        choices=("cimkit", "etsi"),
        help="--planner remote: send cimkit's own messages (default) or the standard's: CPMs for "
        "the HDVs, CAMs plus cimkit statuses for the CAVs",
    )
    p.add_argument(
        "--driver-model",
        type=Path,
        help="the driver-model.json opt and rl predict with (default: the shipped)",
    )
    p.add_argument(
        "--opt-single-changes",
        action="store_true",
        help="opt: candidates change one assignment only, no closures (cimkit's search until 2026-12-18)",
    )


def _evaluate(args: argparse.Namespace) -> None:
    from cimkit.evaluation import EvalConfig, evaluate
    from cimkit.scenarios import SlotLayout

    cfg = EvalConfig(
        traffic=tuple(args.traffic),
        planners=tuple(args.planner),
        scenarios=tuple(args.scenario),
        map=args.map,
        sim=_sim_config(args),
        planner_options=_planner_options(args),
        simulator=args.simulator,
        starts=SlotLayout(first_slot=args.first_slot, slot_spacing=args.slot_spacing),
        criticality_window=args.criticality_on,
        demand=_demand(args),
    )
    path = evaluate(cfg, args.output, workers=args.workers, executor=args.executor, address=args.address)
    print(f"wrote {path}")


def _study_pilot_site(args: argparse.Namespace) -> None:
    from cimkit.report.studies import pilot_site_study

    drives = {"baseline": args.baseline, "opt": args.opt, "rl": args.rl}
    print(f"wrote {pilot_site_study(args.output, drives, sim_config=_sim_config(args))}")


def _study_starts(args: argparse.Namespace) -> None:
    from cimkit.report.starts import FIRST_SLOTS, SPACINGS, starts_sweep

    first_slots = tuple(args.first_slots or FIRST_SLOTS)
    md = starts_sweep(args.output, first_slots, tuple(args.spacings or SPACINGS), workers=args.workers)
    print(f"wrote {md}")


def _study_ablation(args: argparse.Namespace) -> None:
    from cimkit.report.ablation import ablation

    print(f"wrote {ablation(args.output, workers=args.workers, docs=args.docs)}")


def _study_margin(args: argparse.Namespace) -> None:
    from cimkit.report.studies import margin_sweep

    print(f"wrote {margin_sweep(args.output, tuple(args.margins), workers=args.workers)}")


def _study_run(args: argparse.Namespace) -> Any:
    from cimkit.report.traffic_studies import Run

    return Run(workers=args.workers, executor=args.executor, address=args.address)


def _demand(args: argparse.Namespace) -> Any:
    from cimkit.demand import Demand

    return Demand(duration=args.duration, warmup=args.warmup)


def _study_demand(args: argparse.Namespace) -> None:
    from cimkit.report.traffic_studies import demand_study

    md = demand_study(
        args.output,
        tuple(args.volumes),
        args.seeds,
        tuple(args.traffic),
        tuple(args.planner),
        _demand(args),
        _sim_config(args),
        _study_run(args),
        args.simulator,
    )
    print(f"wrote {md}")


def _study_penetration(args: argparse.Namespace) -> None:
    from cimkit.report.traffic_studies import penetration_study

    md = penetration_study(
        args.output,
        tuple(args.shares),
        tuple(args.planner),
        args.seeds,
        args.volume,
        tuple(args.scenario),
        _demand(args),
        _study_run(args),
    )
    print(f"wrote {md}")


def _study_perception(args: argparse.Namespace) -> None:
    from cimkit.perception import PERCEPTION_AXES
    from cimkit.report.traffic_studies import perception_study

    levels = {"noise": args.noise, "latency": args.latency, "loss": args.loss}
    axes = {k: (f, tuple(levels[k] or default), label) for k, (f, default, label) in PERCEPTION_AXES.items()}
    md = perception_study(
        args.output, axes, tuple(args.planner), scenarios=tuple(args.scenario), run=_study_run(args)
    )
    print(f"wrote {md}")


def _add_study_executor(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, help="processes or Ray actors (default: all cores)")
    p.add_argument("--executor", choices=["local", "ray"], default="local", help="where the runs run")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")


def _add_demand_shape(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=300.0, help="[s] arrivals over this long")
    p.add_argument("--warmup", type=float, default=60.0, help="[s] arrivals before this are not measured")


def _report(args: argparse.Namespace) -> None:
    from cimkit.report import report

    print(f"wrote {report(args.results, args.output, sumo=args.sumo, pilot=args.pilot, replays=args.replay)}")


def _train_driver_model(args: argparse.Namespace) -> None:
    from cimkit.driver_model.training import IndSource, TrainConfig, train_driver_model

    cfg = TrainConfig.quick() if args.quick else TrainConfig()
    overrides = {"ppo_iterations": args.ppo_iterations, "gap_runs": args.gap_runs, "seed": args.seed}
    cfg = replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    cfg = replace(cfg, gap_class_weights=args.gap_class_weights)
    if args.human_driver:
        cfg = replace(cfg, human_driver=args.human_driver)
    ind = None
    if args.ind:
        if not (args.ind_map and args.ind_recording):
            raise CimkitError("--ind needs --ind-map (the junction's cimkit map) and --ind-recording")
        dx, dy = (float(v) for v in args.ind_offset.split(","))
        ind = IndSource(args.ind, tuple(args.ind_recording), Map.open(args.ind_map), (dx, dy))
    report = train_driver_model(args.output, cfg, ind=ind)
    print(f"wrote {args.output}/driver-model.json ({report['seconds']:.0f} s)")


def rl_training_config(args: argparse.Namespace) -> TD3Config:
    """`cimkit train rl`'s arguments as a TD3Config."""
    from cimkit.rl.training import TD3Config

    # The shipped policy is learned from a random actor (docs/rl.md); the teacher's warm start
    # (demonstrations, cloning, TD3+BC) is asked for by --teacher or one of its weights.
    cfg = TD3Config.quick() if args.quick else TD3Config()
    teacher = args.teacher or args.teacher_weight is not None or args.teacher_until is not None
    if args.no_teacher and teacher:
        raise CimkitError(
            "--no-teacher has no teacher term: drop --teacher / --teacher-weight / --teacher-until"
        )
    if not teacher:
        cfg = cfg.without_teacher()
    overrides = {
        "steps": args.steps,
        "worlds": args.worlds,
        "seed": args.seed,
        "bc_weight": args.teacher_weight,
        "bc_until": args.teacher_until,
        "device": args.device,
        "log_gradients": args.log_gradients or None,
        "platoons": args.platoons,
    }
    return replace(cfg, **{k: v for k, v in overrides.items() if v is not None})


def _train_rl(args: argparse.Namespace) -> None:
    from cimkit.rl.training import train_rl

    report = train_rl(args.output, rl_training_config(args), resume=args.resume)
    print(
        f"wrote {args.output}/policy.safetensors (and the PyTorch actor policy.pt)"
        f" after {report['step']} steps ({report['updates']} updates this run)"
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cimkit", description="Cooperative intersection management toolkit")
    p.add_argument("--version", action="version", version=f"cimkit {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    mp = sub.add_parser("map", help="inspect, draw, sample and generate junction maps")
    msub = mp.add_subparsers(dest="map_command", required=True)
    map_help = f"built-in map name or map file (default: {DEFAULT_MAP})"

    show = msub.add_parser("show", help="draw the junction to a PNG")
    show.add_argument("--map", default=DEFAULT_MAP, help=map_help)
    show.add_argument("-o", "--output", type=Path, help="PNG to write (default: MAPNAME.png)")
    show.set_defaults(func=_map_show)

    info = msub.add_parser("info", help="routes, conflicts, right of way and speed limits")
    info.add_argument("--map", default=DEFAULT_MAP, help=map_help)
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(func=_map_info)

    sample = msub.add_parser("sample", help="every route's centerline sampled along its arc")
    sample.add_argument("--map", default=DEFAULT_MAP, help=map_help)
    sample.add_argument("--step", type=float, default=0.5, help="sample spacing [m] (default 0.5)")
    sample.add_argument("--csv", action="store_true", help="comma-separated (default: tab-separated)")
    sample.set_defaults(func=_map_sample)

    imp = msub.add_parser(
        "import",
        help="one junction of a SUMO network, OpenStreetMap or OpenDRIVE file as a map file",
        description="Reads a .net.xml (sumolib), or an .osm / .xodr file through SUMO's netconvert"
        " (the sumo extra), and writes one unsignalized junction of it as a cimkit map, with a"
        " report of how its conflicts and right of way compare with SUMO's foe matrix.",
    )
    imp.add_argument("source", type=Path, help=".net.xml[.gz], .osm, .xodr or .mapem (UPER) file")
    imp.add_argument("--junction", help="SUMO junction id (default: the only unsignalized one)")
    imp.add_argument(
        "--list", action="store_true", help="list the junctions it can take (id, type, arms, streets)"
    )
    imp.add_argument("--name", help="the map's name (default: FILE-JUNCTION)")
    imp.add_argument("-o", "--output", type=Path, help="map file to write (default: NAME.json)")
    imp.add_argument(
        "--reference",
        metavar="LAT,LON[,ORIENTATION]",
        help="a MAPEM: the map in a tangent plane here (default: the UTM zone of its reference point)",
    )
    imp.set_defaults(func=_map_import)

    exp = msub.add_parser(
        "export",
        help="the junction as a MAPEM (TS 103 301 MAP extended message, UPER)",
        description="Writes the map as one MAPEM intersection: approach lanes as ingress lanes,"
        " exit lanes as egress lanes, each route a connection with its maneuver, the minor arms"
        " yielding; docs/edge.md says how.",
    )
    exp.add_argument("--map", default=DEFAULT_MAP, help=map_help)
    exp.add_argument("--mapem", action="store_true", required=True, help="write a MAPEM (the one format)")
    exp.add_argument("--intersection", type=int, default=1, help="the MAPEM's intersection id (default 1)")
    exp.add_argument(
        "--reference",
        metavar="LAT,LON[,ORIENTATION]",
        help="where a map without a georeference lies on the earth [deg]",
    )
    exp.add_argument("-o", "--output", type=Path, help="file to write (default: MAPNAME.mapem)")
    exp.set_defaults(func=_map_export)

    gen = msub.add_parser("generate", help="write a parametric junction as a map file")
    gen.add_argument(
        "--arm",
        action="append",
        required=True,
        metavar="ID:ANGLE:RANK:LIMIT[:BEND]",
        help="one per arm, e.g. N:90:major:13.9 (angle [deg] from east, limit [m/s], bend [deg])",
    )
    gen.add_argument("--name", default="generated")
    gen.add_argument("--lane-width", type=float, default=3.5, help="[m]")
    gen.add_argument("--junction-radius", type=float, default=10.0, help="[m]")
    gen.add_argument("--arm-length", type=float, default=150.0, help="[m]")
    gen.add_argument("-o", "--output", type=Path, required=True)
    gen.set_defaults(func=_map_generate)

    from cimkit.scenarios import Traffic

    traffic_modes = [t.value for t in Traffic]
    sp = sub.add_parser("scenarios", help="the paper's scenario set, on its junction or any map")
    ssub = sp.add_subparsers(dest="scenarios_command", required=True)
    set_map = (
        f"built-in map name or map file: the set is made for it by the paper's rules (default: {DEFAULT_MAP})"
    )
    sl = ssub.add_parser("list", help="the 480 scenarios of the paper and the pilot-site maneuver")
    sl.add_argument("--json", action="store_true", help="print JSON")
    sl.add_argument("--traffic", choices=traffic_modes, help="assign vehicle kinds for a traffic mode")
    sl.add_argument("--map", default=DEFAULT_MAP, help=set_map)
    sl.set_defaults(func=_scenarios_list)
    sg = ssub.add_parser("generate", help="write the paper's kind of scenario set for a map (JSON)")
    sg.add_argument("--map", default=DEFAULT_MAP, help=set_map)
    sg.add_argument("--traffic", choices=traffic_modes, help="assign vehicle kinds for a traffic mode")
    sg.add_argument("-o", "--output", type=Path, required=True)
    sg.set_defaults(func=_scenarios_generate)
    sd = ssub.add_parser("dump", help="write one scenario as a scenario file (to edit and run)")
    sd.add_argument("scenario", help="scenario id, e.g. enum-000, rand-017, pilot-site")
    sd.add_argument("--map", default=DEFAULT_MAP, help=set_map)
    sd.add_argument("-o", "--output", type=Path, required=True)
    sd.set_defaults(func=_scenarios_dump)

    from cimkit.evaluation import SIMULATORS
    from cimkit.planners import PLANNERS

    sim = sub.add_parser("simulate", help="run one scenario; writes trajectories, events and a picture")
    sim.add_argument(
        "--scenario", required=True, help="scenario id (see 'cimkit scenarios list') or scenario file"
    )
    sim.add_argument("--traffic", default=Traffic.FULL.value, help="hdv, full, mixed, or cav-N for N %% CAVs")
    sim.add_argument("--planner", choices=sorted(PLANNERS), default="none", help="none: non-cooperative CAVs")
    sim.add_argument(
        "--map", help=f"built-in map name or map file (default: the scenario file's map, else {DEFAULT_MAP})"
    )
    _add_run_settings(sim)
    _add_demand_shape(sim)
    sim.add_argument(
        "--measured-latency", action="store_true", help="add the planner's compute time to its latency"
    )
    sim.add_argument(
        "--realtime",
        type=float,
        nargs="?",
        const=1.0,
        metavar="PACE",
        help="pace the run to the wall clock (PACE times as fast, default 1), the planner beside it",
    )
    sim.add_argument("--animate", action="store_true", help="also write run.gif")
    _add_run_outputs(sim)
    _add_planner_options(sim)
    sim.add_argument("-o", "--output", type=Path, help="directory (default runs/SCENARIO-TRAFFIC-PLANNER)")
    sim.set_defaults(func=_simulate)

    ev = sub.add_parser("evaluate", help="run traffic modes x planners x scenarios; resumable")
    ev.add_argument("-o", "--output", type=Path, default=Path("results/evaluation"), help="results folder")
    ev.add_argument(
        "--traffic", nargs="+", default=traffic_modes, help="hdv, full, mixed, or cav-N for N %% CAVs"
    )
    ev.add_argument(
        "--planner", nargs="+", default=["none"], help="planners for automated traffic (none: NC)"
    )
    ev.add_argument(
        "--scenario",
        nargs="*",
        default=[],
        help="scenario ids (default: the paper's 480); demand-<veh/h>-<seed> is continuous traffic",
    )
    _add_demand_shape(ev)
    ev.add_argument("--map", default=DEFAULT_MAP, help=map_help)
    ev.add_argument("--workers", type=int, help="local processes (default: all cores)")
    ev.add_argument("--executor", choices=["local", "ray"], default="local")
    ev.add_argument("--address", help="Ray cluster address (with --executor ray)")
    _add_planner_options(ev)
    ev.add_argument(
        "--opt-margin",
        type=float,
        default=0.0,
        help="the opt planner's safety margin [s] around conflict zones (the paper's: 0)",
    )
    from cimkit.metrics import CRITICALITY_WINDOWS
    from cimkit.scenarios import SlotLayout

    starts = SlotLayout()
    ev.add_argument(
        "--first-slot",
        type=float,
        default=starts.first_slot,
        help=f"[m] from the first start slot to the entry (default {starts.first_slot:g}; an assumption)",
    )
    ev.add_argument(
        "--slot-spacing",
        type=float,
        default=starts.slot_spacing,
        help=f"[m] between start slots (default {starts.slot_spacing:g})",
    )
    ev.add_argument(
        "--criticality-on",
        choices=CRITICALITY_WINDOWS,
        default=CRITICALITY_WINDOWS[0],
        help="criticality on the evaluation segments (the paper's) or over the whole run",
    )
    _add_run_settings(ev)
    ev.add_argument(
        "--simulator",
        choices=SIMULATORS,
        default="cimkit",
        help="cimkit's simulator, or SUMO co-simulation (needs cimkit[sumo])",
    )
    ev.set_defaults(func=_evaluate)

    rpl = sub.add_parser(
        "replay",
        help="a run as one interactive HTML file: map, vehicles, maneuvers, speed, TTC / PET over time",
        description="Reads a run folder (cimkit simulate or sumo) and writes one self-contained HTML"
        " file (Plotly embedded, opens offline) with a time slider and a play button.",
    )
    rpl.add_argument("run", type=Path, help="a run folder (trajectories.parquet, events.json, run.json)")
    rpl.add_argument("-o", "--output", type=Path, help="HTML file to write (default: RUN/replay.html)")
    rpl.add_argument("--map", help="the run's map file, if it is neither built in nor in the run folder")
    rpl.add_argument("--mcap", type=Path, help="also write the run as this MCAP file (Foxglove schemas)")
    rpl.set_defaults(func=_replay)

    su = sub.add_parser(
        "sumo", help="run one scenario in SUMO (co-simulation: SUMO's traffic, cimkit's CAVs and planner)"
    )
    su.add_argument("--scenario", required=True, help="scenario id or scenario file")
    su.add_argument("--traffic", choices=traffic_modes, default=Traffic.FULL.value)
    su.add_argument("--planner", choices=sorted(PLANNERS), default="none", help="none: non-cooperative CAVs")
    su.add_argument("--map", help=f"built-in map name or map file (default: {DEFAULT_MAP})")
    _add_run_settings(su)
    su.add_argument(
        "--realtime",
        type=float,
        nargs="?",
        const=1.0,
        metavar="PACE",
        help="pace to the wall clock (PACE times as fast, default 1); --planner clients needs it",
    )
    _add_planner_options(su)
    su.add_argument(
        "--export-only", action="store_true", help="only write the SUMO network and the scenario's routes"
    )
    _add_run_outputs(su)
    su.add_argument(
        "-o", "--output", type=Path, help="directory (default runs/sumo-SCENARIO-TRAFFIC-PLANNER)"
    )
    su.set_defaults(func=_sumo)

    sv = sub.add_parser("serve", help="run the edge service: planners over zenoh for one or more sites")
    sv.add_argument("--config", type=Path, required=True, help="service file (TOML): [zenoh], [[site]]")
    sv.add_argument("--listen", action="append", help="zenoh endpoint to listen on (overrides the file)")
    sv.add_argument("--duration", type=float, help="stop after this many seconds")
    sv.set_defaults(func=_serve)

    ro = sub.add_parser(
        "router", help="run a zenoh router: sites on several service processes, vehicles through any router"
    )
    ro.add_argument("--listen", action="append", help="endpoint to listen on (default tcp/127.0.0.1:7447)")
    ro.add_argument("--connect", action="append", help="another router to mesh with")
    ro.add_argument(
        "--unauthenticated", action="store_true", help="without TLS, allow listening beyond loopback"
    )
    ro.add_argument("--ca", type=Path, help="the site CA (scripts/site-ca.sh): mutual TLS on every link")
    ro.add_argument("--cert", type=Path, help="the router's certificate, signed by the site CA")
    ro.add_argument("--key", type=Path, help="the router's private key")
    ro.add_argument("--duration", type=float, help="stop after this many seconds")
    ro.set_defaults(func=_router)

    tp = sub.add_parser("train", help="train the planners' learned models")
    tsub = tp.add_subparsers(dest="train_command", required=True)
    dm = tsub.add_parser(
        "driver-model", help="MLP_gap (supervised) and MLP_acc (PPO) of the optimization-based planner"
    )
    dm.add_argument("-o", "--output", type=Path, default=Path("runs/driver-model"), help="folder to write")
    dm.add_argument("--quick", action="store_true", help="a few seconds' run, to check a setup")
    dm.add_argument("--ppo-iterations", type=int, help="PPO iterations for MLP_acc")
    dm.add_argument("--gap-runs", type=int, help="simulated HDV runs per layout for gap decisions")
    dm.add_argument("--seed", type=int)
    dm.add_argument(
        "--gap-class-weights",
        action="store_true",
        help="weigh MLP_gap's classes equally (uncalibrated; cimkit's model before 2026-12-18)",
    )
    from cimkit._core import HUMAN_DRIVERS

    dm.add_argument(
        "--human-driver",
        choices=HUMAN_DRIVERS,
        help="the simulated human drivers whose gap decisions MLP_gap learns (default: the simulator's)",
    )
    dm.add_argument("--ind", type=Path, help="inD data folder: learn gap decisions from drone data instead")
    dm.add_argument("--ind-recording", nargs="+", help="inD recording ids, e.g. 07 08")
    dm.add_argument("--ind-map", help="cimkit map file of the recorded junction")
    dm.add_argument("--ind-offset", default="0,0", help="X,Y added to inD coordinates to reach the map's")
    dm.set_defaults(func=_train_driver_model)
    rl = tsub.add_parser(
        "rl", help="the RL planner's policy: TD3 on the scene graph (checkpoints, resumable)"
    )
    rl.add_argument("-o", "--output", type=Path, default=Path("runs/rl"), help="folder to write")
    rl.add_argument("--quick", action="store_true", help="a short run, to check a setup")
    rl.add_argument("--steps", type=int, help="environment steps of 0.1 s (all worlds at once)")
    rl.add_argument("--worlds", type=int, help="worlds stepped together")
    rl.add_argument("--seed", type=int)
    rl.add_argument(
        "--platoons",
        type=float,
        help="share of training episodes that start as the paper's scenarios, a platoon on each "
        "approach with no gaps (default 0: continuous traffic only)",
    )
    rl.add_argument(
        "--teacher",
        action="store_true",
        help="warm-start from the rule-based teacher: its demonstrations in the replay, cloned "
        "into the actor, and a pull towards it (TD3+BC); without it (the default, the shipped "
        "policy) TD3 starts from a random actor, learns below the safety shield's cap and keeps "
        "to the speed limit (a governor)",
    )
    rl.add_argument(
        "--teacher-weight",
        type=float,
        help="with the teacher: weight of the pull towards it (default 2.5; 0: cloned start only)",
    )
    rl.add_argument(
        "--teacher-until",
        type=float,
        help="with the teacher: fraction of the steps by which that weight falls to 0 (default: it stays)",
    )
    rl.add_argument(
        "--no-teacher",
        action="store_true",
        help="the default, said explicitly: no demonstrations, no cloning, no teacher term",
    )
    rl.add_argument("--device", help="where the networks learn: cpu (default) or cuda")
    rl.add_argument(
        "--log-gradients",
        action="store_true",
        help="log the actor's gradient norms (Q term, teacher term) and update sizes in the curve",
    )
    rl.add_argument("--resume", action="store_true", help="continue from OUTPUT/checkpoint.pt")
    rl.set_defaults(func=_train_rl)

    st = sub.add_parser("study", help="studies over the evaluation grid")
    stsub = st.add_subparsers(dest="study_command", required=True)
    sm = stsub.add_parser("margin", help="opt's safety margin against efficiency and criticality (a figure)")
    sm.add_argument("-o", "--output", type=Path, default=Path("results/margin"), help="results folder")
    sm.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0], help="[s]")
    sm.add_argument("--workers", type=int, help="local processes (default: all cores)")
    sm.set_defaults(func=_study_margin)
    ss = stsub.add_parser(
        "starts", help="the scenarios' starts (first slot, spacing) against deviations and gains (a figure)"
    )
    ss.add_argument("-o", "--output", type=Path, default=Path("results/starts"), help="results folder")
    ss.add_argument("--first-slots", type=float, nargs="+", help="[m] (default 55 60 65 70 75)")
    ss.add_argument("--spacings", type=float, nargs="+", help="[m] (default 15 20 25 30)")
    ss.add_argument("--workers", type=int, help="local processes (default: all cores)")
    ss.set_defaults(func=_study_starts)
    sa = stsub.add_parser(
        "ablation", help="each change toward the paper alone and all together: the fidelity rows of each"
    )
    sa.add_argument("-o", "--output", type=Path, default=Path("results/ablation"), help="results folder")
    sa.add_argument("--docs", type=Path, help="also write the table between its markers in this file")
    sa.add_argument("--workers", type=int, help="local processes (default: all cores)")
    sa.set_defaults(func=_study_ablation)
    sp_ = stsub.add_parser(
        "pilot-site", help="the pilot-site maneuver driven as often as the paper's drives: figures 8 and 9"
    )
    sp_.add_argument("-o", "--output", type=Path, default=Path("results/pilot-site"), help="results folder")
    sp_.add_argument("--baseline", type=int, default=5, help="runs by priority rules (the paper's 5)")
    sp_.add_argument("--opt", type=int, default=12, help="runs with opt (the paper's 12)")
    sp_.add_argument("--rl", type=int, default=20, help="runs with rl (the paper's 20)")
    _add_run_settings(sp_)
    sp_.set_defaults(func=_study_pilot_site)

    from cimkit.demand import DEMAND_SEEDS, DEMAND_VOLUMES, PENETRATION_SHARES, PENETRATION_VOLUME
    from cimkit.perception import PERCEPTION_AXES

    sd = stsub.add_parser(
        "demand", help="delay, stops, throughput per planner against steady demand, with 95 %% CIs (a figure)"
    )
    sd.add_argument("-o", "--output", type=Path, default=Path("results/demand"), help="results folder")
    sd.add_argument("--volumes", type=float, nargs="+", default=list(DEMAND_VOLUMES), help="[veh/h] in all")
    sd.add_argument("--seeds", type=int, default=DEMAND_SEEDS, help="runs per volume (the CIs' units)")
    sd.add_argument("--traffic", nargs="+", default=["full", "mixed"], help="full, mixed or cav-N")
    sd.add_argument("--planner", nargs="+", default=["none", "opt", "rl"])
    sd.add_argument("--simulator", choices=["cimkit", "sumo"], default="cimkit", help="sumo: co-simulation")
    _add_demand_shape(sd)
    _add_run_settings(sd)
    _add_study_executor(sd)
    sd.set_defaults(func=_study_demand)
    spn = stsub.add_parser(
        "penetration",
        help="each planner at 0-100 %% CAVs: the paper's scenarios and steady demand (a figure)",
    )
    spn.add_argument("-o", "--output", type=Path, default=Path("results/penetration"), help="results folder")
    spn.add_argument("--shares", type=int, nargs="+", default=list(PENETRATION_SHARES), help="[%% CAVs]")
    spn.add_argument("--planner", nargs="+", default=["none", "opt", "rl"])
    spn.add_argument("--seeds", type=int, default=DEMAND_SEEDS, help="steady-demand runs per share")
    spn.add_argument("--volume", type=float, default=PENETRATION_VOLUME, help="[veh/h] the steady demand")
    spn.add_argument("--scenario", nargs="*", default=[], help="scenario ids (default: the paper's 480)")
    _add_demand_shape(spn)
    _add_study_executor(spn)
    spn.set_defaults(func=_study_penetration)
    spc = stsub.add_parser(
        "perception",
        help="position noise, latency, message loss against efficiency and criticality (a figure)",
    )
    spc.add_argument("-o", "--output", type=Path, default=Path("results/perception"), help="results folder")
    for axis, (_, levels, label) in PERCEPTION_AXES.items():
        default = " ".join(f"{x:g}" for x in levels)
        spc.add_argument(f"--{axis}", type=float, nargs="+", help=f"levels of {label} (default {default})")
    spc.add_argument("--planner", nargs="+", default=["opt", "rl"])
    spc.add_argument("--scenario", nargs="*", default=[], help="scenario ids (default: the paper's 480)")
    _add_study_executor(spc)
    spc.set_defaults(func=_study_perception)

    rp = sub.add_parser(
        "report", help="write the report (figures 5/6 panels, tables II/III) of an evaluation"
    )
    rp.add_argument("results", type=Path, help="results folder or results.parquet")
    rp.add_argument(
        "-o", "--output", type=Path, help="folder for report.md and figures (default: beside results)"
    )
    rp.add_argument(
        "--sumo", type=Path, help="results of the same grid in SUMO (evaluate --simulator sumo): side by side"
    )
    rp.add_argument(
        "--pilot", type=Path, help="a pilot-site study's pilot.json (study pilot-site): its rows too"
    )
    rp.add_argument(
        "--replay",
        type=Path,
        action="append",
        default=[],
        help="a replay.html of an example run to link (repeatable)",
    )
    rp.set_defaults(func=_report)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except CimkitError as e:
        print(f"cimkit: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        sys.stderr.close()  # output piped into e.g. `head`: not an error
    return 0


if __name__ == "__main__":
    sys.exit(main())
