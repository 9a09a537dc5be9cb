"""A joint normal over several keys: ``--vary "Jr,br=mvnormal([m1, m2], [[..], [..]])"``.

Physical parameters measured together are correlated (a fitted inertia and friction
trade off); drawing them independently studies plants that were never measured.
:class:`JointNormal` draws rows from N(mean, cov) with NumPy's
``Generator.multivariate_normal`` (``method="eigh"``, so a positive semi-definite,
singular covariance is allowed: a key that is a fixed combination of the others). The
covariance is checked when the distribution is made: square, k x k for k keys, finite,
symmetric (to 1e-12 of its largest entry) and positive semi-definite (no eigenvalue
below -1e-12 of the largest).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError

__all__ = ["JointNormal", "parse_joint", "correlation"]

#: Relative tolerance of the symmetry and positive semi-definiteness checks.
TOLERANCE = 1e-12


def correlation(cov: np.ndarray) -> list[list[float | None]]:
    """The correlation matrix of a covariance (None where a variance is 0).

    Examples
    --------
    >>> correlation(np.array([[4.0, 2.0], [2.0, 1.0]]))
    [[1.0, 1.0], [1.0, 1.0]]
    """
    cov = np.asarray(cov, dtype=float)
    std = np.sqrt(np.diag(cov))
    with np.errstate(all="ignore"):
        corr = cov / np.outer(std, std)
    corr[np.diag_indices_from(corr)] = np.where(std > 0, 1.0, np.nan)  # not 1 + 2e-16
    return [[float(v) if np.isfinite(v) else None for v in row] for row in corr]


def _problem(keys: tuple[str, ...], mean: np.ndarray, cov: np.ndarray) -> str:
    """What is wrong with a joint normal ("" if nothing)."""
    k = len(keys)
    if k < 2:
        return "mvnormal needs at least two keys (KEY1,KEY2=...); use normal(mean, std) " \
               "for one"
    if len(set(keys)) < k:
        return f"a key is given twice ({', '.join(keys)})"
    if mean.shape != (k,):
        return f"the mean has shape {mean.shape}, expected ({k},): one value per key"
    if cov.shape != (k, k):
        return f"the covariance has shape {cov.shape}, expected ({k}, {k})"
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        return "the mean and the covariance must be finite numbers"
    scale = float(np.max(np.abs(cov)))
    asym = float(np.max(np.abs(cov - cov.T)))
    if asym > TOLERANCE * scale:
        return f"the covariance is not symmetric (largest |C - C^T| = {asym:.3g})"
    lowest = float(np.min(np.linalg.eigvalsh(cov)))
    if lowest < -TOLERANCE * scale:
        return (f"the covariance is not positive semi-definite (smallest eigenvalue "
                f"{lowest:.3g})")
    return ""


@dataclass(frozen=True)
class JointNormal:
    """Several scalar keys drawn together from N(mean, cov).

    Attributes
    ----------
    keys : tuple of str
        Batch keys (scalar ones), in the order of ``mean``.
    mean : tuple of float, shape (k,)
    cov : tuple of tuple of float, shape (k, k)
        Symmetric positive semi-definite.
    """

    keys: tuple[str, ...]
    mean: tuple[float, ...]
    cov: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        """Checked when made directly as :func:`parse_joint` checks its text."""
        try:
            mean = np.asarray(self.mean, dtype=float)
            cov = np.asarray(self.cov, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f"JointNormal({self.keys!r}): mean and cov must be numbers"
                                ) from None
        reason = _problem(tuple(self.keys), mean, cov)
        if reason:
            raise ScenarioError(f"JointNormal({self.keys!r}): {reason}")

    kind = "mvnormal"

    @property
    def key(self) -> str:
        """The keys joined by commas (as written in ``--vary``)."""
        return ",".join(self.keys)

    def sample(self, rng: np.random.Generator, size: int) -> dict[str, np.ndarray]:
        """Draw ``size`` rows: one column per key."""
        rows = rng.multivariate_normal(np.asarray(self.mean), np.asarray(self.cov),
                                       size=size, method="eigh")
        return {key: np.ascontiguousarray(rows[:, j]) for j, key in enumerate(self.keys)}

    def correlation(self) -> list[list[float | None]]:
        """The requested correlation matrix (None where a variance is 0)."""
        return correlation(np.asarray(self.cov))

    def spec(self) -> list:
        """The JSON form recorded in a checkpoint's fingerprint."""
        return [list(self.keys), self.kind, [list(self.mean), [list(r) for r in self.cov]]]

    def __str__(self) -> str:
        mean = ", ".join(f"{v:g}" for v in self.mean)
        cov = ", ".join("[" + ", ".join(f"{v:g}" for v in row) + "]" for row in self.cov)
        return f"{self.key}=mvnormal([{mean}], [{cov}])"


def parse_joint(text: str, names: str, raw_args: str, *, source: str,
                key_of: Callable[[str], str]) -> JointNormal:
    """``KEY1,KEY2=mvnormal([means], [[covariance rows]])`` (the part after ``=``).

    ``key_of(name)`` turns a written name into a batch key (or raises).
    """
    keys = tuple(key_of(name.strip()) for name in names.split(","))
    try:
        parts = json.loads(f"[{raw_args}]")
    except ValueError:
        parts = None
    if not (isinstance(parts, list) and len(parts) == 2):
        raise ScenarioError(f"{source} {text!r}: expected mvnormal([mean1, mean2, ...], "
                            "[[c11, c12, ...], [c21, c22, ...], ...]) with numbers")
    try:
        mean, cov = np.asarray(parts[0], dtype=float), np.asarray(parts[1], dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{source} {text!r}: the mean and the covariance must be lists "
                            "of numbers (rows of equal length)") from None
    reason = _problem(keys, mean, cov)
    if reason:
        raise ScenarioError(f"{source} {text!r}: {reason}")
    return JointNormal(keys=keys, mean=tuple(float(v) for v in mean),
                       cov=tuple(tuple(float(v) for v in row) for row in cov))
