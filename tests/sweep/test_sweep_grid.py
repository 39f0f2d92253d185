"""Grid files: crossed keys, named variants in file order, scenes and seeds, stable run ids,
duplicates, and every kind of bad key named with its file."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from lhgs.errors import ConfigError
from lhgs.sweep.facts import SceneFacts
from lhgs.sweep.grid import load_grid
from lhgs.sweep.plan import plan


def write(tmp_path, text: str, name: str = "g.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


SCENE = '\n[[scene]]\nroom = "playroom"\n'


def test_crossed_grid_and_variants_keep_file_order(tmp_path):
    grid = load_grid(write(tmp_path, '''
        profile = "smoke"
        seeds = [0, 1]
        [base]
        method = "3dgs"
        [grid]
        "tone.name" = ["off", "affine"]
        "strategy.absgrad" = [false, true]
        [[variant]]
        name = "plain"
        [[variant]]
        name = "posed"
        "pose.name" = "residual"
    ''' + SCENE))
    labels = [r.label for r in grid.runs if r.seed == 0]
    assert labels[:4] == ["plain, tone.name=off, strategy.absgrad=false", "plain, tone.name=off, strategy.absgrad=true",
                          "plain, tone.name=affine, strategy.absgrad=false",
                          "plain, tone.name=affine, strategy.absgrad=true"]
    assert labels[4].startswith("posed") and len(labels) == 8
    assert [r.seed for r in grid.runs] == [0] * 8 + [1] * 8
    posed = grid.runs[4]
    assert 'pose.name="residual"' in posed.overrides and 'tone.name="off"' in posed.overrides
    # The axes the report pairs rows by: the variant, then the grid's keys as the label shows them.
    assert dict(posed.axes) == {"variant": "posed", "tone.name": "off", "strategy.absgrad": "false"}


def test_methods_as_a_grid_axis_are_labelled_by_name(tmp_path):
    grid = load_grid(write(tmp_path, '[grid]\nmethod = ["3dgs", "lighthousegs"]\n' + SCENE))
    assert [r.label for r in grid.runs] == ["3dgs", "lighthousegs"]
    assert [r.method for r in grid.runs] == ["3dgs", "lighthousegs"]
    assert [dict(r.axes) for r in grid.runs] == [{"method": "3dgs"}, {"method": "lighthousegs"}]


@pytest.mark.parametrize("text, key", [
    ('colour = 1\n[base]\nmethod = "3dgs"\n' + SCENE, "colour"),
    ('[base]\nmethod = "3dgs"\n[[scene]]\nroom = "playroom"\nlights = 2\n', "scene[0].lights"),
    ('[base]\nmethod = "3dgs"\n[[scene]]\nroom = "attic"\n', "scene[0].room"),
    ('[base]\nmethod = "3dgs"\n[grid]\n"tone.name" = "off"\n' + SCENE, "grid.tone.name"),
    ('[[variant]]\n"tone.name" = "off"\nmethod = "3dgs"\n' + SCENE, "variant[0].name"),
    ('[base]\n"tone.name" = "off"\n' + SCENE, "method"),
    ('[base]\nmethod = "3dgs"\n', "scene"),
    ('seeds = ["a"]\n[base]\nmethod = "3dgs"\n' + SCENE, "seeds"),
])
def test_bad_grid_files_name_the_key(tmp_path, text, key):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_grid(path)
    assert err.value.key == key and str(path) in str(err.value)


def test_an_unknown_config_key_names_the_grid_file_and_row(tmp_path):
    path = write(tmp_path, '[base]\nmethod = "3dgs"\n"strategy.grow_grad" = 1e-4\n' + SCENE)
    grid = load_grid(path)
    with pytest.raises(ConfigError) as err:
        plan(grid, {"playroom": SceneFacts()}, tmp_path / "out")
    assert str(path) in err.value.source and "strategy.grow_grad" in err.value.key


def test_duplicate_rows_share_one_launch(tmp_path):
    grid = load_grid(write(tmp_path, '''
        [base]
        method = "3dgs"
        [[variant]]
        name = "a"
        [[variant]]
        name = "b"
        "tone.name" = "off"
    ''' + SCENE))
    planned = plan(grid, {"playroom": SceneFacts()}, tmp_path / "out")
    assert [p.action for p in planned] == ["launch", "reuse"]
    assert planned[0].run_id == planned[1].run_id and "the same config" in planned[1].reasons[0]


def test_run_ids_are_stable_across_processes(tmp_path):
    path = write(tmp_path, '[grid]\nmethod = ["3dgs", "lighthousegs"]\n' + SCENE)
    code = ("import sys; from lhgs.sweep.sweep import load_plan; "
            "print(','.join(p.run_id for p in load_plan(sys.argv[1], sys.argv[2])[1]))")
    ids = {subprocess.run([sys.executable, "-c", code, str(path), str(tmp_path / "o")], capture_output=True,
                          text=True, check=True).stdout.strip() for _ in range(2)}
    here = ",".join(p.run_id for p in plan(load_grid(path), {"playroom": SceneFacts()}, tmp_path / "o"))
    assert ids == {here} and len(here.split(",")) == 2
