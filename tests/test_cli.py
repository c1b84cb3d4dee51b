"""The ``pinbarrier`` console script, through subprocess (exit codes, messages) and in-process (config)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinbarrier as pb
from pinbarrier import cli
from pinbarrier import config as runconfig
from pinbarrier.safety.filter import QUICK_FLOOR

EXE = Path(sys.executable).with_name("pinbarrier")


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    cmd = [str(EXE)] if EXE.exists() else [sys.executable, "-m", "pinbarrier.cli"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=timeout, env=env)


# ---------------------------------------------------------------------------------------------- subprocess
def test_missing_urdf_exits_nonzero_naming_the_file(tmp_path: Path):
    missing = tmp_path / "no_such_arm.urdf"
    out = run("track", str(missing), "--duration", "0.1")
    assert out.returncode == cli.EXIT_INPUT
    assert "no_such_arm.urdf" in out.stderr and "not found" in out.stderr
    assert "Traceback" not in out.stderr


def test_malformed_urdf_exits_nonzero_with_a_message(tmp_path: Path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    out = run("limits", str(bad))
    assert out.returncode == cli.EXIT_INPUT
    assert "broken.urdf" in out.stderr and "Traceback" not in out.stderr


def test_limits_table_lists_every_joint_with_the_urdf_bounds():
    out = run("limits", "panda")
    assert out.returncode == 0, out.stderr
    robot = pb.Robot.from_example("panda")
    rows = [line for line in out.stdout.splitlines() if line.strip().startswith("panda_joint")]
    assert len(rows) == robot.nv
    for row, lo, up, v in zip(rows, robot.lower, robot.upper, robot.velocity_limit, strict=True):
        cells = [c.strip() for c in row.split("|")]
        assert float(cells[1]) == pytest.approx(lo, rel=1e-4) and float(cells[2]) == pytest.approx(up, rel=1e-4)
        assert float(cells[6]) == pytest.approx(v, rel=1e-4)


def test_short_track_writes_run_plots_and_replay(tmp_path: Path):
    out = run(
        "track", "two-link", "--trajectory", "seed", "--duration", "0.5",
        "--out", str(tmp_path / "run.npz"), "--plot", str(tmp_path / "plots"), "--html", str(tmp_path / "run.html"),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "inside: True" in out.stdout
    assert "100 %" in out.stderr  # progress
    result = pb.TrackingResult.load(tmp_path / "run.npz")
    assert result.completed and len(result.t) == 500
    assert len(list((tmp_path / "plots").glob("*.png"))) == 6
    assert (tmp_path / "run.html").stat().st_size > 100_000


def test_unknown_config_key_is_an_error_naming_it(tmp_path: Path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("margin = 0.1\nmargni = 0.2\n")
    out = run("limits", "two_link", "--config", str(cfg))
    assert out.returncode == cli.EXIT_INPUT and "margni" in out.stderr


# ---------------------------------------------------------------------------------------------- configuration
def test_the_documented_config_example_parses_and_means_what_it_says(tmp_path: Path) -> None:
    """The example in pinbarrier.config's docstring is a file a user copies: it parses, each key lands where its
    comment says (the top-level switches above [gains], not inside it), and the defaults it spells out are the
    defaults."""
    doc = runconfig.__doc__ or ""
    path = tmp_path / "example.toml"
    path.write_text(textwrap.dedent(doc[doc.index("::\n") + 3 :]))
    cfg = runconfig.load_config(path)  # the user's path: the file, read as pinbarrier track --config reads it
    assert cfg.allow_wider_bounds is False and cfg.allow_uncertified is False
    assert cfg.quick_path is True and cfg.quick_floor == pytest.approx(0.25)
    assert cfg.gains["consistent"] is True and cfg.uncertainty is not None
    assert QUICK_FLOOR == pytest.approx(0.25)  # the example's floor is the default
    page = (Path(__file__).parents[1] / "docs" / "visualisation.md").read_text()  # the page's example too
    path.write_text(page.split("```toml\n", 1)[1].split("```", 1)[0])
    assert runconfig.load_config(path).gains["consistent"] is True


def test_track_takes_the_consistency_switch_from_the_command_line_and_the_config(tmp_path: Path) -> None:
    """The consistency step is on by default; ``--no-consistent`` or ``consistent = false`` under [gains] turn it
    off, the command line winning; the run's meta records which, and how many bodies the step moved."""
    off = tmp_path / "off.toml"
    off.write_text("[gains]\nconsistent = false\n")
    metas = []
    for argv in ([], ["--no-consistent"], ["--config", str(off)], ["--config", str(off), "--consistent"]):
        out = tmp_path / f"run{len(metas)}.npz"
        assert cli.main(["track", "two_link", "--duration", "0.05", *argv, "--quiet", "--out", str(out)]) == 0
        meta = pb.TrackingResult.load(out).meta
        metas.append(meta["consistent"])
        assert meta["consistency_moves"] >= 0 and (meta["consistent"] or meta["consistency_moves"] == 0)
    assert metas == [True, False, False, True]


def test_config_overrides_bounds_per_joint_and_keeps_a_margin(two_link: pb.Robot):
    cfg = runconfig.parse_config(
        {"margin": 0.1, "joints": {"joint2": {"lower": -2.0, "upper": 1.5, "velocity_upper": 3.0}}, "gains": {"kd": 5}}
    )
    b = runconfig.bounds_for(two_link, cfg)
    assert b.q_lower[0] == pytest.approx(
        0.5 * (two_link.lower[0] + two_link.upper[0]) - 0.9 * 0.5 * (two_link.upper[0] - two_link.lower[0])
    )
    assert (b.q_lower[1], b.q_upper[1], b.dq_upper[1]) == (-2.0, 1.5, 3.0)
    assert b.dq_lower[1] == pytest.approx(-0.9 * two_link.velocity_limit[1])
    assert cfg.gains == {"kd": 5.0}


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"duraton": 3}, "duraton"),
        ({"duration": "long"}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"controller": "pid"}, "pid"),
        ({"gains": {"kp": 1.0}}, "gains.kp"),
        ({"gains": {"adapt": 1}}, "gains.adapt"),
        ({"gains": {"lam": [1.0, "x"]}}, "gains.lam[1]"),
        ({"joints": {"joint1": {"lower": "a"}}}, "joints.joint1.lower"),
        ({"joints": {"joint1": {"min": 0.0}}}, "joints.joint1.min"),
        ({"joints": {"joint1": {"velocity": 1.0, "velocity_upper": 2.0}}}, "joint1"),
        ({"lock": "panda_finger_joint1"}, "lock"),
        ({"margin": 1.5}, "margin"),
        ({"gains": 3}, "gains"),
        ({"armature": "heavy"}, "armature"),
        ({"armature": [0.1, "x"]}, "armature[1]"),
    ],
)
def test_bad_config_entries_raise_config_errors_naming_the_key(data: dict, named: str):
    with pytest.raises(pb.ConfigError, match=named.replace("[", r"\[").replace("]", r"\]")):
        runconfig.parse_config(data)


def test_unknown_joint_in_config_names_the_joint(two_link: pb.Robot):
    cfg = runconfig.parse_config({"joints": {"elbow": {"lower": -1.0}}})
    with pytest.raises(pb.ConfigError, match="elbow"):
        runconfig.bounds_for(two_link, cfg)


def test_override_that_inverts_a_bound_is_rejected_naming_the_joint(two_link: pb.Robot):
    cfg = runconfig.parse_config({"joints": {"joint1": {"lower": 1.0, "upper": 0.5}}})
    with pytest.raises(pb.BoundsError, match="joint1"):
        runconfig.bounds_for(two_link, cfg)


def test_toml_file_round_trip_and_syntax_errors(tmp_path: Path):
    good = tmp_path / "g.toml"
    good.write_text('controller = "slotine_li"\nduration = 1.5\n[gains]\nlam = [1.0, 2.0]\n')
    cfg = runconfig.load_config(good, {"duration": 0.5, "controller": None})
    assert (cfg.controller, cfg.duration, cfg.gains["lam"]) == ("slotine_li", 0.5, [1.0, 2.0])
    bad = tmp_path / "b.toml"
    bad.write_text("margin = = 1\n")
    with pytest.raises(pb.ConfigError, match=r"b\.toml"):
        runconfig.load_config(bad)
    with pytest.raises(pb.ConfigError, match="not found"):
        runconfig.load_config(tmp_path / "none.toml")


def test_seed_trajectory_needs_two_joints(panda: pb.Robot):
    with pytest.raises(pb.ConfigError, match="2-joint"):
        runconfig.run(panda, runconfig.parse_config({"trajectory": "seed", "duration": 0.01}))


def test_unknown_arm_name_lists_the_known_ones():
    with pytest.raises(pb.URDFError, match="panda"):
        pb.Robot.load("pandaa")  # the loader every command uses


def test_progress_prints_quarters_when_not_a_terminal():
    import io

    buf = io.StringIO()
    p = cli.Progress("run", buf)
    for f in np.linspace(0.01, 1.0, 100):
        p(float(f))
    assert buf.getvalue().splitlines() == ["run: 25 %", "run: 50 %", "run: 75 %", "run: 100 %"]


def test_config_armature_reaches_the_robot_and_a_bad_one_names_the_joint(tmp_path: Path):
    """``armature`` (one number, or one per joint) is the robot's rotor inertia in every command; a negative one is
    an input error naming the joint, before anything runs."""
    q = np.zeros(2)
    r = runconfig.robot_for("two_link", runconfig.parse_config({"armature": [0.01, 0.02]}))
    base = pb.Robot.load("two_link")
    np.testing.assert_allclose(np.diag(r.mass_matrix(q) - base.mass_matrix(q)), [0.01, 0.02])
    assert (runconfig.robot_for("two_link", runconfig.parse_config({"armature": 0.5})).model.armature == 0.5).all()
    cfg = tmp_path / "c.toml"
    cfg.write_text("armature = [0.0, -0.1]\n")
    out = run("track", "two_link", "--config", str(cfg), "--duration", "0.1", "--quiet")
    assert out.returncode == cli.EXIT_INPUT and "'joint2'" in out.stderr and "-0.1" in out.stderr
