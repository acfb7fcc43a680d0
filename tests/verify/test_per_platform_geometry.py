"""Each platform with its own geometry: a design whose platforms are calibrated ([calibration.*]) is
modelled with each platform's calibrated legs in the loop's plans and commands, both loop engines,
the plants, and the rigid-drive and multibody certificates. The checks are against leg lengths and
Jacobians computed here from the calibration tables' points, and against the bushing force a
controller with the symmetric layout would leave on the calibrated machine."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign import load_design
from hexalign.design.cell import build_cell
from hexalign.design.spec import BASELINE, stewart_geometry
from hexalign.models.geometry import rotation_zyx
from hexalign.models.kinematics import forward_kinematics, inverse_kinematics, pose_jacobian
from hexalign.verify import plants
from hexalign.verify.loop import _plans, compiled_covers, simulate
from hexalign.verify.model import RunSpec
from hexalign.verify.plants import relative_pose
from hexalign.verify.trajectory import rest_to_rest
from hexalign.verify.model import loop_model
from hexalign.synthesis.certificate import cell_loop_parts

OFF_HOME = np.array([2e-3, -1e-3, 6e-3, np.deg2rad(0.2), np.deg2rad(-0.1), np.deg2rad(0.2)])
"""A workpiece pose offset from home (m, rad) inside every leg's stroke window."""


def _section(platform: str, seed: int) -> tuple[str, np.ndarray, np.ndarray]:
    """A ``[calibration.<platform>]`` table: every point of the symmetric layout moved by ~1 mm
    (at most 2 mm), and reading offsets; returns the text and the base and platform points (m)."""
    nominal = stewart_geometry(load_design())
    rng = np.random.default_rng(seed)
    fixed = nominal.fixed_points + np.clip(rng.normal(0, 1e-3, (6, 3)), -2e-3, 2e-3)
    moving = nominal.moving_points + np.clip(rng.normal(0, 1e-3, (6, 3)), -2e-3, 2e-3)
    offsets = rng.normal(0, 1e-3, 6)

    def points(values: np.ndarray) -> str:
        return "[" + ", ".join("[" + ", ".join(f"{v * 1e3:.6f}" for v in p) + "]" for p in values) + "]"

    text = (f"\n[calibration.{platform}]\nfixed_points_mm = {points(fixed)}\nmoving_points_mm = {points(moving)}\n"
            f"length_offsets_mm = [{', '.join(f'{v * 1e3:.6f}' for v in offsets)}]\nmeasurements = 50\n"
            "source = 'tests'\n")
    # the points as the file holds them (6 decimals of mm)
    return text, np.round(fixed * 1e3, 6) * 1e-3, np.round(moving * 1e3, 6) * 1e-3


def _lengths(fixed: np.ndarray, moving: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Leg lengths (..., 6), m, of the legs b_i -> a_i at ``pose`` (..., 6), written out here."""
    rot = rotation_zyx(pose[..., 3:])
    legs = np.einsum("...ij,kj->...ki", rot, moving) + pose[..., None, :3] - fixed
    return np.linalg.norm(legs, axis=-1)


def _jacobian(fixed: np.ndarray, moving: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """dl/dq (6, 6) of :func:`_lengths` by central differences."""
    h = 1e-7
    cols = [(_lengths(fixed, moving, pose + h * e) - _lengths(fixed, moving, pose - h * e)) / (2 * h)
            for e in np.eye(6)]
    return np.array(cols).T


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """The paper's design with its secondary calibrated, and the secondary's points."""
    text, fixed, moving = _section("secondary", seed=7)
    path = tmp_path_factory.mktemp("cal") / "secondary.toml"
    path.write_text(BASELINE.read_text() + text)
    return load_design(path), fixed, moving


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The paper's design with both platforms calibrated (each its own machine), and their points."""
    primary, fixed1, moving1 = _section("primary", seed=3)
    secondary, fixed2, moving2 = _section("secondary", seed=4)
    path = tmp_path_factory.mktemp("cal") / "both.toml"
    path.write_text(BASELINE.read_text() + primary + secondary)
    return load_design(path), (fixed1, moving1), (fixed2, moving2)


def test_the_cell_carries_each_platforms_own_legs(both, controller):
    design, (fixed1, moving1), (fixed2, moving2) = both
    cell = build_cell(design)
    np.testing.assert_allclose(cell.geometry.fixed_points, fixed1, atol=1e-12)
    np.testing.assert_allclose(cell.secondary_geometry.moving_points, moving2, atol=1e-12)
    model = loop_model(cell, controller)
    for built, (fixed, moving) in zip(model.geometries, ((fixed1, moving1), (fixed2, moving2))):
        np.testing.assert_allclose(built.fixed_points, fixed, atol=1e-12)
        np.testing.assert_allclose(built.moving_points, moving, atol=1e-12)
        np.testing.assert_allclose(built.home_lengths, _lengths(fixed, moving, built.home_pose), atol=1e-12)
    symmetric = build_cell(load_design())
    assert symmetric.geometry.cache_key() == symmetric.secondary_geometry.cache_key()


def test_the_plans_use_each_platforms_legs(both, controller):
    """The primary's commanded extensions are its calibrated legs' lengths less their home lengths;
    the secondary's planned poses are FK of its own legs at the asynchronous pose (a round trip)."""
    design, (fixed1, moving1), (fixed2, moving2) = both
    cell = build_cell(design)
    model = loop_model(cell, controller)
    wp = cell.workpiece
    n = 200
    path = rest_to_rest(wp.home_pose, wp.home_pose + OFF_HOME, 0.1, (n - 1) * 1e-3, 1e-3).position
    rng = np.random.default_rng(0)
    drift = np.cumsum(rng.normal(0, 1e-6, (n, 6)), axis=0)
    plans = _plans(model, [RunSpec("a", path, drift)])
    p1, p2 = wp.platform_poses(path)
    home1 = _lengths(fixed1, moving1, cell.geometry.home_pose)
    expected = _lengths(fixed1, moving1, p1) - home1
    np.testing.assert_allclose(plans["l1_cmd"][:, 0], expected, atol=1e-12)
    # the symmetric layout would command other extensions (the check can tell them apart)
    symmetric = stewart_geometry(design)
    assert np.abs(inverse_kinematics(symmetric, p1) - symmetric.home_lengths - expected).max() > 1e-5
    np.testing.assert_allclose(plans["p2_cmd_plan"][:, 0], p2 + drift, atol=1e-9)
    # and its planned legs are the secondary's own
    np.testing.assert_allclose(_lengths(fixed2, moving2, plans["p2_cmd_plan"][:, 0]),
                               _lengths(fixed2, moving2, p2 + drift), atol=1e-9)


def _held_off_home(cell, n: int = 1200, **kwargs) -> tuple[RunSpec, np.ndarray]:
    """A run moved off home in 0.4 s and held, without asynchrony; and its target (workpiece pose)."""
    wp = cell.workpiece
    target = wp.home_pose + OFF_HOME
    path = rest_to_rest(wp.home_pose, target, 0.4, (n - 1) * 1e-3, 1e-3).position
    return RunSpec("rest", path, np.zeros((n, 6)), load_mass=100.0, **kwargs), target


@pytest.mark.parametrize("fidelity, engine", [("rigid-drive", "numpy"), ("rigid-drive", "compiled"),
                                              ("rigid-drive", "numpy-reference-observation"),
                                              ("multibody", "numpy"), ("multibody", "compiled"),
                                              ("multibody-pinocchio", "numpy")])
def test_at_rest_the_calibrated_cell_keeps_the_bushing_relaxed(calibrated, controller, fidelity, engine,
                                                                monkeypatch):
    """Moved off home and held, without asynchrony or admittance: with the secondary's IK on its own
    legs (and the plant's FK, its dynamics and its drives' feedforward on the same legs) both
    platforms reach their planned poses and the bushing carries (almost) nothing; a controller with
    the symmetric layout would leave hundreds of newtons in it."""
    design, fixed, moving = calibrated
    cell = build_cell(design)
    model = loop_model(cell, controller)
    wp = cell.workpiece
    run, target = _held_off_home(cell, admittance=False)
    if fidelity != "multibody-pinocchio":
        assert compiled_covers(model, [run], fidelity)        # the chain has both geometries
    if engine == "numpy-reference-observation":               # the plant's numpy observation
        monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    record = simulate(model, [run], fidelity=fidelity, engine=engine.split("-")[0])[0]
    assert record.info["engine"] == engine.split("-")[0]
    assert np.abs(record.internal_force[-100:, :3]).max() < 5.0                    # N
    p1, p2 = wp.platform_poses(target)
    np.testing.assert_allclose(record.secondary_pose[-1, :3], p2[:3], atol=5e-6)
    # what the symmetric layout's commands would do on this secondary (FK of the calibrated legs)
    symmetric = stewart_geometry(design)
    legs = _lengths(fixed, moving, cell.secondary_geometry.home_pose) + inverse_kinematics(symmetric, p2) \
        - symmetric.home_lengths
    reached = forward_kinematics(cell.secondary_geometry, legs, guess=p2).pose
    np.testing.assert_allclose(_lengths(fixed, moving, reached), legs, atol=1e-9)
    attachment = wp.platform_poses(wp.workpiece_pose_from_primary(p1))[1]
    mismatch = -relative_pose(attachment[None], reached[None])[0] * model.bushing_stiffness
    assert np.abs(mismatch[:3]).max() > 200.0


def test_the_rigid_drive_certificate_uses_the_secondarys_legs(calibrated, controller):
    design, fixed, moving = calibrated
    cell = build_cell(design)
    pose = cell.workpiece.platform_poses(cell.workpiece.home_pose + OFF_HOME)[1]
    parts = cell_loop_parts(cell, controller, pose)
    np.testing.assert_allclose(parts.leg_jacobian, _jacobian(fixed, moving, pose), atol=1e-6)
    assert np.abs(pose_jacobian(stewart_geometry(design), pose) - parts.leg_jacobian).max() > 1e-3


def test_the_multibody_certificate_uses_each_platforms_legs(both, controller):
    """The assembly is closed with each platform's own legs at rest under its feedforward (the
    linearisation refuses otherwise), and the secondary's leg Jacobian is its own."""
    from hexalign.certification import MultibodyCell
    from hexalign.models.linear_assembly import closure_error

    design, (fixed1, moving1), (fixed2, moving2) = both
    mb = MultibodyCell(design, controller, None)
    load = next(iter(mb.masses))
    pose = mb.cell.workpiece.home_pose + OFF_HOME
    parts, _ = mb.parts(load, pose, "off home")
    p1, p2 = mb.cell.workpiece.platform_poses(pose)
    np.testing.assert_allclose(parts.leg_jacobian, _jacobian(fixed2, moving2, p2), atol=1e-6)
    asm = mb.assemblies[load]
    q = asm.configuration(p1, p2)
    assert closure_error(asm, q) < 1e-9
    np.testing.assert_allclose(np.asarray(q)[asm.q_index_prismatic],
                               np.concatenate([_lengths(fixed1, moving1, p1) - _lengths(fixed1, moving1, mb.cell.geometry.home_pose),
                                               _lengths(fixed2, moving2, p2) - _lengths(fixed2, moving2, mb.cell.secondary_geometry.home_pose)]),
                               atol=1e-9)


def test_the_leg_force_observer_uses_each_platforms_legs(calibrated, controller):
    """Driven by the leg-force observer, held off home: its bushing wrench is the plant's to 0.01 N
    (an observer that solved the secondary's FK on the symmetric layout is off by about 1 N)."""
    design, _, _ = calibrated
    cell = build_cell(design)
    run, _ = _held_off_home(cell, force_source="legs")
    record = simulate(loop_model(cell, controller), [run], engine="numpy")[0]
    assert record.info["force_source"] == "legs"
    error = record.internal_force_estimate[-100:] - record.internal_force[-100:]
    assert np.abs(error[:, :3]).max() < 0.01


def test_the_compiled_observation_matches_the_numpy_one_in_motion(both, controller, monkeypatch):
    """Both platforms calibrated, condition 6 through its acceleration (with asynchrony and
    admittance): the plant's compiled observation (poses, bushing wrench from the twists) is its
    numpy reference's, each with each platform's own legs."""
    from hexalign.plan import build_plan
    from hexalign.verify.campaign import run_specs

    design = both[0]
    n = 500
    runs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:n], asynchrony=s.asynchrony[:n], drift=None)
            for s in run_specs(build_plan(design), [6], 1)]
    model = loop_model(build_cell(design), controller)
    compiled = simulate(model, runs, engine="numpy")
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    reference = simulate(model, runs, engine="numpy")
    for a, b in zip(compiled, reference):
        np.testing.assert_allclose(a.secondary_pose, b.secondary_pose, rtol=0, atol=1e-10)
        scale = np.abs(b.bushing_wrench).max()
        assert scale > 1e2                              # the bushing is loaded: the comparison means something
        np.testing.assert_allclose(a.bushing_wrench, b.bushing_wrench, rtol=0, atol=1e-8 * scale)


def test_the_reduced_plants_feedforward_is_pinocchios_per_platform(both, controller):
    """The multibody plant's drives hold each platform with its own legs: the pose-coordinate
    feedforward equals the Pinocchio one of each platform alone (a second method)."""
    from hexalign.models.dynamics import StewartDynamics, static_actuator_forces
    from hexalign.verify.reduced_plant import static_servo_forces

    cell = build_cell(both[0])
    p1, p2 = cell.workpiece.platform_poses(cell.workpiece.home_pose + OFF_HOME)
    primary, secondary = (StewartDynamics(g, cell.masses) for g in cell.geometries)
    expected = static_actuator_forces(primary, cell.workpiece, p1, p2, 100.0, secondary=secondary)
    ours = static_servo_forces(loop_model(cell, controller), p1[None], p2[None], np.array([100.0]))[0]
    np.testing.assert_allclose(ours, expected, rtol=1e-9, atol=1e-9)
    symmetric = StewartDynamics(stewart_geometry(both[0]), cell.masses).inverse_dynamics(p2)[0]
    assert np.abs(symmetric - expected[6:]).max() > 1e-3          # N: the check can tell the legs apart


def test_the_pinocchio_plants_feedforward_is_each_platforms(both, controller):
    """The Pinocchio plant's drive feedforward holds each platform with its own legs (review: this call
    site had no test): Pinocchio's inverse dynamics of each platform alone, built here from the geometries."""
    from hexalign.models.dynamics import StewartDynamics, static_actuator_forces
    from hexalign.verify.model import RunSpec
    from hexalign.verify.plants import MultibodyPlant

    cell = build_cell(both[0])
    p1, p2 = cell.workpiece.platform_poses(cell.workpiece.home_pose + OFF_HOME)
    primary, secondary = (StewartDynamics(g, cell.masses) for g in cell.geometries)
    expected = static_actuator_forces(primary, cell.workpiece, p1, p2, 100.0, secondary=secondary)
    path = np.tile(cell.workpiece.home_pose + OFF_HOME, (2, 1))
    plant = MultibodyPlant(loop_model(cell, controller), [RunSpec("ff", path, np.zeros((2, 6)), load_mass=100.0)],
                           p1[None], p2[None])
    np.testing.assert_allclose(plant.feedforward[0], expected, rtol=1e-9, atol=1e-9)
    symmetric = StewartDynamics(stewart_geometry(both[0]), cell.masses).inverse_dynamics(p2)[0]
    assert np.abs(symmetric - expected[6:]).max() > 1e-3          # N: the check can tell the legs apart


def test_the_rigid_drive_legs_forces_in_motion_are_each_platforms(both, controller):
    """What the rigid-drive plant's leg-force sensors read (``axial_forces``) while the secondary
    moves and accelerates under a bushing wrench: Pinocchio's inverse dynamics of the secondary on
    its own legs, with its pose rate and acceleration turned into leg rates here (from the points)."""
    from hexalign.models.dynamics import StewartDynamics

    design, _, (fixed2, moving2) = both
    cell = build_cell(design)
    model = loop_model(cell, controller)
    wp = cell.workpiece
    p1, p2 = wp.platform_poses(wp.home_pose + OFF_HOME)
    run = RunSpec("moving", np.tile(wp.home_pose, (2, 1)), np.zeros((2, 6)))
    plant = plants.RigidDrivePlant(model, [run], p1[None], p2[None])
    q_rate = np.array([0.03, -0.02, 0.05, 0.1, -0.05, 0.08])
    q_acc = np.array([1.5, -2.0, 3.0, 6.0, -4.0, 5.0])
    h, period = 1e-6, model.period
    jac = _jacobian(fixed2, moving2, p2)
    jac_dot = (_jacobian(fixed2, moving2, p2 + h * q_rate) - _jacobian(fixed2, moving2, p2 - h * q_rate)) / (2 * h)
    rate2 = jac @ q_rate
    rate2_before = rate2 - period * (jac @ q_acc + jac_dot @ q_rate)
    plant.xg[0, 6:, 1], plant._rate_before[0, 6:] = rate2, rate2_before
    f_mea = np.array([300.0, -900.0, 1200.0, 20.0, -35.0, 15.0])
    forces = plant.axial_forces(0, f_mea, 100.0)
    rot = rotation_zyx(wp.workpiece_pose_from_primary(p1)[3:])
    on_secondary = np.concatenate([rot @ f_mea[:3], rot @ f_mea[3:]])
    expected = StewartDynamics(cell.secondary_geometry, cell.masses).inverse_dynamics(p2, q_rate, q_acc, on_secondary)[0]
    np.testing.assert_allclose(forces[6:], expected, rtol=0, atol=0.01)           # N (differences of differences)
    at_rest = StewartDynamics(cell.secondary_geometry, cell.masses).inverse_dynamics(p2, wrench=on_secondary)[0]
    assert np.abs(at_rest - expected).max() > 1.0                                # the motion is seen


def test_shared_impedance_certificate_uses_the_primarys_legs(both, controller):
    """Shared impedance: the multibody certificate's primary compliance has the primary's own leg
    Jacobian, the secondary's part the secondary's."""
    from hexalign.certification import MultibodyCell
    from hexalign.modes import mode_twin

    design, (fixed1, moving1), (fixed2, moving2) = both
    mb = MultibodyCell(mode_twin(design, "shared", "wrench-prediction"), controller, None)
    pose = mb.cell.workpiece.home_pose + OFF_HOME
    parts, _ = mb.parts(next(iter(mb.masses)), pose, "off home")
    p1, p2 = mb.cell.workpiece.platform_poses(pose)
    np.testing.assert_allclose(parts.primary.leg_jacobian, _jacobian(fixed1, moving1, p1), atol=1e-6)
    np.testing.assert_allclose(parts.leg_jacobian, _jacobian(fixed2, moving2, p2), atol=1e-6)


def test_check_reports_each_platforms_own_legs(both, capsys, monkeypatch):
    """``hexalign check`` (the kinematic study) gives each platform's leg lengths on its own legs, and
    says the design is calibrated (no warning of a symmetric layout). The study checked is the one the
    command computed (kept as it returns it, not computed a second time)."""
    import hexalign.pipeline
    from hexalign.cli import main

    design, (fixed1, moving1), (fixed2, moving2) = both
    studies = []
    real_study = hexalign.pipeline.kinematic_study
    monkeypatch.setattr(hexalign.pipeline, "kinematic_study", lambda d, c=None: studies.append(real_study(d, c)) or studies[-1])
    assert main(["check", str(design.source)]) == 0
    out = capsys.readouterr()
    assert "calibrates the primary and secondary" in out.out and "its own legs" in out.out
    assert "warning" not in out.err
    (study,) = [s.to_dict() for s in studies]          # the typed study, as its JSON
    for name, target in design.targets.items():
        p1, p2 = build_cell(design).workpiece.platform_poses(target.pose)
        entry = study["targets"][name]
        np.testing.assert_allclose(np.array(entry["primary"]["leg_lengths_mm"]) * 1e-3,
                                   _lengths(fixed1, moving1, p1), atol=1e-12)
        np.testing.assert_allclose(np.array(entry["secondary"]["leg_lengths_mm"]) * 1e-3,
                                   _lengths(fixed2, moving2, p2), atol=1e-12)
        assert entry["secondary"]["tracking"]["newton"]["failures"] == 0


def test_the_linearised_observer_maps_the_secondarys_forces_by_its_own_legs(both, controller):
    """The multibody certificate driven by the leg-force observer (force source "legs"): the
    linearised estimate moves with the secondary's axial forces by -blockdiag(R1^T, R1^T) J2^T, J2
    the twist Jacobian of eq. (3) written out here from the secondary's calibrated points."""
    from hexalign.certification import MultibodyCell

    design, _, (fixed2, moving2) = both
    observed = dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, force_source="legs"))
    mb = MultibodyCell(observed, controller, None)
    pose = mb.cell.workpiece.home_pose + OFF_HOME
    parts, _ = mb.parts(next(iter(mb.masses)), pose, "off home")
    p1, p2 = mb.cell.workpiece.platform_poses(pose)
    arms = moving2 @ rotation_zyx(p2[3:]).T
    legs = arms + p2[:3] - fixed2
    n = legs / np.linalg.norm(legs, axis=1, keepdims=True)
    twist_jacobian = np.hstack([n, np.cross(arms, n)])                   # (6 legs, 6)
    rot1_t = rotation_zyx(p1[3:]).T
    expected = -np.block([[rot1_t, np.zeros((3, 3))], [np.zeros((3, 3)), rot1_t]]) @ twist_jacobian.T
    np.testing.assert_allclose(parts.observer.force[:, 6:], expected, atol=1e-6)
