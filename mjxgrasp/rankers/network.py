"""The learned stability ranker (seed 000, step F): a small network predicting P(held) of a candidate
from its features (:mod:`mjxgrasp.rankers.features`), in plain JAX with optax's AdamW.

Model: the standardised features (the training rows' mean and spread) through fully connected
layers (``hidden``, ReLU) to one logit; loss: binary cross-entropy, AdamW (``learning_rate``,
``weight_decay``), mini-batches of ``batch_size`` rows in a seeded order. Early stopping: after each
epoch the loss on the *stopping* rows (held-out objects of the training set, never the validation
objects the report is made on); training stops after ``patience`` epochs without improvement and
keeps the best parameters. Everything is seeded: the same data and seed give the same model.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._checks import fail
from ..camera import DepthFrame
from ..grasps import GraspSet
from ..grippers import ParallelJaw, SuctionCup
from .features import FeatureSpec, features
from .library import gripper_key
from .model_file import check_kind, read_model, write_model
from .ranker import Ranker
from .templates import pixel_segments, templates_by_object

__all__ = ["NetworkConfig", "NetworkRanker", "fit_network", "predict"]


@dataclass(frozen=True)
class NetworkConfig:
    """Training settings (module docstring)."""

    hidden: tuple = (64, 32)
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    epochs: int = 400
    patience: int = 40
    batch_size: int = 128
    seed: int = 0


def _init(key, sizes):
    import jax
    import jax.numpy as jnp

    params = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        key, sub = jax.random.split(key)
        params.append((jax.random.normal(sub, (fan_in, fan_out), jnp.float32) * jnp.sqrt(2.0 / fan_in),
                       jnp.zeros(fan_out, jnp.float32)))
    return params


def _logits(params, x):
    import jax.numpy as jnp

    for w, b in params[:-1]:
        x = jnp.maximum(x @ w + b, 0.0)
    w, b = params[-1]
    return (x @ w + b)[..., 0]


def _loss(params, x, y):
    import optax

    return optax.sigmoid_binary_cross_entropy(_logits(params, x), y).mean()


def fit_network(x_train, y_train, x_stop, y_stop, config: NetworkConfig = NetworkConfig()):
    """Fit on ``x_train`` (N, F) / ``y_train`` (N,) bool, stopping early on ``x_stop`` / ``y_stop``;
    returns ``(params, mean, std, history)`` with ``history``: epochs run, best epoch, stop losses."""
    import jax
    import jax.numpy as jnp
    import optax

    x_train, x_stop = np.asarray(x_train, np.float32), np.asarray(x_stop, np.float32)
    y_train, y_stop = np.asarray(y_train, np.float32), np.asarray(y_stop, np.float32)
    if len(x_train) == 0 or len(x_stop) == 0:
        fail("x_train", "training and stopping rows", f"{len(x_train)} and {len(x_stop)}")
    mean, std = x_train.mean(axis=0), x_train.std(axis=0) + 1e-6
    xs, xv = jnp.asarray((x_train - mean) / std), jnp.asarray((x_stop - mean) / std)
    ys, yv = jnp.asarray(y_train), jnp.asarray(y_stop)
    key = jax.random.PRNGKey(config.seed)
    params = _init(key, (x_train.shape[1], *config.hidden, 1))
    optimiser = optax.adamw(config.learning_rate, weight_decay=config.weight_decay)
    state = optimiser.init(params)

    @jax.jit
    def step(params, state, xb, yb):
        grads = jax.grad(_loss)(params, xb, yb)
        updates, state = optimiser.update(grads, state, params)
        return optax.apply_updates(params, updates), state

    stop_loss = jax.jit(_loss)
    n, bs = len(x_train), min(config.batch_size, len(x_train))
    best, best_epoch, best_params, losses = np.inf, -1, params, []
    rng = np.random.default_rng(config.seed)
    for epoch in range(config.epochs):
        order = rng.permutation(n)
        for start in range(0, n - bs + 1, bs):                     # whole batches: one compile
            rows = order[start:start + bs]
            params, state = step(params, state, xs[rows], ys[rows])
        loss = float(stop_loss(params, xv, yv))
        losses.append(loss)
        if loss < best - 1e-6:
            best, best_epoch, best_params = loss, epoch, params
        elif epoch - best_epoch >= config.patience:
            break
    history = {"epochs": len(losses), "best_epoch": best_epoch, "stop_loss": losses}
    return [(np.asarray(w), np.asarray(b)) for w, b in best_params], mean, std, history


def predict(params, mean, std, x) -> np.ndarray:
    """(N,) P(held) of feature rows ``x`` (N, F) by the network ``params`` on features standardised
    with ``mean`` and ``std`` (:func:`fit_network`'s)."""
    import jax

    x = np.asarray(x, np.float32)
    if x.ndim != 2 or x.shape[1] != len(mean):
        fail("x", f"an (N, {len(mean)}) array of the model's features", f"shape {x.shape}")
    return np.asarray(jax.nn.sigmoid(_logits(params, (x - mean) / std)))


def _gripper_dict(gripper) -> dict:
    return {"class": type(gripper).__name__, "fields": dataclasses.asdict(gripper)}


def _gripper_from(d: dict):
    cls = {"SuctionCup": SuctionCup, "ParallelJaw": ParallelJaw}.get(d.get("class"))
    if cls is None:
        fail("path", "a model of a SuctionCup or ParallelJaw", repr(d.get("class")))
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in d["fields"].items()}
    return cls(**fields)


class NetworkRanker(Ranker):
    """The learned stability ranker: P(held) per candidate (module docstring)."""

    kind = "network"
    file_kind = "mjxgrasp-stability-network"

    def __init__(self, params, mean, std, spec: FeatureSpec, gripper, provenance: dict | None = None):
        self.params = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in params]
        self.mean, self.std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
        self.spec, self.gripper, self.provenance = spec, gripper, dict(provenance or {})
        if self.mean.shape != (len(spec.names),) or self.params[0][0].shape[0] != len(spec.names):
            fail("spec", f"a feature spec of the model's {self.params[0][0].shape[0]} inputs",
                 f"{len(spec.names)} features")

    def predict(self, x) -> np.ndarray:
        """(N,) P(held) of feature rows ``x`` (N, F)."""
        return predict(self.params, self.mean, self.std, x)

    def rank(self, candidates: GraspSet, frame: DepthFrame, *, gripper=None, source=None) -> GraspSet:
        """``candidates`` ordered by predicted P(held) (their ``score`` becomes it), best first; each
        candidate's template at its own closing axis, typed against the object under its pixel.
        ``source``: the candidates' source name (:data:`mjxgrasp.rankers.features.SOURCES`;
        None: unknown, no source feature set). ``gripper``: checked against the model's."""
        if not isinstance(candidates, GraspSet):
            fail("candidates", "an mjxgrasp.GraspSet", type(candidates).__name__)
        if not isinstance(frame, DepthFrame):
            fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
        if gripper is not None and gripper_key(gripper) != gripper_key(self.gripper):
            fail("gripper", f"the model's gripper {gripper_key(self.gripper)}", gripper_key(gripper))
        templates = templates_by_object(frame, candidates, pixel_segments(frame, candidates), self.spec.template,
                                        rotations=False)
        rows = templates.grasp
        x = features(templates, self.spec, self.gripper, candidates.score[rows], [source] * len(rows))
        p = self.predict(x)
        order = np.argsort(-p, kind="stable")
        kept = candidates.take(rows[order])
        return GraspSet(kept.position, kept.approach, kept.rotation, p[order].astype(np.float64), kept.uv,
                        kept.valid, kept.frame)

    def save(self, path) -> None:
        arrays = {f"w{i}": w for i, (w, _) in enumerate(self.params)} | {f"b{i}": b for i, (_, b) in enumerate(self.params)}
        write_model(path, {"kind": self.file_kind, "features": self.spec.to_dict(), "layers": len(self.params),
                           "gripper": _gripper_dict(self.gripper), "provenance": self.provenance},
                    {"mean": self.mean, "std": self.std, **arrays})

    @classmethod
    def load(cls, path) -> "NetworkRanker":
        what = "a stability network"
        meta, z = read_model(path, what)
        check_kind(path, meta, cls.file_kind, what)
        spec = FeatureSpec.from_dict(meta["features"])
        params = [(z[f"w{i}"], z[f"b{i}"]) for i in range(meta["layers"])]
        return cls(params, z["mean"], z["std"], spec, _gripper_from(meta["gripper"]), meta.get("provenance"))
