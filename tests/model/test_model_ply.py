"""The 3DGS .ply writer and reader: bitwise round trip, graphdeco's property names and order,
channel-major f_rest, and clear errors on damaged files."""

import numpy as np
import pytest
import torch

from lhgs.errors import CaptureError
from lhgs.model.ply import read_gaussian_ply, write_gaussian_ply

# graphdeco's construct_list_of_attributes for SH degree 1 (K = 3), written out by hand.
DEGREE1_NAMES = [
    "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    "f_rest_0", "f_rest_1", "f_rest_2", "f_rest_3", "f_rest_4", "f_rest_5", "f_rest_6", "f_rest_7", "f_rest_8",
    "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
]


def random_params(n: int, k: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "means": torch.randn(n, 3, generator=g),
        "quats": torch.randn(n, 4, generator=g),
        "scales": torch.randn(n, 3, generator=g) - 4.0,
        "opacities": torch.randn(n, generator=g),
        "sh0": torch.randn(n, 1, 3, generator=g),
        "shN": torch.randn(n, k, 3, generator=g),
    }


def split_file(path):
    """(header lines, vertex floats [N, P]) parsed independently of the reader."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    n_props = sum(line.startswith("property") for line in lines)
    return lines, np.frombuffer(data[end:], dtype="<f4").reshape(-1, n_props)


@pytest.mark.parametrize("n", [0, 1, 100])
@pytest.mark.parametrize("k", [15, 0])
def test_round_trip_is_bitwise(tmp_path, n, k):
    params = random_params(n, k, seed=n + k)
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, params)
    back = read_gaussian_ply(path)
    assert set(back) == set(params)
    for name, value in params.items():
        assert back[name].dtype == torch.float32 and back[name].shape == value.shape, name
        assert torch.equal(back[name].view(torch.int32), value.view(torch.int32)), name


def test_round_trip_of_trainable_parameters(tmp_path):
    params = {k: torch.nn.Parameter(v) for k, v in random_params(5, 3).items()}
    write_gaussian_ply(tmp_path / "g.ply", params)
    back = read_gaussian_ply(tmp_path / "g.ply")
    assert all(torch.equal(back[k], params[k].detach()) for k in params)


def test_header_has_graphdeco_names_in_order(tmp_path):
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, random_params(7, 3))
    lines, table = split_file(path)
    assert lines[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 7"]
    assert lines[3:-1] == [f"property float {name}" for name in DEGREE1_NAMES]
    assert lines[-1] == "end_header"
    assert table.shape == (7, len(DEGREE1_NAMES))


def test_columns_hold_the_documented_values(tmp_path):
    k = 15
    params = {
        "means": torch.tensor([[1.0, 2.0, 3.0]]),
        "quats": torch.tensor([[0.5, -1.0, 2.0, 3.0]]),  # unnormalised, (w, x, y, z)
        "scales": torch.tensor([[-1.0, -2.0, -3.0]]),
        "opacities": torch.tensor([0.25]),
        "sh0": torch.tensor([[[4.0, 5.0, 6.0]]]),
        "shN": torch.zeros(1, k, 3),
    }
    params["shN"][0, 2, 1] = 7.0  # coefficient 2 of the green channel
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, params)
    _, table = split_file(path)
    row = table[0]
    rest = row[9:9 + 3 * k]
    assert rest[1 * k + 2] == 7.0 and np.count_nonzero(rest) == 1
    np.testing.assert_array_equal(row[:9], [1, 2, 3, 0, 0, 0, 4, 5, 6])
    np.testing.assert_array_equal(row[9 + 3 * k:], [0.25, -1, -2, -3, 0.5, -1, 2, 3])
    assert read_gaussian_ply(path)["shN"][0, 2, 1] == 7.0


def test_reads_files_without_normals_and_in_another_order(tmp_path):
    # Same values, columns permuted and normals dropped (as gsplat's exporter writes them).
    src = tmp_path / "g.ply"
    params = random_params(4, 3)
    write_gaussian_ply(src, params)
    lines, table = split_file(src)
    names = [line.split()[-1] for line in lines if line.startswith("property")]
    order = [i for i in reversed(range(len(names))) if names[i] not in ("nx", "ny", "nz")]
    props = "".join(f"property float {names[i]}\n" for i in order)
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex 4\n{props}end_header\n"
    other = tmp_path / "other.ply"
    other.write_bytes(header.encode() + np.ascontiguousarray(table[:, order]).tobytes())
    back = read_gaussian_ply(other)
    assert all(torch.equal(back[k], params[k]) for k in params)


def test_truncated_file_names_file_and_sizes(tmp_path):
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, random_params(10, 3))
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(CaptureError, match="truncated") as err:
        read_gaussian_ply(path)
    assert str(path) in str(err.value) and err.value.key == "element vertex"


@pytest.mark.parametrize("old, new, key, problem", [
    (b"property float opacity\n", b"", "opacity", "missing"),
    (b"property float opacity\n", b"property float opacity\nproperty float extra\n", "extra", "unexpected"),
    (b"property float rot_3\n", b"property float rot_2\n", "rot_2", "more than once"),
    (b"property float scale_0\n", b"property double scale_0\n", "scale_0", "plain float"),
    (b"property float f_rest_8\n", b"", "f_rest_*", "multiple of 3"),
])
def test_bad_header_names_the_property(tmp_path, old, new, key, problem):
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, random_params(2, 3))
    path.write_bytes(path.read_bytes().replace(old, new))
    with pytest.raises(CaptureError, match=problem) as err:
        read_gaussian_ply(path)
    assert err.value.key == key and err.value.file == str(path)


def test_not_a_ply_file(tmp_path):
    path = tmp_path / "g.ply"
    path.write_bytes(b"hello")
    with pytest.raises(CaptureError, match="not a PLY"):
        read_gaussian_ply(path)


def test_write_replaces_atomically_and_leaves_no_temp_file(tmp_path):
    path = tmp_path / "g.ply"
    write_gaussian_ply(path, random_params(3, 0))
    write_gaussian_ply(path, random_params(5, 0, seed=1))
    assert read_gaussian_ply(path)["means"].shape == (5, 3)
    assert [p.name for p in tmp_path.iterdir()] == ["g.ply"]


def test_bad_shape_is_refused_before_writing(tmp_path):
    params = random_params(3, 3)
    params["sh0"] = params["sh0"].reshape(3, 3)
    with pytest.raises(ValueError, match="sh0"):
        write_gaussian_ply(tmp_path / "g.ply", params)
    assert not any(tmp_path.iterdir())
