"""The paper's scenario set: counts, limits, the mixed split, reproducibility, the pilot site."""

import itertools
import json
import subprocess
import sys
from collections import Counter

import pytest

from cimkit import scenarios as S


@pytest.fixture(scope="module")
def paper():
    return S.paper_set()


def test_280_enumerated_plus_200_random(paper):
    ids = [s.id for s in paper]
    assert len(paper) == 480 and len(set(ids)) == 480
    assert sum(i.startswith("enum-") for i in ids) == 280
    assert sum(i.startswith("rand-") for i in ids) == 200


def test_enumeration_counts_342_combinations_of_which_280_conflict(ulm_lehr):
    per_arm = {}
    for r in ulm_lehr.routes:
        per_arm.setdefault(r.from_arm, []).append(r.id)
    options = [[(), *((r,) for r in rs), *itertools.product(rs, repeat=2)] for rs in per_arm.values()]
    combos = [c for c in itertools.product(*options) if any(c)]
    assert len(combos) == 342
    conflicts = {frozenset(c.routes) for c in ulm_lehr.conflicts}
    assert sum(S.has_conflict([r for p in c for r in p], conflicts) for c in combos) == 280


def test_random_scenarios_respect_the_limits(paper):
    for s in paper[280:]:
        per_arm = Counter(v.route.split("_")[0] for v in s.vehicles)
        assert max(per_arm.values()) <= 4 and 2 <= len(s.vehicles) <= 8, s.id


def test_slots_fill_from_the_junction_outwards_at_8_m_s(paper):
    for s in paper:
        by_arm: dict[str, list[float]] = {}
        for v in s.vehicles:
            by_arm.setdefault(v.route.split("_")[0], []).append(v.s)
            assert v.speed == 8.0
        for positions in by_arm.values():
            assert positions == [-65.0 - 15.0 * k for k in range(len(positions))]


def test_mixed_traffic_is_half_cav_and_the_odd_vehicle_varies(paper):
    odd_kinds = Counter()
    for s in paper:
        kinds = Counter(v.kind for v in s.with_traffic("mixed").vehicles)
        n = len(s.vehicles)
        assert kinds[S.VehicleKind.CAV] in ({n // 2} if n % 2 == 0 else {n // 2, n // 2 + 1}), s.id
        if n % 2:
            odd_kinds[kinds[S.VehicleKind.CAV] > n // 2] += 1
    assert odd_kinds[True] > 20 and odd_kinds[False] > 20
    assert all(v.kind is S.VehicleKind.HDV for v in paper[0].with_traffic("hdv").vehicles)


def test_the_set_is_reproducible():
    a = [s.with_traffic("mixed").to_dict() for s in S.paper_set()]
    b = [s.with_traffic("mixed").to_dict() for s in S.paper_set()]
    assert a == b


def test_the_pilot_site_maneuver_and_its_variations():
    nominal = S.by_id("pilot-site")
    assert [v.route for v in nominal.vehicles] == ["E_to_W", "W_to_E", "N_to_E"]
    assert all(v.kind is S.VehicleKind.CAV for v in nominal.vehicles)
    varied = [S.pilot_site(k) for k in range(10)]
    assert len({v.vehicles[0].s for v in varied}) == 10
    assert [v.s for v in nominal.vehicles] == [-65.0, -65.0, -65.0 - S.PILOT_NU_3_BEHIND]
    for p in varied:
        for v, n in zip(p.vehicles, nominal.vehicles, strict=True):
            assert abs(v.s - n.s) <= 5 and abs(v.speed - 8) <= 1


def test_unknown_scenarios_and_bad_layouts_are_refused():
    with pytest.raises(S.ScenarioError, match="unknown scenario 'enum-999'"):
        S.by_id("enum-999")
    with pytest.raises(S.ScenarioError, match="slot layout"):
        S.SlotLayout(first_slot=-1)


def test_scenarios_list_json():
    out = subprocess.run(
        [sys.executable, "-m", "cimkit.cli", "scenarios", "list", "--json", "--traffic", "mixed"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    data = json.loads(out)
    assert data["version"] == S.SCENARIO_SET_VERSION and len(data["scenarios"]) == 481
