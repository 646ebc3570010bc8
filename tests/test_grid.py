"""Value specifications, cartesian products and chunks of a sweep grid (pure NumPy)."""

import numpy as np
import pytest

from jboom._errors import ParameterError
from jboom._studies.grid import check_positive, chunk_slices, parse_values, product_points


def test_linear_and_log_ranges():
    axis = parse_values("1:3:5", "x")
    np.testing.assert_allclose(axis.values, [1.0, 1.5, 2.0, 2.5, 3.0], rtol=0, atol=0)
    assert axis.spacing == "linear"
    axis = parse_values("1e5:1e7:3:log", "stiffness")
    np.testing.assert_allclose(axis.values, [1e5, 1e6, 1e7], rtol=1e-15)
    assert axis.spacing == "log" and len(axis) == 3
    assert parse_values(" 2 : 4 : 1 ", "x").values.tolist() == [2.0]


def test_lists_numbers_and_sequences():
    assert parse_values("0, 450,900", "m").values.tolist() == [0.0, 450.0, 900.0]
    assert parse_values("5e5", "c").values.tolist() == [5e5]
    assert parse_values(3, "c").values.tolist() == [3.0]
    assert parse_values([1, 2.5], "c").values.tolist() == [1.0, 2.5]
    assert parse_values("1,2", "c").spacing == "list"


@pytest.mark.parametrize(
    "spec,needle",
    [
        ("", "empty"),
        ("   ", "empty"),
        ("1:2", "malformed range '1:2'"),
        ("1:2:3:4:5", "malformed range"),
        ("a:2:3", "range start 'a'"),
        ("1:b:3", "range stop 'b'"),
        ("1:2:x", "must be an integer, got 'x'"),
        ("1:2:0", "must be >= 1, got 0"),
        ("1:2:-3", "must be >= 1, got -3"),
        ("1:2:3:cubic", "unknown spacing 'cubic'"),
        ("0:10:3:log", "positive START and STOP"),
        ("1:1:3", "START == STOP"),
        ("1,,2", "empty item"),
        ("1,x", "list item 'x'"),
        ("1,nan", "not finite"),
        ("1,2,1", "repeated value(s) [1.0]"),
        ([], "empty"),
        ([1, "a"], "list item 'a'"),
        (True, "expected a number"),
    ],
)
def test_bad_specifications_name_the_parameter_and_value(spec, needle):
    with pytest.raises(ParameterError) as error:
        parse_values(spec, "stiffness")
    assert str(error.value).startswith("stiffness: ")
    assert needle in str(error.value)


def test_product_is_c_ordered_and_complete():
    a, b = parse_values("1,2", "a"), parse_values("10,20,30", "b")
    points = product_points([a, b])
    assert points["a"].tolist() == [1, 1, 1, 2, 2, 2]
    assert points["b"].tolist() == [10, 20, 30, 10, 20, 30]
    i = np.ravel_multi_index((1, 2), (2, 3))
    assert (points["a"][i], points["b"][i]) == (2, 30)
    with pytest.raises(ParameterError, match="swept twice"):
        product_points([a, parse_values("3", "a")])


def test_chunks_cover_every_point_once():
    order = np.random.default_rng(0).permutation(11)
    chunks = chunk_slices(order, 4)
    assert [c.size for c in chunks] == [4, 4, 3]
    np.testing.assert_array_equal(np.concatenate(chunks), order)
    with pytest.raises(ParameterError, match="chunk_size"):
        chunk_slices(order, 0)


def test_check_positive_names_the_first_bad_value():
    with pytest.raises(ParameterError, match=r"value -1 N/m \(point 2 of 3\) is not positive"):
        check_positive(parse_values("1,-1,0", "stiffness"), unit=" N/m")
    check_positive(parse_values("0,1", "payload_mass"), allow_zero=True)
