"""One site of the edge service without the network, as it runs for weeks: bounded state however
many road users passed, clocks that lie refused, and the service file's checks."""

import math
import os
from pathlib import Path

import pytest

from cimkit import _core, errors
from cimkit.service.config import ServiceConfig, SiteConfig

SITE, SENDER = 1, 900
EPOCH = 1_700_000_000_000


def rss_mb() -> float:
    """This process's resident memory [MB]."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def sightings(ids: range, t_ms: int, near: tuple[float, float, float]) -> bytes:
    """Perceived cars with these ids as the perception sends them: the first at `near` (x, y,
    heading), the others tracked far out, beyond the map (the sensors see more than the junction)."""
    far = (5_000.0, 5_000.0, 0.0)
    users = [(k, *(near if k == ids[0] else far), 8.0, 4.6, 1.8) for k in ids]
    return _core.edge_objects(SITE, t_ms, SENDER, users)


def test_a_million_road_users_pass_one_site_in_bounded_time_and_memory(ulm_lehr):
    """An accelerated clock: every 100 ms of site time 100 road users the site never heard of, each
    heard once, one of them at the junction (`stale_after` 0.1 s: one car in each environment
    model), and a planning cycle. What the site holds stays what its retention (2 s here) keeps;
    the planning time and the memory do not grow with the million that passed."""
    # docs/benchmarks.md has the same soak with the retention switched off.
    site = _core.EdgeSite(SITE, ulm_lehr._inner, "opt", epoch_ms=EPOCH, stale_after=0.1, retention=2.0)
    per_cycle, cycles = 100, 10_000
    p = ulm_lehr.route_points("N_to_E", [-60.0])
    near = (float(p["x"][0]), float(p["y"][0]), float(p["heading"][0]))
    start: dict[str, float] = {}
    for c in range(cycles):
        t = EPOCH + 100 * c
        site.receive(sightings(range(c * per_cycle, (c + 1) * per_cycle), t, near), t)
        site.plan(t)
        if c == 1_000:  # warmed up: the window of planning times and the memory as they start
            s = site.stats
            start = {"p50": s["planning_p50"] or math.nan, "rss": rss_mb(), "known": site.known}
    end = site.stats
    assert end["cycles"] == cycles and end["forgotten"] == cycles * per_cycle - site.known
    assert site.known == start["known"] <= 21 * per_cycle, "what the last 2 s brought"
    assert end["planning_p50"] is not None and end["planning_p99"] is not None
    # The median cycle at the end within 20 % of the start's (plus 1 ms: the other test process
    # shares the two cores, and the p99 of sub-millisecond cycles follows its bursts, seen at
    # 4.8 ms), the p99 under 25 ms; holding the million, a cycle walks them all and takes
    # tens of milliseconds (11.5 ms at the p99 after 200,000 already, docs/benchmarks.md).
    assert end["planning_p50"] <= 1.2 * start["p50"] + 1e-3, (start, end)
    assert end["planning_p99"] < 0.025, (start, end)
    assert rss_mb() - start["rss"] < 10.0, (start, rss_mb())


def test_a_status_an_hour_ahead_is_refused_and_the_next_correct_ones_are_used(ulm_lehr):
    site = _core.EdgeSite(SITE, ulm_lehr._inner, "opt", epoch_ms=EPOCH)
    t = EPOCH + 10_000
    p = ulm_lehr.route_points("W_to_E", [-60.0])
    vehicle = (5, float(p["x"][0]), float(p["y"][0]), float(p["heading"][0]), 8.0, 5.1, 1.89)
    site.receive(_core.edge_status(SITE, t, vehicle, True, []), t)
    site.receive(_core.edge_status(SITE, t + 3_600_000, vehicle, True, []), t)
    assert site.stats["dropped"] == {"future": 1} and site.latest_ms == t
    for k in range(1, 6):
        site.receive(_core.edge_status(SITE, t + 100 * k, vehicle, True, []), t + 100 * k)
    assert site.stats["dropped"] == {"future": 1}, "none of the correct statuses was dropped"
    assert site.latest_ms == t + 500


def test_the_stats_are_strict_json_before_the_first_cycle(ulm_lehr):
    import json

    stats = _core.EdgeSite(SITE, ulm_lehr._inner, "rl").stats
    assert stats["planning_p99"] is None
    json.dumps(stats, allow_nan=False)


def sites(*ids: int) -> tuple[SiteConfig, ...]:
    return tuple(SiteConfig(i) for i in ids)


def test_the_service_file_refuses_what_would_serve_wrongly(tmp_path):
    with pytest.raises(errors.ConfigError, match=r"site id\(s\) 1 configured more than once"):
        ServiceConfig(sites(1, 2, 1))
    f = tmp_path / "site.toml"
    f.write_text('[[site]]\nid = 3\nplanner = "opt"\n\n[[site]]\nid = 3\nplanner = "rl"\n')
    with pytest.raises(errors.ConfigError, match=rf"{f}: site id\(s\) 3 configured more than once"):
        ServiceConfig.load(f)
    # Without [tls]: loopback by default, and nothing beyond it unless the file says so.
    assert ServiceConfig(sites(1)).listen == ("tcp/127.0.0.1:7447",)
    assert ServiceConfig(sites(1), listen=("tcp/[::1]:7447", "tcp/localhost:1")).open_without_tls == []
    with pytest.raises(errors.ConfigError, match=r"listen tcp/0.0.0.0:7447 without \[tls\]"):
        ServiceConfig(sites(1), listen=("tcp/0.0.0.0:7447",))
    opened = ServiceConfig(sites(1), listen=("tcp/0.0.0.0:7447",), unauthenticated=True)
    assert opened.open_without_tls == ["tcp/0.0.0.0:7447"]
    f.write_text('[metrics]\nlisten = "9464"\n\n[[site]]\nid = 1\n')
    with pytest.raises(errors.ConfigError, match=r"\[metrics\] listen must be HOST:PORT, not '9464'"):
        ServiceConfig.load(f)
    f.write_text('[metrics]\nlisten = "0.0.0.0:9464"\n\n[[site]]\nid = 1\n')
    assert ServiceConfig.load(f).metrics == ("0.0.0.0", 9464)


def test_with_tls_every_endpoint_must_be_tls(tmp_path):
    import subprocess

    ca = Path(__file__).resolve().parents[1] / "scripts" / "site-ca.sh"
    subprocess.run(["bash", str(ca), str(tmp_path)], check=True, capture_output=True)
    f = tmp_path / "site.toml"
    tls = '[tls]\nca = "ca.pem"\ncert = "service.pem"\nkey = "service.key"\n\n[[site]]\nid = 1\n'
    f.write_text('[zenoh]\nlisten = ["tls/0.0.0.0:7447", "tcp/0.0.0.0:7448"]\n\n' + tls)
    with pytest.raises(errors.ConfigError, match=r"every endpoint must be tls/: tcp/0.0.0.0:7448"):
        ServiceConfig.load(f)
    f.write_text('[zenoh]\nlisten = ["tls/0.0.0.0:7447"]\n\n' + tls)
    assert ServiceConfig.load(f).open_without_tls == []
