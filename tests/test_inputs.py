"""Issue 11: every bad or edge input gets a PinbarrierError (or a one-line CLI message and a non-zero
exit) naming the joint, link, value or path and what to do, before anything runs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import pinbarrier as pb
from pinbarrier import cli

LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'
INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'


def urdf(tmp_path: Path, joints: str, links: str | None = None, name: str = "arm.urdf") -> Path:
    """A URDF with links base, a, b (each 1 kg) unless ``links`` is given."""
    if links is None:
        links = f'<link name="base"/><link name="a">{INERTIAL}</link><link name="b">{INERTIAL}</link>'
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?><robot name="arm">{links}{joints}</robot>')
    return p


def joint(name: str, parent: str, child: str, extra: str = LIMIT, kind: str = "revolute") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>{extra}</joint>'
    )


TWO = joint("j1", "base", "a") + joint("j2", "a", "b")


# ---------------------------------------------------------------- 1-DoF arms
def test_cli_tracks_a_one_joint_arm(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["track", "two_link", "--lock", "joint1", "--duration", "0.1", "--quiet"]) == 0
    assert "joint2" in capsys.readouterr().out


def test_one_joint_urdf_with_custom_gamma(tmp_path: Path) -> None:
    robot = pb.Robot.load(
        urdf(tmp_path, joint("j1", "base", "a"), f'<link name="base"/><link name="a">{INERTIAL}</link>')
    )
    assert robot.nv == 1
    for law in ("barrier", "paper", "slotine_li"):
        result = pb.track(robot, duration=0.2, controller=law, gains={"gamma": 0.3})
        assert result.completed and result.summary()["inside"], (law, result.message)


# ---------------------------------------------------------------- locking a joint named like a link
def test_lock_a_joint_that_shares_its_name_with_a_link(tmp_path: Path) -> None:
    links = f'<link name="base"/><link name="a">{INERTIAL}</link><link name="wrist">{INERTIAL}</link>'
    p = urdf(tmp_path, joint("j1", "base", "a") + joint("wrist", "a", "wrist"), links)
    robot = pb.Robot.load(p, ("wrist",))
    assert robot.joint_names == ("j1",) and robot.locked_joints == ("wrist",)
    assert robot.frame_placement(np.zeros(1), "wrist").shape == (3,)  # the link, not the locked joint
    assert pb.track(robot, duration=0.1).completed


# ---------------------------------------------------------------- inertia
@pytest.mark.parametrize(
    ("inertial", "match"),
    [
        (
            '<mass value="-1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>',
            r"link 'b' has mass -1 kg; a mass must be >= 0",
        ),
        (
            '<mass value="1"/><inertia ixx="0.01" ixy="0.05" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>',
            r"link 'b': inertia tensor is not positive semi-definite \(principal moments -0.04",
        ),
        (
            '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/>',
            r"link 'b': principal moments \(0.01, 0.01, 0.05 kg m\^2\) break the triangle inequality",
        ),
        ('<mass value="nan"/>', r"link 'b' <mass>: value='nan' is not finite"),
    ],
)
def test_physically_invalid_inertia_is_refused_with_the_link(tmp_path: Path, inertial: str, match: str) -> None:
    links = f'<link name="base"/><link name="a">{INERTIAL}</link><link name="b"><inertial>{inertial}</inertial></link>'
    with pytest.raises(pb.InertiaError if "nan" not in inertial else pb.URDFError, match=match):
        pb.Robot.load(urdf(tmp_path, TWO, links))


def test_massless_link_that_matters_is_refused(tmp_path: Path) -> None:
    links = f'<link name="base"/><link name="a">{INERTIAL}</link><link name="b"/>'
    with pytest.raises(pb.InertiaError, match=r"joint 'j2' moves no mass or inertia .*links after it \('b'\)"):
        pb.Robot.load(urdf(tmp_path, TWO, links))
    robot = pb.Robot.load(urdf(tmp_path, TWO, links), ("j2",))  # locked, the massless link does not matter
    assert robot.joint_names == ("j1",)


# ---------------------------------------------------------------- URDF limits and urdfdom's reasons
def test_lower_above_upper_is_refused(tmp_path: Path) -> None:
    bad = joint("j2", "a", "b", '<limit lower="1" upper="-1" effort="10" velocity="2"/>')
    with pytest.raises(pb.URDFError, match=r"joint 'j2': <limit lower=1 upper=-1> has lower above upper; swap"):
        pb.Robot.load(urdf(tmp_path, joint("j1", "base", "a") + bad))


@pytest.mark.parametrize(
    ("limit", "said"),
    [
        ('<limit lower="0.5" upper="0.5" effort="10" velocity="2"/>', "lower = upper = 0.5, no position range"),
        ('<limit lower="-1" upper="1" effort="10" velocity="0"/>', "<limit velocity> is 0, read as no velocity limit"),
        ('<limit lower="-1" upper="1" effort="0" velocity="2"/>', "<limit effort> is 0, read as no effort limit"),
    ],
)
def test_limits_read_as_none_are_stated(tmp_path: Path, limit: str, said: str) -> None:
    p = urdf(tmp_path, joint("j1", "base", "a") + joint("j2", "a", "b", limit))
    with pytest.warns(pb.PinbarrierWarning, match=f"joint 'j2': .*{said}") as record:
        robot = pb.Robot.load(p)
    assert len(record) == 1 and robot.notes == (str(record[0].message),)


def test_cli_prints_notes_on_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    limit = '<limit lower="-1" upper="1" effort="10" velocity="0"/>'
    p = urdf(tmp_path, joint("j1", "base", "a") + joint("j2", "a", "b", limit))
    assert cli.main(["limits", str(p)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "pinbarrier: note: arm.urdf: joint 'j2': <limit velocity> is 0, read as no velocity limit (no velocity barrier)"
    ]


def test_mimic_joint_is_stated_unless_locked(tmp_path: Path) -> None:
    mimic = LIMIT + '<mimic joint="j1" multiplier="2" offset="0.1"/>'
    p = urdf(tmp_path, joint("j1", "base", "a") + joint("j2", "a", "b", mimic))
    said = r"joint 'j2' mimics joint 'j1' \(multiplier 2, offset 0.1\) .* controlled as an independent joint; lock it"
    with pytest.warns(pb.PinbarrierWarning, match=said):
        assert pb.Robot.load(p).joint_names == ("j1", "j2")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", pb.PinbarrierWarning)  # locked: nothing to say
        assert pb.Robot.load(p, ("j2",)).joint_names == ("j1",)


def test_unknown_joint_to_lock_named_before_anything_else(tmp_path: Path) -> None:
    with pytest.raises(
        pb.JointError, match=r"cannot lock unknown joint\(s\) \['j9'\] in arm.urdf; joints are \['j1', 'j2'\]"
    ):
        pb.Robot.load(urdf(tmp_path, TWO), ("j9",))


@pytest.mark.parametrize(
    ("joints", "links", "match"),
    [
        (joint("j1", "base", "a") + joint("j2", "a", "b", ""), None, r"joint 'j2' \(revolute\) has no <limit>"),
        (joint("j1", "base", "a") + joint("j1", "a", "b"), None, r"two <joint> elements are named 'j1'"),
        (
            joint("j1", "base", "a"),
            f'<link name="base"/><link name="a">{INERTIAL}</link><link name="a"/>',
            r"two <link> elements are named 'a'",
        ),
        (
            joint("j1", "base", "a") + joint("j2", "a", "b", '<limit lower="nan" upper="1" effort="1" velocity="1"/>'),
            None,
            r"joint 'j2' <limit>: lower='nan' is not finite",
        ),
        (
            joint("j1", "base", "a") + joint("j2", "a", "b", '<limit lower="-1" upper="x" effort="1" velocity="1"/>'),
            None,
            r"joint 'j2' <limit>: upper='x' is not a number",
        ),
        (joint("j1", "base", "a"), None, r"2 root links \['base', 'b'\]"),
        (joint("j1", "base", "b") + joint("j2", "a", "b"), None, r"link 'b' is the child of two joints"),
        (
            joint("j1", "base", "a") + joint("j2", "a", "b").replace('xyz="0 1 0"', 'xyz="0 0 0"'),
            None,
            r"joint 'j2': <axis xyz='0 0 0'> must be 3 finite numbers, not all 0",
        ),
        (joint("j1", "base", "a", kind="hinge") + joint("j2", "a", "b"), None, r"joint 'j1' has type 'hinge'"),
    ],
)
def test_urdf_reasons_reach_the_exception(tmp_path: Path, joints: str, links: str | None, match: str) -> None:
    with pytest.raises(pb.URDFError, match=match):
        pb.Robot.load(urdf(tmp_path, joints, links))


# ---------------------------------------------------------------- type errors
@pytest.fixture(scope="module")
def two_link() -> pb.Robot:
    return pb.Robot.load("two_link")


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda r: pb.JointBounds(["a", "b"], [1, 1], [-1, -1], [1, 1]), pb.BoundsError, r"q_lower must be numbers"),
        (lambda r: pb.JointBounds.from_robot(r, margin="5%"), pb.ConfigError, r"margin must be a number, got str"),
        (lambda r: pb.track(r, duration="0.2"), pb.ConfigError, r"duration must be a number, got str '0.2'"),
        (lambda r: pb.track(r, duration=0.1, gains={"kd": "high"}), pb.ConfigError, r"gains\['kd'\] .* got str 'high'"),
        (lambda r: pb.track(r, duration=0.1, gains={"kd": [1, "x"]}), pb.ConfigError, r"gains\['kd'\]"),
        (lambda r: pb.track(r, duration=0.1, gains="fast"), pb.ConfigError, r"gains must be a dict"),
        (lambda r: pb.track(None, duration=0.1), pb.ConfigError, r"needs a Robot or a URDF path .* got NoneType"),
        (lambda r: pb.track(r, duration=0.1, controller=3), pb.ConfigError, r"controller must be a law's name"),
        (lambda r: pb.Robot.from_urdf(123), pb.URDFError, r"needs a path to a \.urdf file .* got int 123"),
        (lambda r: pb.Robot.load(None), pb.URDFError, r"got NoneType"),
        (
            lambda r: pb.Robot.from_urdf(pb.bundled_urdf(), locked_joints=None),
            pb.JointError,
            r"locked_joints must be a list of joint names, got NoneType",
        ),
        (lambda r: pb.Robot.load("two_link", "joint1"), pb.JointError, r"got str 'joint1'"),
        (lambda r: pb.track(r, duration=0.1, locked_joints=None), pb.JointError, r"locked_joints must be a list"),
        (lambda r: r.with_payload(-1.0), pb.ConfigError, r"payload mass must be finite and >= 0 kg, got -1"),
        (lambda r: r.with_payload("1"), pb.ConfigError, r"payload mass must be a number"),
        (
            lambda r: r.with_payload(1.0, com=(0, 0)),
            pb.ShapeError,
            r"payload com .* must have shape \(3,\), got \(2,\)",
        ),
        (lambda r: r.with_payload(1.0, com=(0, 0, np.nan)), pb.NonFiniteError, r"payload com .* is nan"),
        (lambda r: pb.simulate("barrier", r, pb.SeedTrajectory(), duration=0.1), pb.ConfigError, r"needs a Controller"),
        (lambda r: pb.track(r, duration=0.1, q0="ab"), pb.ConfigError, r"q0 must be 2 numbers, got 'ab'"),
        (lambda r: pb.track(r, duration=0.1, dq0=["a", "b"]), pb.ConfigError, r"dq0 must be 2 numbers"),
        (lambda r: pb.track(r, duration=0.1, theta0="x"), pb.ConfigError, r"theta0 must be numbers"),
        (lambda r: pb.track(r, duration=0.1, control_period="x"), pb.ConfigError, r"control_period must be a number"),
        (lambda r: pb.track(r, duration=0.1, noise="x"), pb.ConfigError, r"noise must be a number"),
        (lambda r: pb.track(r, duration=0.1, seed="x"), pb.ConfigError, r"seed must be a whole number or None"),
        (lambda r: pb.track(r, duration=0.1, bounds="x"), pb.ConfigError, r"bounds must be a pb.JointBounds"),
        (lambda r: pb.track(r, duration=0.1, plant="x"), pb.ConfigError, r"plant must be a Robot or have nv"),
        (lambda r: pb.track(r, duration=0.1, saturate="x"), pb.ConfigError, r"saturate must be True or False"),
        (lambda r: pb.track(r, duration=0.1, progress=3), pb.ConfigError, r"progress must be a callable"),
        (lambda r: pb.track(r, 5, duration=0.1), pb.ConfigError, r"desired must be a callable"),
    ],
)
def test_type_errors_are_wrapped(two_link: pb.Robot, call, error: type, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(error, match=match):
        call(two_link)


def test_desired_returning_strings(two_link: pb.Robot) -> None:
    with pytest.raises(pb.ConfigError, match=r"desired q at t = 0 s must be numbers, got \['a', 'b'\]"):
        pb.track(two_link, lambda t: (["a", "b"], np.zeros(2), np.zeros(2)), duration=0.1)


class WrongPlant:
    """A custom plant whose effort vector is for another arm."""

    def __init__(self, robot: pb.Robot, effort: np.ndarray) -> None:
        self.nv, self.theta, self.effort_limit = robot.nv, robot.theta, effort

    def step(self, q, dq, tau, h):  # type: ignore[no-untyped-def]
        raise AssertionError("must not run")


@pytest.mark.parametrize(
    ("effort", "error", "match"),
    [
        (np.ones(3), pb.ShapeError, r"plant.effort_limit must have shape \(2,\) .* got \(3,\)"),
        (np.array([1.0, -1.0]), pb.ConfigError, r"effort_limit of joint 'joint2' is -1.0"),
    ],
)
def test_custom_plant_with_wrong_effort_vector(two_link: pb.Robot, effort: np.ndarray, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        pb.track(two_link, duration=0.1, plant=WrongPlant(two_link, effort))


# ---------------------------------------------------------------- sizes and rounding
def test_huge_duration_refused_with_the_memory_it_needs(two_link: pb.Robot) -> None:
    with pytest.raises(pb.ConfigError) as info:
        pb.track(two_link, duration=1e12)
    msg = str(info.value)
    assert "1e+15 samples" in msg and "PiB" in msg and "the longest run that fits is" in msg, msg


def test_duration_not_a_multiple_of_the_period(two_link: pb.Robot) -> None:
    with pytest.raises(
        pb.ConfigError, match=r"duration 0.2505 s is not a whole number of control periods .* 0.25 or 0.251"
    ):
        pb.track(two_link, duration=0.2505)
    assert len(pb.track(two_link, duration=0.05).t) == 50  # 0.05 / 1e-3 = 50.000000000000004 is whole


@pytest.mark.parametrize("substeps", [1.7, 0, True, "2"])
def test_substeps_must_be_a_whole_number(two_link: pb.Robot, substeps: object) -> None:
    with pytest.raises(pb.ConfigError, match=r"substeps must be a whole number >= 1"):
        pb.track(two_link, duration=0.1, substeps=substeps)


def test_demo_duration_zero_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["demo", "two-link", "--duration", "0", "--out", str(tmp_path / "d"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == "pinbarrier: error: --duration must be > 0 s, got 0"
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("law", ["slotine_li", "barrier", "paper"])
@pytest.mark.parametrize("dt", [-1.0, np.nan, np.inf, 0.0, "0.001"])
def test_step_dt_refused_before_theta_moves(two_link: pb.Robot, law: str, dt: object) -> None:
    ctrl = pb.make_controller(law, two_link)
    theta = ctrl.theta_hat.copy()
    q = two_link.neutral()
    with pytest.raises(pb.ConfigError, match=rf"{law}: step dt must be"):
        ctrl.step(q, np.ones(2), q + 0.1, np.zeros(2), np.zeros(2), dt)  # type: ignore[arg-type]
    np.testing.assert_array_equal(ctrl.theta_hat, theta)


def test_controller_built_for_another_robot(two_link: pb.Robot) -> None:
    panda = pb.Robot.load("panda")
    ctrl = pb.make_controller("barrier", panda)
    with pytest.raises(pb.ConfigError, match=r"controller was built for robot 'panda' .* not for 'two_link'"):
        pb.track(two_link, duration=0.1, controller=ctrl)
    with pytest.raises(pb.ConfigError, match=r"controller was built for .*panda\.urdf, not for .*two_link\.urdf"):
        pb.track(pb.bundled_urdf("two_link"), duration=0.1, controller=ctrl)
    same = pb.make_controller("slotine_li", two_link.copy())  # a copy of the same robot is fine
    assert pb.track(two_link, duration=0.05, controller=same).completed


def test_unknown_arm_lists_every_arm() -> None:
    for load in (pb.Robot.from_example, pb.Robot.load):
        with pytest.raises(pb.URDFError) as info:
            load("r2d2")
        for arm in ("two_link", "panda", "so100", "ur5", "double_pendulum"):
            assert repr(arm) in str(info.value)


# ---------------------------------------------------------------- saved runs
@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pb.track(pb.Robot.load("two_link"), duration=0.05).save(tmp_path_factory.mktemp("run") / "run.npz")


def test_load_bad_run_files(tmp_path: Path, saved: Path) -> None:
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(saved.read_bytes()[:2000])
    unrelated = tmp_path / "unrelated.npz"
    np.savez(unrelated, x=np.zeros(3))
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    cases = {
        tmp_path / "missing.npz": r"run file not found: .*missing\.npz",
        tmp_path: r"run file not found: .* \(it is a folder\)",
        truncated: r"truncated\.npz is not a pinbarrier run .* damaged \(truncated\?\)",
        unrelated: r"unrelated\.npz is not a pinbarrier run .* it has no 'meta' entry",
        single: r"single\.npy is not a pinbarrier run .* single array",
        text: r"notes\.txt is not a pinbarrier run",
    }
    for path, match in cases.items():
        with pytest.raises(pb.ResultFileError, match=match):
            pb.TrackingResult.load(path)
    assert pb.TrackingResult.load(saved).nv == 2


def test_view_a_truncated_file(tmp_path: Path, saved: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(saved.read_bytes()[:3000])
    assert cli.main(["view", str(truncated), "--seconds", "0.1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "t.npz is not a pinbarrier run" in err[0]


# ---------------------------------------------------------------- output paths
def _cli_track(*extra: str) -> list[str]:
    return ["track", "two_link", "--duration", "0.05", "--quiet", *extra]


@pytest.mark.parametrize(
    ("option", "target", "match"),
    [
        ("--out", "adir", r"--out .*adir is a folder; give a file name \(e.g. .*adir/run\.npz\)"),
        ("--html", "adir", r"--html .*adir is a folder; give a file name \(e.g. .*adir/run\.html\)"),
        ("--out", "afile/run.npz", r"--out .*afile is a file, so no folder can be made under it"),
        ("--html", "afile/deeper/run.html", r"afile is a file, so no folder can be made under it"),
        ("--plot", "afile", r"--plot .*afile is a file, a folder is needed"),
        ("--plot", "afile/plots", r"afile is a file, so no folder can be made under it"),
        ("--out", "/proc/pinbarrier/run.npz", r"cannot write in /proc"),
        ("--html", "/sys/run.html", r"cannot write in /sys"),
    ],
)
def test_output_paths_checked_before_the_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    option: str,
    target: str,
    match: str,
) -> None:
    import re

    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    ran: list[object] = []
    monkeypatch.setattr(cli, "run", lambda *a, **k: ran.append(a))  # must not be reached
    path = target if target.startswith("/") else str(tmp_path / target)
    assert cli.main(_cli_track(option, path)) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err
    assert ran == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]
    assert list((tmp_path / "adir").iterdir()) == []


def test_unwritable_folder_as_a_user(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):  # root writes anyway: the probe rightly says it is writable
            assert pb.validation.check_output_path(ro / "run.npz") == ro / "run.npz"
        else:
            with pytest.raises(pb.OutputPathError, match="cannot write in"):
                pb.validation.check_output_path(ro / "run.npz")
    finally:
        ro.chmod(0o755)
    assert list(ro.iterdir()) == []


def test_outputs_written_without_temporaries(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, plots = tmp_path / "new" / "run.npz", tmp_path / "new" / "plots"
    assert cli.main(_cli_track("--out", str(out), "--plot", str(plots))) == 0
    assert pb.TrackingResult.load(out).nv == 2
    names = sorted(p.name for p in (tmp_path / "new").rglob("*"))
    assert names and not [n for n in names if ".tmp" in n or n.startswith(".")], names
    assert (plots / "positions.png").stat().st_size > 0


def test_atomic_write_leaves_nothing_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "plot.png"
    target.write_bytes(b"old")

    def half(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        pb.validation.atomic_write(target, half)
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["plot.png"]
