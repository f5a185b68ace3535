from __future__ import annotations

from pathlib import Path

from learner.store import EpisodeStore
from shared.messages import encode
from tests.conftest import make_episode


def test_insert_detects_duplicates_and_survives_reopen(tmp_path: Path) -> None:
    path = tmp_path / "episodes.sqlite"
    eps = [make_episode(seq=i, seed=i) for i in range(5)]
    with EpisodeStore(path) as store:
        assert store.insert_many([(e, encode(e)) for e in eps[:3]]) == [True, True, True]
        # a batch with a repeat inside it and a repeat of an earlier batch
        assert store.insert_many(
            [(eps[3], encode(eps[3])), (eps[3], encode(eps[3])), (eps[0], encode(eps[0]))]
        ) == [
            True,
            False,
            False,
        ]
        store.set_meta("param_version", 7)
    with EpisodeStore(path) as store:
        assert store.count() == 4
        assert store.get_meta("param_version") == 7
        assert store.episode_ids() == {e.episode_id for e in eps[:4]}
        recent = list(store.recent(2))
        assert [r.episode.episode_id for r in recent] == [eps[2].episode_id, eps[3].episode_id]
        assert store.per_cell() == {"a": {"episodes": 4, "policy_versions": 1}}


def test_wal_mode_and_success_rate(tmp_path: Path) -> None:
    with EpisodeStore(tmp_path / "s.sqlite") as store:
        mode = store._db.execute("PRAGMA journal_mode").fetchone()[0]
        assert mode == "wal"
        eps = [make_episode(seq=i, seed=i, reward=float(i % 2)) for i in range(4)]
        eps.append(make_episode(seq=9, seed=9, reward=None))
        store.insert_many([(e, encode(e)) for e in eps])
        assert store.success_rate() == 0.5
        assert [r.reward for r in store.recent(10)][-1] is None
