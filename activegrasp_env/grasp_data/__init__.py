"""Labelled grasp data from our own simulator, for training and evaluating grasp models (see ``docs/grasp_data.md``).

Modules, in pipeline order: :mod:`.candidates` (antipodal sampling on the true mesh, hard and easy negatives),
:mod:`.labelling` (the free-hand executor, fast and full), :mod:`.scene_record` (one scene: clutter, views,
model inputs, SDF samples, labels), :mod:`.shards` (the file format), :mod:`.generate` (the parallel,
resumable CLI). Privileged by design: it reads true meshes and poses, so it lives beside the simulator.
"""
from .candidates import CandidateConfig
from .labelling import REASONS, Label, LabelConfig, Labeller, agreement
from .scene_record import SOURCES, DataConfig, SceneRecord, make_scene_record

__all__ = ["CandidateConfig", "LabelConfig", "Labeller", "Label", "REASONS", "agreement", "DataConfig", "SceneRecord",
           "SOURCES", "make_scene_record"]
