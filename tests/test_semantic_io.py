"""semantic.json (DESIGN §4.3) and semantic.png."""

import json
import os

import numpy as np
import pytest
from PIL import Image

from actimap.host.errors import InputError
from actimap.host.mapping import semantic_io
from actimap.host.mapping.location_type import OccupancyView
from actimap.host.mapping.semantic import SemanticConfig, SemanticMap, SemanticModel


def _room():
    probability = np.full((100, 120), 0.03)
    probability[[0, -1], :] = 0.97
    probability[:, [0, -1]] = 0.97
    return OccupancyView(probability, 0.05, (-1.0, -1.0))


def _session(grid=None):
    semantic = SemanticMap(SemanticModel.default(), SemanticConfig(evidence="hard"))
    script = [(0.0, 0.0, 0.0, "lying"), (10.0, 4.55, 3.55, "opening_fridge"),
              (20.0, 1.5, 3.0, "eating"), (30.0, 4.65, 3.65, "opening_fridge")]
    for t, x, y, activity in script:
        semantic.observe(t, x, y, activity, grid)
    return semantic


def test_semantic_json_has_the_contract_keys(tmp_path):
    path = tmp_path / "semantic.json"
    semantic_io.save_semantic_json(path, _session(_room()))
    document = json.loads(path.read_text())
    assert document["version"] == 1 and document["map"] == "map.yaml"
    assert len(document["places"]) == 3
    for place in document["places"]:
        assert {"id", "position", "label", "posterior", "entropy_bits", "observations",
                "location_type", "history"} <= set(place)
        assert len(place["position"]) == 2
        assert sum(place["posterior"].values()) == pytest.approx(1.0)
        assert place["label"] == max(place["posterior"], key=place["posterior"].get)
        for entry in place["history"]:
            assert set(entry) == {"t", "activity", "location_type", "entropy_bits"}
    fridge = document["places"][1]
    assert fridge["observations"] == 2 and fridge["label"] == "refrigerator"
    assert fridge["position"] == pytest.approx([4.6, 3.6])
    assert fridge["location_type"] == "corner"  # standing in the room's corner
    assert [h["t"] for h in fridge["history"]] == [10.0, 30.0]


def test_semantic_json_round_trips(tmp_path):
    original = _session(_room())
    path = tmp_path / "semantic.json"
    semantic_io.save_semantic_json(path, original)
    loaded = semantic_io.load_semantic_json(path, SemanticMap(SemanticModel.default()))
    assert [p.id for p in loaded.places] == [p.id for p in original.places]
    for a, b in zip(original.places, loaded.places):
        assert a.position == b.position and a.label == b.label
        np.testing.assert_allclose(a.belief.probabilities, b.belief.probabilities, rtol=1e-15)
        assert a.history == b.history and a.observations == b.observations
        assert a.location_type == b.location_type
    # The loaded map carries on: a revisit joins the loaded place.
    belief = loaded.observe(40.0, 4.6, 3.6, "opening_fridge")
    assert belief.place_id == 2 and belief.observations == 3
    semantic_io.save_semantic_json(tmp_path / "again.json", original)
    assert (tmp_path / "again.json").read_text() == path.read_text()


def test_failed_save_keeps_the_previous_file(tmp_path):
    path = tmp_path / "semantic.json"
    semantic = _session()
    semantic_io.save_semantic_json(path, semantic)
    before = path.read_bytes()
    semantic.places[0].history.append({"t": object()})  # cannot be written as JSON
    with pytest.raises(TypeError):
        semantic_io.save_semantic_json(path, semantic)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["semantic.json"]  # no temp file left behind


@pytest.mark.parametrize("content, message", [
    ("{", "not JSON"),
    ('{"version": 7, "places": []}', "version 1"),
    ('{"version": 1, "places": [{"id": 1, "position": [0, 0], "posterior": {"piano": 1},'
     ' "observations": 1}]}', "piano"),
    ('{"version": 1, "places": [{"id": 1}]}', "places\\[0\\]"),
])
def test_bad_semantic_json_is_an_input_error(tmp_path, content, message):
    path = tmp_path / "semantic.json"
    path.write_text(content)
    with pytest.raises(InputError, match=message):
        semantic_io.load_semantic_json(path, SemanticMap(SemanticModel.default()))


def test_semantic_png_labels_every_place(tmp_path):
    grid = _room()
    semantic = _session(grid)
    semantic_io.save_outputs(tmp_path, semantic, grid)
    assert sorted(os.listdir(tmp_path)) == ["semantic.json", "semantic.png"]
    with Image.open(tmp_path / "semantic.png") as picture:
        pixels = np.asarray(picture.convert("RGB")).astype(int)
    scale = pixels.shape[0] // grid.height
    assert pixels.shape[0] == grid.height * scale
    assert pixels.shape[1] > grid.width * scale  # the legend's panel beside the map
    for place in semantic.places:
        u = int((place.x - grid.origin[0]) / grid.resolution * scale)
        v = int(pixels.shape[0] - (place.y - grid.origin[1]) / grid.resolution * scale)
        colour = semantic_io.type_colour(place.label)
        assert tuple(pixels[v, u]) == colour, place.label
    # Walls are drawn black, free floor white.
    assert (pixels[0, grid.width * scale // 2] < 10).all()
    assert (pixels > 240).all(axis=2).mean() > 0.5
    # The legend shows each type's colour in the panel.
    panel = pixels[:, grid.width * scale:]
    for place in semantic.places:
        assert (panel == semantic_io.type_colour(place.label)).all(axis=2).any()


def test_semantic_png_without_a_grid(tmp_path):
    semantic = _session()
    semantic_io.save_semantic_png(tmp_path / "semantic.png", None, semantic.places)
    with Image.open(tmp_path / "semantic.png") as picture:
        assert picture.size[0] > 100 and picture.size[1] > 100


def test_type_colours_are_stable_and_distinct():
    canonical = ["bed", "bath_sink", "refrigerator", "table", "sofa", "chair", "shelf",
                 "desk", "kitchen_counter"]
    colours = [semantic_io.type_colour(t) for t in canonical]
    assert len(set(colours)) == len(colours)
    assert semantic_io.type_colour("piano") == semantic_io.type_colour("piano")
    assert all(0 <= c <= 255 for c in semantic_io.type_colour("piano"))
