"""One writer per result folder: a second run (or a second worker with the same id, or a
worker of another layout) stops at once with one sentence; I/O problems are sentences."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest
from test_sweep import fake_metrics

from mjx_landing import campaign
from mjx_landing.campaign import lock
from mjx_landing.errors import InvalidConfig


def _spec():
    return campaign.SweepSpec.from_dict(
        {
            "name": "lock",
            "seed": 0,
            "terrains": 2,
            "variants": ["FF", "HS"],
            "experiments": [{"name": "exp1"}],
            "chunk_size": 2,
        }  # fmt: skip
    )


def _holder(out, pid=0, n=1):
    """A process that holds the folder's lock until it is killed."""
    code = textwrap.dedent(
        f"""
        import sys, time
        from mjx_landing.campaign import lock
        with lock.hold({str(out)!r}, {pid}, {n}):
            print("held", flush=True)
            time.sleep(120)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_second_run_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    p = _holder(out)
    try:
        t0 = time.perf_counter()
        with pytest.raises(lock.FolderBusy, match="being written by another run: process"):
            campaign.run_sweep(_spec(), out, fake_metrics, progress=False)
        assert time.perf_counter() - t0 < 5
        assert not (out / "sweep.json").exists()  # nothing was written
    finally:
        p.kill()
        p.wait()
    # the holder is gone (killed: the OS released its lock): the run goes through
    df = campaign.run_sweep(_spec(), out, fake_metrics, progress=False)
    assert len(df) == 4


def test_workers_same_id_or_other_layout_are_refused(tmp_path):
    out = tmp_path / "out"
    p = _holder(out, 0, 2)
    try:
        with pytest.raises(lock.FolderBusy, match="a worker with the same --process-id"):
            campaign.run_chunks(_spec(), out, fake_metrics, process_id=0, num_processes=2,
                                progress=False)  # fmt: skip
        with pytest.raises(lock.FolderBusy, match="must use the same --num-processes"):
            campaign.run_chunks(_spec(), out, fake_metrics, process_id=1, num_processes=3,
                                progress=False)  # fmt: skip
        # worker 1 of the same layout shares the folder by design
        info = campaign.run_chunks(_spec(), out, fake_metrics, process_id=1, num_processes=2,
                                   progress=False)  # fmt: skip
        assert info["computed_chunks"] == 1
    finally:
        p.kill()
        p.wait()


def test_read_only_folder_is_one_sentence(tmp_path, monkeypatch):
    """As root every folder is writable, so the refusal of the file system is simulated
    where the lock file is opened (the first write of a run)."""

    def refuse(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(lock, "_try_lock", refuse)
    with pytest.raises(InvalidConfig, match=r"cannot write into the output folder .* \(Permission"):
        campaign.run_sweep(_spec(), tmp_path / "ro", fake_metrics, progress=False)


def test_out_under_a_file_is_one_sentence(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InvalidConfig, match="cannot write into the output folder"):
        campaign.run_sweep(_spec(), f / "out", fake_metrics, progress=False)


def test_a_full_disk_is_one_sentence_that_says_the_sweep_resumes(tmp_path, capsys):
    """ENOSPC while a chunk's shard is written: the stop says the chunks are kept and how
    to resume, and the command line turns the error into one sentence."""
    import errno

    from mjx_landing.campaign import store
    from mjx_landing.cli import common

    calls = {"n": 0}
    real = store.atomic_write

    def full_after_one(path, *a, **k):
        if str(path).endswith(".parquet"):
            calls["n"] += 1
            if calls["n"] > 1:
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, *a, **k)

    mp = pytest.MonkeyPatch()
    mp.setattr(store, "atomic_write", full_after_one)
    try:
        with pytest.raises(OSError) as info:
            campaign.run_sweep(_spec(), tmp_path / "full", fake_metrics, progress=False)
    finally:
        mp.undo()
    err = capsys.readouterr().err
    assert "1 chunk(s) are saved" in err and "run the same command again to resume" in err
    msg = common.os_error_sentence(info.value)
    assert "No space left on device" in msg and "resumes" in msg and msg.count(". ") == 0


def test_an_error_that_a_rerun_meets_again_gives_no_resume_advice(tmp_path, capsys):
    def broken(jobs):
        raise ValueError("a defect of the chunk runner")

    with pytest.raises(ValueError):
        campaign.run_sweep(_spec(), tmp_path / "bug", broken, progress=False)
    err = capsys.readouterr().err
    assert "stopped (ValueError) at chunk 1/2: 0 chunk(s) are saved" in err
    assert "resume" not in err
