"""The stack registry: validation of registrations and files, idempotent storage, legacy tables kept."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from reward.registry import CellPosition, Registry, RegistryError, StackRecord, load_file, validate


def book(n: int = 5, stack_id: str = "book-1") -> StackRecord:
    return validate({"stack_id": stack_id, "material": "book", "pages": {"first": 1, "last": n}})


def test_shorthands_expand_to_layers() -> None:
    pages = validate({"stack_id": "b", "material": "book", "pages": {"first": 3, "last": 9, "step": 2}})
    assert [x.identity for x in pages.layers] == ["3", "5", "7", "9"]
    assert {x.kind for x in pages.layers} == {"page"}
    codes = validate({"stack_id": "f", "material": "winter_fabric", "codes": {"count": 3}})
    assert [x.identity for x in codes.layers] == ["f:0000", "f:0001", "f:0002"]
    mixed = validate(
        {
            "stack_id": "h",
            "material": "hybrid_fabric",
            "kind": "qr",
            "sequence": ["h:0000", {"identity": "2", "kind": "page"}, "h:0002"],
        }
    )
    assert [x.kind for x in mixed.layers] == ["qr", "page", "qr"]
    assert pages.reset_position == 3 and mixed.kinds == {"page", "qr"}


@pytest.mark.parametrize(
    ("entry", "fragment"),
    [
        ({"stack_id": "Book 1", "material": "book", "pages": {"first": 1, "last": 3}}, "stack_id"),
        (
            {"stack_id": "b", "material": "book", "kind": "page", "sequence": ["1", "2", "1"]},
            "both carry identity '1'",
        ),
        ({"stack_id": "b", "material": "book", "pages": {"first": 1, "last": 1}}, "at least 2"),
        ({"stack_id": "b", "material": "book", "pages": {"first": 5, "last": 1}}, "from first up to last"),
        ({"stack_id": "b", "material": "book", "sequence": ["1", "2"]}, "needs kind"),
        (
            {"stack_id": "b", "material": "book", "kind": "page", "sequence": [" 1", "2"]},
            "surrounding spaces",
        ),
        (
            {"stack_id": "b", "material": "book", "pages": {"first": 1, "last": 4}, "reset_at": 4},
            "at most layers - 1",
        ),
        (
            {
                "stack_id": "b",
                "material": "book",
                "pages": {"first": 1, "last": 4},
                "page_region": [0.5, 0, 0.4, 1],
            },
            "region",
        ),
        ({"stack_id": "b", "material": "book", "pages": {"first": 1, "last": 4}, "colour": "red"}, "colour"),
        ({"stack_id": "b", "material": "book"}, "exactly one of"),
    ],
)
def test_invalid_stacks_are_refused_with_the_reason(entry: dict, fragment: str) -> None:
    with pytest.raises(RegistryError, match="stack") as exc:
        validate(entry)
    assert fragment in str(exc.value)
    assert "\n" not in str(exc.value)


def test_yaml_and_csv_files(tmp_path: Path) -> None:
    y = tmp_path / "stacks.yaml"
    y.write_text(
        "stacks:\n"
        "  - {stack_id: b1, material: book, pages: {first: 1, last: 40}, page_region: [0.5, 0.4, 0.9, 0.8]}\n"
        "  - {stack_id: f1, material: winter_fabric, codes: {count: 12, prefix: 'f1:'}}\n"
    )
    recs = load_file(y)
    assert [r.stack_id for r in recs] == ["b1", "f1"] and recs[0].page_region == (0.5, 0.4, 0.9, 0.8)
    c = tmp_path / "maker.csv"
    c.write_text(
        "stack_id,material,index,identity,kind\nh1,hybrid,0,h1:0000,qr\nh1,hybrid,1,2,page\nh1,hybrid,2,h1:0002,qr\n"
    )
    (h,) = load_file(c)
    assert [x.kind for x in h.layers] == ["qr", "page", "qr"]
    bad = tmp_path / "bad.csv"
    bad.write_text("stack_id,material,index,identity,kind\nh1,hybrid,0,a,qr\nh1,hybrid,2,b,qr\n")
    with pytest.raises(RegistryError, match=r"bad.csv:3: .*index 2, expected 1"):
        load_file(bad)
    broken = tmp_path / "broken.yaml"
    broken.write_text("stacks: [ {stack_id: x")
    with pytest.raises(RegistryError, match="not valid YAML"):
        load_file(broken)
    txt = tmp_path / "x.txt"
    txt.write_text("1")
    with pytest.raises(RegistryError, match="unknown format"):
        load_file(txt)


def test_register_is_idempotent_and_never_silently_changes_a_stack(tmp_path: Path) -> None:
    with Registry(tmp_path / "r.sqlite") as reg:
        assert reg.register(book(5)) == "registered"
        assert reg.register(book(5)) == "unchanged"
        with pytest.raises(RegistryError, match="--replace"):
            reg.register(book(6))
        reg.put_cell(CellPosition("a", "book-1", 4, False, "ready", 0, 0))
        assert reg.register(book(4), replace=True) == "replaced"
        got = reg.stack("book-1")
        assert got is not None and len(got.layers) == 4
        cell = reg.cell("a")
        assert cell is not None and cell.position == 3 and cell.uncertain  # clamped, and no longer certain
    with Registry(tmp_path / "r.sqlite") as again:  # persisted
        assert again.stacks() == ["book-1"]


def test_judgements_are_stored_once_with_the_position(tmp_path: Path) -> None:
    with Registry(tmp_path / "r.sqlite") as reg:
        reg.register(book())
        row = {
            "episode_id": "e1",
            "cell_id": "a",
            "stack_id": "book-1",
            "purpose": "judge",
            "position_before": 0,
            "identity": "2",
            "confidence": 0.99,
            "reward": 1.0,
            "layers_lifted": 1,
            "reported_layers": 1,
            "reset": 0,
            "detail": "",
            "read_ms": 50.0,
            "judged_at": 1.0,
        }
        pos = CellPosition("a", "book-1", 1, False, "ready", 0, 0)
        assert reg.commit_judgement(row, pos, [("note", "x")], {"reward/frames": 1.0})
        assert not reg.commit_judgement(
            row, CellPosition("a", "book-1", 3, False, "ready", 0, 0), [], {"reward/frames": 1.0}
        )
        cell = reg.cell("a")
        assert cell is not None and cell.position == 1
        assert reg.metrics()["reward/frames"] == 1.0
        stored = reg.judgement("e1")
        assert stored is not None and stored["identity"] == "2"
        reg.set_exhausted("book-1")
        assert reg.exhausted("book-1")
        with pytest.raises(RegistryError):
            reg.set_exhausted("nope")


def test_first_schema_tables_are_kept_under_legacy_names(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.executescript(
        "CREATE TABLE positions (cell_id TEXT PRIMARY KEY, stack_id TEXT, next_layer INTEGER, stack_layers INTEGER, updated_at REAL);"
        "CREATE TABLE judgements (episode_id TEXT PRIMARY KEY, cell_id TEXT, stack_id TEXT, layer_index INTEGER,"
        " reward REAL, layers_lifted INTEGER, judged_at REAL);"
        "INSERT INTO judgements VALUES ('old', 'a', 's', 0, 1.0, 1, 0.0);"
    )
    db.commit()
    db.close()
    with Registry(path) as reg:
        reg.register(book())
    db = sqlite3.connect(path)
    assert db.execute("SELECT episode_id FROM legacy_judgements").fetchall() == [("old",)]
    assert db.execute("SELECT COUNT(*) FROM judgements").fetchone() == (0,)
