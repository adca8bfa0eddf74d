"""benchmarks.protocol_pool: a protocol's (scene, target) pairs as a scene pool index (issue 33's training envs)."""
import json
from pathlib import Path

import pytest

from benchmarks.protocol import load_protocol, trial_list
from benchmarks.protocol_pool import main, pool_index

ROOT = Path(__file__).resolve().parents[1]


def test_the_pool_of_a_protocol_gives_its_scenes_and_targets(tmp_path, capsys):
    from activegrasp_env.scene import Scene, ScenePool

    out = tmp_path / "sub" / "quick_pool.json"
    assert main(["--protocol", "quick", "--out", str(out)]) == 0
    assert "(scene, target) pairs of quick" in capsys.readouterr().out
    pool = ScenePool.load(out)
    trials = [t for t in trial_list(load_protocol("quick")) if t.repeat == 0]
    assert len(pool) == len(trials)
    for i, t in enumerate(trials):  # the files are relative to the index's folder, wherever it is written
        scene = pool.scene(i)
        assert scene.target == t.target and scene.objects == Scene.load(t.scene_file).objects
    index = json.loads(out.read_text())
    assert index["protocol"] == "quick" and index["env"] == load_protocol("quick").env_kwargs()
    with pytest.raises(SystemExit):
        main(["--protocol", "quick", "--out", str(tmp_path / "pool")])  # not a .json index


@pytest.mark.parametrize("name,pool,visibility", [("occluded", "occluded.json", "visibility.json"),
                                                    ("sideview", "sideview.json", "visibility_side.json")])
def test_a_training_protocol_is_its_benchmark_on_training_objects(name, pool, visibility):
    """The shipped training protocols (``occluded-train``, ``sideview-train``): procedural scenes of the pool (never
    YCB, disjoint from the benchmark's scenes), targets under 0.85 visible from the protocol's own first view, the
    benchmark protocol's env settings, and a committed pool index that is up to date."""
    from benchmarks.target_visibility import load_visibility

    train, bench = load_protocol(f"{name}-train"), load_protocol(name)
    assert train.object_set == "procedural" and train.env == bench.env
    assert (train.target_rule, train.target_max_visible) == (bench.target_rule, bench.target_max_visible)
    assert train.target_visibility == bench.target_visibility == visibility
    trials = trial_list(train)
    vis = load_visibility(ROOT / "assets/scenes/pool/procedural", visibility)
    assert len(trials) >= 100 and all(vis[t.scene][t.target] < 0.85 for t in trials)
    benchmark_seeds = {e["seed"] for d in ("procedural", "ycb")
                       for e in json.loads((ROOT / "assets/scenes" / d / "index.json").read_text())["scenes"]}
    assert not benchmark_seeds & {t.scene_seed for t in trials}
    committed = ROOT / "assets/scenes/pool/procedural" / pool  # the RL agent's training pool, up to date
    index = pool_index(train, committed)
    assert len(index["scenes"]) == len(trials) and index["env"]["num_initial_views"] == 1
    assert json.loads(committed.read_text()) == index, (f"rerun `python -m benchmarks.protocol_pool --protocol "
                                                        f"{name}-train --out {committed.relative_to(ROOT)}`")
