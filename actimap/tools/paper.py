"""``actimap paper``: the paper's computer simulations (§5), reproduced from its models.

- ``table4`` — incremental map learning (§5.1, Table 4): the person visits the five pieces
  of the Fig. 9 apartment in the order a1(f1) → a2(f2) → a3(f3) → a4(f4) → a5(f5) → a3(f3)
  → a5(f5); each step prints the true type F, the observation O, the location type LT,
  the MAP estimate F̂, the entropy E (bits) and the mutual information MI (bits).
- ``table5`` — accuracy of furniture recognition (§5.2, Table 5): the confusion matrix of
  the MAP decision after K visits to a piece (rows = decision, columns = true type), each
  visit an activity observation O ~ P(O|F) (eq. 1) and a location-type observation
  LT ~ P(LT|F), drawn independently, starting from a uniform prior.
  ``--exact`` sums over every outcome: O and LT are independent given F and the decision
  depends only on how many times each value was seen, so it enumerates count vectors
  (multinomial outcomes) of O and of LT separately — C(K+|O|−1, |O|−1) × C(K+|LT|−1,
  |LT|−1) pairs, 15 876 for K = 5 — instead of (|O|·|LT|)^K sequences.  ``--trials N`` is
  the same experiment by Monte Carlo.
- ``soft`` — soft evidence against hard labels on the Table 5 experiment, with a simulated
  recogniser whose posterior is calibrated (see :func:`soft_evidence_study`).

Ties in the MAP decision go to the type listed first in the model (numpy's argmax).
"""

from __future__ import annotations

import argparse
import io
import itertools
import json
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

if TYPE_CHECKING:  # imported where used, so `actimap paper --help` stays quick
    from actimap.host.mapping.semantic import SemanticModel

HELP = "reproduce the paper's simulations: table4, table5, soft (soft vs hard evidence)"

#: §5's activity sequence (Fig. 9) with the location types of Table 4:
#: (true furniture, observed activity, location type) per time step.
TABLE4_STEPS = (
    ("bed", "lying", "wall"),
    ("bath_sink", "using_sink", "corner"),
    ("refrigerator", "opening_fridge", "corner"),
    ("table", "eating", "free"),
    ("sofa", "sitting_on_sofa", "wall"),
    ("refrigerator", "opening_fridge", "corner"),
    ("sofa", "sitting_on_sofa", "wall"),
)

#: The paper's printed Table 4 (E and MI rows) and Table 5, for the comparison printouts.
PAPER_TABLE4_ENTROPY = (1.134, 1.236, 1.234, 0.428, 1.624, 0.859, 0.997)
PAPER_TABLE4_MI = (1.188, 1.086, 1.088, 1.893, 0.698, 0.376, 0.628)
PAPER_TABLE5 = (
    (0.8851, 0.0018, 0.0016, 0.0004, 0.1079),
    (0.0009, 0.7399, 0.2571, 0.0003, 0.0020),
    (0.0006, 0.2558, 0.7402, 0.0003, 0.0003),
    (0.0007, 0.0003, 0.0004, 0.9554, 0.0411),
    (0.1128, 0.0023, 0.0069, 0.0435, 0.8486),
)

_LOG_FLOOR = 1e-300  # log(0) stand-in: an impossible outcome scores ~ −690 per count


def add_arguments(parser: argparse.ArgumentParser) -> None:
    tables = parser.add_subparsers(dest="table", metavar="TABLE", required=True)
    t4 = tables.add_parser("table4", help="incremental map learning (§5.1, Table 4)")
    t4.add_argument("--json", action="store_true", help="print the rows as JSON")
    t4.add_argument("--model", help="semantic model file (default: the paper's Tables 1-3)")
    t5 = tables.add_parser("table5", help="furniture recognition after K visits (§5.2, Table 5)")
    how = t5.add_mutually_exclusive_group()
    how.add_argument(
        "--exact", action="store_true", help="sum over every visit outcome (the default)"
    )
    how.add_argument(
        "--trials",
        type=_trials,
        metavar="N",
        help="Monte Carlo with N trials per furniture type instead",
    )
    t5.add_argument(
        "--visits",
        type=_positive_int,
        default=5,
        metavar="K",
        help="visits to each piece (default 5, as in the paper)",
    )
    t5.add_argument("--seed", type=int, default=0, metavar="S", help="Monte Carlo seed")
    t5.add_argument(
        "--json", action="store_true", help='print {"confusion": [[...]], "accuracy": [...]}'
    )
    t5.add_argument("--plot", metavar="FILE", help="draw accuracy against visits 1-10 (PNG)")
    t5.add_argument("--model", help="semantic model file (default: the paper's Tables 1-3)")
    soft = tables.add_parser("soft", help="soft evidence vs hard labels on the Table 5 run")
    soft.add_argument(
        "--trials",
        type=_trials,
        default=100000,
        metavar="N",
        help="Monte Carlo trials per furniture type (default 100000)",
    )
    soft.add_argument("--visits", type=_positive_int, default=5, metavar="K")
    soft.add_argument(
        "--votes",
        type=_positive_int,
        default=5,
        metavar="V",
        help="sub-window votes per recognised activity (default 5)",
    )
    soft.add_argument("--seed", type=int, default=0, metavar="S")
    soft.add_argument("--json", action="store_true")
    soft.add_argument("--model", help="semantic model file (default: the paper's Tables 1-3)")


def run(args: argparse.Namespace) -> int:
    from actimap.host.mapping.semantic import SemanticModel

    model = SemanticModel.load(args.model) if args.model else SemanticModel.default()
    out = sys.stdout
    if args.table == "table4":
        rows = table4(model)
        if args.json:
            json.dump({"steps": rows}, out, indent=2)
            out.write("\n")
        else:
            print_table4(rows, out)
        return 0
    if args.table == "table5":
        if args.trials:
            confusion = confusion_monte_carlo(model, args.visits, args.trials, args.seed)
            method = f"Monte Carlo, {args.trials} trials per type, seed {args.seed}"
        else:
            confusion = confusion_exact(model, args.visits)
            method = "exact"
        if args.plot:
            _plot_accuracy(args.plot, model, args.trials, args.seed)
        if args.json:
            json.dump(
                {
                    "confusion": confusion.round(6).tolist(),
                    "accuracy": np.diag(confusion).round(6).tolist(),
                    "furniture": list(model.furniture),
                    "visits": args.visits,
                    "method": "monte_carlo" if args.trials else "exact",
                },
                out,
            )
            out.write("\n")
        else:
            print_table5(model, confusion, args.visits, method, out)
        return 0
    study = [
        soft_evidence_study(model, error, args.votes, args.visits, args.trials, args.seed)
        for error in SOFT_STUDY_ERRORS
    ]
    if args.json:
        json.dump(
            {
                "furniture": list(model.furniture),
                "visits": args.visits,
                "votes": args.votes,
                "trials": args.trials,
                "rows": study,
            },
            out,
            indent=2,
        )
        out.write("\n")
    else:
        print_soft_study(model, study, args, out)
    return 0


#: The most ``--trials`` and ``--visits`` (and ``--votes``) may be (docs/limits.md): the
#: Monte Carlo holds a few (trials x visits) arrays of 8-byte numbers, ~0.5 GB at the most;
#: the exact method's sequences grow as visits^(|O|·|LT|).
MAX_TRIALS = 1_000_000
MAX_VISITS = 20


def _positive_int(text, most=MAX_VISITS):
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= most:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number from 1 to {most}")
    return value


def _trials(text):
    return _positive_int(text, MAX_TRIALS)


# -- Table 4 ----------------------------------------------------------------------------


def table4(model: SemanticModel, steps: Sequence[Any] = TABLE4_STEPS) -> list[dict[str, Any]]:
    """Run §5.1: one belief per piece of furniture, updated by eqs. 1–2 at each visit.

    Returns one dict per step: ``t`` (1-based), ``furniture``, ``observed``,
    ``location_type``, ``estimate`` (F̂), ``entropy_bits`` (E), ``mutual_information_bits``
    (MI) and ``posterior``.
    """
    from actimap.host.mapping.semantic import FurnitureBelief

    beliefs: dict[str, FurnitureBelief] = {}
    rows = []
    for t, (furniture, observed, location_type) in enumerate(steps, start=1):
        belief = beliefs.setdefault(furniture, FurnitureBelief(model))
        update = belief.update_hard(observed, location_type)
        rows.append(
            {
                "t": t,
                "furniture": furniture,
                "observed": observed,
                "location_type": location_type,
                "estimate": update.label,
                "entropy_bits": update.entropy_bits,
                "mutual_information_bits": update.mutual_information_bits,
                "posterior": belief.as_dict(),
            }
        )
    return rows


def print_table4(rows: Sequence[dict[str, Any]], out: TextIO) -> None:
    width = max(len(r["furniture"]) for r in rows) + 2
    out.write("Table 4 - incremental map learning (paper section 5.1), entropy in bits\n")
    fields = (("F", "furniture"), ("O", "observed"), ("LT", "location_type"), ("F^", "estimate"))
    for name, key in fields:
        out.write(f"{name:<4}" + "".join(f"{r[key]:>{max(width, 16)}}" for r in rows) + "\n")
    col = max(width, 16)
    out.write("E   " + "".join(f"{r['entropy_bits']:>{col}.3f}" for r in rows) + "\n")
    out.write("MI  " + "".join(f"{r['mutual_information_bits']:>{col}.3f}" for r in rows) + "\n")
    if len(rows) == len(PAPER_TABLE4_ENTROPY):
        out.write("paper E  " + " ".join(f"{v:.3f}" for v in PAPER_TABLE4_ENTROPY) + "\n")
        out.write("paper MI " + " ".join(f"{v:.3f}" for v in PAPER_TABLE4_MI) + "\n")


# -- Table 5 ----------------------------------------------------------------------------


def compositions(total: int, parts: int) -> np.ndarray:
    """Every vector of ``parts`` non-negative integers summing to ``total`` (stars and bars),
    as an int array (rows in lexicographic order of the bar positions)."""
    rows = []
    for bars in itertools.combinations(range(total + parts - 1), parts - 1):
        edges = (-1,) + bars + (total + parts - 1,)
        rows.append([edges[i + 1] - edges[i] - 1 for i in range(parts)])
    return np.array(rows, dtype=np.int64).reshape(-1, parts)


def _log(p):
    return np.log(np.maximum(np.asarray(p, dtype=np.float64), _LOG_FLOOR))


def _count_log_likelihoods(distribution, visits):
    """For every count vector n of ``visits`` draws from each column of ``distribution``
    (values × types): the counts, Σ n·log p (what the decision compares) and the
    multinomial log-probability of the counts (what the outcome weighs)."""
    counts = compositions(visits, distribution.shape[0])
    scores = counts @ _log(distribution)
    log_coefficient = math.lgamma(visits + 1) - np.array(
        [sum(math.lgamma(c + 1) for c in row) for row in counts]
    )
    return scores, scores + log_coefficient[:, None]


def confusion_exact(model: SemanticModel, visits: int, chunk: int = 4096) -> np.ndarray:
    """Table 5 by exact summation: ``confusion[decision, true]`` after ``visits`` visits."""
    obs_score, obs_logp = _count_log_likelihoods(model.observation_given_furniture(), visits)
    loc_score, loc_logp = _count_log_likelihoods(model.location_given_furniture, visits)
    n_types = len(model.furniture)
    confusion = np.zeros((n_types, n_types))
    loc_p = np.exp(loc_logp)  # (location outcomes × types)
    for start in range(0, obs_score.shape[0], chunk):
        stop = start + chunk
        total = obs_score[start:stop, None, :] + loc_score[None, :, :]
        decision = total.argmax(axis=2)  # (obs outcomes × loc outcomes)
        weight = np.exp(obs_logp[start:stop])[:, None, :] * loc_p[None, :, :]
        for true in range(n_types):
            confusion[:, true] += np.bincount(
                decision.ravel(), weights=weight[..., true].ravel(), minlength=n_types
            )
    return confusion


def confusion_monte_carlo(
    model: SemanticModel, visits: int, trials: int, seed: int = 0
) -> np.ndarray:
    """Table 5 by simulation: ``trials`` runs of ``visits`` visits per true type."""
    rng = np.random.default_rng(seed)
    p_o_f = model.observation_given_furniture()
    p_l_f = model.location_given_furniture
    log_o, log_l = _log(p_o_f), _log(p_l_f)
    n_types = len(model.furniture)
    confusion = np.zeros((n_types, n_types))
    for true in range(n_types):
        observed = _draw(rng, p_o_f[:, true], (trials, visits))
        located = _draw(rng, p_l_f[:, true], (trials, visits))
        score = log_o[observed].sum(axis=1) + log_l[located].sum(axis=1)
        confusion[:, true] = np.bincount(score.argmax(axis=1), minlength=n_types) / trials
    return confusion


def _draw(rng, probabilities, shape):
    """Indices drawn from a discrete distribution (inverse CDF, vectorised)."""
    cumulative = np.cumsum(probabilities)
    draws = np.searchsorted(cumulative, rng.random(shape) * cumulative[-1], side="right")
    return np.minimum(draws, len(probabilities) - 1)


def print_table5(
    model: SemanticModel, confusion: np.ndarray, visits: int, method: str, out: TextIO
) -> None:
    names = [f.replace("_", " ") for f in model.furniture]
    col = max(12, max(len(n) for n in names) + 2)
    out.write(
        f"Table 5 - confusion matrix of furniture recognition after {visits} visits "
        f"({method})\nrows = decision F^, columns = true type F\n"
    )
    out.write(" " * col + "".join(f"{n:>{col}}" for n in names) + "\n")
    for name, row in zip(names, confusion):
        out.write(f"{name:<{col}}" + "".join(f"{v:>{col}.4f}" for v in row) + "\n")
    out.write(f"{'accuracy':<{col}}" + "".join(f"{v:>{col}.4f}" for v in np.diag(confusion)) + "\n")
    if visits == 5 and confusion.shape == (5, 5) and model.name == "paper":
        out.write(
            f"{'paper':<{col}}"
            + "".join(f"{PAPER_TABLE5[i][i]:>{col}.4f}" for i in range(5))
            + "\n"
        )


def accuracy_by_visits(
    model: SemanticModel, max_visits: int = 10, trials: int | None = None, seed: int = 0
) -> np.ndarray:
    """Per-type accuracy (rows = visits 1..max_visits), exact or by Monte Carlo."""
    rows = []
    for k in range(1, max_visits + 1):
        confusion = (
            confusion_monte_carlo(model, k, trials, seed) if trials else confusion_exact(model, k)
        )
        rows.append(np.diag(confusion))
    return np.array(rows)


def _plot_accuracy(path, model, trials, seed) -> None:
    from actimap.host.atomic import write_bytes

    accuracy = accuracy_by_visits(model, 10, trials, seed)
    picture = accuracy_chart(model.furniture, accuracy)
    buffer = io.BytesIO()
    picture.save(buffer, format="PNG")
    write_bytes(path, buffer.getvalue())


def accuracy_chart(
    furniture: Sequence[str], accuracy: np.ndarray, size: tuple[int, int] = (760, 480)
) -> Any:
    """A line chart (Pillow) of accuracy (rows = visits 1..K, columns = types)."""
    from PIL import Image, ImageDraw, ImageFont

    from actimap.host.mapping.semantic_io import type_colour

    font = ImageFont.load_default(size=13)
    picture = Image.new("RGB", size, (255, 255, 255))
    draw = ImageDraw.Draw(picture)
    left, right, top, bottom = 60, size[0] - 160, 40, size[1] - 50
    visits = accuracy.shape[0]
    low = math.floor(max(0.0, accuracy.min() - 0.05) * 10) / 10

    def at(k, a):
        x = left + (k - 1) / max(1, visits - 1) * (right - left)
        y = bottom - (a - low) / (1.0 - low) * (bottom - top)
        return x, y

    draw.text(
        (left, 12),
        "Furniture recognition accuracy against visits (paper section 5.2)",
        fill=(0, 0, 0),
        font=font,
    )
    steps = int(round((1.0 - low) / 0.1))
    for n in range(steps + 1):
        a = low + n * 0.1
        _, y = at(1, a)
        draw.line((left, y, right, y), fill=(225, 225, 225))
        draw.text((left - 40, y - 7), f"{a:.1f}", fill=(0, 0, 0), font=font)
    for k in range(1, visits + 1):
        x, _ = at(k, low)
        draw.line((x, bottom, x, bottom + 4), fill=(0, 0, 0))
        draw.text((x - 4, bottom + 8), str(k), fill=(0, 0, 0), font=font)
    draw.rectangle((left, top, right, bottom), outline=(0, 0, 0))
    draw.text(((left + right) / 2 - 20, bottom + 26), "visits", fill=(0, 0, 0), font=font)
    for j, name in enumerate(furniture):
        colour = type_colour(name)
        points = [at(k + 1, accuracy[k, j]) for k in range(visits)]
        draw.line(points, fill=colour, width=3)
        for x, y in points:
            draw.ellipse((x - 3, y - 3, x + 3, y + 3), fill=colour)
        ly = top + 10 + 20 * j
        draw.line((right + 15, ly + 7, right + 40, ly + 7), fill=colour, width=3)
        draw.text((right + 46, ly), name.replace("_", " "), fill=(0, 0, 0), font=font)
    return picture


# -- soft evidence ----------------------------------------------------------------------

#: Per-vote error rates of the simulated recogniser swept by ``actimap paper soft``.
SOFT_STUDY_ERRORS = (0.1, 0.2, 0.3, 0.38, 0.45, 0.5, 0.6)


def vote_recogniser(model: SemanticModel, per_vote_error: float, votes: int) -> tuple[Any, ...]:
    """A simulated recogniser whose posterior is calibrated by construction.

    The recogniser classifies ``votes`` sub-windows of an activity (the paper's gesture
    recogniser votes over 1 s sliding windows, §4.2.2); each vote is wrong with probability
    ``per_vote_error``, spread like the model's own confusions: ``R = (1 − ε) I + ε S`` with
    ``S`` the off-diagonal part of ``P(O|A)``, column-normalised.  Its posterior over
    activities is the exact Bayes posterior given the votes (uniform class prior), its hard
    label that posterior's argmax.  Returns ``(per_vote, counts, log_votes, decision,
    confusion)``: the per-vote confusion R, every vote-count outcome, ``log P(counts|A)``
    up to the multinomial coefficient, the hard label of each outcome, and the
    recogniser's exact confusion matrix P(O|A) — what ``actimap evaluate`` would measure.
    """
    shape = model.observation_given_activity
    if shape is None or shape.shape[0] != shape.shape[1]:
        raise ValueError("the soft-evidence study needs a square P(O|A) to shape its errors")
    spread = shape.copy()
    np.fill_diagonal(spread, 0.0)
    spread /= spread.sum(axis=0, keepdims=True)
    per_vote = (1.0 - per_vote_error) * np.eye(len(spread)) + per_vote_error * spread
    counts = compositions(votes, len(spread))
    log_votes = counts @ _log(per_vote)
    decision = log_votes.argmax(axis=1)
    log_coefficient = math.lgamma(votes + 1) - np.array(
        [sum(math.lgamma(c + 1) for c in row) for row in counts]
    )
    outcome_p = np.exp(log_votes + log_coefficient[:, None])
    confusion = np.zeros_like(per_vote)
    for true in range(len(spread)):
        confusion[:, true] = np.bincount(
            decision, weights=outcome_p[:, true], minlength=len(spread)
        )
    return per_vote, counts, log_votes, decision, confusion


def soft_evidence_study(
    model: SemanticModel,
    per_vote_error: float,
    votes: int = 5,
    visits: int = 5,
    trials: int = 100000,
    seed: int = 0,
) -> dict[str, Any]:
    """Table 5's experiment with the recogniser of :func:`vote_recogniser`, decided twice
    on the same simulated visits: from hard labels (eq. 1 with the recogniser's measured
    P(O|A)) and from its posteriors (the virtual-evidence update of
    ``FurnitureBelief.update_soft``).  Returns a dict of per-type accuracies and the
    recogniser's mean activity accuracy."""
    per_vote, counts, log_votes, decision, confusion = vote_recogniser(model, per_vote_error, votes)
    p_a_f = model.activity_given_furniture
    # Per-visit log-likelihood of each furniture type, indexed by vote-count outcome.
    hard = _log((confusion @ p_a_f)[decision])
    peak = log_votes.max(axis=1, keepdims=True)
    soft = _log(np.exp(log_votes - peak) @ p_a_f)  # Σ_A q(A)/π(A) P(A|F), up to a constant
    code_base = (votes + 1) ** np.arange(counts.shape[1])
    lookup = np.zeros(int((counts * code_base).sum(axis=1).max()) + 1, dtype=np.int64)
    lookup[(counts * code_base).sum(axis=1)] = np.arange(len(counts))
    log_l = _log(model.location_given_furniture)
    rng = np.random.default_rng(seed)
    n_types = len(model.furniture)
    hard_acc, soft_acc = np.zeros(n_types), np.zeros(n_types)
    for true in range(n_types):
        activity = _draw(rng, p_a_f[:, true], (trials, visits))
        vote_counts = rng.multinomial(votes, per_vote.T[activity])
        outcome = lookup[(vote_counts * code_base).sum(axis=2)]
        located = log_l[_draw(rng, model.location_given_furniture[:, true], (trials, visits))]
        location = located.sum(axis=1)
        hard_acc[true] = ((hard[outcome].sum(axis=1) + location).argmax(axis=1) == true).mean()
        soft_acc[true] = ((soft[outcome].sum(axis=1) + location).argmax(axis=1) == true).mean()
    return {
        "per_vote_error": per_vote_error,
        "recogniser_accuracy": float(np.diag(confusion).mean()),
        "hard": hard_acc.round(5).tolist(),
        "soft": soft_acc.round(5).tolist(),
        "hard_mean": float(hard_acc.mean()),
        "soft_mean": float(soft_acc.mean()),
    }


def print_soft_study(
    model: SemanticModel, study: Sequence[dict[str, Any]], args: argparse.Namespace, out: TextIO
) -> None:
    names = [f.replace("_", " ") for f in model.furniture]
    out.write(
        f"Soft evidence vs hard labels: accuracy after {args.visits} visits, "
        f"{args.trials} trials per type, recogniser voting over {args.votes} "
        "sub-windows\n"
    )
    out.write(
        f"{'vote err':>9}{'recog acc':>10}  {'':5}"
        + "".join(f"{n[:12]:>13}" for n in names)
        + f"{'mean':>9}\n"
    )
    for row in study:
        for kind in ("hard", "soft"):
            lead = (
                f"{row['per_vote_error']:>9.2f}{row['recogniser_accuracy']:>10.3f}"
                if kind == "hard"
                else " " * 19
            )
            out.write(
                f"{lead}  {kind:5}"
                + "".join(f"{v:>13.4f}" for v in row[kind])
                + f"{row[kind + '_mean']:>9.4f}\n"
            )
