"""benchmarks.summarize: the headline table from result JSONs (synthetic results, no benchmark run)."""

from __future__ import annotations

import json

from benchmarks.summarize import main, rows


def _walking(path, date, steps_per_s, gpu="NVIDIA H100 80GB HBM3, 81559 MiB"):
    r = {"batch": 16384, "closed_loop_steps_per_s": steps_per_s, "physics_alone_steps_per_s": 2.5e6,
         "ratio_closed_loop_to_physics": steps_per_s / 2.5e6}
    small = {**r, "batch": 1024, "closed_loop_steps_per_s": 1e5}
    path.write_text(json.dumps({"benchmark": "walking_throughput", "results": [small, r],
                                "env": {"date": date, "jax_backend": "gpu", "gpu": gpu, "cpu_count": 16}}))
    return path


def test_newest_result_per_benchmark_and_device(tmp_path, capsys):
    old = _walking(tmp_path / "old.json", "2026-12-01T10:00:00+00:00", 2.0e6)
    new = _walking(tmp_path / "new.json", "2026-12-13T21:52:02+00:00", 2.25e6)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"note": "not a result"}))

    table = rows([new, bad, old])  # order of the files does not matter: the newest per device wins
    assert [(r["benchmark"], r["device"], r["file"]) for r in table] == [
        ("walking_throughput", "NVIDIA H100 80GB HBM3", "new.json")]
    assert table[0]["headline"] == ["batch 16384: 2.25e+06 physics steps/s walking, 2.5e+06 physics alone (ratio 0.90)"]
    assert "bad.json: left out" in capsys.readouterr().err

    assert main([str(old), str(new)]) == 0
    md = capsys.readouterr().out
    lines = [x for x in md.splitlines() if x.startswith("| `")]
    assert lines == ["| `python3 -m benchmarks.walking_throughput` | NVIDIA H100 80GB HBM3 | 2026-12-13 | batch 16384: "
                     "2.25e+06 physics steps/s walking, 2.5e+06 physics alone (ratio 0.90) | new.json |"]


def test_devices_are_separate_rows(tmp_path):
    h100 = _walking(tmp_path / "h100.json", "2026-12-13T00:00:00+00:00", 2.2e6)
    h200 = _walking(tmp_path / "h200.json", "2026-12-12T00:00:00+00:00", 2.6e6, gpu="NVIDIA H200, 143771 MiB")
    assert [r["device"] for r in rows([h100, h200])] == ["NVIDIA H100 80GB HBM3", "NVIDIA H200"]
