"""What every object set shares: the spec of one object, the set interface, and loading into a client.

Every pybullet call passes ``physicsClientId``: several worlds may coexist in one process.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet as p

from ..naming import did_you_mean


@dataclass(frozen=True)
class ObjectSpec:
    """Everything needed to put one object in a world."""

    name: str
    """Set-qualified name, e.g. ``"banana"`` or ``"procedural/023"``."""
    urdf_path: str
    """Absolute path of a URDF ready for ``p.loadURDF``."""
    scale: float = 1.0
    """``globalScaling`` to apply at load."""
    mass: float | None = None
    """kg, set with ``changeDynamics`` after load (None keeps the URDF's)."""
    lateral_friction: float = 0.9
    rolling_friction: float = 0.0
    spinning_friction: float = 0.0
    extents: tuple[float, float, float] | None = None
    """Axis-aligned box size (m) at ``scale``, loaded with identity orientation."""


class ObjectSet(abc.ABC):
    """A named, deterministic collection of objects."""

    name: str = ""

    @abc.abstractmethod
    def names(self) -> list[str]:
        """Sorted names of the objects in this set."""

    @abc.abstractmethod
    def spec(self, name: str) -> ObjectSpec:
        """The spec of one object; ValueError listing the valid names if unknown."""

    def __len__(self) -> int:
        return len(self.names())

    def __contains__(self, name: object) -> bool:
        return name in self.names()

    def _check_name(self, name: str) -> None:
        if name not in self.names():
            raise ValueError(f"unknown object {name!r} in set {self.name!r}{did_you_mean(name, self.names(), n=3)}; "
                             f"valid names: {self.names()}")

    def sample(self, rng: np.random.Generator, n: int, replace: bool = False) -> list[ObjectSpec]:
        """``n`` specs drawn uniformly with ``rng``: without replacement unless ``replace=True``."""
        names = self.names()
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        if not replace and n > len(names):
            raise ValueError(f"cannot draw {n} distinct objects from set {self.name!r} of {len(names)}; "
                             "pass replace=True")
        idx = rng.choice(len(names), size=n, replace=replace)
        return [self.spec(names[int(i)]) for i in idx]


def apply_dynamics(client: int, body_id: int, spec: ObjectSpec) -> None:
    """Set the spec's mass (split over links by their current masses) and frictions on every link."""
    links = [-1] + list(range(p.getNumJoints(body_id, physicsClientId=client)))
    masses = None
    if spec.mass is not None:
        current = [p.getDynamicsInfo(body_id, i, physicsClientId=client)[0] for i in links]
        total = sum(current)
        if len(links) == 1 or total <= 0:
            masses = [spec.mass] + [m for m in current[1:]]
        else:
            masses = [spec.mass * m / total for m in current]
    for k, link in enumerate(links):
        kwargs = dict(
            lateralFriction=spec.lateral_friction,
            rollingFriction=spec.rolling_friction,
            spinningFriction=spec.spinning_friction,
        )
        if masses is not None:
            kwargs["mass"] = masses[k]
        p.changeDynamics(body_id, link, physicsClientId=client, **kwargs)


def load_object(client: int, spec: ObjectSpec, position: Sequence[float] = (0.0, 0.0, 0.0),
                orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> int:
    """Load ``spec`` at a pose (inertia computed by pybullet from the collision shape); returns the body id."""
    body = p.loadURDF(spec.urdf_path, basePosition=list(position), baseOrientation=list(orientation),
                      globalScaling=float(spec.scale), physicsClientId=client)
    apply_dynamics(client, body, spec)
    return body
