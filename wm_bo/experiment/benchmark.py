"""Seeded, exact transforms of BoTorch's test functions: the optimum moved, and still known.

A method that wins because a test function's optimum sits at the box centre, or on the
diagonal, or because its variables are the function's own axes, shows nothing about a
problem of one's own (``results/centre_check/REPORT.md``). Each transform here takes that
away and keeps the optimum known: the transformed function states its optimal value and an
optimiser (``optimal_value``, ``optimizers``), and its tests evaluate it there.

A transform is a step from the points of the new function (``n x d_out``) to those of the
function before it (``n x d_in``); a chain of them ends at the BoTorch function:

==========  ====================================================================================
step        what, and the optimiser that follows
==========  ====================================================================================
shift       ``x = y - delta``, the box kept: the optimiser moves to 15-40 % of each side from
            the centre (a seeded side each), so that neither the centre nor the diagonal is it
permute     the variables in a seeded order (never the identity)
mirror      ``x_i = lower_i + upper_i - y_i`` on a seeded, non-empty set of variables
rotate      a seeded orthogonal matrix (Haar) about the box centre, in box-scaled coordinates;
            the box kept, the matrix drawn again until the optimiser lies inside the box, at
            least 5 % of each side from its faces
inert:k     ``k`` variables on [0, 1] that the function ignores, after the others
fail:p      NaN (a failed evaluation) on a block of the box at the corner of two seeded
            variables, ``p`` of its volume (``0 < p < 0.25``), on the far side of the optimiser
==========  ====================================================================================

Shift and rotate keep the box, so they evaluate the function outside its own: they are allowed
only for a family whose minimum over all of ``R^d`` is its optimum (:attr:`Family.whole_space`
says why), and the BoTorch function is made with a box that holds every point the chain can
reach. Neither enlarges the box (the base box would be a sliver of it in 9 dimensions) nor
clips the function (whole regions of plateau): the optimum stays known because no point of the
whole space is lower. A failure region is the last step but permute, mirror and inert, which
keep its share; nothing after it moves the box.

The known optimum is the BoTorch function's value at its optimiser, polished from BoTorch's
stated one (given to about six digits) by L-BFGS-B in float64; for Michalewicz, which states
none above two dimensions, each coordinate is found on its own (the function is a sum of one
term per coordinate). Each family's test checks the polished value against BoTorch's.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
import torch
from botorch.test_functions import synthetic
from botorch.test_functions.synthetic import SyntheticTestFunction

MARGIN = 0.05
"""The least distance, as a share of each side, of a rotated optimiser from the box's faces."""
SHIFT_FROM_CENTRE = (0.15, 0.4)
"""The range of a shifted optimiser's distance from the centre, as a share of each side."""
MAX_DRAWS = 10_000
"""Rotations drawn at most before a chain is refused (its optimiser too near a corner)."""
GRID = 20_001
"""Points of the grid that finds each coordinate of a separable function's optimiser."""


@dataclass(frozen=True)
class Family:
    """A BoTorch test function family.

    Attributes:
        cls: Its ``SyntheticTestFunction`` class.
        dims: The dimensions it has a known optimum in; empty: any ``d >= 2``.
        whole_space: Why its minimum over all of ``R^d`` is its optimum (then shift and rotate
            may evaluate it outside its box); empty: it is not, and they are refused.
        separable: Whether it is a sum of one term per coordinate (its optimiser is then
            found one coordinate at a time where BoTorch states none).

    """

    cls: type[SyntheticTestFunction]
    dims: tuple[int, ...] = ()
    whole_space: str = ""
    separable: bool = False

    def allows(self, dim: int) -> bool:
        """Whether it has a known optimum in ``dim`` dimensions."""
        return dim in self.dims if self.dims else dim >= 2

    def make(
        self, dim: int, bounds: Sequence[tuple[float, float]] | None = None
    ) -> SyntheticTestFunction:
        """The function in ``dim`` dimensions (float64), on its own box or ``bounds``.

        Raises:
            ValueError: for a dimension it has no known optimum in.

        """
        if not self.allows(dim):
            raise ValueError(
                f"{self.cls.__name__} has no known optimum in {dim} dimensions; allowed: "
                f"{', '.join(map(str, self.dims)) if self.dims else 'd >= 2'}"
            )
        kwargs: dict[str, Any] = {"bounds": None if bounds is None else list(bounds)}
        if "dim" in inspect.signature(self.cls).parameters:
            kwargs["dim"] = dim
        return self.cls(**kwargs).to(torch.float64)


_NONNEGATIVE = "f >= 0 everywhere and f* = 0"
_PROJECTION = "projecting a point onto the box moves it nearer every centre: none outside is lower"

FAMILIES: dict[str, Family] = {
    "branin": Family(
        synthetic.Branin,
        (2,),
        "the square term is 0 on a curve through every x1 and cos x1 = -1 at x1 = (2k+1) pi",
    ),
    "hartmann": Family(synthetic.Hartmann, (3, 6), _PROJECTION),
    "levy": Family(synthetic.Levy, (), _NONNEGATIVE),
    "rosenbrock": Family(synthetic.Rosenbrock, (), _NONNEGATIVE),
    "ackley": Family(synthetic.Ackley, (), "each of its two terms is least at 0, f* = 0"),
    "styblinski_tang": Family(
        synthetic.StyblinskiTang,
        (),
        "a sum of one quartic per coordinate, each least over R at x = -2.9035",
        separable=True,
    ),
    "michalewicz": Family(synthetic.Michalewicz, (), separable=True),
    "griewank": Family(synthetic.Griewank, (), f"{_NONNEGATIVE} (the cosines' product <= 1)"),
    "rastrigin": Family(synthetic.Rastrigin, (), _NONNEGATIVE, separable=True),
    "dixon_price": Family(synthetic.DixonPrice, (), _NONNEGATIVE),
    "powell": Family(synthetic.Powell, (4, 8, 12), _NONNEGATIVE),
    "shekel": Family(synthetic.Shekel, (4,), _PROJECTION),
    "six_hump_camel": Family(
        synthetic.SixHumpCamel, (2,), "a polynomial rising in every direction: its two minima"
    ),
}
"""Family id: the BoTorch function. Michalewicz is not whole-space: outside [0, pi] one of its
terms reaches -1."""


def family(name: str) -> Family:
    """The family ``name``.

    Raises:
        ValueError: for an unknown name, naming the allowed ones.

    """
    if name not in FAMILIES:
        raise ValueError(f"family {name!r} is not known; allowed: {', '.join(FAMILIES)}")
    return FAMILIES[name]


# --- the known optimum -----------------------------------------------------------------------


def box_of(f: SyntheticTestFunction) -> torch.Tensor:
    """``2 x d``: the lower and upper bounds of ``f`` (a registered buffer, typed as a Module's)."""
    return torch.as_tensor(f.bounds).clone()


def _value(f: SyntheticTestFunction, x: np.ndarray) -> float:
    return float(f.evaluate_true(torch.as_tensor(x, dtype=torch.float64)[None])[0])


def _coordinate_optimiser(f: SyntheticTestFunction) -> np.ndarray:
    """The optimiser of a separable function, one coordinate at a time on a grid."""
    lower, upper = box_of(f).numpy()
    x = (lower + upper) / 2
    for i in range(f.dim):
        X = torch.as_tensor(x, dtype=torch.float64).repeat(GRID, 1)
        X[:, i] = torch.linspace(float(lower[i]), float(upper[i]), GRID, dtype=torch.float64)
        x[i] = float(X[int(torch.argmin(f.evaluate_true(X))), i])
    return x


def _polished(f: SyntheticTestFunction, x0: np.ndarray) -> np.ndarray:
    """``x0`` moved downhill by L-BFGS-B in the box (``x0`` itself if that gains nothing)."""

    def value_and_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        X = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        y = f.evaluate_true(X[None])[0]
        (grad,) = torch.autograd.grad(y, X)
        return float(y.detach()), np.nan_to_num(grad.numpy())

    bounds = list(zip(*box_of(f).tolist(), strict=True))
    found = scipy.optimize.minimize(
        value_and_gradient,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"ftol": 0.0, "gtol": 0.0, "maxiter": 500},
    )
    x = np.asarray(found.x, dtype=float)
    better = math.isfinite(_value(f, x)) and _value(f, x) < _value(f, x0)
    return x if better else np.asarray(x0, dtype=float)


@functools.cache
def known_optimum(name: str, dim: int) -> tuple[tuple[float, ...], float]:
    """The optimiser and optimal value of family ``name`` in ``dim`` dimensions.

    Returns:
        The optimiser (``d`` values, in the family's own box) and ``f`` there.

    Raises:
        ValueError: for an unknown family or a dimension it has no known optimum in.

    """
    spec = family(name)
    f = spec.make(dim)
    stated = getattr(f, "_optimizers", None)
    if stated:
        x0 = np.asarray(stated[0], dtype=float)
    elif spec.separable:
        x0 = _coordinate_optimiser(f)
    else:  # pragma: no cover - every family of FAMILIES has one or the other
        raise ValueError(f"{name} states no optimiser in {dim} dimensions")
    x = _polished(f, x0)
    return tuple(x.tolist()), _value(f, x)


# --- the steps -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Step:
    """One transform: the map from its points to those of the function before it.

    Attributes:
        kind: The transform's name (``shift``, ``permute``, ...).
        matrix: ``d_in x d_out``: a point ``y`` of this step is ``x = matrix @ y + offset``.
        offset: ``d_in``.
        fail_lower: ``d_out``: the failure region's lower corner (``fail`` only), else None.
        fail_upper: ``d_out``: its upper corner.

    """

    kind: str
    matrix: torch.Tensor
    offset: torch.Tensor
    fail_lower: torch.Tensor | None = None
    fail_upper: torch.Tensor | None = None

    def pull(self, Y: torch.Tensor) -> torch.Tensor:
        """``n x d_out`` points of this step to ``n x d_in`` points of the one before."""
        return Y @ self.matrix.T + self.offset

    def fails(self, Y: torch.Tensor) -> torch.Tensor:
        """``n`` booleans: the points of ``Y`` (``n x d_out``) in the failure region."""
        if self.fail_lower is None or self.fail_upper is None:
            return torch.zeros(Y.shape[:-1], dtype=torch.bool)
        return ((Y >= self.fail_lower) & (Y <= self.fail_upper)).all(dim=-1)


@dataclass(frozen=True)
class Stage:
    """The function after some steps: its box and optimiser (each ``d`` values, float64)."""

    lower: torch.Tensor
    upper: torch.Tensor
    optimizer: torch.Tensor

    @property
    def width(self) -> torch.Tensor:
        """``d``: the box's sides."""
        return self.upper - self.lower

    @property
    def fraction(self) -> torch.Tensor:
        """``d``: where the optimiser lies along each side, from 0 (lower) to 1 (upper)."""
        return (self.optimizer - self.lower) / self.width


def _affine(kind: str, matrix: torch.Tensor, offset: torch.Tensor) -> Step:
    return Step(kind, matrix.to(torch.float64), offset.to(torch.float64))


def shift(stage: Stage, rng: np.random.Generator) -> tuple[Step, Stage]:
    """Translate the function so that its optimiser lies off the centre; the box kept."""
    d = stage.lower.numel()
    away = rng.uniform(*SHIFT_FROM_CENTRE, size=d) * rng.choice([-1.0, 1.0], size=d)
    target = stage.lower + torch.as_tensor(0.5 + away) * stage.width
    step = _affine("shift", torch.eye(d), stage.optimizer - target)
    return step, Stage(stage.lower, stage.upper, target)


def permute(stage: Stage, rng: np.random.Generator) -> tuple[Step, Stage]:
    """The variables in a seeded order, never the identity: new variable j is old ``order[j]``."""
    d = stage.lower.numel()
    order = np.arange(d)
    while (order == np.arange(d)).all():
        order = rng.permutation(d)
    index = torch.as_tensor(order)
    matrix = torch.zeros(d, d)
    matrix[index, torch.arange(d)] = 1.0
    moved = Stage(stage.lower[index], stage.upper[index], stage.optimizer[index])
    return _affine("permute", matrix, torch.zeros(d)), moved


def mirror(stage: Stage, rng: np.random.Generator) -> tuple[Step, Stage]:
    """``x_i = lower_i + upper_i - y_i`` on a seeded non-empty set of variables."""
    d = stage.lower.numel()
    flip = rng.random(d) < 0.5
    if not flip.any():
        flip[rng.integers(d)] = True
    mask = torch.as_tensor(flip)
    sign = torch.where(mask, -1.0, 1.0).to(torch.float64)
    offset = torch.where(mask, stage.lower + stage.upper, torch.zeros_like(stage.lower))
    optimizer = torch.where(mask, stage.lower + stage.upper - stage.optimizer, stage.optimizer)
    return _affine("mirror", torch.diag(sign), offset), Stage(stage.lower, stage.upper, optimizer)


def _orthogonal(d: int, rng: np.random.Generator) -> torch.Tensor:
    """A ``d x d`` orthogonal matrix drawn from the Haar measure (QR of a Gaussian matrix)."""
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    return torch.as_tensor(q * np.sign(np.diag(r)))


def rotate(stage: Stage, rng: np.random.Generator) -> tuple[Step, Stage]:
    """A seeded orthogonal matrix about the box centre, in box-scaled coordinates; box kept.

    Raises:
        ValueError: if no rotation of :data:`MAX_DRAWS` puts the optimiser inside the box,
            :data:`MARGIN` from its faces.

    """
    d = stage.lower.numel()
    centre, half = (stage.lower + stage.upper) / 2, stage.width / 2
    for _ in range(MAX_DRAWS):
        q = _orthogonal(d, rng)
        optimizer = centre + half * (q.T @ ((stage.optimizer - centre) / half))
        inside = (optimizer - stage.lower) / stage.width
        if bool(((inside >= MARGIN) & (inside <= 1 - MARGIN)).all()):
            matrix = torch.diag(half) @ q @ torch.diag(1 / half)
            step = _affine("rotate", matrix, centre - matrix @ centre)
            return step, Stage(stage.lower, stage.upper, optimizer)
    raise ValueError(f"no rotation of {MAX_DRAWS} keeps the optimiser inside the box")


def inert(stage: Stage, rng: np.random.Generator, k: int) -> tuple[Step, Stage]:
    """``k`` variables on [0, 1] after the others, which the function ignores.

    Any value of them is optimal; the stated optimiser has seeded ones.
    """
    if k < 1:
        raise ValueError(f"inert:{k}: allowed: inert:k with k >= 1")
    d = stage.lower.numel()
    matrix = torch.cat([torch.eye(d), torch.zeros(d, k)], dim=1)
    grow = torch.zeros(k, dtype=torch.float64)
    optimizer = torch.cat([stage.optimizer, torch.as_tensor(rng.uniform(size=k))])
    moved = Stage(torch.cat([stage.lower, grow]), torch.cat([stage.upper, grow + 1]), optimizer)
    return _affine("inert", matrix, torch.zeros(d)), moved


def fail(stage: Stage, rng: np.random.Generator, share: float) -> tuple[Step, Stage]:
    """NaN on ``share`` of the box: a block at the corner of two seeded variables.

    Each of the two sides of the block is ``sqrt(share)`` of its variable's, at the end away
    from the optimiser, so the optimiser is never inside.

    Raises:
        ValueError: for a share outside (0, 0.25) or a function of one variable.

    """
    d = stage.lower.numel()
    if not 0 < share < 0.25 or d < 2:
        raise ValueError(f"fail:{share} in {d} dimensions; allowed: 0 < share < 0.25, d >= 2")
    side = math.sqrt(share)
    low, high = stage.lower.clone(), stage.upper.clone()
    for i in rng.choice(d, size=2, replace=False).tolist():
        if stage.fraction[i] < 0.5:
            low[i] = stage.upper[i] - side * stage.width[i]
        else:
            high[i] = stage.lower[i] + side * stage.width[i]
    eye, zero = torch.eye(d, dtype=torch.float64), torch.zeros(d, dtype=torch.float64)
    return Step("fail", eye, zero, low, high), stage


STEPS: dict[str, tuple[Callable[..., tuple[Step, Stage]], type | None]] = {
    "shift": (shift, None),
    "permute": (permute, None),
    "mirror": (mirror, None),
    "rotate": (rotate, None),
    "inert": (inert, int),
    "fail": (fail, float),
}
"""Transform name: its step and the type of its argument (``inert:k``, ``fail:p``), if any."""
MOVES_THE_BOX = ("shift", "rotate")
"""Steps that evaluate the function before them outside its box."""
AFTER_FAIL = ("permute", "mirror", "inert")
"""Steps that keep a failure region's share of the box, the only ones allowed after it."""


def parse_transform(transform: str) -> tuple[str, int | float | None]:
    """``"inert:4"`` to ``("inert", 4)``, ``"shift"`` to ``("shift", None)``.

    Raises:
        ValueError: for an unknown transform, or an argument missing, extra or malformed.

    """
    kind, colon, text = transform.partition(":")
    if kind not in STEPS:
        raise ValueError(f"transform {transform!r} is not known; allowed: {', '.join(STEPS)}")
    argument_type = STEPS[kind][1]
    if argument_type is None:
        if colon:
            raise ValueError(f"transform {transform!r}: allowed: {kind} without an argument")
        return kind, None
    try:
        return kind, argument_type(text)
    except ValueError:
        raise ValueError(
            f"transform {transform!r}: allowed: {kind}:<{argument_type.__name__}>"
        ) from None


def _check_order(kinds: Sequence[str], whole_space: bool, name: str) -> None:
    """Refuse a chain whose optimum would not be known (see the module's docstring)."""
    if not whole_space and any(k in MOVES_THE_BOX for k in kinds):
        raise ValueError(
            f"{name}'s minimum outside its box is not its optimum; allowed: no shift or rotate"
        )
    if "fail" in kinds:
        after = kinds[kinds.index("fail") + 1 :]
        if any(k not in AFTER_FAIL for k in after):
            raise ValueError(f"after fail, allowed: only {', '.join(AFTER_FAIL)}")


def chain(
    name: str, dim: int, transforms: Sequence[str], seed: int
) -> tuple[tuple[Step, ...], Stage, float]:
    """The steps of ``transforms`` on family ``name`` in ``dim`` dimensions, in order.

    Step ``i`` draws from ``numpy.random.default_rng([seed, i])``: a chain's first steps are
    the same whatever follows them.

    Returns:
        The steps (the first next to the BoTorch function), the last stage (the box and the
        optimiser of the transformed function) and the optimal value.

    Raises:
        ValueError: for an unknown family, dimension or transform, or a chain whose optimum
            would not be known.

    """
    spec = family(name)
    parsed = [parse_transform(t) for t in transforms]
    _check_order([kind for kind, _ in parsed], bool(spec.whole_space), name)
    x, value = known_optimum(name, dim)
    box = box_of(spec.make(dim))
    stage = Stage(box[0], box[1], torch.tensor(x, dtype=torch.float64))
    steps = []
    for index, (kind, argument) in enumerate(parsed):
        rng = np.random.default_rng([seed, index])
        function = STEPS[kind][0]
        step, stage = function(stage, rng) if argument is None else function(stage, rng, argument)
        steps.append(step)
    return tuple(steps), stage, value


def reach(steps: Sequence[Step], stage: Stage) -> tuple[torch.Tensor, torch.Tensor]:
    """The box (``d_in`` lower and upper values) of the points the steps map ``stage``'s box to.

    Padded by a relative 1e-9, so that rounding keeps every mapped point inside.
    """
    centre, half = (stage.lower + stage.upper) / 2, stage.width / 2
    for step in reversed(steps):
        centre, half = step.matrix @ centre + step.offset, step.matrix.abs() @ half
    pad = 1e-9 * (half + centre.abs() + 1)
    return centre - half - pad, centre + half + pad


class TransformedFunction(SyntheticTestFunction):
    """A BoTorch test function after a chain of transforms, with its optimum known.

    ``optimal_value`` is the family's optimal value and ``optimizers`` (``1 x d``) a point of
    the box where the function takes it; evaluating a point (``batch x d``) gives a
    ``batch`` tensor, NaN in a failure region.
    """

    _check_grad_at_opt = False
    base: SyntheticTestFunction
    steps: tuple[Step, ...]

    def __init__(self, name: str, dim: int, transforms: Sequence[str] = (), seed: int = 0) -> None:
        """The family ``name`` in ``dim`` dimensions, transformed.

        Args:
            name: A family of :data:`FAMILIES`.
            dim: The family's dimension (inert variables come on top).
            transforms: Transforms in order, the first next to the BoTorch function
                (:data:`STEPS`: ``"shift"``, ``"inert:4"``, ``"fail:0.2"``, ...).
            seed: Seeds every draw of the chain.

        Raises:
            ValueError: as :func:`chain`.

        """
        steps, stage, value = chain(name, dim, transforms, seed)
        self.dim = stage.lower.numel()
        self.continuous_inds = list(range(self.dim))
        self._optimal_value = value
        self._optimizers = [tuple(stage.optimizer.tolist())]
        super().__init__(bounds=list(zip(stage.lower.tolist(), stage.upper.tolist(), strict=True)))
        lower, upper = reach(steps, stage)
        own = box_of(family(name).make(dim))
        wide = torch.stack([torch.minimum(lower, own[0]), torch.maximum(upper, own[1])])
        self.base = family(name).make(dim, list(zip(*wide.tolist(), strict=True)))
        self.steps = steps
        self.family, self.transforms, self.seed = name, tuple(transforms), seed

    def _evaluate_true(self, X: torch.Tensor) -> torch.Tensor:
        Y = X.to(torch.float64)
        failed = torch.zeros(Y.shape[:-1], dtype=torch.bool)
        for step in reversed(self.steps):
            failed |= step.fails(Y)
            Y = step.pull(Y)
        return self.base.evaluate_true(Y).masked_fill(failed, math.nan)
