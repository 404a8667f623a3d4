"""A timeline like the paper's Fig. 8, drawn with Pillow: raw waist acceleration above,
true and recognised body activities below, then true and recognised daily activities."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from actimap.host.atomic import write_bytes
from actimap.host.messages import BodyActivity, DailyActivity
from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES

if TYPE_CHECKING:
    from actimap.host.messages import Record
    from actimap.tools.recognition_data import Recording

WIDTH, LEFT, RIGHT = 1400, 130, 20
PANELS = ((20, 200), (240, 440), (480, 560))  # accel, body, daily (top, bottom) px
AXIS_COLOURS = ((200, 40, 40), (40, 150, 40), (40, 70, 200))
TRUE_COLOUR, RECOGNISED_COLOUR = (120, 120, 120), (220, 60, 20)
DAILY_COLOURS = [
    (228, 26, 28),
    (55, 126, 184),
    (77, 175, 74),
    (152, 78, 163),
    (255, 127, 0),
    (166, 86, 40),
    (247, 129, 191),
    (153, 153, 153),
    (0, 160, 160),
]


def draw_timeline(
    path: str | os.PathLike[str], rec: Recording, records: Sequence[tuple[float, Record]]
) -> None:
    """Write a PNG timeline of one recording and the recogniser's [(arrival, record)] to ``path``."""
    height = PANELS[-1][1] + 60
    img = Image.new("RGB", (WIDTH, height), "white")
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    t_max = float(rec.t[-1])

    def x_of(t):
        return LEFT + (np.asarray(t) / t_max) * (WIDTH - LEFT - RIGHT)

    # Raw waist acceleration (m/s², REP-103 axes).
    top, bottom = PANELS[0]
    accel = rec.accel["waist"]
    lo, hi = float(accel.min()), float(accel.max())
    for axis, colour in enumerate(AXIS_COLOURS):
        y = bottom - (accel[:, axis] - lo) / max(hi - lo, 1e-9) * (bottom - top)
        d.line(list(zip(x_of(rec.t).tolist(), y.tolist())), fill=colour, width=1)
        d.text((8, top + 14 * axis), f"waist a{'xyz'[axis]}", fill=colour, font=font)
    d.text((8, bottom - 12), f"{lo:.0f}..{hi:.0f} m/s^2", fill="black", font=font)

    # Body activities: one row per label, truth and recognised as step lines.
    top, bottom = PANELS[1]
    rows = len(BODY_ACTIVITIES)

    def y_of(label):
        return top + (BODY_ACTIVITIES.index(label) + 0.5) * (bottom - top) / rows

    for name in BODY_ACTIVITIES:
        d.text((8, y_of(name) - 6), name, fill="black", font=font)
        d.line([(LEFT, y_of(name)), (WIDTH - RIGHT, y_of(name))], fill=(235, 235, 235))
    truth = [(float(t), str(b)) for t, b in zip(rec.t[::5], rec.body[::5])]
    d.line([(x_of(t), y_of(b) - 3) for t, b in truth], fill=TRUE_COLOUR, width=3)
    body = [r for _, r in records if isinstance(r, BodyActivity)]
    if body:
        d.line(
            [(x_of(r.t - 0.5), y_of(r.label) + 3) for r in body], fill=RECOGNISED_COLOUR, width=2
        )

    # Daily activities: truth bar above, recognised bar below, coloured by activity.
    top, bottom = PANELS[2]
    mid = (top + bottom) / 2
    d.text((8, top + 8), "daily (true)", fill="black", font=font)
    d.text((8, mid + 8), "daily (recog.)", fill="black", font=font)
    for t, a in zip(rec.t[::5], rec.daily[::5]):
        if a:
            x = x_of(t)
            d.line(
                [(x, top + 4), (x, mid - 2)], fill=DAILY_COLOURS[DAILY_ACTIVITIES.index(a)], width=2
            )
    for _, r in records:
        if isinstance(r, DailyActivity):
            x0, x1 = x_of(r.t - 1.0), x_of(r.t)
            d.rectangle(
                [x0, mid + 2, x1, bottom - 4], fill=DAILY_COLOURS[DAILY_ACTIVITIES.index(r.label)]
            )
    # Legend and time axis.
    y = bottom + 10
    x = LEFT
    for name, colour in zip(DAILY_ACTIVITIES, DAILY_COLOURS):
        d.rectangle([x, y, x + 10, y + 10], fill=colour)
        d.text((x + 14, y), name, fill="black", font=font)
        x += 14 + int(d.textlength(name, font=font)) + 16
    d.text(
        (LEFT, y + 20),
        f"0 s .. {t_max:.0f} s   grey: truth, orange: recognised",
        fill="black",
        font=font,
    )
    import io

    buffer = io.BytesIO()
    img.save(buffer, format="PNG")
    write_bytes(path, buffer.getvalue())
