"""SVM seafloor classifier: training, folded quadratic inference, pickle-free model files (method.md §2).

A model is plain arrays plus JSON metadata: the standardisation, the kernel
parameters, the support vectors with their dual coefficients and intercepts
(libsvm one-vs-one layout), the folded quadratic forms for polynomial-2 and
linear kernels, and an optional probability calibration.  Loading reads
arrays; it never runs code.  Decisions are computed by crustflow itself (the
folded numba kernel, or the kernel expansion in numpy for rbf), so scikit-learn
is needed only to train.
"""
from __future__ import annotations

import datetime
import itertools
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..classes import CLASS_NAMES
from ..errors import CrustflowError
from . import _kernels

KERNELS = ("poly", "rbf", "linear")
MAX_ITER = 300_000     # libsvm iterations per fit (a few seconds at most)


@dataclass
class SvmModel:
    features: tuple[str, ...]
    kernel: str
    C: float
    gamma: float
    coef0: float
    mean: np.ndarray                  # (d,) training mean
    scale: np.ndarray                 # (d,) training std
    support_vectors: np.ndarray       # (n_sv, d), standardised
    dual_coef: np.ndarray             # (n_class - 1, n_sv)
    intercept: np.ndarray             # (n_pairs,)
    n_support: np.ndarray             # (n_class,)
    calibration_coef: np.ndarray | None = None       # (n_class, n_pairs) multinomial logistic on decisions
    calibration_intercept: np.ndarray | None = None  # (n_class,)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def degree(self) -> int:
        return 2

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(itertools.combinations(range(len(self.n_support)), 2))

    # --- folding -----------------------------------------------------------
    def _pair_coefficients(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Support vectors and coefficients of the (i, j) one-vs-one machine (libsvm layout)."""
        offsets = np.r_[0, np.cumsum(self.n_support)]
        si = slice(offsets[i], offsets[i + 1])
        sj = slice(offsets[j], offsets[j + 1])
        vectors = np.vstack([self.support_vectors[si], self.support_vectors[sj]])
        alpha = np.r_[self.dual_coef[j - 1, si], self.dual_coef[i, sj]]
        return vectors, alpha

    def folded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pair (A, w, c) with decision x'Ax + w'x + c in standardised features (poly-2 and linear)."""
        if self.kernel not in ("poly", "linear"):
            raise CrustflowError(f"a {self.kernel} kernel does not fold into a quadratic form")
        d = len(self.features)
        a = np.zeros((len(self.pairs), d, d))
        w = np.zeros((len(self.pairs), d))
        c = np.zeros(len(self.pairs))
        for p, (i, j) in enumerate(self.pairs):
            s, alpha = self._pair_coefficients(i, j)
            if self.kernel == "poly":          # sum a (g x.s + r)^2 = x'(g^2 S'diag(a)S)x + 2 g r (S'a).x + r^2 sum a
                a[p] = self.gamma ** 2 * (s.T * alpha) @ s
                w[p] = 2 * self.gamma * self.coef0 * (s.T @ alpha)
                c[p] = self.coef0 ** 2 * alpha.sum() + self.intercept[p]
            else:
                w[p] = s.T @ alpha
                c[p] = self.intercept[p]
        return a, w, c

    # --- inference ---------------------------------------------------------
    def _check(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise CrustflowError(f"model expects (n, {len(self.features)}) features {self.features}, got {x.shape}")
        return x

    def decision_and_labels(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One-vs-one decision values (n, n_pairs) and class codes (n,), for finite rows."""
        x = self._check(x)
        n_pairs = len(self.pairs)
        if self.kernel in ("poly", "linear"):
            a, w, c = self.folded()
            labels = np.empty(len(x), np.int64)
            decisions = np.empty((len(x), n_pairs))
            pi = np.array([p[0] for p in self.pairs], np.int64)
            pj = np.array([p[1] for p in self.pairs], np.int64)
            _kernels.quadratic_ovo_predict(x, self.mean, self.scale, a, w, c, pi, pj, len(self.n_support), labels, decisions)
            return decisions, labels
        decisions = self._expanded_decisions((x - self.mean) / self.scale)
        return decisions, self._vote(decisions)

    def _expanded_decisions(self, z: np.ndarray, chunk: int = 4096) -> np.ndarray:
        out = np.empty((len(z), len(self.pairs)))
        for start in range(0, len(z), chunk):
            block = z[start:start + chunk]
            sq = ((block[:, None, :] - self.support_vectors[None, :, :]) ** 2).sum(-1)
            kernel = np.exp(-self.gamma * sq)
            for p, (i, j) in enumerate(self.pairs):
                offsets = np.r_[0, np.cumsum(self.n_support)]
                cols = np.r_[offsets[i]:offsets[i + 1], offsets[j]:offsets[j + 1]]
                _, alpha = self._pair_coefficients(i, j)
                out[start:start + chunk, p] = kernel[:, cols] @ alpha + self.intercept[p]
        return out

    def _vote(self, decisions: np.ndarray) -> np.ndarray:
        votes = np.zeros((len(decisions), len(self.n_support)), np.int64)
        for p, (i, j) in enumerate(self.pairs):
            positive = decisions[:, p] > 0
            votes[positive, i] += 1
            votes[~positive, j] += 1
        return np.argmax(votes, axis=1)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.decision_and_labels(x)[1]

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """Calibrated class probabilities (n, 3): softmax of a logistic model on the decision values."""
        if self.calibration_coef is None:
            raise CrustflowError("this model was trained without probability calibration")
        decisions, _ = self.decision_and_labels(x)
        logits = decisions @ self.calibration_coef.T + self.calibration_intercept
        logits -= logits.max(axis=1, keepdims=True)
        p = np.exp(logits)
        return p / p.sum(axis=1, keepdims=True)

    # --- files ---------------------------------------------------------------
    ARRAYS = ("mean", "scale", "support_vectors", "dual_coef", "intercept", "n_support",
              "calibration_coef", "calibration_intercept")

    def save(self, path: str | Path) -> Path:
        """Write the model as a zarr v3 group of plain arrays plus JSON attrs (into an empty or new folder;
        ``crustflow.stages.training`` makes the store's model appear atomically)."""
        import zarr

        path = Path(path)
        group = zarr.open_group(str(path), mode="w", zarr_format=3)
        for name in self.ARRAYS:
            value = getattr(self, name)
            if value is not None:
                value = np.ascontiguousarray(value)
                group.create_array(name, shape=value.shape, dtype=value.dtype, chunks=value.shape or None,
                                   fill_value=0)[...] = value
        group.attrs.update({"format": "crustflow-svm/1", "features": list(self.features), "kernel": self.kernel,
                            "C": self.C, "gamma": self.gamma, "coef0": self.coef0, "degree": self.degree,
                            "classes": list(CLASS_NAMES), "metadata": self.metadata})
        return path

    @classmethod
    def load(cls, path: str | Path) -> "SvmModel":
        import zarr

        path = Path(path)
        if not (path / "zarr.json").exists():
            raise CrustflowError(f"{path}: not a crustflow model (no zarr.json)")
        group = zarr.open_group(str(path), mode="r", zarr_format=3)
        attrs = dict(group.attrs)
        if attrs.get("format") != "crustflow-svm/1":
            raise CrustflowError(f"{path}: expected model format 'crustflow-svm/1', got {attrs.get('format')!r}")
        arrays = {name: (np.asarray(group[name][...]) if name in group else None) for name in cls.ARRAYS}
        return cls(features=tuple(attrs["features"]), kernel=attrs["kernel"], C=attrs["C"], gamma=attrs["gamma"],
                   coef0=attrs["coef0"], metadata=attrs.get("metadata", {}), **arrays)


def fit_svm(x: np.ndarray, y: np.ndarray, features, *, kernel: str = "poly", C: float = 1.0, gamma: float | None = None,
            coef0: float = 1.0, crust_weight: float = 2.0, calibrate: tuple[np.ndarray, np.ndarray] | None = None,
            metadata: dict | None = None) -> SvmModel:
    """Train an SVM on (cells, features) ``x`` with labels ``y`` in {0, 1, 2}.

    ``gamma`` None means 1 / n_features (on standardised features).
    ``calibrate`` = (x, y) of held-out cells fits the probability calibration.
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.svm import SVC

    if kernel not in KERNELS:
        raise CrustflowError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    x = np.asarray(x, float)
    if not np.isfinite(x).all():
        raise CrustflowError("training features must be finite (drop invalid cells first)")
    classes = np.unique(y)
    if not np.array_equal(classes, np.arange(3)):
        raise CrustflowError(f"training needs cells of all three classes {CLASS_NAMES}, got classes {classes.tolist()}")
    mean, scale = x.mean(0), x.std(0)
    scale[scale == 0] = 1.0
    z = (x - mean) / scale
    gamma = 1.0 / x.shape[1] if gamma is None else float(gamma)
    # libsvm can crawl on heavy-tailed features with a polynomial kernel; bound its work, say so in the metadata
    svc = SVC(kernel=kernel, degree=2, C=C, gamma=gamma, coef0=coef0, class_weight={0: crust_weight, 1: 1.0, 2: 1.0},
              decision_function_shape="ovo", cache_size=500, max_iter=MAX_ITER)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        svc.fit(z, y)
    converged = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
    model = SvmModel(tuple(features), kernel, float(C), gamma, float(coef0), mean, scale, svc.support_vectors_.copy(),
                     svc.dual_coef_.copy(), svc.intercept_.copy(), svc.n_support_.astype(np.int64),
                     metadata=dict(metadata or {}))
    model.metadata.setdefault("created", datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    model.metadata.setdefault("versions", library_versions())
    model.metadata["converged"] = converged
    if calibrate is not None:
        from sklearn.linear_model import LogisticRegression

        decisions, _ = model.decision_and_labels(calibrate[0])
        logistic = LogisticRegression(max_iter=2000).fit(decisions, calibrate[1])
        model.calibration_coef = logistic.coef_.copy()
        model.calibration_intercept = logistic.intercept_.copy()
    model._sklearn = svc          # kept in memory only, for tests and benchmarks; never saved
    return model


def library_versions() -> dict[str, str]:
    import numba
    import sklearn

    return {"crustflow": __version__, "numpy": np.__version__, "scikit-learn": sklearn.__version__,
            "numba": numba.__version__}


def scores(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Crust F1, precision, recall, accuracy and the 3x3 confusion matrix (rows true, columns predicted)."""
    from sklearn.metrics import confusion_matrix, f1_score, precision_score, recall_score

    return {"crust_f1": float(f1_score(y_true, y_pred, labels=[0], average="macro", zero_division=0)),
            "crust_precision": float(precision_score(y_true, y_pred, labels=[0], average="macro", zero_division=0)),
            "crust_recall": float(recall_score(y_true, y_pred, labels=[0], average="macro", zero_division=0)),
            "accuracy": float(np.mean(y_true == y_pred)),
            "confusion": confusion_matrix(y_true, y_pred, labels=[0, 1, 2]).tolist(),
            "n": int(len(y_true))}
