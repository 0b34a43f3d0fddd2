import json

import numpy as np
import pytest

from crustflow.errors import InputError
from crustflow.io.polygon import parse_polygon, polygon_geojson, read_polygon

RING = [[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 0.0]]


def test_polygon_roundtrip_and_the_accepted_shapes(tmp_path):
    path = tmp_path / "b.geojson"
    path.write_text(json.dumps(polygon_geojson([np.array(RING)])))
    rings = read_polygon(path)
    np.testing.assert_array_equal(rings[0], RING)
    assert len(parse_polygon({"type": "Polygon", "coordinates": [RING]})) == 1
    assert len(parse_polygon({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [RING, RING]}})) == 2


@pytest.mark.parametrize("doc, where", [
    ({"type": "FeatureCollection", "features": []}, "features"),
    ({"type": "MultiPolygon", "coordinates": [[RING]]}, "geometry.type"),
    ({"type": "Polygon", "coordinates": [[[0, 0], [1, 1]]]}, "ring 0"),
    ({"type": "Polygon", "coordinates": []}, "geometry.coordinates"),
])
def test_bad_polygons_name_the_file_and_the_field(doc, where):
    with pytest.raises(InputError, match=f"block.geojson: {where}"):
        parse_polygon(doc, "block.geojson")


def test_unreadable_file_is_an_input_error(tmp_path):
    (tmp_path / "x.geojson").write_text("{not json")
    with pytest.raises(InputError, match="x.geojson: file"):
        read_polygon(tmp_path / "x.geojson")
