"""The semantic map's files: ``semantic.json`` and ``semantic.png`` (DESIGN §4.3).

``semantic.json`` is a contract: ``{"version": 1, "map": "map.yaml", "places": [{"id",
"position": [x, y], "label", "posterior": {furniture: p}, "entropy_bits", "observations",
"location_type", "history": [{"t", "activity", "location_type", "entropy_bits"}]}]}``.
This module adds (never renames) ``"model"`` (the model's name and furniture list, so a
reader knows what the posteriors range over) and, per place, ``"label_probability"``,
``"position_sigma_m"`` (the position's 1-sigma uncertainty, m, from the person tracker;
null when unknown) and ``"evidence"`` (each update's activity likelihood and location
type, docs/fleet.md).

``semantic.png`` is the map as a person wants to see it: the occupancy grid, each place a
coloured disc (one colour per furniture type) with its name and probability beside it, and
beside the map a legend of the types present and a one-metre scale bar.  Both files go through
``host.atomic``, so a crash never leaves a torn file.
"""

import io
import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from actimap.host.atomic import write_bytes, write_text
from actimap.host.errors import InputError
from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.location_type import OccupancyView, as_occupancy
from actimap.host.mapping.semantic import FurnitureBelief, Place, SemanticMap

VERSION = 1

#: Colours of the canonical furniture types (DESIGN §3); other types get a stable colour
#: from their name.
TYPE_COLOURS = {
    "bed": (31, 119, 180),
    "bath_sink": (23, 190, 207),
    "refrigerator": (148, 103, 189),
    "table": (255, 127, 14),
    "sofa": (214, 39, 40),
    "chair": (44, 160, 44),
    "shelf": (140, 86, 75),
    "desk": (227, 119, 194),
    "kitchen_counter": (188, 189, 34),
}


def type_colour(furniture_type: str) -> tuple[int, int, int]:
    """An RGB colour for a furniture type, the same in every picture."""
    if furniture_type in TYPE_COLOURS:
        return TYPE_COLOURS[furniture_type]
    seed = sum((i + 1) * ord(ch) for i, ch in enumerate(furniture_type))
    hue = (seed * 0.61803398875) % 1.0
    r, g, b = (int(255 * c) for c in _hsv_to_rgb(hue, 0.65, 0.8))
    return r, g, b


def _hsv_to_rgb(h, s, v):
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


# -- semantic.json ----------------------------------------------------------------------


def to_document(semantic_map: SemanticMap, map_name: str = "map.yaml") -> dict[str, Any]:
    """The ``semantic.json`` object of a :class:`SemanticMap`."""
    model = semantic_map.model
    places = []
    for place in semantic_map.places:
        posterior = place.belief.as_dict()
        places.append(
            {
                "id": place.id,
                "position": [place.x, place.y],
                "position_sigma_m": place.position_sigma_m,
                "label": place.label,
                "label_probability": posterior[place.label],
                "posterior": posterior,
                "entropy_bits": place.belief.entropy_bits,
                "observations": place.observations,
                "location_type": place.location_type,
                "history": [dict(entry) for entry in place.history],
                "evidence": semantic_map.evidence_records(place),
            }
        )
    return {
        "version": VERSION,
        "map": map_name,
        "model": {"name": model.name, "furniture": list(model.furniture)},
        "places": places,
    }


def save_semantic_json(
    path: str | os.PathLike, semantic_map: SemanticMap, map_name: str = "map.yaml"
) -> None:
    """Write ``semantic.json`` atomically."""
    save_document(path, to_document(semantic_map, map_name))


def save_document(path: str | os.PathLike, document: dict[str, Any]) -> None:
    """Write a :func:`to_document` object as ``semantic.json``, atomically."""
    write_text(path, json.dumps(document, indent=2, sort_keys=False) + "\n")


def load_semantic_json(path: str | os.PathLike, semantic_map: SemanticMap) -> SemanticMap:
    """Read ``semantic.json`` into ``semantic_map`` (its model must know every furniture type
    in the file), replacing its places; returns the map.  ``InputError`` names the problem."""
    try:
        with open(path, encoding="utf-8") as handle:
            document = json.load(handle)
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror})") from err
    except ValueError as err:
        raise InputError(f"{path}: not JSON ({err})") from err
    if not isinstance(document, dict) or document.get("version") != VERSION:
        raise InputError(f"{path}: not a version {VERSION} semantic map")
    model = semantic_map.model
    places = []
    for n, entry in enumerate(document.get("places", [])):
        where = f"{path}: places[{n}]"
        try:
            x, y = (float(v) for v in entry["position"])
            posterior = entry["posterior"]
            unknown = sorted(set(posterior) - set(model.furniture))
            if unknown:
                raise InputError(
                    f"{where}: furniture type {unknown[0]!r} is not in model {model.name!r}"
                )
            place = Place(int(entry["id"]), x, y, model)
            place.belief = FurnitureBelief(
                model, [float(posterior.get(f, 0.0)) for f in model.furniture]
            )
            place.observations = int(entry["observations"])
            sigma = entry.get("position_sigma_m")
            place.position_sigma_m = None if sigma is None else float(sigma)
            place.location_type = entry.get("location_type")
            place.history = [dict(h) for h in entry.get("history", [])]
        except InputError:
            raise
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(f"{where}: malformed place ({err})") from err
        places.append(place)
    semantic_map.places = places
    return semantic_map


# -- semantic.png -----------------------------------------------------------------------


def render_semantic_png(
    grid: OccupancyGrid | None, places: Sequence[Any], scale: int | None = None
) -> Image.Image:
    """A picture of the map with every place labelled.

    ``grid``: anything :func:`host.mapping.location_type.as_occupancy` accepts (the SLAM
    grid, or a probability array with resolution and origin) or None for a blank canvas
    around the places.  ``places``: the :class:`~host.mapping.semantic.Place` objects (or
    ``PlaceBelief`` messages).  Returns a PIL image.
    """
    places = list(places)
    view = _canvas_view(grid, places)
    if scale is None:
        scale = max(1, min(6, 900 // max(1, view.width, view.height)))
    grey = _grey(view.probability)
    floor = Image.fromarray(np.flipud(grey)).convert("RGB")
    floor = floor.resize((view.width * scale, view.height * scale), Image.Resampling.NEAREST)
    height_px = floor.height
    font = _font(14)
    small = _font(12)
    types = sorted({_place_fields(p)[0] for p in places})
    # The legend and scale bar live in a panel right of the map, so they never hide a place.
    probe = ImageDraw.Draw(floor)
    panel = int(
        40
        + max(
            [probe.textlength(t.replace("_", " "), font=small) for t in types]
            + [probe.textlength("1 m", font=small), 1.0 / view.resolution * scale]
        )
    )
    picture = Image.new(
        "RGB", (floor.width + panel, max(floor.height, 30 + 18 * len(types))), (255, 255, 255)
    )
    picture.paste(floor, (0, 0))

    def to_px(x, y):
        return (
            (x - view.origin[0]) / view.resolution * scale,
            height_px - (y - view.origin[1]) / view.resolution * scale,
        )

    draw = ImageDraw.Draw(picture)
    radius = max(5, int(0.15 / view.resolution * scale))
    taken: list[tuple[int, int, int, int]] = []  # label boxes drawn so far
    for place in places:
        label, probability, x, y = _place_fields(place)
        colour = type_colour(label)
        u, v = to_px(x, y)
        draw.ellipse(
            (u - radius, v - radius, u + radius, v + radius),
            fill=colour,
            outline=(0, 0, 0),
            width=2,
        )
        text = f"{label.replace('_', ' ')} {probability:.2f}"
        box = _place_text(draw, text, font, u, v, radius, picture.size, taken)
        draw.rectangle(box, fill=(255, 255, 255), outline=colour, width=2)
        draw.text((box[0] + 4, box[1] + 2), text, fill=(0, 0, 0), font=font)
    _legend(draw, types, small, floor.width + 8)
    _scale_bar(draw, view.resolution, scale, small, (floor.width + 12, picture.height - 14))
    return picture


def save_semantic_png(
    path: str | os.PathLike,
    grid: OccupancyGrid | None,
    places: Sequence[Any],
    scale: int | None = None,
) -> None:
    """Write :func:`render_semantic_png` as a PNG, atomically."""
    buffer = io.BytesIO()
    render_semantic_png(grid, places, scale).save(buffer, format="PNG", compress_level=1)
    write_bytes(path, buffer.getvalue())


def save_outputs(
    folder: str, semantic_map: SemanticMap, grid: OccupancyGrid | None, map_name: str = "map.yaml"
) -> None:
    """``semantic.json`` and ``semantic.png`` into ``folder`` (both atomic)."""
    save_semantic_json(os.path.join(folder, "semantic.json"), semantic_map, map_name)
    save_semantic_png(os.path.join(folder, "semantic.png"), grid, semantic_map.places)


def _place_fields(place):
    if isinstance(place, Place):
        probabilities = place.belief.as_dict()
        return place.label, probabilities[place.label], place.x, place.y
    return place.label, place.posterior[place.label], place.x, place.y


def _canvas_view(grid, places):
    if grid is not None:
        return as_occupancy(grid)
    xs = [_place_fields(p)[2] for p in places] or [0.0]
    ys = [_place_fields(p)[3] for p in places] or [0.0]
    res = 0.05
    x0, y0 = min(xs) - 1.5, min(ys) - 1.5
    w = int(math.ceil((max(xs) + 1.5 - x0) / res))
    h = int(math.ceil((max(ys) + 1.5 - y0) / res))
    return OccupancyView(np.full((h, w), 0.5), res, (x0, y0))


def _grey(probability):
    """Free white, occupied black, unknown light grey (map_server's look)."""
    p = np.nan_to_num(probability, nan=0.5)
    grey = np.rint(255.0 * (1.0 - p)).astype(np.uint8)
    grey[np.abs(p - 0.5) < 1e-6] = 205
    return grey


def _font(size):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow built without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _place_text(draw, text, font, u, v, radius, size, taken):
    """A label box beside the disc that stays inside the picture and off other labels."""
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    w, h = right - left + 8, bottom - top + 6
    candidates = [
        (u + radius + 4, v - h / 2),
        (u - radius - 4 - w, v - h / 2),
        (u - w / 2, v - radius - 4 - h),
        (u - w / 2, v + radius + 4),
    ]
    shifts = [0.0] + [sign * k * (h + 2) for k in range(1, 4) for sign in (1, -1)]
    for shift in shifts:
        for cu, cv in candidates:
            cu = min(max(2, cu), size[0] - w - 2)
            cv = min(max(2, cv + shift), size[1] - h - 2)
            box = (cu, cv, cu + w, cv + h)
            if not any(_overlap(box, other) for other in taken):
                taken.append(box)
                return box
    box = (candidates[0][0], candidates[0][1], candidates[0][0] + w, candidates[0][1] + h)
    taken.append(box)
    return box


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _legend(draw, types, font, x0) -> None:
    line = 18
    for n, ftype in enumerate(types):
        cy = 12 + n * line + line / 2
        draw.ellipse((x0 + 4, cy - 6, x0 + 16, cy + 6), fill=type_colour(ftype), outline=(0, 0, 0))
        draw.text((x0 + 22, cy - 7), ftype.replace("_", " "), fill=(0, 0, 0), font=font)


def _scale_bar(draw, resolution, scale, font, at) -> None:
    length = 1.0 / resolution * scale
    x0, y0 = at
    draw.line((x0, y0, x0 + length, y0), fill=(0, 0, 0), width=3)
    draw.text((x0, y0 - 17), "1 m", fill=(0, 0, 0), font=font)
