import numpy as np
import pytest

from omnihinf import BUILTIN, ConfigError, CSVPath, get_reference
from omnihinf.model.angles import wrap


@pytest.mark.parametrize("name", list(BUILTIN))
def test_velocities_are_derivatives_of_positions(name):
    ref = BUILTIN[name]
    t = np.linspace(0, ref.duration, 4001)
    x, dx = ref.sample(t)
    h = 1e-6
    xp, _ = ref.sample(t[1:-1] + h)
    xm, _ = ref.sample(t[1:-1] - h)
    num = (xp - xm) / (2 * h)
    # dx is the derivative of x: positions -> velocities, velocities -> accelerations
    np.testing.assert_allclose(num, dx[1:-1], atol=2e-5)
    np.testing.assert_allclose(dx[:, 0::2], x[:, 1::2], atol=0)


@pytest.mark.parametrize("name", list(BUILTIN))
def test_starts_at_rest(name):
    x0, dx0 = BUILTIN[name].sample(0.0)
    assert np.allclose(x0[1::2], 0) and np.allclose(dx0[1::2], 0)


def test_paths_mix_translation_and_rotation():
    for name in [f"path{i}" for i in range(1, 7)]:
        x, _ = BUILTIN[name].sample(np.linspace(0, 20, 2001))
        assert np.ptp(x[:, 0]) + np.ptp(x[:, 2]) > 0.5
        assert np.ptp(x[:, 4]) > 0.1


def write_csv(path, t, x, y, th, header="t,x,y,theta"):
    rows = [header] + [f"{a},{b},{c},{d}" for a, b, c, d in zip(t, x, y, th)]
    path.write_text("\n".join(rows) + "\n")


def test_csv_path_interpolates_and_unwraps(tmp_path):
    t = np.linspace(0, 10, 41)
    th = 0.8 * t  # passes pi several times
    f = tmp_path / "p.csv"
    write_csv(f, t, 0.2 * t, np.sin(0.3 * t), wrap(th))
    ref = CSVPath.from_csv(f)
    x, dx = ref.sample(np.array([2.0, 5.0, 7.5]))
    np.testing.assert_allclose(x[:, 4], 0.8 * np.array([2.0, 5.0, 7.5]), rtol=1e-6)
    np.testing.assert_allclose(x[:, 5], 0.8, rtol=1e-6)
    np.testing.assert_allclose(x[:, 1], 0.2, rtol=1e-6)
    np.testing.assert_allclose(x[:, 2], np.sin(0.3 * np.array([2.0, 5.0, 7.5])), atol=1e-4)
    assert ref.duration == 10.0


@pytest.mark.parametrize(
    "content, match",
    [
        ("t,x,y\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n", "missing column.*theta"),
        ("t,x,y,theta\n0,0,0,0\n1,0,0,0\n2,0,nan,0\n3,0,0,0\n", "row 4.*not finite"),
        ("t,x,y,theta\n0,0,0,0\n1,0,0,0\n1,0,0,0\n3,0,0,0\n", "strictly increasing"),
        ("t,x,y,theta\n0,0,0,0\n1,0,0,0\n2,0,0,0\n", "at least 4"),
        ("t,x,y,theta\n0,0,0,0\n1,0,abc,0\n2,0,0,0\n3,0,0,0\n", "row 3, column 'y'.*not a number"),
    ],
)
def test_csv_bad_input(tmp_path, content, match):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    with pytest.raises(ConfigError, match=match):
        CSVPath.from_csv(f)


def test_unknown_name_lists_valid():
    with pytest.raises(ConfigError, match="path1, path2"):
        get_reference("path99")
