"""Post-hoc calibrators of a grasp policy's reported p_S, fitted on executed grasps (issue 32, item 4).

Temperature scaling (``calibration_temperature``, :mod:`.calibration`) rescales the network's logits; the
calibrators here map the reported probability itself, after ranking, so they never change which grasp is
executed:

* ``platt``: ``sigmoid(a * logit(p) + b)``, fitted by maximum likelihood (Newton's method; two numbers);
* ``isotonic``: the non-decreasing step function of p that fits the outcomes best in squared error (pool
  adjacent violators), interpolated linearly between its block centres and kept inside ``[EPS, 1 - EPS]``.

A fitted calibrator is a small dict (``to_dict``; plain floats, so a checkpoint's ``meta["calibrator"]`` still
loads with ``weights_only=True``). :func:`cross_validated` says what each would do on grasps it was not fitted on
(k folds, seeded): its ECE (the benchmark's 15 bins), negative log-likelihood and Brier score, beside no
calibrator at all.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("platt", "isotonic")
"""The calibrator kinds."""
EPS = 1e-3
"""Calibrated probabilities stay inside [EPS, 1 - EPS] (a step function fitted on few grasps would say 0 or 1)."""


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), EPS, 1 - EPS)
    return np.log(p / (1 - p))


@dataclass(frozen=True)
class Calibrator:
    """A fitted map p -> calibrated p (see the module docstring)."""

    kind: str
    params: tuple[float, ...]
    """``platt``: (a, b); ``isotonic``: the knots' x values then their y values (2n numbers, x increasing)."""
    fitted_on: int = 0
    """How many grasps it was fitted on."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"calibrator kind must be one of {KINDS}, got {self.kind!r}")
        vals = np.asarray(self.params, dtype=np.float64)
        if not np.isfinite(vals).all():
            raise ValueError(f"{self.kind} calibrator parameters must be finite, got {self.params}")
        if self.kind == "platt" and len(vals) != 2:
            raise ValueError(f"a platt calibrator has 2 parameters (a, b), got {len(vals)}")
        if self.kind == "isotonic":
            if len(vals) < 2 or len(vals) % 2:
                raise ValueError(f"an isotonic calibrator has 2n parameters (n knots' x then y), got {len(vals)}")
            x, y = vals[: len(vals) // 2], vals[len(vals) // 2:]
            if (np.diff(x) < 0).any() or (np.diff(y) < -1e-12).any() or y.min() < 0 or y.max() > 1:
                raise ValueError("isotonic knots must have non-decreasing x and y, y in [0, 1]")

    def __call__(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        out = np.full(p.shape, np.nan)
        ok = np.isfinite(p)
        if self.kind == "platt":
            a, b = self.params
            out[ok] = 1.0 / (1.0 + np.exp(-(a * _logit(p[ok]) + b)))
        else:
            n = len(self.params) // 2
            x, y = np.asarray(self.params[:n]), np.asarray(self.params[n:])
            out[ok] = np.interp(p[ok], x, y)
        out[ok] = np.clip(out[ok], EPS, 1 - EPS)
        return out

    def torch(self, p):
        """The same map on a torch tensor, differentiable in ``p`` (the clips aside: Platt's through the logistic,
        isotonic's through the slope of its linear pieces). ActiveGrasp's gain differentiates the entropy of the
        reported p_S through it (:func:`policies.views.grasp_information.entropy_gradient`)."""
        import torch

        if self.kind == "platt":
            a, b = self.params
            q = p.clamp(EPS, 1 - EPS)
            out = torch.sigmoid(a * torch.log(q / (1 - q)) + b)
        else:
            n = len(self.params) // 2
            x = torch.as_tensor(self.params[:n], dtype=p.dtype)
            y = torch.as_tensor(self.params[n:], dtype=p.dtype)
            pc = p.clamp(float(x[0]), float(x[-1]))
            i = (torch.searchsorted(x, pc.detach(), right=True) - 1).clamp(0, n - 2)
            dx = x[i + 1] - x[i]
            t = torch.where(dx > 0, (pc - x[i]) / torch.where(dx > 0, dx, torch.ones_like(dx)), torch.ones_like(pc))
            out = y[i] + t * (y[i + 1] - y[i])
        return out.clamp(EPS, 1 - EPS)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "params": [float(v) for v in self.params], "fitted_on": int(self.fitted_on)}

    @classmethod
    def from_dict(cls, d: dict) -> "Calibrator":
        if not isinstance(d, dict) or set(d) - {"kind", "params", "fitted_on"} or "kind" not in d or "params" not in d:
            raise ValueError(f"a calibrator is a dict with 'kind', 'params' (and 'fitted_on'), got {d!r}")
        return cls(str(d["kind"]), tuple(float(v) for v in d["params"]), int(d.get("fitted_on", 0)))


def _check(p, y) -> tuple[np.ndarray, np.ndarray]:
    p, y = np.asarray(p, dtype=np.float64).reshape(-1), np.asarray(y, dtype=np.float64).reshape(-1)
    if len(p) != len(y) or not len(p):
        raise ValueError(f"need as many outcomes as probabilities (and at least one), got {len(p)} and {len(y)}")
    if not np.isfinite(p).all() or ((p < 0) | (p > 1)).any():
        raise ValueError("probabilities must be finite and in [0, 1]")
    if not np.isin(y, (0.0, 1.0)).all():
        raise ValueError("outcomes must be 0 or 1 (success)")
    return p, y


def fit_platt(p, y, iterations: int = 100) -> Calibrator:
    """Maximum-likelihood (a, b) of ``sigmoid(a * logit(p) + b)``: Newton's method from the constant fit
    (a = 0, b = logit of the success rate) with a backtracking line search, and a tiny ridge so a separable or
    constant sample still gives finite numbers."""
    p, y = _check(p, y)
    X = np.stack([_logit(p), np.ones_like(p)], axis=1)
    ridge = 1e-6 * len(p)

    def loss(w: np.ndarray) -> float:
        z = X @ w
        return float(np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * ridge * w @ w)

    w = np.array([0.0, float(_logit(np.clip(y.mean(), EPS, 1 - EPS)))])
    cur = loss(w)
    for _ in range(iterations):
        q = 0.5 * (1.0 + np.tanh(0.5 * (X @ w)))  # the logistic function without overflow
        grad = X.T @ (q - y) + ridge * w
        H = (X * (q * (1 - q))[:, None]).T @ X + ridge * np.eye(2)
        step = np.linalg.solve(H, grad)
        t = 1.0
        while t > 1e-8 and loss(w - t * step) > cur:
            t *= 0.5
        w = w - t * step
        new = loss(w)
        if cur - new < 1e-12 * max(1.0, abs(cur)):
            break
        cur = new
    return Calibrator("platt", (float(w[0]), float(w[1])), len(p))


def fit_isotonic(p, y) -> Calibrator:
    """The pool-adjacent-violators fit: blocks of sorted p whose mean outcomes never decrease; knots at each block's
    mean p (and the two ends of [0, 1], held at the first and last block's value)."""
    p, y = _check(p, y)
    order = np.argsort(p, kind="stable")
    xs, ys = p[order], y[order]
    # blocks: [sum of y, count, sum of p]
    blocks: list[list[float]] = []
    for xv, yv in zip(xs, ys):
        blocks.append([yv, 1.0, xv])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] >= blocks[-1][0] / blocks[-1][1]:
            s, n, sx = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += n
            blocks[-1][2] += sx
    kx = [b[2] / b[1] for b in blocks]
    ky = [b[0] / b[1] for b in blocks]
    kx, ky = [0.0, *kx, 1.0], [ky[0], *ky, ky[-1]]
    return Calibrator("isotonic", (*map(float, kx), *map(float, ky)), len(p))


def fit(kind: str, p, y) -> Calibrator:
    """A calibrator of ``kind`` (one of :data:`KINDS`) fitted on probabilities ``p`` and outcomes ``y``."""
    if kind == "platt":
        return fit_platt(p, y)
    if kind == "isotonic":
        return fit_isotonic(p, y)
    raise ValueError(f"calibrator kind must be one of {KINDS}, got {kind!r}")


def scores(p, y) -> dict[str, float]:
    """ECE (15 bins), mean negative log-likelihood and Brier score of probabilities against outcomes."""
    from .calibration import ece

    p, y = _check(p, y)
    q = np.clip(p, EPS, 1 - EPS)
    return {"ece": ece(p, y), "nll": float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q))),
            "brier": float(np.mean((p - y) ** 2)), "mean_p": float(p.mean()), "success": float(y.mean())}


def cross_validated(p, y, kinds=KINDS, folds: int = 5, seed: int = 0) -> dict[str, dict[str, float]]:
    """Each kind's scores on held-out folds (every grasp scored once, by a calibrator fitted without its fold),
    and ``"none"``: the probabilities as they are."""
    p, y = _check(p, y)
    if not 2 <= folds <= len(p):
        raise ValueError(f"folds must be in [2, {len(p)}], got {folds}")
    fold = np.random.default_rng(seed).permutation(len(p)) % folds
    out = {"none": scores(p, y)}
    for kind in kinds:
        held = np.empty_like(p)
        for k in range(folds):
            test = fold == k
            held[test] = fit(kind, p[~test], y[~test])(p[test])
        out[kind] = scores(held, y)
    return out


__all__ = ["KINDS", "Calibrator", "fit", "fit_platt", "fit_isotonic", "scores", "cross_validated"]
