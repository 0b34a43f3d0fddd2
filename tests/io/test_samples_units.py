"""samples.csv in the wrong unit: thicknesses in metres under the ``thickness_mm`` header are rejected by name."""
from crustflow.io.samples import read_samples
from tests.io.test_readers import raises_naming


def test_sample_thicknesses_in_metres_are_rejected(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,x,y,depth,thickness_mm\nS1,1,2,1400,0.061\nS2,3,4,1400,0.0\nS3,5,6,1400,0.094\n")
    with raises_naming(path, "column 'thickness_mm'", "expected millimetres", "0.061-0.094", "metres?"):
        read_samples(path, None)
    path.write_text("sample_id,x,y,depth,thickness_mm\nS1,1,2,1400,61\nS2,3,4,1400,0\nS3,5,6,1400,0.5\n")
    assert read_samples(path, None).thickness_mm.tolist() == [61.0, 0.0, 0.5]      # one thin sample among crust
