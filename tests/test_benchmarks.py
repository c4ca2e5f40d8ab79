"""The benchmark suite runs end to end at small sizes on the CPU and reports valid JSON, tables and a plot."""

import json

from benchmarks.__main__ import BENCHMARKS, main


def test_whole_suite_at_small_sizes(tmp_path):
    assert main(["--quick", "--device", "cpu", "--num-envs", "1", "2", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "results.json").read_text())
    assert report["meta"]["versions"]["warp-lang"] and report["meta"]["cards"]
    seen = {row["benchmark"] for row in report["results"]}
    assert seen == set(BENCHMARKS)
    for row in report["results"]:
        rate = row.get("env_steps_per_s") or row.get("ours_images_per_s")
        assert rate and rate > 0, row
        assert row["command"].startswith("python ")
    assert "## env_step" in (tmp_path / "results.md").read_text()
    assert (tmp_path / "throughput.png").stat().st_size > 10_000
