"""The edge service as a user runs it: `cimkit serve` in one process, the simulator as its client
over zenoh on loopback in another; garbage on the wire is counted and the service plans on."""

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cimkit import Map, _core, errors, metrics
from cimkit import scenarios as S
from cimkit import simulation as sim

zenoh = pytest.importorskip("zenoh")

from cimkit.service.config import ServiceConfig, SiteConfig  # noqa: E402
from cimkit.service.remote import RemotePlanner  # noqa: E402
from cimkit.service.wire import key, session  # noqa: E402

SITE_CA = Path(__file__).resolve().parents[1] / "scripts" / "site-ca.sh"
# The service's own certificate, as scripts/site-ca.sh writes it into the site folder.
TLS_TABLE = '[tls]\nca = "ca.pem"\ncert = "service.pem"\nkey = "service.key"\n\n'


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """A service for site 1 (opt) and site 2 (rl) listening on a loopback port."""
    d = tmp_path_factory.mktemp("edge")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    (d / "site.toml").write_text(
        f'[zenoh]\nmode = "peer"\nlisten = ["{endpoint}"]\n\n'
        '[[site]]\nid = 1\nplanner = "opt"\n\n[[site]]\nid = 2\nplanner = "rl"\n'
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(d / "site.toml"), "--duration", "300"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert "serving site 1 (opt on ulm-lehr), site 2 (rl on ulm-lehr)" in proc.stdout.readline()
    yield endpoint
    proc.terminate()
    proc.wait(timeout=10)


def assert_nu1_and_nu2_cross_before_nu3(r: sim.SimResult, m: Map, why: str = "") -> None:
    """The pilot-site maneuver's outcome: both CAVs enter the intersection before the HDV."""
    t = {e.vehicle: e.t_entry for e in metrics.efficiency(r, m)}
    assert t[0] < t[2] and t[1] < t[2], f"{why} {t}"


@pytest.mark.parametrize("site", [1, 2])
def test_over_the_network_nu1_and_nu2_cross_before_nu3_as_in_process(service, ulm_lehr, site):
    remote = RemotePlanner(ulm_lehr, service, site)
    try:
        assert remote.planner == ("opt" if site == 1 else "rl")
        r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        stats = remote.stats()
    finally:
        remote.close()
    assert r.outcome == "completed" and r.collisions == []
    assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr)
    assert stats["cycles"] > 0 and stats["messages_out"] > 0 and not stats["dropped"], json.dumps(stats)
    # Lock-step with the planner's latency in simulated time: the same run as in process, every
    # vehicle's trajectory bit for bit (both plan on what the messages carry).
    from cimkit.planners import make_planner

    local = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=make_planner(remote.planner, ulm_lehr))
    assert local.table().equals(r.table())


def test_lock_step_runs_equal_in_process_runs_where_the_wires_centimetre_used_to_tell(service, ulm_lehr):
    # enum-029: each waypoint came back 0.01 m from where the in-process planner put it, and
    # the crossing order changed (benchmarks/lockstep_rows.py runs all 960).
    from cimkit.planners import make_planner

    scenario = S.by_id("enum-029")
    for traffic in ("full", "mixed"):
        remote = RemotePlanner(ulm_lehr, service, 1)
        try:
            r = sim.simulate(scenario, traffic, ulm_lehr, planner=remote)
        finally:
            remote.close()
        local = sim.simulate(scenario, traffic, ulm_lehr, planner=make_planner("opt", ulm_lehr))
        assert local.table().equals(r.table()), traffic


def test_on_the_real_time_clock_the_service_answers_beside_the_running_simulation(service, ulm_lehr):
    """Paced to the wall clock (four times as fast), the simulator keeps stepping while the
    service plans; the measured round trip is the latency, and the pilot-site order holds."""
    remote = RemotePlanner(ulm_lehr, service, 1)
    try:
        r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote, config=sim.SimConfig(realtime=4.0))
    finally:
        remote.close()
    assert r.outcome == "completed" and r.collisions == []
    assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "real time")
    clock = r.config["clock"]
    assert clock["cycles"] > 50 and clock["latency_p50"] >= sim.DT - 1e-9, clock


def test_the_cli_client_runs_the_pilot_site_through_the_service(service, tmp_path, ulm_lehr):
    out = tmp_path / "remote"
    cmd = [sys.executable, "-m", "cimkit.cli", "simulate", "--scenario", "pilot-site", "--planner", "remote"]
    p = subprocess.run(
        [*cmd, "--endpoint", service, "-o", str(out)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    assert "planner remote: completed" in p.stdout and "0 collisions" in p.stdout
    assert_nu1_and_nu2_cross_before_nu3(sim.SimResult.load(out), ulm_lehr)


def test_ten_thousand_garbage_messages_are_counted_and_the_service_plans_on(service, ulm_lehr):
    z = session("peer", connect=(service,))
    try:
        time.sleep(0.5)  # let the peers learn each other's interests
        for k in range(10_000):
            z.put(
                key(1, "status", k % 50),
                bytes((k * 7 + b) % 256 for b in range(k % 40 + 1)),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
        deadline = time.time() + 20
        stats: dict = {}
        while time.time() < deadline:
            stats = json.loads(next(iter(z.get(key(1, "stats"), timeout=5))).ok.payload.to_bytes())
            if sum(stats["dropped"].values()) >= 10_000:
                break
            time.sleep(0.2)
    finally:
        z.close()
    assert sum(stats["dropped"].values()) >= 10_000, stats
    # (garbage whose first byte reads as a GeoNetworking packet's is refused as one)
    garbage = {"malformed", "unknown_version", "empty", "trailing_bytes", "etsi_malformed"}
    assert set(stats["dropped"]) <= garbage, stats
    remote = RemotePlanner(ulm_lehr, service, 1)
    try:
        r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
    finally:
        remote.close()
    assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "still plans")


@pytest.mark.parametrize("site", [1, 2])
def test_the_pilot_site_through_cams_and_cpms_gives_the_in_process_order(service, ulm_lehr, site):
    """`--v2x etsi`: the HDVs as a roadside unit's CPMs, each CAV's state as its CAM beside its
    cimkit status (its route); the site reads them in its UTM frame (the map's georeference)."""
    from cimkit.planners import make_planner

    for traffic in ("full", "mixed"):  # mixed: the pilot site's third vehicle is an HDV, in CPMs
        remote = RemotePlanner(ulm_lehr, service, site, v2x="etsi")
        try:
            r = sim.simulate(S.pilot_site(), traffic, ulm_lehr, planner=remote)
            stats = remote.stats()
        finally:
            remote.close()
        assert r.outcome == "completed" and r.collisions == [], traffic
        assert stats["cycles"] > 0 and not stats["dropped"], stats
        local = sim.simulate(
            S.pilot_site(), traffic, ulm_lehr, planner=make_planner(remote.planner, ulm_lehr)
        )
        order = [e.vehicle for e in sorted(metrics.efficiency(r, ulm_lehr), key=lambda e: e.t_entry)]
        in_process = [e.vehicle for e in sorted(metrics.efficiency(local, ulm_lehr), key=lambda e: e.t_entry)]
        assert order == in_process, (traffic, order, in_process)
        if traffic == "full":  # (mixed: the HDV on the main road goes first, no CAV needs a maneuver)
            assert stats["messages_out"] > 0, stats
            assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "etsi")


def _stats(z) -> dict:
    return json.loads(next(iter(z.get(key(1, "stats"), timeout=5))).ok.payload.to_bytes())


def _put_and_count(service: str, puts: list[tuple[str, bytes]]) -> tuple[dict, dict]:
    """Site 1's counts before and after `puts` (key, payload) on the live keys, once it has
    taken them all in (or after 10 s)."""
    z = session("peer", connect=(service,))
    try:
        time.sleep(0.5)  # let the peers learn each other's interests
        before = _stats(z)
        for k, payload in puts:
            z.put(k, payload)
        deadline, stats = time.time() + 10, before
        while time.time() < deadline and stats["messages_in"] < before["messages_in"] + len(puts):
            time.sleep(0.1)
            stats = _stats(z)
    finally:
        z.close()
    return before, stats


def test_cams_and_cpms_on_the_live_keys_are_read_and_a_malformed_cpm_is_counted(service, ulm_lehr):
    now = int(time.time() * 1000)
    cam = _core.etsi_cam(ulm_lehr._inner, now, (41, -60.0, -20.0, 0.3, 8.0, 4.6, 1.8))
    cpm = _core.etsi_cpm(ulm_lehr._inner, now, 900, (0.0, 0.0), [(7, 20.0, -10.0, 2.6, 6.0, 4.6, 1.8)])
    cpm_key = key(1, "etsi", "cpm", 900)
    before, stats = _put_and_count(
        service, [(key(1, "etsi", "cam", 41), cam), (cpm_key, cpm), (cpm_key, cpm[: len(cpm) // 2])]
    )
    assert stats["messages_in"] - before["messages_in"] == 3, stats
    dropped = {r: n - before["dropped"].get(r, 0) for r, n in stats["dropped"].items()}
    assert {r: n for r, n in dropped.items() if n} == {"etsi_malformed": 1}, stats
    assert stats["known"] >= before["known"] + 2, stats


def test_a_status_or_cam_for_another_station_on_a_stations_key_is_dropped(service, ulm_lehr):
    now = int(time.time() * 1000)
    me = (43, -60.0, -20.0, 0.3, 8.0, 4.6, 1.8)
    cam = _core.etsi_cam(ulm_lehr._inner, now, me)
    before, stats = _put_and_count(
        service,
        [
            (key(1, "status", 44), _core.edge_status(1, now, me, True, [])),  # 43 on 44's key
            (key(1, "etsi", "cam", 44), cam),
            (key(1, "etsi", "cam", 43), cam),  # its own: taken
        ],
    )
    assert stats["dropped"].get("wrong_station", 0) - before["dropped"].get("wrong_station", 0) == 2, stats
    assert stats["messages_in"] - before["messages_in"] == 3, stats


def test_a_service_file_with_problems_names_them(tmp_path):
    bad = tmp_path / "bad.toml"
    for text, message in [
        ("[zenoh]\n", "needs at least one \\[\\[site\\]\\]"),
        ("[[site]]\nid = 1\nplanner = 'fifo'\n", "site 1: unknown planner 'fifo' \\(opt, rl\\)"),
        ("[[site]]\nid = 1\ncolour = 'red'\n", "unexpected keyword argument 'colour'"),
        ("[[site]\n", "not valid TOML"),
        ("[[site]]\nid = 70000\n", "site id 70000 is outside 0..65535"),
    ]:
        bad.write_text(text)
        with pytest.raises(errors.ConfigError, match=message):
            ServiceConfig.load(bad)


def test_a_remote_planner_without_a_service_says_so(ulm_lehr):
    with pytest.raises(errors.CimkitError, match="no edge service answers for site 1"):
        RemotePlanner(ulm_lehr, f"tcp/127.0.0.1:{free_port()}", 1, timeout=0.5)


def _serve(config, endpoint: str, realtime: bool = False, tls: str = "") -> subprocess.Popen[str]:
    """`cimkit serve` for site 1 on opt, written to `config` (with a `[tls]` table if given)."""
    site = '[[site]]\nid = 1\nplanner = "opt"\n' + ("realtime = true\n" if realtime else "")
    config.write_text(f'[zenoh]\nlisten = ["{endpoint}"]\n\n{tls}{site}')
    cmd = [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(config), "--duration", "120"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None and "serving site 1" in proc.stdout.readline()
    return proc


def test_the_service_killed_and_restarted_mid_run_leaves_no_collision(tmp_path, ulm_lehr):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs = [_serve(tmp_path / "site.toml", endpoint)]
    remote = RemotePlanner(ulm_lehr, endpoint, 1, timeout=0.3)
    real_plan, cycle = remote.plan, [0]

    def plan(em):
        cycle[0] += 1
        if cycle[0] == 15:  # killed three seconds in, while nu_3 is still approaching
            procs[0].kill()
            procs[0].wait()
        if cycle[0] == 25:  # and back two seconds later, knowing nothing
            procs.append(_serve(tmp_path / "site.toml", endpoint))
        return real_plan(em)

    remote.plan = plan  # type: ignore[method-assign]
    try:
        r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        stats = remote.stats()
    finally:
        remote.close()
        for p in procs:
            p.kill()
            p.wait()
    assert r.outcome == "completed" and r.collisions == []
    assert remote.silent_cycles >= 10, "the service was down for ten cycles"
    assert stats.get("cycles", 0) > 0, "the restarted service planned again from the next messages"


def test_a_fifth_of_the_cycles_lost_and_300_ms_of_jitter_cause_no_collision(service, ulm_lehr):
    import random

    rng = random.Random(13)
    sample = S.paper_set()[::9][:50]
    cooperated = 0
    for k, sc in enumerate(sample):
        traffic = "full" if k < 25 else "mixed"
        remote = RemotePlanner(ulm_lehr, service, 1)  # one client per run, as the evaluation makes them
        real_plan, base_latency = remote.plan, remote.latency
        sent: list = []

        def lossy(em, real_plan=real_plan, base_latency=base_latency, remote=remote, sent=sent):
            remote.latency = base_latency + rng.uniform(0.0, 0.3)  # late maneuvers
            out = real_plan(em)
            sent.extend(out)
            return [] if rng.random() < 0.2 else out  # lost answers

        remote.plan = lossy  # type: ignore[method-assign]
        try:
            r = sim.simulate(sc, traffic, ulm_lehr, planner=remote)
        finally:
            remote.close()
        assert r.outcome == "completed" and r.collisions == [], (sc.id, traffic, r.collisions)
        cooperated += bool(sent)
    assert cooperated >= 10, f"the service planned maneuvers in {cooperated} of the 50 runs"


def test_a_cav_client_gets_its_maneuver_answers_it_and_falls_back_when_silent(tmp_path, ulm_lehr):
    from cimkit.service.client import Client

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = _serve(tmp_path / "site.toml", endpoint, realtime=True)
    # The pilot site's start: nu_1 E->W, nu_2 W->E, nu_3 N->E, 65 m before the junction.
    cavs = {0: "E_to_W", 1: "W_to_E", 2: "N_to_E"}

    def wall_ms() -> float:
        return time.time() * 1000

    clients = {sid: Client(endpoint, 1, sid, silence_timeout=0.5, clock_ms=wall_ms) for sid in cavs}
    try:
        # The search adds one assignment a cycle: wait until nu_3's maneuver names both.
        deadline, got, preceding = time.time() + 15, None, set()
        while time.time() < deadline and preceding != {0, 1}:
            now = int(time.time() * 1000)
            for sid, route in cavs.items():
                p = ulm_lehr.route_points(route, [-65.0 + 10.0 * k for k in range(13)])
                ahead = list(zip(p["x"][1:].tolist(), p["y"][1:].tolist(), strict=True))
                clients[sid].publish(now, p["x"][0], p["y"][0], p["heading"][0], 8.0, 5.1, 1.89, ahead)
            time.sleep(0.1)
            got = clients[2].maneuver(int(time.time() * 1000))
            preceding = {w[4] for w in got.waypoints if w[4] is not None} if got else set()
        assert got is not None and preceding == {0, 1}, f"nu_3 lets nu_1 and nu_2 go first: {got}"
        clients[2].answer(got, "accept")
        with pytest.raises(errors.QueryError, match="answer 'maybe'"):
            clients[2].answer(got, "maybe")
        proc.kill()
        proc.wait()
        time.sleep(0.8)
        assert clients[2].maneuver(int(time.time() * 1000)) is None, "silent service: back to priority rules"
    finally:
        for c in clients.values():
            c.close()
        proc.kill()


@pytest.mark.parametrize("simulator", ["cimkit", "sumo"])
def test_every_cav_as_its_own_client_of_a_real_time_service_gets_the_pilot_site_order(
    tmp_path, ulm_lehr, simulator
):
    """The simulator talks to the service as the junction's vehicles and sensors do: each CAV a
    vehicle-side client on its own keys, the HDVs as perception, the service on its own clock;
    in cimkit's simulator and with SUMO's vehicles alike."""
    from cimkit.service.fleet import ClientFleet

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = _serve(tmp_path / "site.toml", endpoint, realtime=True)
    fleet = ClientFleet(ulm_lehr, endpoint, 1)
    # A simulator that takes its time to start (SUMO's first start takes about as long) must not
    # age the fleet's first statuses past the service's 1 s `stale_after`: the site clock starts
    # with the run, not with the fleet (all its statuses were once dropped, and NC's order came out).
    time.sleep(1.5)
    try:
        with pytest.raises(errors.CimkitError, match="runs on the wall clock"):
            sim.simulate(S.pilot_site(), "full", ulm_lehr, fleet)
        if simulator == "cimkit":
            r = sim.simulate(S.pilot_site(), "full", ulm_lehr, fleet, sim.SimConfig(realtime=1.0))
        else:
            from cimkit.sumo.cosim import Cosimulation, SumoConfig

            cosim = Cosimulation(ulm_lehr, tmp_path / "sumo")
            r = cosim.run(S.pilot_site(), "full", fleet, SumoConfig(sim=sim.SimConfig(realtime=1.0))).result
            assert r.config["simulator"] == "sumo"
        assert fleet.opened == 3 and len(fleet.clients) <= 1, "one client per CAV, closed once it left"
    finally:
        fleet.close()
        proc.kill()
    assert r.outcome == "completed" and r.collisions == []
    assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, f"clients in {simulator}")
    assert sum(1 for e in r.events if e[2] == "maneuver_received") >= 2
    assert r.config["clock"]["pace"] == 1.0


@pytest.mark.parametrize("link", ["tcp", "tls"])
def test_rust_vehicle_clients_get_their_maneuvers_from_the_python_service(tmp_path, ulm_lehr, link):
    """`cimkit-vehicle` (the Rust client a CAV stack embeds) against `cimkit serve`, over TCP and
    over mutual TLS with a site certificate: the pilot site's three CAVs as Rust clients; nu_3's
    maneuver lets nu_1 and nu_2 go first."""
    import shutil

    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("no Rust toolchain to build the Rust client")
    root = Path(__file__).resolve().parents[1]
    build = [cargo, "build", "--quiet", "--workspace", "--example", "pilot_site"]
    subprocess.run(build, cwd=root, check=True, timeout=900)
    endpoint, files, config, tls = f"{link}/127.0.0.1:{free_port()}", [], tmp_path / "site.toml", ""
    if link == "tls":
        subprocess.run(["bash", str(SITE_CA), str(tmp_path), "cav"], check=True, capture_output=True)
        files = [str(tmp_path / f) for f in ("ca.pem", "cav.pem", "cav.key")]
        tls = TLS_TABLE
    proc = _serve(config, endpoint, realtime=True, tls=tls)
    try:
        out = subprocess.run(
            [str(root / "target" / "debug" / "examples" / "pilot_site"), endpoint, "1", "8", *files],
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        ).stdout
    finally:
        proc.kill()
    held = [json.loads(line) for line in out.splitlines()]
    assert {m["station"] for m in held} == {0, 1, 2}, out
    assert any(m["station"] == 2 and set(m["preceding"]) == {0, 1} for m in held), out


def test_a_burst_of_10000_messages_in_a_second_does_not_stop_the_planning_period(tmp_path, ulm_lehr):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = _serve(tmp_path / "site.toml", endpoint, realtime=True)
    z = session("peer", connect=(endpoint,))

    def stats() -> dict:
        return json.loads(next(iter(z.get(key(1, "stats"), timeout=5))).ok.payload.to_bytes())

    try:
        time.sleep(0.5)
        p = ulm_lehr.route_points("N_to_E", [-60.0 + 10.0 * k for k in range(13)])
        ahead = list(zip(p["x"][1:].tolist(), p["y"][1:].tolist(), strict=True))
        before, started = stats(), time.monotonic()
        for k in range(10_000):  # 50 stations, 200 statuses each, as fast as they go out
            user = (k % 50, float(p["x"][0]), float(p["y"][0]) + (k % 50) * 8.0, 0.0, 8.0, 4.6, 1.8)
            z.put(key(1, "status", k % 50), _core.edge_status(1, int(time.time() * 1000), user, True, ahead))
        burst = time.monotonic() - started
        time.sleep(max(0.0, 2.0 - burst))
        after, elapsed = stats(), time.monotonic() - started
    finally:
        z.close()
        proc.kill()
        proc.wait()
    assert burst < 1.0, f"the burst took {burst:.2f} s: not 10,000 a second"
    assert after["messages_in"] - before["messages_in"] >= 9_000, (before, after)
    cycles = after["cycles"] - before["cycles"]
    assert cycles >= int(elapsed / 0.2) - 2, f"{cycles} cycles in {elapsed:.1f} s: the 5 Hz period held"


def test_mutual_tls_lets_only_peers_with_a_site_certificate_reach_the_service(tmp_path, ulm_lehr):
    from cimkit.service.wire import Tls

    for ca in ("site", "rogue"):
        subprocess.run(
            ["bash", str(SITE_CA), str(tmp_path / ca), "simulator"], check=True, capture_output=True
        )
    endpoint = f"tls/127.0.0.1:{free_port()}"
    proc = _serve(tmp_path / "site" / "site.toml", endpoint, tls=TLS_TABLE)

    def tls(ca: str) -> Tls:
        d = tmp_path / ca
        return Tls(str(d / "ca.pem"), str(d / "simulator.pem"), str(d / "simulator.key"))

    try:
        remote = RemotePlanner(ulm_lehr, endpoint, 1, tls=tls("site"))
        try:
            r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        finally:
            remote.close()
        assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "with the site's certificate, the service plans")
        for who in (None, tls("rogue")):  # no certificate; one from another CA
            with pytest.raises(errors.CimkitError, match="no edge service answers"):
                RemotePlanner(ulm_lehr, endpoint, 1, timeout=0.5, tls=who)
    finally:
        proc.kill()
        proc.wait()
    with pytest.raises(errors.ConfigError, match="tls cert: no file at"):
        Tls(
            str(tmp_path / "site" / "ca.pem"),
            str(tmp_path / "missing.pem"),
            str(tmp_path / "site" / "service.key"),
        )


def test_a_station_may_only_speak_for_itself_and_only_site_certificates_get_in(tmp_path, ulm_lehr):
    from cimkit.service.client import Client
    from cimkit.service.wire import Tls

    names = ["simulator", "station-3", "station-4"]
    subprocess.run(["bash", str(SITE_CA), str(tmp_path), *names], check=True, capture_output=True)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    access = '[access]\nstations = [3]\nsimulators = ["simulator"]\n\n'
    proc = _serve(tmp_path / "site.toml", endpoint, tls=TLS_TABLE + access)

    def tls(name: str) -> Tls:
        return Tls(str(tmp_path / "ca.pem"), str(tmp_path / f"{name}.pem"), str(tmp_path / f"{name}.key"))

    def heard(remote: RemotePlanner) -> int:
        return int(remote.stats()["messages_in"])

    try:
        remote = RemotePlanner(ulm_lehr, endpoint, 1, tls=tls("simulator"))
        r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "the simulator's cycles are served")
        p = ulm_lehr.route_points("N_to_E", [-65.0, -55.0])
        pose = (float(p["x"][0]), float(p["y"][0]), float(p["heading"][0]), 8.0, 4.6, 1.8)
        for station, cert, counted in (
            (3, "station-3", True),
            (4, "station-3", False),
            (4, "station-4", False),
        ):
            client = Client(endpoint, 1, station, tls=tls(cert))
            time.sleep(0.5)
            before = heard(remote)
            client.publish(int(time.time() * 1000), *pose, [(float(p["x"][1]), float(p["y"][1]))])
            time.sleep(0.5)
            client.close()
            assert (heard(remote) > before) == counted, f"station {station} with {cert}'s certificate"
        remote.close()
    finally:
        proc.kill()
        proc.wait()
    bad = tmp_path / "bad.toml"
    bad.write_text("[access]\nstations = [3]\n\n[[site]]\nid = 1\n")
    with pytest.raises(errors.ConfigError, match="needs \\[tls\\]"):
        ServiceConfig.load(bad)


def test_an_endpoint_that_cannot_be_opened_is_refused_in_one_line_naming_it():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        for listen in (endpoint, "tcp/no-such-host.invalid:7447"):
            with pytest.raises(errors.ConfigError) as e:
                session("peer", listen=(listen,))
            message = str(e.value)
            assert listen in message and "\n" not in message and ".rs:" not in message, message


def test_the_metrics_port_shows_the_counts_and_sigterm_stops_the_service_cleanly(tmp_path, ulm_lehr):
    """`[metrics]`: OpenMetrics text at /metrics (what Prometheus scrapes); a service manager's
    SIGTERM ends `cimkit serve` with its sessions closed and exit code 0."""
    import signal
    import urllib.request

    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    config = tmp_path / "site.toml"
    config.write_text(
        f'[zenoh]\nlisten = ["{endpoint}"]\n\n[metrics]\nlisten = "127.0.0.1:{port}"\n\n'
        '[[site]]\nid = 1\nplanner = "opt"\nrealtime = true\n'
    )
    cmd = [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(config)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None and "serving site 1" in proc.stdout.readline()
        assert f"metrics at http://127.0.0.1:{port}/metrics" in proc.stdout.readline()
        time.sleep(0.5)  # a few real-time cycles
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as r:
            assert r.headers["Content-Type"].startswith("application/openmetrics-text")
            text = r.read().decode()
        assert 'cimkit_site_cycles_total{site="1"}' in text and text.endswith("# EOF\n"), text
        cycles = next(line for line in text.splitlines() if line.startswith("cimkit_site_cycles_total"))
        assert int(cycles.split()[-1]) > 0, text
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0 and "stopped" in out, out
    finally:
        proc.kill()


def test_a_second_service_for_a_site_already_served_within_reach_refuses_to_start():
    from cimkit.service.server import EdgeService

    first_endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = EdgeService(ServiceConfig((SiteConfig(1),), listen=(first_endpoint,)))
    try:
        again = ServiceConfig(
            (SiteConfig(2), SiteConfig(1)),
            listen=(f"tcp/127.0.0.1:{free_port()}",),
            connect=(first_endpoint,),
        )
        with pytest.raises(errors.ConfigError, match=r"site 1 is already served by \S+-\d+ within reach"):
            EdgeService(again)
        other = ServiceConfig(
            (SiteConfig(2),), listen=(f"tcp/127.0.0.1:{free_port()}",), connect=(first_endpoint,)
        )
        EdgeService(other).close()  # another site beside it is fine
    finally:
        first.close()


def test_a_flood_of_garbage_is_one_log_line_per_site_and_interval_not_one_per_message():
    from cimkit.service.server import EdgeService

    service = EdgeService(ServiceConfig((SiteConfig(1),), listen=(f"tcp/127.0.0.1:{free_port()}",)))
    lines: list[str] = []
    try:
        for k in range(5_000):
            service.sites[1].core.receive(bytes([k % 256] * (k % 13 + 1)), 0)
        service.run(duration=0.35, log=lines.append, log_interval=0.1)
    finally:
        service.close()
    assert len(lines) == 1, lines
    assert lines[0].startswith("site 1: dropped in the last 0.1 s: "), lines
    counted = sum(int(part.split()[0]) for part in lines[0].split(": ", 2)[2].split(", "))
    assert counted == 5_000, lines


def test_sites_on_three_service_processes_behind_two_routers_reach_vehicles_through_either(
    tmp_path, ulm_lehr
):
    """Routers a and b meshed; site 1 served behind a, sites 2 and 3 each by its own process
    behind b; the pilot site through either router to every site; site 3's process killed (the
    others serve on) and started again."""
    a, b = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    procs: list[subprocess.Popen[str]] = []

    def start(args: list[str], says: str) -> subprocess.Popen[str]:
        cmd = [sys.executable, "-m", "cimkit.cli", *args, "--duration", "120"]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs.append(p)
        assert p.stdout is not None and says in p.stdout.readline()
        return p

    def serve(site: int, planner: str, router: str) -> subprocess.Popen[str]:
        cfg = tmp_path / f"site-{site}.toml"
        cfg.write_text(
            f'[zenoh]\nmode = "client"\nconnect = ["{router}"]\n\n'
            f'[[site]]\nid = {site}\nplanner = "{planner}"\n'
        )
        return start(["serve", "--config", str(cfg)], f"serving site {site} ({planner}")

    def through(router: str, site: int) -> None:
        remote = RemotePlanner(ulm_lehr, router, site, timeout=2.0)
        try:
            r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        finally:
            remote.close()
        assert r.collisions == [] and remote.silent_cycles == 0, f"site {site} through {router}"
        assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, f"site {site} through {router}")

    try:
        start(["router", "--listen", a], "routing")
        start(["router", "--listen", b, "--connect", a], "routing")
        serve(1, "opt", a)
        serve(2, "rl", b)
        third = serve(3, "opt", b)
        for site in (1, 2, 3):
            for router in (a, b):
                through(router, site)
        third.kill()
        third.wait()
        with pytest.raises(errors.CimkitError, match="no edge service answers for site 3"):
            RemotePlanner(ulm_lehr, a, 3, timeout=0.5)
        through(a, 1)
        through(a, 2)
        serve(3, "opt", b)
        through(a, 3)
        # The sites' claims travel through the mesh: a second service for site 3 behind a refuses.
        cfg = tmp_path / "again.toml"
        cfg.write_text(f'[zenoh]\nmode = "client"\nconnect = ["{a}"]\n\n[[site]]\nid = 3\n')
        again = subprocess.run(
            [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(cfg), "--duration", "5"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert again.returncode != 0 and "site 3 is already served by" in again.stderr + again.stdout
    finally:
        for p in procs:
            p.terminate()
        # Five processes close their sessions at once (each within CLOSE_TIMEOUT, 5 s); on two
        # busy cores (the other pytest worker, a training beside it) a router once needed more
        # than 10 s to get the CPU for it.
        for p in procs:
            p.wait(timeout=30)


def test_a_router_with_the_sites_certificates_is_mutual_tls_on_every_link(tmp_path, ulm_lehr):
    """A TLS service behind a TLS router: the simulator with the site's certificate reaches the
    site through the router; a peer without one gets nothing; a tcp/ endpoint beside TLS is
    refused."""
    from cimkit.service.router import Router
    from cimkit.service.wire import Tls

    d = tmp_path / "site"
    subprocess.run(["bash", str(SITE_CA), str(d), "router", "simulator"], check=True, capture_output=True)
    router_at = f"tls/127.0.0.1:{free_port()}"
    (d / "site.toml").write_text(
        f'[zenoh]\nmode = "client"\nconnect = ["{router_at}"]\n\n'
        f'{TLS_TABLE}[[site]]\nid = 1\nplanner = "opt"\n'
    )
    mine = Tls(str(d / "ca.pem"), str(d / "router.pem"), str(d / "router.key"))
    with pytest.raises(
        errors.ConfigError, match=r"tcp/127\.0\.0\.1:1 would let peers in without a certificate"
    ):
        Router((router_at, "tcp/127.0.0.1:1"), tls=mine)
    router = Router((router_at,), tls=mine)
    cmd = [sys.executable, "-m", "cimkit.cli", "serve", "--config", str(d / "site.toml"), "--duration", "60"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None and "serving site 1" in proc.stdout.readline()
        simulator = Tls(str(d / "ca.pem"), str(d / "simulator.pem"), str(d / "simulator.key"))
        remote = RemotePlanner(ulm_lehr, router_at, 1, tls=simulator)
        try:
            r = sim.simulate(S.pilot_site(), "full", ulm_lehr, planner=remote)
        finally:
            remote.close()
        assert_nu1_and_nu2_cross_before_nu3(r, ulm_lehr, "through the TLS router")
        with pytest.raises(errors.CimkitError, match="no edge service answers"):
            RemotePlanner(ulm_lehr, router_at, 1, timeout=0.5)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        router.close()


def test_a_cav_client_ends_only_the_maneuver_a_withdrawal_names():
    """A planner sends a withdrawal in several cycles (`edge::issuer::WITHDRAWAL_CYCLES`): one of
    an old maneuver arriving after a new one must not end the new one."""
    from cimkit.service.client import ReceivedManeuver, held_after

    wp = ((1.0, 2.0, 1000, 9000, 2, None),)

    def m(mid: int, uid: int, waypoints: tuple = wp) -> ReceivedManeuver:
        return ReceivedManeuver(mid, uid, (1, 2), waypoints, 0)

    held = held_after(None, m(7, 0), ends=False)
    assert held == m(7, 0)
    assert held_after(held, m(7, 1, ()), ends=True) is None, "its withdrawal ends it"
    new = held_after(None, m(8, 0), ends=False)
    assert held_after(new, m(7, 2, ()), ends=True) == new, "the old one's withdrawal, sent again"
    assert held_after(m(8, 3), m(8, 2), ends=False) == m(8, 3), "an older revision arriving late"
    assert held_after(new, m(8, 1), ends=False) == m(8, 1)
