"""The provenance registry covers every constant of the simulated cell, and its citations hold."""

from __future__ import annotations

import dataclasses
import re
import sys
import textwrap
from pathlib import Path

import pytest

from hardware.sim import provenance as pv
from hardware.sim import provenance_literals as pl
from hardware.sim.materials import MATERIALS


def test_every_constant_of_the_sim_has_a_well_formed_entry() -> None:
    c = pv.check()
    assert c.missing == [], (
        f"constants without a provenance entry (hardware/sim/provenance_entries.py): {c.missing}"
    )
    assert c.mismatched == [], f"sourced entries whose value the code no longer holds: {c.mismatched}"
    assert c.malformed == []
    assert c.ok


def test_the_enumeration_reaches_materials_modules_configs_and_inline_sensor_literals() -> None:
    names = pv.constants()
    assert "material.printer_paper.thickness_mm" in names
    assert "material.winter_fabric.bending_n_mm" in names
    assert "sim.physics.REACH_MM" in names
    assert "trial.SLIP_STANDOFF_MM" in names
    assert "config.TactileConfig.deadband_mm" in names
    assert "config.SimConfig.wear" in names
    assert "inline.world.SimWorld.wrench.force_noise_n" in names
    assert "stack.towel.sizes_mm.medium" in names
    assert not any(n.startswith("sim.render.CURL_DECAY_MM") for n in names), (
        "an imported name is not render's"
    )


def test_a_new_material_without_entries_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    new = dataclasses.replace(MATERIALS["cloth"], name="felt")
    monkeypatch.setitem(MATERIALS, "felt", new)
    c = pv.check()
    assert "material.felt.thickness_mm" in c.missing
    assert "material.felt.bending_n_mm" in c.missing
    assert not c.ok


def test_a_new_module_constant_without_an_entry_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sim_extra_mod.py").write_text(
        'NEW_GAIN_N = 0.7\n"""A new constant."""\n_PRIVATE = 3.0\nlabel = 2\n'
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(pv, "SIM_MODULES", (*pv.SIM_MODULES, "sim_extra_mod"))
    try:
        c = pv.check()
    finally:
        sys.modules.pop("sim_extra_mod", None)
    assert c.missing == ["sim_extra_mod.NEW_GAIN_N"]


def test_a_cited_value_the_code_no_longer_holds_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    changed = dataclasses.replace(MATERIALS["coated_paper"], thickness_mm=(0.08, 0.08))
    monkeypatch.setitem(MATERIALS, "coated_paper", changed)
    c = pv.check()
    assert any(m.startswith("material.coated_paper.thickness_mm") for m in c.mismatched)


def test_an_assumption_needs_its_why_and_a_sourced_entry_its_value() -> None:
    bad = pv.Entry("x.Y", "mm", "assumption", "no source")
    assert pv._malformed(bad) is not None
    assert pv._malformed(pv.Entry("x.Z", "mm", "paper", "Table S3")) is not None
    assert pv._malformed(pv.Entry("x.W", "mm", "paper", "Table S3", cited=1.0)) is None


def test_a_target_makes_the_entry_sourced_once_the_code_holds_it() -> None:
    e = pv.Entry("a.B", "1", "assumption", "S3: 11 of 200", why="w", target=0.055, target_kind="derivation")
    assert pv.resolved(e, 0.055).kind == "derivation"
    missed = pv.resolved(e, 0.012)
    assert missed.kind == "assumption"
    assert "0.055" in str(missed.conflict)


def test_inline_entries_find_their_literal_and_notice_when_it_is_gone() -> None:
    inline = {i.name: i for i in pv.INLINE}
    noise = inline["inline.world.SimWorld.wrench.force_noise_n"]
    assert noise.present()
    assert not dataclasses.replace(noise, literal=0.0123).present()
    assert not dataclasses.replace(noise, function="SimWorld.no_such_method").present()


def test_no_number_in_the_sims_code_escapes_the_registry() -> None:
    assert pv.unregistered_literals() == [], "name each as a module constant with an entry"


def test_a_literal_planted_in_a_copy_of_a_module_fails_the_check(tmp_path: Path) -> None:
    original = pl.module_source("hardware.sim.physics")
    planted = original.replace("p_side = SIDE_CATCH_PROB * sigmoid(", "p_side = 0.71 * sigmoid(")
    assert planted != original
    copy = tmp_path / "physics.py"
    copy.write_text(planted)

    def source(module: str) -> str:
        return copy.read_text() if module == "hardware.sim.physics" else pl.module_source(module)

    c = pv.check(source=source)
    assert not c.ok
    assert len(c.literals) == 1 and c.literals[0].startswith("hardware.sim.physics:")
    assert c.literals[0].endswith("(grasp_odds): 0.71")


def _scan(code: str, registered: frozenset[str] = frozenset()) -> list[float]:
    return [f.value for f in pl.scan_source("m", textwrap.dedent(code), registered)]


def test_the_allow_list_passes_non_physical_numbers_only() -> None:
    allowed = """
        def f(x, a, rng, im, d):
            y = x**2 / 2 + 2 * x - 1 + a[3] + a[:, 2:4].sum(axis=1)
            z = np.zeros(6) + rng.normal(0.0, x, (4, 3)) + np.linspace(0, x, 25) + np.eye(4)[0]
            w = d / 1000.0 + d * 1e-3 + max(x, 1e-12) + np.exp(-np.clip(x, -60.0, 60.0)) + x**0.5
            return np.clip(im, 0, 255) + rng.integers(0, 2**31) + np.transpose(im, (2, 0, 1))
    """
    assert _scan(allowed) == []
    physical = """
        GAIN = 0.3
        _HIDDEN = 0.4
        def f(x, rng, w):
            return 0.5 * w + (x + 2.0) + rng.normal(0.0, 0.001, 3) + 3 * x
    """
    assert sorted(_scan(physical, frozenset({"GAIN"}))) == [0.001, 0.4, 0.5, 2.0, 3.0]
    assert sorted(_scan(physical)) == [0.001, 0.3, 0.4, 0.5, 2.0, 3.0]


def test_a_config_fields_bounds_are_validation_and_its_defaults_registered() -> None:
    code = """
        class C(BaseModel):
            gain: float = Field(default=0.7, ge=0.1, le=5.0)
        def g() -> Field:
            return Field(default=0.2, gt=0.0, lt=9.0)
    """
    assert _scan(code, frozenset({"C"})) == [0.2]


def test_inline_entries_cover_their_literal() -> None:
    keys = frozenset((i.module, i.function, float(i.literal)) for i in pv.INLINE)
    src = pl.module_source("hardware.sim.world")
    assert pl.scan_source("hardware.sim.world", src, pv._registered_names("hardware.sim.world"), keys) == []
    got = pl.scan_source("hardware.sim.world", src, pv._registered_names("hardware.sim.world"))
    assert {f.value for f in got} == {0.005, 0.02, 0.001}


PAPER = Path(__file__).resolve().parents[2].parent / "shared" / "paper" / "ltdom-paper.tex"
NOT_THE_PAPERS = {"paper, Methods"}
"""Quoted text of entries that is not a passage of the paper (a docstring quoted in a conflict)."""


def _norm(text: str) -> str:
    text = text.replace("\\%", "%").replace("\\degree{}", " degrees").replace("$", "")
    return re.sub(r"\s+", " ", text).lower()


@pytest.mark.skipif(not PAPER.exists(), reason="the paper's source is not beside the repository")
def test_every_passage_an_entry_quotes_is_in_the_paper() -> None:
    paper = _norm(PAPER.read_text())
    quote = re.compile(r"(?:(?<=[\s(:])|^)'(.{8,}?)'(?=[\s,;.)]|$)")
    missing = []
    for name, e in pv.registry().items():
        text = " ".join((e.source, e.why, e.conflict if isinstance(e.conflict, str) else ""))
        for q in quote.findall(text):
            parts = [p.strip() for p in q.split("...") if p.strip()]
            if q not in NOT_THE_PAPERS and not all(_norm(p) in paper for p in parts):
                missing.append(f"{name}: {q}")
    assert missing == []


def test_outside_citations_are_marked_unverified() -> None:
    reg = pv.registry()
    assert "Intel's L515 specification" in pv.unverified(reg["sim.perception.FRAME_S"])
    assert pv.unverified(reg["trial.SLIP_STANDOFF_MM"]) == []
