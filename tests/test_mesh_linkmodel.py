"""The link model: determinism, the documented formula, asymmetry statistics, outages."""

from __future__ import annotations

import hashlib
import itertools
import math

import pytest

from links.mesh.linkmodel import LinkModel, PerfectLinks
from planner.core.linkmodel import Outage, SeededLinkModel, link_uniform, link_up


def independent_uniform(seed: int, s: int, r: int, k: int) -> float:
    """The formula of docs/messaging.md, written out again from the text."""
    digest = hashlib.sha256(f"parallax-link-v1:{seed}:{s}:{r}:{k}".encode("ascii")).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def test_link_uniform_follows_the_documented_formula() -> None:
    for seed, s, r, k in [(0, 1, 2, 0), (7, 2, 1, 0), (123456789, 18, 3, 999), (-4, 0, 5, 2)]:
        assert link_uniform(seed, s, r, k) == independent_uniform(seed, s, r, k)
    # a pinned value, so an accidental change of the formula cannot pass unnoticed
    assert link_uniform(0, 1, 2, 0) == 0.1980848507254767
    assert link_uniform(7, 3, 1, 12) == 0.35969110666321175
    assert not link_up(0, 0.3, 1, 2, 0)  # 0.198 < 0.3: down
    assert link_up(0, 0.15, 1, 2, 0)


def test_same_seed_same_graphs_other_seed_other_graphs() -> None:
    a, b, c = SeededLinkModel(42, 0.3), SeededLinkModel(42, 0.3), SeededLinkModel(43, 0.3)
    nodes = range(1, 7)
    ga = [a.graph(nodes, k) for k in range(50)]
    assert ga == [b.graph(nodes, k) for k in range(50)]
    assert ga != [c.graph(nodes, k) for k in range(50)]
    assert len(set(ga)) > 40  # the graph changes from round to round


def test_extremes() -> None:
    assert all(link_up(1, 0.0, 1, 2, k) for k in range(1000))
    assert not any(link_up(1, 1.0, 1, 2, k) for k in range(1000))
    assert isinstance(PerfectLinks(), LinkModel)
    assert isinstance(SeededLinkModel(0), LinkModel)
    assert PerfectLinks().accepts(1, 2, 10**9)


def test_drops_are_independent_per_direction_with_the_right_rate() -> None:
    # K rounds of a pair, both directions, p = 0.3. For independent Bernoulli(p) the
    # counts are binomial; 5 standard deviations is far outside what an unbiased
    # uniform gives (and the run is seeded: it cannot flake), but well inside what a
    # broken hash (constant, symmetric, correlated) would produce.
    K, p = 20_000, 0.3
    m = SeededLinkModel(2024, p)
    down_ij = [not m.accepts(1, 2, k) for k in range(K)]
    down_ji = [not m.accepts(2, 1, k) for k in range(K)]

    def close(count: int, q: float) -> bool:
        return abs(count - K * q) <= 5 * math.sqrt(K * q * (1 - q))

    assert close(sum(down_ij), p)
    assert close(sum(down_ji), p)
    both = sum(a and b for a, b in zip(down_ij, down_ji, strict=True))
    i_hears_j_only = sum((not b) and a for a, b in zip(down_ij, down_ji, strict=True))
    assert close(both, p * p)
    assert close(i_hears_j_only, p * (1 - p))  # asymmetric rounds do happen
    # and consecutive rounds are not correlated
    runs = sum(a and b for a, b in itertools.pairwise(down_ij))
    assert abs(runs - (K - 1) * p * p) <= 5 * math.sqrt(K * p * p * (1 - p * p))


def test_directed_override_is_one_way() -> None:
    m = SeededLinkModel(5, 0.0, p_drop_directed={(1, 2): 1.0})
    assert not any(m.accepts(1, 2, k) for k in range(100))
    assert all(m.accepts(2, 1, k) for k in range(100))
    assert m.drop_probability(1, 2) == 1.0 and m.drop_probability(2, 1) == 0.0


def test_outages_cover_half_open_round_ranges() -> None:
    m = SeededLinkModel(0, 0.0, outages=(Outage(1, 2, 5, 8), Outage(3, 4, 0, 2, directed=True)))
    assert [m.accepts(1, 2, k) for k in range(10)] == [k not in (5, 6, 7) for k in range(10)]
    assert [m.accepts(2, 1, k) for k in range(10)] == [k not in (5, 6, 7) for k in range(10)]
    assert [m.accepts(3, 4, k) for k in range(4)] == [False, False, True, True]
    assert all(m.accepts(4, 3, k) for k in range(4))
    assert all(m.accepts(1, 3, k) for k in range(10))


def test_a_killed_node_is_silent_and_deaf_from_its_round_on() -> None:
    m = SeededLinkModel(0, 0.0, kills={3: 4})
    assert [m.accepts(3, 1, k) for k in range(6)] == [True] * 4 + [False] * 2
    assert [m.accepts(1, 3, k) for k in range(6)] == [True] * 4 + [False] * 2
    assert m.graph([1, 2, 3], 5) == {(1, 2), (2, 1)}
    assert len(m.graph([1, 2, 3], 3)) == 6


@pytest.mark.parametrize("p", [-0.1, 1.1])
def test_probabilities_outside_zero_one_are_refused(p: float) -> None:
    with pytest.raises(ValueError):
        SeededLinkModel(0, p)
    with pytest.raises(ValueError):
        SeededLinkModel(0, 0.1, p_drop_directed={(1, 2): p})


def test_seed_must_be_an_int() -> None:
    with pytest.raises(TypeError):
        SeededLinkModel(1.5)  # type: ignore[arg-type]


def test_base_graph_edges_are_undirected_and_exclusive() -> None:
    m = SeededLinkModel(0, 0.0, edges=frozenset({(2, 1), (2, 3)}))
    assert m.accepts(1, 2, 0) and m.accepts(2, 1, 0) and m.accepts(3, 2, 0)
    assert not m.accepts(1, 3, 0) and not m.accepts(3, 1, 0)
    assert m.graph([1, 2, 3], 0) == {(1, 2), (2, 1), (2, 3), (3, 2)}


def test_importing_the_link_model_loads_no_transport() -> None:
    import subprocess
    import sys

    code = (
        "import sys; from planner.core import linkmodel; "
        "bad = {'zenoh', 'threading', 'asyncio', 'socket', 'links.mesh.bus'} & set(sys.modules); "
        "print(sorted(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
