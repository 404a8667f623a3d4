"""The semantic layer: furniture beliefs at the places where a person does things (paper §3).

Three pieces, each with one job:

- :class:`SemanticModel` — the pre-learned models of DESIGN §3 read from a model file
  (``docs/semantic-model.md``): the activity observation model ``P(O|A)`` (the recogniser's
  confusion matrix), the activity–furniture model ``P(A|F)`` and the location–furniture
  model ``P(LT|F)``.  ``models/paper.toml`` holds the paper's Tables 1–3.
- :class:`FurnitureBelief` — the Bayesian filter of one place, eqs. 1–2: ``P_t(F) ∝
  P(O|F) P(LT|F) P_{t−1}(F)`` with ``P(O|F) = Σ_A P(O|A) P(A|F)``, its MAP label, entropy
  in bits and the mutual information (entropy drop) of each update; plus the soft-evidence
  update that uses the recogniser's posterior over activities instead of its hard label.
- :class:`SemanticMap` — the places: an observation joins the nearest place within the
  association radius or founds a new one, and the place's location type is recomputed from
  the occupancy grid every time it is observed.

Everything is a pure state machine over timestamped observations (no I/O, no clock), so a
recorded session replays to the same beliefs.  Files are read and written by
``host.mapping.semantic_io`` (and the model file by :meth:`SemanticModel.load`).
"""

import json
import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.errors import InputError
from actimap.host.messages import DailyActivity, PlaceBelief
from actimap.host.tuning import choice, tunable
from actimap.vocabulary import LOCATION_TYPES

if TYPE_CHECKING:  # the grid module does not import this one either: no cycle, no cost
    from actimap.host.mapping.grid import OccupancyGrid

#: a hard label, or the recogniser's posterior over activity names
Evidence = str | Mapping[str, float]
#: ``classify(grid, x, y)``: the location type name of a map point (grid None: unknown)
LocationClassifier = Callable[[Any, float, float], str]

#: The shipped default model: the paper's Tables 1–3.
DEFAULT_MODEL_PATH = os.path.join(os.path.dirname(__file__), "models", "paper.toml")
#: Every furniture type and activity of DESIGN §3, with the shipped recogniser's P(O|A):
#: the model the running agent uses.
HOUSEHOLD_MODEL_PATH = os.path.join(os.path.dirname(__file__), "models", "household.toml")

#: How far from 1 a distribution in a model file may sum before it is an error (the
#: paper's tables are printed to two decimals and sum to 1 exactly; hand-edited files
#: may round).  Within this tolerance the distribution is renormalised.
SUM_TOLERANCE = 0.011

_MODEL_KEYS = {
    "version",
    "name",
    "description",
    "furniture",
    "activities",
    "observations",
    "location_types",
    "activity_given_furniture",
    "location_given_furniture",
    "observation_given_activity",
    "observation_given_activity_by_mode",
    "activity_prior",
    "footprint",
}


def entropy_bits(probabilities: ArrayLike) -> float:
    """Shannon entropy ``H = −Σ p log2 p`` in bits (0 log 0 = 0)."""
    p = np.asarray(probabilities, dtype=np.float64)
    p = p[p > 0.0]
    return float(-(p * np.log2(p)).sum())


# -- the model --------------------------------------------------------------------------


class SemanticModel:
    """The pre-learned models of DESIGN §3 over named furniture, activities, location types.

    Arrays are column-stochastic, one column per conditioning value:

    - ``activity_given_furniture[a, f]`` = P(A=a | F=f)           (activities × furniture)
    - ``location_given_furniture[l, f]`` = P(LT=l | F=f)          (location types × furniture)
    - ``observation_given_activity[o, a]`` = P(O=o | A=a) or None  (observations × activities)
    - ``observation_given_activity_by_mode[mode]``: the same for observations the recogniser
      made in a degraded mode (a node missing: ``DailyActivity.mode``), measured in that
      mode; an observation whose mode is not listed uses ``observation_given_activity``

    The observed labels ``observations`` are the recogniser's vocabulary; by default the
    same as ``activities``, but a recogniser may know activities the model does not (their
    columns are simply not needed).  ``activity_prior`` is the class prior the recogniser's
    posterior was computed under, needed by the soft-evidence update (default uniform).
    ``footprints`` maps a furniture type to its typical ``(width_m, depth_m)``.
    """

    def __init__(
        self,
        furniture: Sequence[str],
        activities: Sequence[str],
        activity_given_furniture: ArrayLike,
        location_given_furniture: ArrayLike,
        observation_given_activity: ArrayLike | None = None,
        observations: Sequence[str] | None = None,
        location_types: Sequence[str] = LOCATION_TYPES,
        activity_prior: ArrayLike | None = None,
        footprints: Mapping[str, tuple[float, float]] | None = None,
        name: str = "custom",
        description: str = "",
        observation_given_activity_by_mode: Mapping[Any, ArrayLike] | None = None,
    ) -> None:
        self.name = str(name)
        self.description = str(description)
        self.furniture = tuple(furniture)
        self.activities = tuple(activities)
        self.location_types = tuple(location_types)
        self.observations = tuple(observations) if observations is not None else self.activities
        self.activity_given_furniture = np.array(activity_given_furniture, dtype=np.float64)
        self.location_given_furniture = np.array(location_given_furniture, dtype=np.float64)
        self.observation_given_activity = (
            None
            if observation_given_activity is None
            else np.array(observation_given_activity, dtype=np.float64)
        )
        self.observation_given_activity_by_mode: dict[str | None, np.ndarray] = {
            str(mode): np.array(matrix, dtype=np.float64)
            for mode, matrix in dict(observation_given_activity_by_mode or {}).items()
        }
        if activity_prior is None:
            activity_prior = np.full(len(self.activities), 1.0 / len(self.activities))
        self.activity_prior = np.array(activity_prior, dtype=np.float64)
        self.footprints = dict(footprints or {})
        self._check_shapes()
        self._furniture_index = {f: i for i, f in enumerate(self.furniture)}
        self._activity_index = {a: i for i, a in enumerate(self.activities)}
        self._observation_index = {o: i for i, o in enumerate(self.observations)}
        self._location_index = {lt: i for i, lt in enumerate(self.location_types)}

    def _check_shapes(self):
        n_f, n_a, n_l, n_o = (
            len(self.furniture),
            len(self.activities),
            len(self.location_types),
            len(self.observations),
        )
        for names, what in (
            (self.furniture, "furniture"),
            (self.activities, "activities"),
            (self.location_types, "location_types"),
            (self.observations, "observations"),
        ):
            if not names or len(set(names)) != len(names):
                raise ValueError(f"{what} must be a non-empty list of distinct names")
        expected = [
            (self.activity_given_furniture, (n_a, n_f), "P(A|F)"),
            (self.location_given_furniture, (n_l, n_f), "P(LT|F)"),
        ]
        if self.observation_given_activity is not None:
            expected.append((self.observation_given_activity, (n_o, n_a), "P(O|A)"))
        for mode, matrix in self.observation_given_activity_by_mode.items():
            expected.append((matrix, (n_o, n_a), f"P(O|A) of mode {mode!r}"))
        for array, shape, what in expected:
            if array.shape != shape:
                raise ValueError(f"{what} has shape {array.shape}, expected {shape}")
            if (array < 0).any() or not np.allclose(array.sum(axis=0), 1.0, atol=1e-9):
                raise ValueError(f"{what} columns must be distributions summing to 1")
        if self.activity_prior.shape != (n_a,) or (self.activity_prior <= 0).any():
            raise ValueError("activity_prior must give every activity a positive probability")

    # -- loading ------------------------------------------------------------------------

    @classmethod
    def default(cls) -> "SemanticModel":
        """The shipped default: the paper's Tables 1–3 (``models/paper.toml``)."""
        return cls.load(DEFAULT_MODEL_PATH)

    @classmethod
    def household(cls) -> "SemanticModel":
        """The agent's model: nine furniture types, nine activities (``models/household.toml``)."""
        return cls.load(HOUSEHOLD_MODEL_PATH)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SemanticModel":
        """Read a model file (TOML, or JSON by extension); ``InputError`` names what is wrong."""
        path = os.fspath(path)
        try:
            with open(path, "rb") as handle:
                raw = handle.read()
        except OSError as err:
            raise InputError(f"{path}: cannot read the semantic model ({err.strerror})") from err
        try:
            if path.endswith(".json"):
                data = json.loads(raw.decode("utf-8"))
            else:
                data = tomllib.loads(raw.decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as err:
            raise InputError(f"{path}: not a valid model file ({err})") from err
        return cls.from_dict(data, source=path)

    @classmethod
    def from_dict(cls, data: Any, source: str = "model") -> "SemanticModel":
        """Build a model from the file layout of ``docs/semantic-model.md``."""

        def fail(message):
            raise InputError(f"{source}: {message}")

        if not isinstance(data, Mapping):
            fail("the model must be a table")
        unknown = sorted(set(data) - _MODEL_KEYS)
        if unknown:
            fail(f"unknown key {unknown[0]!r} (known: {', '.join(sorted(_MODEL_KEYS))})")
        if data.get("version", 1) != 1:
            fail(f"version {data.get('version')!r} is not supported (this build reads 1)")
        furniture = _name_list(data, "furniture", fail)
        activities = _name_list(data, "activities", fail)
        location_types = _name_list(data, "location_types", fail, LOCATION_TYPES)
        observations = _name_list(data, "observations", fail, activities)
        p_a_f = _conditional(data, "activity_given_furniture", furniture, activities, fail)
        p_l_f = _conditional(data, "location_given_furniture", furniture, location_types, fail)
        p_o_a = None
        if "observation_given_activity" in data:
            p_o_a = _conditional(data, "observation_given_activity", activities, observations, fail)
        by_mode = data.get("observation_given_activity_by_mode", {})
        if not isinstance(by_mode, Mapping):
            fail("observation_given_activity_by_mode must be a table of modes")
        by_mode = {
            mode: _conditional(
                {f"observation_given_activity_by_mode.{mode}": tables},
                f"observation_given_activity_by_mode.{mode}",
                activities,
                observations,
                fail,
            )
            for mode, tables in by_mode.items()
        }
        prior = None
        if "activity_prior" in data:
            prior = _distribution(data["activity_prior"], activities, "activity_prior", fail)
            if (prior <= 0).any():
                fail("activity_prior must give every activity a positive probability")
        footprints = {}
        for ftype, size in dict(data.get("footprint", {})).items():
            if ftype not in furniture:
                fail(f"footprint.{ftype}: {ftype!r} is not in furniture")
            try:
                width, depth = float(size["width_m"]), float(size["depth_m"])
            except (KeyError, TypeError, ValueError):
                fail(f"footprint.{ftype} needs numbers width_m and depth_m")
            if not (width > 0 and depth > 0):
                fail(f"footprint.{ftype}: width_m and depth_m must be positive")
            footprints[ftype] = (width, depth)
        return cls(
            furniture,
            activities,
            p_a_f,
            p_l_f,
            p_o_a,
            observations,
            location_types,
            prior,
            footprints,
            name=data.get("name", os.path.basename(str(source))),
            description=data.get("description", ""),
            observation_given_activity_by_mode=by_mode,
        )

    def with_observation_model(
        self,
        confusion: Any,
        labels: Sequence[str] | None = None,
        source: str = "confusion",
        mode: str | None = None,
    ) -> "SemanticModel":
        """A copy of this model with ``P(O|A)`` taken from the recogniser's own evaluation.

        ``confusion`` is what ``actimap evaluate --json`` prints: a square matrix with
        columns = true activity, rows = recognised label, columns summing to 1 (a list of
        lists, or the whole JSON object with keys ``confusion`` and ``labels``, or a
        ``{true: {observed: p}}`` mapping).  ``labels`` names the rows/columns; without it
        they are this model's activities in order.  Every activity of the model must be
        among the labels; extra labels stay possible observations.  ``mode`` (e.g. "waist",
        the evaluation's ``mode``) stores it as that degraded mode's ``P(O|A)`` instead of the
        default one; the observation labels must then be the model's ``observations``.
        """
        if isinstance(confusion, Mapping) and "confusion" in confusion:
            labels = labels or confusion.get("labels") or confusion.get("activities")
            confusion = confusion["confusion"]
        if isinstance(confusion, Mapping):
            labels = list(confusion)
            observed = sorted({o for col in confusion.values() for o in col} - set(labels))
            labels += observed
            matrix = np.array(
                [[float(confusion.get(a, {}).get(o, 0.0)) for a in labels] for o in labels]
            )
        else:
            matrix = np.array(confusion, dtype=np.float64)
            if labels is None:
                labels = list(self.activities)
        labels = [str(name) for name in labels]
        if matrix.ndim != 2 or matrix.shape != (len(labels), len(labels)):
            raise InputError(
                f"{source}: the confusion matrix must be square over its "
                f"{len(labels)} labels, got shape {matrix.shape}"
            )
        missing = [a for a in self.activities if a not in labels]
        if missing:
            raise InputError(
                f"{source}: no column for activity {missing[0]!r}; the "
                "recogniser must be evaluated on every activity of the model"
            )
        columns = [labels.index(a) for a in self.activities]
        p_o_a = matrix[:, columns]
        sums = p_o_a.sum(axis=0)
        if (p_o_a < 0).any() or (np.abs(sums - 1.0) > SUM_TOLERANCE).any():
            raise InputError(f"{source}: confusion columns (true activities) must sum to 1")
        p_o_a = p_o_a / sums
        default, by_mode = p_o_a, dict(self.observation_given_activity_by_mode)
        if mode is not None:
            if labels != list(self.observations):
                raise InputError(
                    f"{source}: a mode's confusion must be over the model's "
                    f"observations ({', '.join(self.observations)})"
                )
            default, by_mode[str(mode)], labels = (
                self.observation_given_activity,
                p_o_a,
                self.observations,
            )
        return SemanticModel(
            self.furniture,
            self.activities,
            self.activity_given_furniture,
            self.location_given_furniture,
            default,
            labels,
            self.location_types,
            self.activity_prior,
            self.footprints,
            name=self.name,
            description=self.description,
            observation_given_activity_by_mode=by_mode,
        )

    def to_dict(self) -> dict[str, Any]:
        """The model in the model-file layout (round-trips through :meth:`from_dict`)."""

        def table(matrix, outer, inner):
            return {
                c: {r: float(matrix[i, j]) for i, r in enumerate(inner)}
                for j, c in enumerate(outer)
            }

        data = {
            "version": 1,
            "name": self.name,
            "description": self.description,
            "furniture": list(self.furniture),
            "activities": list(self.activities),
            "observations": list(self.observations),
            "location_types": list(self.location_types),
            "activity_given_furniture": table(
                self.activity_given_furniture, self.furniture, self.activities
            ),
            "location_given_furniture": table(
                self.location_given_furniture, self.furniture, self.location_types
            ),
            "activity_prior": {a: float(p) for a, p in zip(self.activities, self.activity_prior)},
            "footprint": {f: {"width_m": w, "depth_m": d} for f, (w, d) in self.footprints.items()},
        }
        if self.observation_given_activity is not None:
            data["observation_given_activity"] = table(
                self.observation_given_activity, self.activities, self.observations
            )
        if self.observation_given_activity_by_mode:
            data["observation_given_activity_by_mode"] = {
                mode: table(matrix, self.activities, self.observations)
                for mode, matrix in self.observation_given_activity_by_mode.items()
            }
        return data

    # -- indices and derived models ----------------------------------------------------

    def furniture_index(self, name: str) -> int:
        return self._lookup(self._furniture_index, name, "furniture type")

    def activity_index(self, name: str) -> int:
        return self._lookup(self._activity_index, name, "activity")

    def observation_index(self, name: str) -> int:
        return self._lookup(self._observation_index, name, "observed activity")

    def location_index(self, name: str) -> int:
        return self._lookup(self._location_index, name, "location type")

    @staticmethod
    def _lookup(index, name, what):
        try:
            return index[name]
        except KeyError:
            raise ValueError(f"unknown {what} {name!r} (model has: {', '.join(index)})") from None

    def observation_given_furniture(self, mode: str | None = None) -> np.ndarray:
        """Eq. 1: ``P(O|F) = Σ_A P(O|A) P(A|F)`` (observations × furniture), with the
        ``P(O|A)`` of recognition ``mode`` when the model has one for it.

        The recogniser's output depends on the furniture only through the true activity
        (paper §3.2), which is why the sum drops F from ``P(O|A, F)``.
        """
        p_o_a = self.observation_given_activity_by_mode.get(mode, self.observation_given_activity)
        if p_o_a is None:
            raise ValueError(
                f"model {self.name!r} has no P(O|A): supply the recogniser's "
                "confusion matrix (with_observation_model) or use soft evidence"
            )
        return p_o_a @ self.activity_given_furniture

    def footprint(self, furniture_type: str) -> tuple[float, float] | None:
        """Typical (width_m, depth_m) of a furniture type, or None if the model has none."""
        return self.footprints.get(furniture_type)

    def activity_likelihood(self, evidence: Evidence, mode: str | None = None) -> np.ndarray:
        """``λ(A) ∝ p(data | A)`` over :attr:`activities` for one observation: the row
        ``P(O=label | A)`` of a hard label (recognised in ``mode``), or ``q(A|x) / π(A)`` of
        a posterior (see :meth:`FurnitureBelief.update_soft`).  It is everything an
        observation says about the furniture — ``P(O|F) ∝ λ · P(A|F)`` — without the
        recogniser's own ``P(O|A)``, which is why a fleet shares it (docs/fleet.md)."""
        if isinstance(evidence, str):
            p_o_a = self.observation_given_activity_by_mode.get(
                mode, self.observation_given_activity
            )
            if p_o_a is None:
                raise ValueError(f"model {self.name!r} has no P(O|A) for a hard label")
            return p_o_a[self.observation_index(evidence)].copy()
        ratios = np.zeros(len(self.activities))
        for name, q in dict(evidence).items():
            index = self._activity_index.get(name)
            if index is not None:
                ratios[index] = max(0.0, float(q)) / self.activity_prior[index]
        return ratios


def _name_list(data, key, fail, default=None):
    if key not in data:
        if default is None:
            fail(f"missing {key!r} (a list of names)")
        return tuple(default)
    names = data[key]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        fail(f"{key!r} must be a non-empty list of names")
    if len(set(names)) != len(names):
        fail(f"{key!r} names a value twice")
    return tuple(names)


def _distribution(table, names, where, fail):
    if not isinstance(table, Mapping):
        fail(f"{where} must be a table of name = probability")
    unknown = sorted(set(table) - set(names))
    if unknown:
        fail(f"{where}: unknown name {unknown[0]!r}")
    try:
        values = np.array([float(table.get(n, 0.0)) for n in names])
    except (TypeError, ValueError):
        fail(f"{where}: probabilities must be numbers")
    if (values < 0).any() or not np.isfinite(values).all():
        fail(f"{where}: probabilities must be finite and non-negative")
    total = values.sum()
    if abs(total - 1.0) > SUM_TOLERANCE:
        fail(f"{where}: probabilities sum to {total:.4f}, not 1")
    return values / total


def _conditional(data, key, given, outcomes, fail):
    """A column-stochastic matrix (outcomes × given) from ``[key.<given>] outcome = p``."""
    tables = data.get(key)
    if not isinstance(tables, Mapping):
        fail(f"missing table {key!r}")
    unknown = sorted(set(tables) - set(given))
    if unknown:
        fail(f"{key}.{unknown[0]}: {unknown[0]!r} is not a declared name")
    columns = []
    for name in given:
        if name not in tables:
            fail(f"{key}.{name} is missing")
        columns.append(_distribution(tables[name], outcomes, f"{key}.{name}", fail))
    return np.stack(columns, axis=1)


# -- one place's belief -----------------------------------------------------------------


class BeliefUpdate:
    """What one update did: entropies before/after (bits), the MI gained, the new label."""

    __slots__ = ("entropy_before_bits", "entropy_bits", "label", "applied")

    def __init__(
        self, entropy_before_bits: float, entropy_bits: float, label: str, applied: bool = True
    ) -> None:
        self.entropy_before_bits = entropy_before_bits
        self.entropy_bits = entropy_bits
        self.label = label
        self.applied = applied

    @property
    def mutual_information_bits(self) -> float:
        """``I_t = H_{t−1} − H_t`` (paper §5.1): the information this observation gave."""
        return self.entropy_before_bits - self.entropy_bits


class FurnitureBelief:
    """``P_t(F)`` at one place, updated recursively by eqs. 1–2 (paper §3.4).

    Starts uniform (paper §2: least prior knowledge, maximum entropy) unless a prior is
    given.  The label is the MAP type (eq. 2); ties go to the type listed first in the model.
    """

    def __init__(self, model: SemanticModel, prior: ArrayLike | None = None) -> None:
        self.model = model
        n = len(model.furniture)
        self.probabilities = (
            np.full(n, 1.0 / n) if prior is None else _normalised(np.array(prior, dtype=np.float64))
        )

    @property
    def label(self) -> str:
        """Eq. 2: ``argmax_F P_t(F)``."""
        return self.model.furniture[int(np.argmax(self.probabilities))]

    @property
    def entropy_bits(self) -> float:
        return entropy_bits(self.probabilities)

    def as_dict(self) -> dict[str, float]:
        return {f: float(p) for f, p in zip(self.model.furniture, self.probabilities)}

    def update(
        self, evidence: Evidence, location_type: str | None = None, mode: str | None = None
    ) -> BeliefUpdate:
        """One update from a hard label (str) or the recogniser's posterior (mapping).

        ``location_type`` (a name of the model's location types, or None when no grid
        was available) adds the ``P(LT|F)`` factor; ``mode`` is the recognition mode the
        label was observed in (see :meth:`update_hard`).
        """
        if isinstance(evidence, str):
            return self.update_hard(evidence, location_type, mode)
        return self.update_soft(evidence, location_type)

    def update_hard(
        self, observed: str, location_type: str | None = None, mode: str | None = None
    ) -> BeliefUpdate:
        """Eq. 2's update with a hard label: ``P_t(F) ∝ P(O|F) P(LT|F) P_{t−1}(F)``.

        ``P(O|F)`` comes from eq. 1 with the model's ``P(O|A)`` for the recognition
        ``mode`` the label came from, so a label the recogniser often confuses — in
        general, or because a node was missing — moves the belief less than a label it
        rarely gets wrong.
        """
        row = self.model.observation_index(observed)
        likelihood = self.model.observation_given_furniture(mode)[row]
        return self._apply(likelihood, location_type)

    def update_soft(
        self, activity_posterior: Mapping[str, float], location_type: str | None = None
    ) -> BeliefUpdate:
        """The update from the recogniser's posterior ``q(A|x)`` instead of its label.

        Derivation (virtual evidence, Pearl 1988).  The recogniser saw sensor data ``x``
        and, under its class prior ``π(A)``, reports ``q(A|x) = p(x|A) π(A) / p(x)``.
        What the furniture filter needs is the likelihood of that data under each type.
        The data depend on the furniture only through the activity, so

            p(x|F) = Σ_A p(x|A) P(A|F) = p(x) · Σ_A [q(A|x) / π(A)] P(A|F),

        and ``p(x)`` is the same for every F, so it cancels in the normalisation:

            P_t(F) ∝ [Σ_A λ(A) P(A|F)] · P(LT|F) · P_{t−1}(F),   λ(A) = q(A|x) / π(A).

        The likelihood ratios ``λ`` play the role of ``P(O|A)`` in eq. 1; the confusion
        matrix is not used, because a calibrated posterior already carries how sure the
        recogniser is about *this* window, where ``P(O|A)`` only knows how often it errs
        on average.  With a one-hot posterior that is exactly right this reduces to
        ``P(A=a|F)``.  Jeffrey's rule, the other way to use uncertain evidence, would
        instead *set* the activity marginal to ``q`` — right for a single revision, but
        repeated revisions would not accumulate evidence across visits, which is the
        point of incremental map learning; virtual evidence multiplies in like any other
        observation.  It assumes ``q`` is calibrated; for an over-confident recogniser
        the hard update with its measured ``P(O|A)`` is the safer choice.  A degraded
        observation (``DailyActivity.mode`` with a node missing) needs nothing extra here:
        the recogniser calibrates each mode's posterior on held-out subjects of that mode,
        so its posterior is already the flatter one.

        ``activity_posterior`` maps labels to probabilities (it need not be normalised);
        labels the model does not know carry no evidence for any furniture type.
        """
        return self.update_likelihood(
            self.model.activity_likelihood(activity_posterior), location_type
        )

    def update_likelihood(
        self, activity_likelihood: ArrayLike, location_type: str | None = None
    ) -> BeliefUpdate:
        """The update from an activity likelihood ``λ(A)`` itself
        (:meth:`SemanticModel.activity_likelihood`; what a fleet message carries):
        ``P_t(F) ∝ [Σ_A λ(A) P(A|F)] P(LT|F) P_{t−1}(F)``."""
        likelihood = np.asarray(activity_likelihood, dtype=np.float64)
        return self._apply(likelihood @ self.model.activity_given_furniture, location_type)

    def _apply(self, likelihood, location_type):
        before = self.entropy_bits
        if location_type is not None:
            likelihood = (
                likelihood
                * self.model.location_given_furniture[self.model.location_index(location_type)]
            )
        unnormalised = likelihood * self.probabilities
        total = unnormalised.sum()
        if not total > 0.0:
            # Evidence impossible under every type (e.g. a posterior over labels the model
            # has never heard of): keep the belief rather than divide by zero.
            return BeliefUpdate(before, before, self.label, applied=False)
        self.probabilities = unnormalised / total
        return BeliefUpdate(before, self.entropy_bits, self.label)


def _normalised(p):
    total = p.sum()
    if not (total > 0 and (p >= 0).all()):
        raise ValueError("a prior must be non-negative with a positive sum")
    return p / total


# -- places and the map -----------------------------------------------------------------


class Place:
    """Where a person performs activities: a position (mean of its observations, map frame,
    metres), a furniture belief, the latest location type and the history of updates."""

    def __init__(self, place_id: int, x: float, y: float, model: SemanticModel) -> None:
        self.id = int(place_id)
        self.x = float(x)
        self.y = float(y)
        self.belief = FurnitureBelief(model)
        self.location_type: str | None = None
        self.observations = 0
        self.history: list[dict[str, Any]] = []
        #: 1-sigma uncertainty of the position (m), None when an observation came without
        self.position_sigma_m: float | None = None
        #: every update's (evidence, location type or None, mode): re-scoring replays them
        self.evidence: list[tuple[Any, ...]] = []

    @property
    def position(self) -> tuple[float, float]:
        return (self.x, self.y)

    @property
    def label(self) -> str:
        return self.belief.label

    def to_message(self, t: float) -> PlaceBelief:
        return PlaceBelief(
            t=t,
            place_id=self.id,
            x=self.x,
            y=self.y,
            label=self.label,
            posterior=self.belief.as_dict(),
            entropy_bits=self.belief.entropy_bits,
            location_type=self.location_type,
            observations=self.observations,
        )


@dataclass(frozen=True)
class SemanticConfig:
    """Tuning of :class:`SemanticMap`; a robot config's ``[semantic]`` table may set it.

    ``association_radius_m``: an activity observed within this of a place is evidence for
    that place (else it founds a new one).  ``evidence``: ``"soft"`` weighs each activity
    by the recogniser's posterior, ``"hard"`` takes its label and the model's ``P(O|A)``.
    """

    association_radius_m: float = tunable(0.6, 0.05, 5.0)
    evidence: str = choice("soft", "soft", "hard")

    def __post_init__(self) -> None:
        # Built in code too, not only from robot.toml: the same limits hold there.
        if self.evidence not in ("soft", "hard"):
            raise ValueError("evidence must be 'soft' or 'hard'")
        if not self.association_radius_m > 0:
            raise ValueError("association_radius_m must be positive")


class SemanticMap:
    """The places of one session and their furniture beliefs (DESIGN §3).

    ``observe(t, x, y, activity, grid)`` is the one entry point the agent calls, once per
    recognised daily activity, with the person's position in the map frame.  ``evidence``
    chooses how a :class:`~host.messages.DailyActivity` is used: ``"soft"`` (its posterior,
    falling back to its label when the posterior is empty) or ``"hard"`` (its label and the
    model's ``P(O|A)``), set in its :class:`SemanticConfig`.  ``location_classifier`` is a callable ``(grid, x, y) -> name`` (by
    default :func:`host.mapping.location_type.classify_location` with the model's
    footprints); a place observed with no grid keeps no ``P(LT|F)`` factor for that update.
    """

    def __init__(
        self,
        model: SemanticModel | None = None,
        config: SemanticConfig | None = None,
        location_classifier: LocationClassifier | None = None,
    ) -> None:
        self.model = model if model is not None else SemanticModel.default()
        self.config = config or SemanticConfig()
        if location_classifier is None:
            from actimap.host.mapping.location_type import LocationTypeClassifier

            location_classifier = LocationTypeClassifier(footprints=self.model.footprints).classify
        self.location_classifier = location_classifier
        self.places: list[Place] = []

    def nearest_place(self, x: float, y: float) -> Place | None:
        """The place nearest (x, y) within the association radius, or None."""
        best, best_d = None, self.config.association_radius_m
        for place in self.places:
            d = math.hypot(place.x - x, place.y - y)
            if d <= best_d:
                best, best_d = place, d
        return best

    def status(self) -> list[dict[str, Any]]:
        """Each place as the status document shows it (id, position, label, its
        probability, observations, location type)."""
        return [
            {
                "id": p.id,
                "position": [round(p.x, 3), round(p.y, 3)],
                "label": p.label,
                "probability": round(float(p.belief.as_dict()[p.label]), 4),
                "observations": p.observations,
                "location_type": p.location_type,
            }
            for p in self.places
        ]

    def observe(
        self,
        t: float,
        x: float,
        y: float,
        activity: DailyActivity | str,
        grid: "OccupancyGrid | None" = None,
        sigma_m: float | None = None,
    ) -> PlaceBelief:
        """Fold one activity observation at person position (x, y) into the map.

        ``activity``: a ``DailyActivity`` (anything with ``label`` and ``posterior``, and
        optionally ``mode``: hard evidence then uses that mode's ``P(O|A)``), a label
        string, or a posterior mapping.  ``grid``: the current occupancy grid (an
        ``OccupancyGrid``, or anything ``host.mapping.location_type.as_occupancy``
        accepts) or None.  ``sigma_m``: the position's 1-sigma uncertainty (m); while every
        observation of a place has one, its position is their inverse-variance weighted
        mean and ``position_sigma_m`` that mean's uncertainty, else the plain mean.
        Returns the place's new :class:`~host.messages.PlaceBelief`.
        """
        evidence = self._evidence(activity)
        place = self.nearest_place(x, y)
        if place is None:
            place = Place(len(self.places) + 1, x, y, self.model)
            self.places.append(place)
            place.position_sigma_m = None if sigma_m is None else max(float(sigma_m), 1e-3)
        elif sigma_m is not None and place.position_sigma_m is not None:
            held, weight = place.position_sigma_m**-2, max(sigma_m, 1e-3) ** -2
            place.x = (place.x * held + x * weight) / (held + weight)
            place.y = (place.y * held + y * weight) / (held + weight)
            place.position_sigma_m = math.sqrt(1.0 / (held + weight))
        else:
            n = place.observations
            place.x = (place.x * n + x) / (n + 1)
            place.y = (place.y * n + y) / (n + 1)
            place.position_sigma_m = None
        if grid is not None:
            place.location_type = self.location_classifier(grid, place.x, place.y)
        update = place.belief.update(
            evidence,
            place.location_type if grid is not None else None,
            getattr(activity, "mode", None),
        )
        place.observations += 1
        place.evidence.append(
            (
                evidence,
                place.location_type if grid is not None else None,
                getattr(activity, "mode", None),
            )
        )
        place.history.append(
            {
                "t": float(t),
                "activity": _activity_label(activity, evidence),
                "location_type": place.location_type if grid is not None else None,
                "entropy_bits": update.entropy_bits,
            }
        )
        return place.to_message(t)

    def _evidence(self, activity):
        if isinstance(activity, str):
            return activity
        if isinstance(activity, Mapping):
            return activity
        label = getattr(activity, "label", None)
        posterior = getattr(activity, "posterior", None)
        if self.config.evidence == "soft" and posterior:
            return posterior
        if label is None:
            raise TypeError("activity must be a label, a posterior mapping, or a DailyActivity")
        return label

    def beliefs(self, t: float) -> list[PlaceBelief]:
        """Every place as a ``PlaceBelief`` at time t."""
        return [place.to_message(t) for place in self.places]

    def rescore(self, model: SemanticModel) -> None:
        """Use ``model`` from now on, and give every place the belief it would have had under
        it from the start: its kept evidence replayed in order (exact, not approximate; the
        history's entropies follow).  ``model`` must share this model's activities and
        location types (a fleet model does: docs/fleet.md)."""
        if (model.activities, model.location_types) != (
            self.model.activities,
            self.model.location_types,
        ):
            raise ValueError("a re-scoring model must have the same activities and location types")
        self.model = model
        for place in self.places:
            if len(place.evidence) != len(place.history):
                continue  # read from a file without its evidence: kept as read
            place.belief = FurnitureBelief(model)
            for (evidence, location_type, mode), entry in zip(place.evidence, place.history):
                entry["entropy_bits"] = place.belief.update(
                    evidence, location_type, mode
                ).entropy_bits

    def evidence_records(self, place: Place) -> list[dict[str, Any]]:
        """A place's kept evidence as documents: ``{"t", "likelihood": [λ over the model's
        activities, summing to 1], "location_type"}`` (what a fleet agent publishes and
        ``semantic.json`` keeps; docs/fleet.md)."""
        records = []
        for (evidence, location_type, mode), entry in zip(place.evidence, place.history):
            likelihood = self.model.activity_likelihood(evidence, mode)
            total = likelihood.sum()
            if total > 0:
                records.append(
                    {
                        "t": entry["t"],
                        "likelihood": [float(v) for v in likelihood / total],
                        "location_type": location_type,
                    }
                )
        return records


def _activity_label(activity, evidence):
    """The label recorded in a place's history: the recogniser's label, or the MAP of a
    bare posterior."""
    label = getattr(activity, "label", None)
    if isinstance(activity, str):
        return activity
    if label is not None:
        return label
    return max(evidence.items(), key=lambda item: item[1])[0]
