"""skillgraph-bag compare: decoded messages per topic, in order, log times ignored."""

from __future__ import annotations

from pathlib import Path

from skillgraph.bags.compare import compare_bags
from skillgraph_cli.bag import main as bag_main

DEMOS = Path(__file__).resolve().parents[2] / "recordings" / "demos" / "A"


def test_a_bag_equals_itself_and_differs_from_another_run(capsys):
    a, b = DEMOS / "A_seed0", DEMOS / "A_seed1"
    same = compare_bags(a, a)
    assert same.equal() and same.topics and all(t.count_a == t.count_b > 0 for t in same.topics)
    other = compare_bags(a, b)
    assert not other.equal(prefix=True)
    moved = {t.topic for t in other.topics if t.first_difference is not None}
    assert "/ee_pose" in moved  # another seed, another start pose
    assert bag_main(["compare", str(a), str(a)]) == 0
    assert capsys.readouterr().out.strip().endswith("equal")
    assert bag_main(["compare", str(a), str(b)]) == 1
    assert "DIFFERENT" in capsys.readouterr().out


def test_timing_keys_and_a_longer_tail_can_be_left_out():
    from dataclasses import dataclass

    from skillgraph.bags.compare import _plain

    @dataclass
    class KeyValue:
        key: str
        value: str

    @dataclass
    class Status:
        values: list

    x = Status([KeyValue("step", "3"), KeyValue("speculated_targets", "27")])
    y = Status([KeyValue("step", "3"), KeyValue("speculated_targets", "23")])
    assert _plain(x, ("speculated_targets",)) == _plain(y, ("speculated_targets",))
    assert _plain(x, ()) != _plain(y, ())


def test_a_missing_bag_is_named(tmp_path, capsys):
    assert bag_main(["compare", str(tmp_path / "nope"), str(DEMOS / "A_seed0")]) == 2
    assert "nope" in capsys.readouterr().err
