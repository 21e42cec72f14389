"""``robotom bench``: its rows, its command line, and the JAX twin it compares against.

Speed itself is never asserted here (a timed unit test measures the machine,
not robotom); what is asserted is that every row is there, with the keys the
README documents, and that the JAX model computes the same thing as the kernels.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from robotom.bench import WHATS, BenchConfig, bench, format_table
from robotom.cli import main
from robotom.jaxmodel import jax_available
from robotom.observer_config import ObserverConfig
from robotom.rollout import onestep_residuals, rollout
from robotom.tangents import onestep_jacobian, rollout_jacobian
from robotom.worlds import make_world

TINY = dict(candidates=3, lights=(2,), min_seconds=0.0)


def test_bench_gives_every_row_with_its_sizes_and_speeds():
    rows = bench(BenchConfig(envs=("car", "epuck"), jax=False, engines=False, **TINY))
    assert [(r["env"], r["what"]) for r in rows] == [(e, w) for e in ("car", "epuck") for w in WHATS]
    for r in rows:
        assert r["K"] == 2 and r["robotom"] > 0 and r["numpy"] > 0 and r["jax"] is None
        obs = ObserverConfig()
        assert r["P"] == {"lm-iteration": obs.islands, "oe-iteration": obs.islands * obs.oe_starts}.get(r["what"], 3)
        steps = make_world(r["env"]).steps
        assert r["T"] == (steps // 10 if r["what"] == "oe-iteration" else steps)
    jac = [r for r in rows if r["what"].startswith("jacobian")]
    assert all(r["robotom_differences"] > 0 for r in jac)
    table = format_table(rows)
    assert table.count("\n") == len(rows) + 1 and "| car | jacobian-oe | 3 | 2 | 60 |" in table


def test_bench_command_prints_json_rows_and_refuses_bad_sizes():
    r = CliRunner().invoke(main, ["bench", "--json", "--env", "car", "--lights", "1", "--candidates", "2",
                                  "--min-seconds", "0", "--no-jax", "--no-engines"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.stdout)
    assert {tuple(sorted(row)) for row in rows if not row["what"].startswith("jacobian")} == {
        ("K", "P", "T", "env", "jax", "numpy", "robotom", "what")}
    assert [row["what"] for row in rows] == list(WHATS)
    bad = CliRunner().invoke(main, ["bench", "--lights", "0,x"])
    assert bad.exit_code == 2 and "--lights wants comma-separated whole numbers" in bad.output
    assert "Traceback" not in bad.output
    unknown = CliRunner().invoke(main, ["bench", "--env", "moon"])
    assert unknown.exit_code == 2 and "choose from" in unknown.output


needs_jax = pytest.mark.skipif(not jax_available(), reason="JAX is not installed (pip install 'robotom[jax]')")

# JAX runs in a child process: its threads would make every later fork of the test process unsafe.
TWIN_CHECK = """
import json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_tangents import case
from robotom.jaxmodel import JaxModel
from robotom.rollout import onestep_residuals, rollout
from robotom.tangents import onestep_jacobian, rollout_jacobian
from robotom.worlds import make_world
out = {{}}
for name in ("car", "car-trap", "epuck"):
    world = make_world(name)
    rng = np.random.default_rng(4)
    layers, params, scene = case(world, rng, False)
    model = JaxModel(world, layers, 25)
    poses = rollout(world, params, layers, scene, 25)
    traj = poses[0] + rng.normal(0, 0.3, poses[0].shape)
    gap = lambda a, b: float(np.abs(np.asarray(a) - b).max())
    out[name] = [
        gap(model.rollout(params, scene), poses),
        gap(model.rollout_jacobian(params, scene), rollout_jacobian(world, params, layers, scene, 25)[1]),
        gap(model.onestep(params, scene, traj), onestep_residuals(world, params, layers, scene, traj)),
        gap(model.onestep_jacobian(params, scene, traj), onestep_jacobian(world, params, layers, scene, traj)[1]),
    ]
print(json.dumps(out))
"""


@needs_jax
def test_the_jax_twin_computes_what_the_kernels_compute():
    import os
    import subprocess
    import sys

    tests = os.path.dirname(os.path.abspath(__file__))
    r = subprocess.run([sys.executable, "-c", TWIN_CHECK.format(tests=tests)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    gaps = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(gaps) == {"car", "car-trap", "epuck"}
    for name, (poses, jac, res, res_jac) in gaps.items():
        # The same physics in another order of operations (and the C library's
        # transcendental functions against robotom.fastmath): equal to rounding,
        # measured at most 4e-14 over 25 steps.
        assert poses < 1e-11 and res < 1e-11, name
        assert jac < 1e-9 and res_jac < 1e-9, name


@needs_jax
def test_bench_fills_the_jax_column_when_jax_is_installed():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "robotom", "bench", "--json", "--env", "car", "--lights", "2",
                        "--candidates", "3", "--min-seconds", "0", "--no-engines"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["what"] for row in rows] == list(WHATS)
    assert all((row["jax"] is None) == row["what"].endswith("iteration") for row in rows)
    assert all(row["jax"] is None or row["jax"] > 0 for row in rows)


def test_without_jax_the_twin_says_how_to_install_it(monkeypatch):
    import sys

    from robotom.errors import RobotomError
    from robotom.jaxmodel import JaxModel

    monkeypatch.setitem(sys.modules, "jax", None)
    assert not jax_available()
    with pytest.raises(RobotomError, match=r"pip install 'robotom\[jax\]'"):
        JaxModel(make_world("car"), (2, 4, 2))
