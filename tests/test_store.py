"""The result store trusts only what it can check: a terrain preset edited after a folder
was started changes the fingerprint (and the refusal names it), a damaged shard is never
read with changed data, and each shard records where its rows come from."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from test_sweep import fake_metrics

from mjx_landing import campaign
from mjx_landing.campaign import store
from mjx_landing.config import paths
from mjx_landing.errors import InvalidConfig


def _spec(terrain: str):
    return campaign.SweepSpec.from_dict(
        {
            "name": "store",
            "seed": 0,
            "terrains": 2,
            "variants": ["FF", "HS+HAC"],
            "experiments": [{"name": "e", "terrain": terrain}],
            "chunk_size": 2,
        }  # fmt: skip
    )


def test_an_edited_terrain_preset_is_refused_on_resume(tmp_path):
    preset = tmp_path / "mine.toml"
    shutil.copy(paths.terrains_dir() / "exp1.toml", preset)
    out = tmp_path / "out"
    campaign.run_sweep(_spec(str(preset)), out, fake_metrics, progress=False)
    assert json.loads((out / "sweep.json").read_text())["inputs"] == _spec(str(preset)).inputs
    text = preset.read_text().replace("height_range = [0.0, 0.012]", "height_range = [0.0, 0.06]")
    assert text != preset.read_text()
    preset.write_text(text)
    with pytest.raises(InvalidConfig, match=f"changed: the content of terrain {preset}"):
        campaign.run_sweep(_spec(str(preset)), out, fake_metrics, progress=False)


def test_shards_record_their_origin(tmp_path):
    out = tmp_path / "out"
    campaign.run_sweep(_spec("exp1"), out, fake_metrics, progress=False)
    import pyarrow.parquet as pq

    md = pq.read_schema(store.shard_path(out, 0)).metadata
    info = json.loads(md[b"mjx_landing.shard"])
    assert info["code_version"].startswith("mjx-landing ")
    assert info["host"] and len(info["sha256"]) == 64
    assert info["fingerprint"] == _spec("exp1").fingerprint


def test_a_damaged_shard_is_never_read_with_changed_data(tmp_path):
    spec = _spec("exp1")
    jobs = campaign.expand(spec).iloc[:2]
    df = jobs.merge(fake_metrics(jobs), on="job")
    path = tmp_path / "chunk.parquet"
    store.write_shard(path, df, {"fingerprint": spec.fingerprint, "chunk": 0, "n_rows": 2})
    good = path.read_bytes()
    ref, _ = store.read_shard(path, spec.fingerprint, 0, np.array([0, 1]))
    ref = ref.to_pandas()
    rng = np.random.default_rng(0)
    accepted_changed = 0
    for pos in rng.choice(len(good), size=min(600, len(good)), replace=False):
        bad = bytearray(good)
        bad[pos] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(bad))
        got = store.read_shard(path, spec.fingerprint, 0, np.array([0, 1]))
        if got is not None:
            try:
                pd.testing.assert_frame_equal(got[0].to_pandas(), ref)
            except AssertionError:
                accepted_changed += 1
    assert accepted_changed == 0


def _finished(tmp_path):
    out = tmp_path / "out"
    campaign.run_sweep(_spec("exp1"), out, fake_metrics, progress=False)
    return out


def test_report_refuses_foreign_damaged_partial_and_doe_folders(tmp_path, capsys):
    from mjx_landing import cli

    out = _finished(tmp_path)
    assert cli.main(["report", str(out)]) == 0
    capsys.readouterr()
    # a shard of another sweep dropped in
    other = tmp_path / "other"
    campaign.run_sweep(_spec("exp2"), other, fake_metrics, progress=False)
    shutil.copy(store.shard_path(other, 0), out / "shards" / "chunk_00099.parquet")
    assert cli.main(["report", str(out)]) == 2
    assert "not shards of this sweep (chunk_00099.parquet)" in capsys.readouterr().err
    (out / "shards" / "chunk_00099.parquet").unlink()
    # a flipped byte in a shard's data
    p = store.shard_path(out, 1)
    good = p.read_bytes()
    spec, ids = _spec("exp1"), campaign.expand(_spec("exp1"))["job"].to_numpy()[2:4]
    for pos in range(len(good) // 4, len(good)):  # the first flip the checks catch
        raw = bytearray(good)
        raw[pos] ^= 0x10
        p.write_bytes(bytes(raw))
        if store.read_shard(p, spec.fingerprint, 1, ids) is None:
            break
    assert cli.main(["report", str(out)]) == 2
    assert "chunk_00001.parquet" in capsys.readouterr().err
    # a partial folder: refused, or reported as partial in its first line
    p.unlink()
    assert cli.main(["report", str(out)]) == 2
    assert "1 of 2 chunk(s) have no shard" in capsys.readouterr().err
    assert cli.main(["report", str(out), "--partial"]) == 0
    first = (out / "table2.md").read_text().splitlines()[0]
    assert first.startswith("# PARTIAL (1 of 2 chunks)")
    # a DOE folder is not a Table II
    doe = tmp_path / "doe"
    (doe / "design").mkdir(parents=True)
    (doe / "doe.json").write_text("{}")
    assert cli.main(["report", str(doe)]) == 2
    assert "design-of-experiments folder" in capsys.readouterr().err


def test_writes_do_not_follow_links_and_orphan_temps_are_removed(tmp_path):
    import os
    import platform

    from mjx_landing.config import files

    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    target = out / "table2.md"
    # a link planted at the predictable temp name, and one at the destination
    files.temp_name(target).symlink_to(victim)
    files.write_text(target, "report")
    assert victim.read_text() == "keep me" and target.read_text() == "report"
    (out / "run.json").symlink_to(victim)
    files.write_text(out / "run.json", "{}")
    assert victim.read_text() == "keep me" and not (out / "run.json").is_symlink()
    # a temp file of a dead process of this host is removed when a run takes the folder
    dead = out / f".chunk.parquet.{platform.node()}.{2**22 + 12345}.tmp"
    live = out / f".chunk.parquet.{platform.node()}.{os.getpid()}.tmp"
    other = out / ".chunk.parquet.otherhost.1.tmp"
    for p in (dead, live, other):
        p.write_bytes(b"x")
    from mjx_landing.campaign import lock

    with lock.hold(out):
        pass
    assert not dead.exists() and live.exists() and other.exists()
